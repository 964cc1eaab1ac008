"""How the unobserved wind moves a controller's touchdown: success by wind speed and the lateral bias.

    python bench/wind_bias.py --policy policies/ppo-rajs-s.pt [--episodes 4000] [--seed 1]

Flies `rajs-eval`'s episodes (seed, 0..N−1; `sim.evaluate.run_episodes`, which also reports each
episode's true mean wind) with a policy file or `baseline`, then, within landings, fits the terminal
lateral position to the wind component along it by least squares (x = a·w_x + b, z = a·w_z + b): a
controller that rejects the wind has a ≈ 0; a proportional controller without wind information leaves
a steady offset a·w. Also prints each constraint's miss rate within landings by wind-speed bin, so the
constraint that the wind breaks is named. Diagnostic only (no figure is written).
"""

from __future__ import annotations

import numpy as np

from sim.evaluate import run_episodes
from sim.stats import WIND_EDGES_MPS, wind_bins
from sim.terminal import CONSTRAINED_NAMES
from evaluation.diagnostics import diagnostic_args

SHOWN = ("x", "z", "vx", "vz", "vy", "pitch", "yaw")


def main() -> None:
    a, cfg, factory = diagnostic_args(__doc__.splitlines()[0], episodes=4000)
    res = run_episodes(cfg, factory, a.episodes, a.seed)
    landed, ok, w = res["landed"], res["success"], res["wind_mps"]
    e = res["normalized_error"]
    term = res["terminal_obs"]
    print(f"{a.policy}: {a.episodes} episodes of seed {a.seed}: success {ok.mean():.4f}, landing {landed.mean():.4f}")
    print("wind speed [m/s]   episodes  success   miss rate within landings: " + " ".join(f"{n:>6}" for n in SHOWN))
    b = wind_bins(w)
    for k in range(len(WIND_EDGES_MPS) - 1):
        m = b == k
        if not m.any():
            continue
        ml = m & landed
        hi = WIND_EDGES_MPS[k + 1]
        miss = " ".join(f"{(e[ml, CONSTRAINED_NAMES.index(n)] > 1).mean():>6.3f}" if ml.any() else "     -"
                        for n in SHOWN)
        print(f"  {WIND_EDGES_MPS[k]:>4g}-{'' if not np.isfinite(hi) else format(hi, 'g'):<4}        {m.sum():>7}  "
              f"{ok[m].mean():.3f}                             {miss}")
    for axis, col, wcol in (("x", 0, 0), ("z", 2, 1)):
        A = np.c_[w[landed, wcol], np.ones(int(landed.sum()))]
        (slope, offset), *_ = np.linalg.lstsq(A, term[landed, col], rcond=None)
        r = np.corrcoef(term[landed, col], w[landed, wcol])[0, 1]
        print(f"terminal {axis} = {slope:.3f} s * wind_{axis} {offset:+.2f} m within landings "
              f"(correlation {r:.2f}; std of {axis} {term[landed, col].std():.2f} m)")


if __name__ == "__main__":
    main()
