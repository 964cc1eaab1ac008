"""Swap a checkpoint's running input normalizer for the guide-flight one, preserving the networks' function
(experiment 20).

    python docs/experiments/data/normalizer/widen.py SRC_RUN_STAGE OUT_DIR [SIGMA]

Reads SRC_RUN_STAGE/checkpoint.pt (a stage trained with network.normalizer = "running"), fits the
guide-flight normalizer (train.ppo.guide_flight_normalizer: 256 whole guide flights), takes its moments on every channel
where they are wider than the old ones, and rewrites the
first layer of the actor and of the critic so that each computes on the new normalized input what it
computed on the old one wherever the old one did not clip (train.ppo.refit_first_layer, the rewrite the
"tracking" normalizer makes at every update: W' = W·diag(s₂/s₁), b' = b + W·(m₂ − m₁)/s₁). The inputs the old
normalizer clipped (the upper flight) now reach the network unclipped. Adam's moments are cleared (they
are in the old parametrization's units). Writes OUT_DIR/checkpoint.pt with network.normalizer =
"guide_flights" and a copy of the source's config.json. SIGMA, if given, also resets the exploration
noise (the policy's state-independent std) to SIGMA on every action channel.
"""
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import torch

from train import checkpoint as ckpt
from train.ppo import guide_flight_normalizer, refit_first_layer

src, out = Path(sys.argv[1]), Path(sys.argv[2])
tr = ckpt.load(src / "checkpoint.pt")
cfg = tr.cfg.replace(normalizer="guide_flights")
old = tr.obs_rms
fit = guide_flight_normalizer(cfg, tr.plant, tr.guide_file, tr.plant_seed)
# only the channels the guide's whole flights spread wider than the old normalizer change (the others,
# the command channels among them, keep the old moments, so no input the old one passed is clipped now)
wider = fit.std > old.std
new = type(old)(np.where(wider, fit.mean, old.mean), np.where(wider, fit.var, old.var), fit.count)
s1, s2 = old.std, new.std
for net in (tr.agent.actor_mean, tr.agent.critic):
    refit_first_layer(net[0], tr.obs_dim, old, new.mean, new.std)
tr.optimizer.state.clear()
if len(sys.argv) > 3:
    with torch.no_grad():
        tr.agent.actor_logstd.fill_(math.log(float(sys.argv[3])))
tr.cfg, tr.obs_rms = cfg, new
out.mkdir(parents=True, exist_ok=True)
ckpt.save(tr, out / "checkpoint.pt")
shutil.copy(src / "config.json", out / "config.json")
print(f"{out / 'checkpoint.pt'}: step {tr.global_step}, beta {tr.beta:.3f}; std ratio s2/s1 "
      f"{np.array2string(s2[:13] / s1[:13], precision=1)}")
