"""Which inputs of whole guide flights a policy's normalizer clips (experiment 20).

    python docs/experiments/data/normalizer/clipcheck.py POLICY [RECIPE]

Flies 256 whole braking-guide flights from Table I starts (the training seeds' stream, episode ids 2^41..),
records the policy's inputs along them (observation, applied command, features: RECIPE's stage `rajs`
configuration, default recipes/ppo-rajs-braking.toml) and prints the share of states in which POLICY's
normalizer clips an observation channel at ±obs_clip, overall, per channel and per 5 s of flight time.
"""
import sys

import numpy as np

from sim.core import RocketCore
from train import policy as pf
from train import recipe as R
from train.curriculum import make_guide
from train.features import FeatureState
from train.ppo import TRAIN_SEED_OFFSET

pol = pf.load(sys.argv[1])
cfg = R.config(R.load(sys.argv[2] if len(sys.argv) > 2 else "recipes/ppo-rajs-braking.toml"), "rajs", 0)
plant, n = cfg.training_plant(), 256
core = RocketCore(plant, n)
core.reset(TRAIN_SEED_OFFSET, np.arange(2**41, 2**41 + n))
guide = make_guide(cfg, plant, None, n)
feats = FeatureState(cfg.network.features, n, plant.timing.control_period_s)
alive, rows, times = np.ones(n, bool), [], []
while alive.any():
    o = core.observation()
    x = np.concatenate([o, core.applied, feats.step(o).astype(float)], 1)
    rows.append(x[alive])
    times.append(core.time_s[alive])
    _, _, te, tr, _ = core.step(guide.act(o))
    alive &= ~(te | tr)
X, t = np.concatenate(rows), np.concatenate(times)
clip = np.abs((X[:, :13] - pol.obs_mean.numpy()[:13]) / pol.obs_std.numpy()[:13]) >= pol.spec.obs_clip
print(f"{len(X)} states; any observation channel clipped: {clip.any(1).mean():.3f}")
for k, name in enumerate(["x", "y", "z", "vx", "vy", "vz"]):
    print(f"  {name}: {clip[:, k].mean():.3f}")
for a in range(0, 30, 5):
    m = (t >= a) & (t < a + 5)
    if m.any():
        print(f"  flight time {a}-{a + 5} s: {clip[m].any(1).mean():.3f} of {m.sum()} states")
