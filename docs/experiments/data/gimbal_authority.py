"""Is a 30 % gimbal-gain loss a robustness problem or an authority problem? The braking guide told, and not told.

    python docs/experiments/data/gimbal_authority.py [--episodes 2000] [--seed 1]

At `actuator.gimbal_gain` 0.7 a full command deflects the nozzle 5.6° instead of 8°: the loop gain falls by 30 %
and so does the largest deflection (the servo's position limit stays 8°, so at 1.3 only the loop gain rises).
The braking guide (sim/guide.py, wind unobserved) plans its attitude loop from `actuator.max_deflection_deg`;
flying it on a plant whose limit is 5.6° at gain 1 is the guide *told* the loss (its loop gains and rate caps
re-derived from the smaller authority), against the guide not told (gain 0.7, limit 8°). If the told guide keeps
its nominal success, the authority suffices and the policy's loss at gain 0.7 is a robustness gap training can
close; if not, landing needs more than 70 % of the gimbal. Same episodes for every row. Diagnostic only.
"""

from __future__ import annotations

import argparse

from sim.config import PlantConfig
from sim.evaluate import run_episodes
from sim.guide import BrakingGuide


def plant(max_deflection_deg: float = 8.0, gimbal_gain: float = 1.0) -> PlantConfig:
    return PlantConfig().replace(actuator={"max_deflection_deg": max_deflection_deg, "gimbal_gain": gimbal_gain})


ROWS = (
    ("nominal (limit 8°, gain 1)", plant()),
    ("not told: gain 0.7 (5.6° at a full command)", plant(gimbal_gain=0.7)),
    ("told: limit 5.6°, gain 1", plant(max_deflection_deg=5.6)),
    ("not told: gain 0.85", plant(gimbal_gain=0.85)),
    ("told: limit 6.8°, gain 1", plant(max_deflection_deg=6.8)),
    ("not told: gain 1.3", plant(gimbal_gain=1.3)),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    for label, cfg in ROWS:
        r = run_episodes(cfg, lambda c, n: BrakingGuide(c, n), a.episodes, a.seed)
        print(f"{label:<46} success {r['success'].mean():.3f}  landing {r['landed'].mean():.3f}"
              f"  F2 {r['f2'].mean():.4f}", flush=True)


if __name__ == "__main__":
    main()
