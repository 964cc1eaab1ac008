"""Hard touchdowns: which starts end in a landing outside the touchdown-speed tolerance, and how hard.

    python bench/touchdown_tail.py --policy policies/ppo-rajs-s.pt [--episodes 4000] [--seed 1]

Flies `rajs-eval`'s episodes (seed, 0..N−1; `sim.evaluate.run_episodes`) with a policy file or
`baseline` and, within landings, counts the hard touchdowns (vy outside its Table I tolerance) by the
start's horizontal distance |r0| (`sim.stats.RADIUS_EDGES_M`) and by the unobserved wind's speed, with
their touchdown speeds (m/s) and how often the lateral constraints fail with them. It says whether a
tail of hard landings comes from the last seconds alone (spread over every start) or from the starts
whose divert is longest (concentrated at large |r0|, lateral constraints failing too). Diagnostic only.
"""

from __future__ import annotations

import numpy as np

from sim.evaluate import run_episodes
from sim.stats import RADIUS_EDGES_M, WIND_EDGES_MPS, start_bins, wind_bins
from sim.terminal import CONSTRAINED_NAMES
from evaluation.diagnostics import diagnostic_args

LATERAL = ("x", "z", "vx", "vz")


def hard_touchdowns(res: dict[str, np.ndarray]) -> np.ndarray:
    """Per episode: landed with the touchdown speed outside its tolerance (normalized vy error > 1)."""
    return res["landed"].astype(bool) & (res["normalized_error"][:, CONSTRAINED_NAMES.index("vy")] > 1.0)


def _by_bin(name: str, edges: tuple[float, ...], bins: np.ndarray, landed: np.ndarray, hard: np.ndarray) -> None:
    for k in range(len(edges) - 1):
        m = landed & (bins == k)
        if not m.any():
            continue
        hi = "" if not np.isfinite(edges[k + 1]) else format(edges[k + 1], "g")
        print(f"  {name} {edges[k]:>5g}-{hi:<5}  landings {m.sum():>6}  hard {hard[m].sum():>4}  "
              f"share {hard[m].mean():.4f}")


def main() -> None:
    a, cfg, factory = diagnostic_args(__doc__.splitlines()[0], episodes=4000)
    res = run_episodes(cfg, factory, a.episodes, a.seed)
    landed = res["landed"].astype(bool)
    hard = hard_touchdowns(res)
    print(f"{a.policy}: {a.episodes} episodes of seed {a.seed}: success {res['success'].mean():.4f}, "
          f"{hard.sum()} hard touchdowns in {landed.sum()} landings ({hard.sum() / max(landed.sum(), 1):.4f})")
    rbin, _ = start_bins(res["initial_obs"])
    _by_bin("|r0| [m]     ", RADIUS_EDGES_M, rbin, landed, hard)
    _by_bin("wind [m/s]   ", WIND_EDGES_MPS, wind_bins(res["wind_mps"]), landed, hard)
    if hard.any():
        speed = res["physical_error"][hard, CONSTRAINED_NAMES.index("vy")]
        print("  touchdown speed of the hard ones [m/s]: p10 {:.2f}, median {:.2f}, p90 {:.2f}".format(
            *np.percentile(speed, [10, 50, 90])))
        e = res["normalized_error"][hard]
        print("  lateral constraints failing with them:  " + ", ".join(
            f"{n} {(e[:, CONSTRAINED_NAMES.index(n)] > 1).mean():.2f}" for n in LATERAL))


if __name__ == "__main__":
    main()
