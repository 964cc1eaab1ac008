"""The braking guide flown with changed gains: success and where in the box it lands (experiment 40 (a)).

    python docs/experiments/data/margin/guide_gains.py EPISODES SEED '{}' '{"tau_min_s": 3.0}' ...

Each argument after the seed is a JSON object of sim.guide.GuideGains fields ({} for the defaults); for each,
rajs-eval's episodes (seed, 0..EPISODES−1) flown by the guide (wind unobserved) with those gains: success,
landing rate, the touchdown's mean and spread along the start's direction for the 200-400 m starts (+: short of
the pad), the successes with some constraint beyond 0.8 of its tolerance, and the success from 400 m and more.
Diagnostic only.
"""

import json
import sys

import numpy as np

from sim.config import PlantConfig
from sim.evaluate import run_episodes
from sim.guide import BrakingGuide, GuideGains


def main() -> None:
    if len(sys.argv) < 4:
        raise SystemExit(__doc__.strip().splitlines()[2].strip())
    cfg = PlantConfig()
    episodes, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        gains = GuideGains(**json.loads(spec))
        res = run_episodes(cfg, lambda c, n: BrakingGuide(c, n, gains), episodes, seed)
        t = res["terminal_obs"]
        landed, ok = res["landed"].astype(bool), res["success"].astype(bool)
        x0, z0 = res["initial_obs"][:, 0], res["initial_obs"][:, 2]
        r0 = np.hypot(x0, z0)
        along = (t[:, 0] * x0 + t[:, 2] * z0) / np.maximum(r0, 1e-9)
        near = landed & (r0 >= 200) & (r0 < 400)
        e = res["normalized_error"].max(axis=1)
        print(f"{spec}: success {ok.mean():.4f}, landed {landed.mean():.4f}; along (200-400 m) "
              f"{along[near].mean():.2f} ± {along[near].std():.2f} m; successes beyond 0.8: {int((ok & (e > 0.8)).sum())}; "
              f"400 m and more: {ok[r0 >= 400].mean():.3f}")


if __name__ == "__main__":
    main()
