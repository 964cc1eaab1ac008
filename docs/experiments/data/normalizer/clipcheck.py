"""Which inputs of whole guide flights a policy's normalizer clips (experiment 20).

    python docs/experiments/data/normalizer/clipcheck.py POLICY [RECIPE]

Flies 256 whole braking-guide flights from Table I starts (the training seeds' stream, episode ids 2^41..),
records the policy's inputs along them (observation, applied command, features: RECIPE's stage `rajs`
configuration, default recipes/ppo-rajs-braking.toml) and prints the share of states in which POLICY's
normalizer clips an observation channel at ±obs_clip, overall, per channel and per 5 s of flight time.
"""
import sys

import numpy as np

from train import policy as pf
from train import recipe as R
from train.ppo import TRAIN_SEED_OFFSET, guide_flight_inputs

pol = pf.load(sys.argv[1])
cfg = R.config(R.load(sys.argv[2] if len(sys.argv) > 2 else "recipes/ppo-rajs-braking.toml"), "rajs", 0)
rows, times = zip(*guide_flight_inputs(cfg.replace(normalizer_flights=256), cfg.training_plant(), None,
                                       TRAIN_SEED_OFFSET))
X, t = np.concatenate(rows), np.concatenate(times)
clip = np.abs((X[:, :13] - pol.obs_mean.numpy()[:13]) / pol.obs_std.numpy()[:13]) >= pol.spec.obs_clip
print(f"{len(X)} states; any observation channel clipped: {clip.any(1).mean():.3f}")
for k, name in enumerate(["x", "y", "z", "vx", "vy", "vz"]):
    print(f"  {name}: {clip[:, k].mean():.3f}")
for a in range(0, 30, 5):
    m = (t >= a) & (t < a + 5)
    if m.any():
        print(f"  flight time {a}-{a + 5} s: {clip[m].any(1).mean():.3f} of {m.sum()} states")
