"""How much command noise the braking guide tolerates: the start of a residual policy (guide + k·a, a ~ N(0, σ)).

    python docs/experiments/data/residual/noise.py --episodes 2000 --seed 1

Flies the guide (wind unobserved) with Gaussian noise of std s added to each command channel (clipped to
[−1, 1]), on Table I starts of plant seed `--seed`; prints success per s.
"""
import argparse

import numpy as np

from sim.config import PlantConfig
from sim.core import RocketCore
from sim.guide import BrakingGuide

p = argparse.ArgumentParser()
p.add_argument("--episodes", type=int, default=2000)
p.add_argument("--seed", type=int, default=1)
p.add_argument("--std", type=float, nargs="+", default=[0.0, 0.01, 0.02, 0.04, 0.08])
a = p.parse_args()
plant = PlantConfig()
for s in a.std:
    n = a.episodes
    core = RocketCore(plant, n)
    core.reset(a.seed, np.arange(n))
    guide = BrakingGuide(plant, n)
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    while not done.all():
        obs = core.observation()
        cmd = np.clip(guide.act(obs) + s * rng.standard_normal((n, 4)), -1.0, 1.0)
        _, _, term, trunc, _ = core.step(cmd)
        done |= term | trunc
    r = core.episode_results()
    print(f"std {s:.3f}: success {r['success'].mean():.4f}  f2 {r['f2'].mean():.4f}", flush=True)
