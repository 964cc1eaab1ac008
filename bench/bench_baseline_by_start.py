"""Where the PID baseline fails: success by initial horizontal distance and by inbound/outbound start.

    python bench/bench_baseline_by_start.py [--episodes 10000] [--seed 0] [--no-wind]

Flies the plant's built-in baseline on episodes (seed, 0..N−1) with the default plant (mean wind
U(0, 15) m/s unless --no-wind) through `sim.evaluate.run_episodes(..., baseline_factory, ...)`, the
episodes `rajs-eval --policy baseline --episodes N --seed S` flies, and bins them by the initial state
read from `RocketCore.reset` (base position and velocity): |r0| = hypot(x0, z0), and the sign of the
horizontal r0 · v0 (> 0: moving away from the pad at the start, "outbound"; ≤ 0: "inbound").
Table I's ranges give |r0| up to ≈ 740 m (x0 ∈ [−450, 550], z0 ∈ [−500, 500]).
"""

from __future__ import annotations

import argparse

import numpy as np

from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import baseline_factory, run_episodes

EDGES_M = (0, 100, 200, 300, 400, 550, 800)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10000, help="episodes (default 10000)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    ap.add_argument("--no-wind", action="store_true", help="disable the mean wind (default: on)")
    a = ap.parse_args()
    cfg = PlantConfig()
    if a.no_wind:
        cfg = cfg.replace(wind={"enabled": False})
    obs0 = RocketCore(cfg, a.episodes).reset(a.seed, np.arange(a.episodes))
    r0 = np.hypot(obs0[:, 0], obs0[:, 2])
    radial = obs0[:, 0] * obs0[:, 3] + obs0[:, 2] * obs0[:, 5]
    outbound = radial > 0
    res = run_episodes(cfg, baseline_factory, a.episodes, a.seed)
    ok = res["success"]
    print(f"PID baseline, {a.episodes} episodes, seed {a.seed}, {'no wind' if a.no_wind else 'wind U(0, 15) m/s'}: "
          f"success {ok.mean():.4f}, outbound starts {outbound.mean():.3f}")
    print(f"{'|r0| m':>10} {'episodes':>9} {'success (k)':>14} {'inbound n':>10} {'success (k)':>14} "
          f"{'outbound n':>11} {'success (k)':>14}")

    def row(label: str, sel: np.ndarray) -> None:
        cells = []
        for part in (sel, sel & ~outbound, sel & outbound):
            n = int(part.sum())
            cells.append((n, f"{ok[part].mean():.3f} ({int(ok[part].sum())})" if n else "-"))
        print(f"{label:>10} {cells[0][0]:>9} {cells[0][1]:>14} {cells[1][0]:>10} {cells[1][1]:>14} "
              f"{cells[2][0]:>11} {cells[2][1]:>14}")

    for lo, hi in zip(EDGES_M[:-1], EDGES_M[1:]):
        row(f"{lo}-{hi}", (r0 >= lo) & (r0 < hi))
    row("all", np.ones_like(ok))


if __name__ == "__main__":
    main()
