"""Where a controller's F2 comes from: by action channel and by part of the flight.

    python bench/f2_parts.py --policy policies/ppo-rajs-s.pt [--episodes 1000] [--seed 1]

F2 is the paper's smoothness measure, per episode (1/(T−2))·Σ_t mean_i |a_t − 2a_{t−1} + a_{t−2}| of the
applied commands (`sim.core.RocketCore`, the figure `rajs-eval` reports as the mean over episodes). This
flies the episodes (seed, 0..N−1, all at once in one batched core), records the applied commands, and
splits the sum of the second differences by channel and by the fraction of each episode's flight time
(0-25 %, ... 90-100 %) and by altitude band, with the share of the largest 1 % of steps and how often each channel saturates.
It says which part of the flight a smoothness loss has to act on. Diagnostic only (no figure is written).
"""

from __future__ import annotations

import numpy as np

from sim.config import PlantConfig
from sim.core import RocketCore
from sim.terminal import ACTION_NAMES
from evaluation.diagnostics import diagnostic_args

PHASES = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 0.9), (0.9, 1.0))
ALTITUDE_BANDS_M = (1000.0, 500.0, 170.0, 100.0, 30.0, 0.0)   # band k: [ALTITUDE_BANDS_M[k], the one above)


def fly(cfg: PlantConfig, factory, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Applied commands (T, n, 4), the mask of steps whose second difference counts (T, n), the
    mean over episodes of the plant's own F2, and the observed altitude (m) at each step (T, n)."""
    core = RocketCore(cfg, num_envs=n)
    core.reset(seed, np.arange(n))
    ctl = factory(cfg, n)
    applied, counted, altitude = [], [], []
    while not core.done.all():
        live = ~core.done
        obs = core.observation()
        altitude.append(obs[:, 1].copy())
        counted.append(live & (core.steps >= 2))       # the plant's rule: t ≥ 2 of the episode's commands
        before = [core.applied.copy(), core._applied_prev.copy()]     # a_{t−1}, a_{t−2}
        if ctl is None:                                                # the plant's own baseline flies
            core.step(np.zeros((n, len(ACTION_NAMES))), use_baseline=np.ones(n, dtype=bool))
        else:
            core.step(ctl.act(obs))
        applied.append(np.stack([*before, core.applied.copy()]))       # ..., a_t
    return (np.array(applied), np.array(counted), float(core.episode_results()["f2"].mean()),
            np.array(altitude))


def main() -> None:
    a, cfg, factory = diagnostic_args(__doc__.splitlines()[0], episodes=1000)
    triples, counted, f2_plant, altitude = fly(cfg, factory, a.episodes, a.seed)
    a1, a2, a0 = triples[:, 0], triples[:, 1], triples[:, 2]           # a_{t−1}, a_{t−2}, a_t
    second = np.abs(a0 - 2.0 * a1 + a2)                                 # (T, n, 4)
    m = counted
    per_step = second.mean(-1)
    total = per_step[m].sum()
    print(f"{a.policy}: {a.episodes} episodes of seed {a.seed}")
    print(f"  F2, mean over episodes (rajs-eval's figure)   {f2_plant:.5f}")
    print(f"  F2, mean over counted steps                   {per_step[m].mean():.5f}")
    print("  by channel (mean over steps):  " + ", ".join(f"{name} {second[..., c][m].mean():.5f}"
                                                        for c, name in enumerate(ACTION_NAMES)))
    t = np.arange(m.shape[0])[:, None]
    length = np.maximum(m.sum(0) + 2, 1)[None]                          # the episode's steps
    frac = t / length
    for lo, hi in PHASES:
        s = m & (frac >= lo) & ((frac < hi) if hi < 1 else (frac <= hi))
        first = np.minimum((lo * length[0]).astype(int), m.shape[0] - 1)     # each episode's first step of the part
        y0 = np.median(altitude[first, np.arange(m.shape[1])])
        print(f"  flight {lo:4.0%}-{hi:4.0%}: {per_step[s].sum() / total:6.1%} of the F2 sum, "
              f"mean {per_step[s].mean() if s.any() else float('nan'):.5f} (median altitude at its start {y0:.0f} m)")
    top = np.inf
    for lo in ALTITUDE_BANDS_M:
        s = m & (altitude >= lo) & (altitude < top)
        print(f"  altitude {lo:6.0f}-{top:6.0f} m: {per_step[s].sum() / total:6.1%} of the F2 sum, "
              f"mean {per_step[s].mean() if s.any() else float('nan'):.5f}")
        top = lo
    q = np.sort(per_step[m])
    print(f"  steps: median {np.median(q):.5f}, p99 {np.quantile(q, 0.99):.5f}, largest 1 % carry "
          f"{q[-max(len(q) // 100, 1):].sum() / total:.1%} of the sum")
    sat = (np.abs(a1) >= 1.0)[m]
    print("  saturated (|a| = 1) share of steps:  " + ", ".join(f"{name} {sat[:, c].mean():.3f}"
                                                             for c, name in enumerate(ACTION_NAMES)))


if __name__ == "__main__":
    main()
