"""Step-size convergence of the closed loop: 10 ms against 1 ms substeps, PID baseline, paired episodes.

    python bench/bench_substep.py [--episodes 1000] [--seed 5] [--fine-substep 0.001]

Flies episodes (seed, 0..N−1) with the plant's built-in baseline (`sim.evaluate.run_episodes`,
`baseline_factory`) twice: at the default substep (10 ms) and at `--fine-substep`
(`PlantConfig().replace(timing={"max_substep_s": ...})`; the control period stays 0.1 s). Reports
per constrained terminal state (x, z, vx, vy, vz, φ, ψ, φ̇, ψ̇) the change |s_coarse − s_fine| in units of
its Table I tolerance (the normalized error's range), its max, p99 and p95 over episodes, the episodes
whose ending reason differs, and the success flips.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.config import PlantConfig
from sim.evaluate import baseline_factory, run_episodes
from sim.terminal import CONSTRAINED, targets_and_ranges


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000, help="paired episodes (default 1000)")
    ap.add_argument("--seed", type=int, default=5, help="episode seed (default 5)")
    ap.add_argument("--fine-substep", type=float, default=0.001, help="fine substep, s (default 0.001)")
    a = ap.parse_args()
    cfg = PlantConfig()
    fine_cfg = cfg.replace(timing={"max_substep_s": a.fine_substep})
    t0 = time.perf_counter()
    coarse = run_episodes(cfg, baseline_factory, a.episodes, a.seed)
    t1 = time.perf_counter()
    fine = run_episodes(fine_cfg, baseline_factory, a.episodes, a.seed)
    t2 = time.perf_counter()
    _, ranges = targets_and_ranges(cfg.terminal)
    idx = [i for _, i in CONSTRAINED]
    same = coarse["reason"] == fine["reason"]
    diff = np.abs(coarse["terminal_obs"][:, idx] - fine["terminal_obs"][:, idx]) / ranges
    d = diff[same]
    print(f"PID baseline, {a.episodes} paired episodes, seed {a.seed}: substep {cfg.timing.substep_s * 1e3:g} ms "
          f"({t1 - t0:.0f} s) vs {fine_cfg.timing.substep_s * 1e3:g} ms ({t2 - t1:.0f} s)")
    print(f"ending reason differs in {int((~same).sum())} episodes")
    print("change of the terminal state, in tolerances (episodes with the same ending):")
    print(f"{'state':>11} {'max':>8} {'p99':>8} {'p95':>8}")
    for k, (name, _) in enumerate(CONSTRAINED):
        print(f"{name:>11} {d[:, k].max():>8.4f} {np.percentile(d[:, k], 99):>8.4f} {np.percentile(d[:, k], 95):>8.4f}")
    worst = d.max(axis=1)
    print(f"{'any':>11} {worst.max():>8.4f} {np.percentile(worst, 99):>8.4f} {np.percentile(worst, 95):>8.4f}"
          f"   (episodes over 0.1 tolerance: {int((worst > 0.1).sum())})")
    flips = coarse["success"] != fine["success"]
    print(f"success {coarse['success'].mean():.4f} (coarse) vs {fine['success'].mean():.4f} (fine); "
          f"flips {int(flips.sum())} (lost at fine {int((coarse['success'] & ~fine['success']).sum())}, "
          f"gained {int((~coarse['success'] & fine['success']).sum())})")


if __name__ == "__main__":
    main()
