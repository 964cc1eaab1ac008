"""Plant throughput: batched control steps per second with the baseline, against the naive path.

    python bench/bench_plant.py [--steps 50] [--sizes 1 256 4096]

Runs on one core (BLAS/OpenMP threads pinned to 1; numpy's elementwise kernels are single-threaded).
The naive peer, measured in the same run, is a Python loop over N single Gymnasium envs
(`gymnasium.make("RocketLanding-v0")`), each flown by the same baseline.
Target (issue 2): >= 100,000 control steps/s at N = 4096 with a 0.1 s period and 10 ms substeps.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import sim  # noqa: E402,F401
from sim.config import PlantConfig  # noqa: E402
from sim.core import RocketCore  # noqa: E402


def batched_rate(n: int, steps: int, cfg: PlantConfig) -> float:
    core = RocketCore(cfg, n)
    core.reset(seed=0)
    zeros, mask = np.zeros((n, 4)), np.ones(n, dtype=bool)
    core.step(zeros, use_baseline=mask)      # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        core.step(zeros, use_baseline=mask)
    return n * steps / (time.perf_counter() - t0)


def naive_rate(n: int, steps: int, cfg: PlantConfig) -> float:
    envs = [gym.make("RocketLanding-v0", config=cfg).unwrapped for _ in range(n)]
    for k, env in enumerate(envs):
        env.reset(seed=0, options={"episode_id": k})
        env.use_baseline = True
    zero = np.zeros(4)
    t0 = time.perf_counter()
    for _ in range(steps):
        for env in envs:
            env.step(zero)
    return n * steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=50, help="control steps timed per size (episodes last ~200)")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 256, 4096])
    p.add_argument("--naive-max", type=int, default=256, help="largest N for the naive loop (it is slow)")
    args = p.parse_args()
    cfg = PlantConfig()
    t = cfg.timing
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        core_note = "pinned to one core"
    except (AttributeError, OSError):
        core_note = "not pinned"
    print(f"control period {t.control_period_s * 1e3:.0f} ms, {t.substeps} substeps of {t.substep_s * 1e3:.1f} ms, "
          f"Heun (RK2) rigid body, baseline controller in the loop, {core_note}")
    print(f"{'N':>6} {'batched steps/s':>16} {'naive steps/s':>14} {'batched/naive':>14}")
    for n in args.sizes:
        fast = batched_rate(n, args.steps, cfg)
        m = min(n, args.naive_max)
        slow = naive_rate(m, max(5, args.steps // 5), cfg)
        note = "" if m == n else f"  (naive measured at N={m}: it scales linearly)"
        print(f"{n:>6} {fast:>16,.0f} {slow:>14,.0f} {fast / slow:>13.1f}x{note}")
    print("target: >= 100,000 control steps/s at N = 4096")


if __name__ == "__main__":
    main()
