"""How much of Table I can a PID controller land, if it may pick its gains per episode?

    python bench/feasibility.py [--episodes 1000] [--seed 11]

Flies the same episodes with 16 variants of the baseline (planned decelerations a1, a2 and the tilt
limit: a gentler single-engine phase buys time for the lateral divert and costs propellant) and
reports each variant's success and the per-episode union: the share of initial states that at least
one variant lands within every Table I tolerance. The union is a lower bound on what an adaptive
controller (a trained policy) can reach in this plant; it is not a speed benchmark.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from sim.baseline import BaselineController, BaselineGains
from sim.config import PlantConfig
from sim.core import RocketCore


def fly(config: PlantConfig, gains: BaselineGains, episodes: int, seed: int) -> dict[str, np.ndarray]:
    core = RocketCore(config, episodes)
    obs = core.reset(seed)
    ctl = BaselineController(config, episodes, gains)
    while not core.done.all():
        obs, *_ = core.step(ctl.act(obs))
    return core.episode_results(np.arange(episodes))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=11)
    args = p.parse_args()
    cfg = PlantConfig()
    success = []
    print(f"{'a1 m/s²':>8} {'a2 m/s²':>8} {'tilt°':>6} {'success':>8} {'landed':>7}")
    for a1, a2, tilt in itertools.product((28.0, 34.0), (4.0, 3.0, 2.5, 2.0), (15.0, 20.0)):
        res = fly(cfg, BaselineGains(a1_ref_mps2=a1, a2_ref_mps2=a2, tilt_max_deg=tilt), args.episodes, args.seed)
        success.append(res["success"])
        print(f"{a1:>8.1f} {a2:>8.1f} {tilt:>6.1f} {res['success'].mean():>8.3f} {res['landed'].mean():>7.3f}", flush=True)
    union = np.array(success).any(axis=0).mean()
    print(f"per-episode best of {len(success)} variants: {union:.3f} of {args.episodes} episodes (seed {args.seed})")


if __name__ == "__main__":
    main()
