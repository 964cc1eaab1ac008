"""Where the braking guide's roughness comes from: its F2 and success with the attitude loop's gains changed.

    python docs/experiments/data/guide_f2_sweep.py [--episodes 1000] [--seed 1]

Flies the braking-aware guide (sim/guide.py, wind unobserved) with its default gains and with one or two
gains replaced (dataclasses.replace on GuideGains), on the same episodes, and prints success and mean F2
for each. Experiment 32 (docs/experiments/32-far-starts-and-smoothness.md). Diagnostic only.
"""

from __future__ import annotations

import argparse
import dataclasses

from sim.config import PlantConfig
from sim.evaluate import run_episodes
from sim.guide import BrakingGuide, GuideGains

VARIANTS = (
    {},
    {"att_krate": 7.0}, {"att_krate": 5.0}, {"att_krate": 3.5},
    {"att_kp": 0.7}, {"tilt_rate_dps": 10.0},
    {"att_krate": 5.0, "tilt_rate_dps": 12.0}, {"att_krate": 4.0, "att_kp": 1.3},
    {"att_krate": 5.0, "authority_use": 0.6}, {"att_krate": 5.0, "authority_use": 0.4},
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    cfg = PlantConfig()
    for change in VARIANTS:
        gains = dataclasses.replace(GuideGains(), **change)
        r = run_episodes(cfg, lambda c, n, g=gains: BrakingGuide(c, n, gains=g), a.episodes, a.seed)
        label = ", ".join(f"{k} {v}" for k, v in change.items()) or "default gains"
        print(f"{label:<40} success {r['success'].mean():.3f}  F2 {r['f2'].mean():.4f}", flush=True)


if __name__ == "__main__":
    main()
