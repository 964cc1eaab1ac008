"""Mean-action success of a checkpoint's policy against the guide horizon (experiment 21).

    python docs/experiments/data/normalizer/horizon.py CHECKPOINT

For β = 1.0, 0.9, ..., 0.52: loads CHECKPOINT, sets the exploration noise to σ = 1e-6 (the mean action) and
the curriculum's β (the handover window, train.curriculum.handover_window_s), flies one rollout to let the
episodes begun under the checkpoint's own β finish, then two more, and prints the success of their
policy-flown episodes. Nothing is written.
"""
import math
import sys

import numpy as np
import torch

from train import checkpoint as ckpt
from train.curriculum import handover_window_s

path = sys.argv[1]
for beta in (1.0, 0.9, 0.8, 0.7, 0.6, 0.52):
    tr = ckpt.load(path)
    with torch.no_grad():
        tr.agent.actor_logstd.fill_(math.log(1e-6))
    tr.beta = beta
    tr.rollout()
    success: list = []
    for _ in range(2):
        _, log = tr.rollout()
        success += list(log.success)
    print(f"beta {beta:.2f}, handover window {handover_window_s(beta, tr.cfg):.1f} s: {len(success)} episodes, "
          f"mean-action success {np.mean(success):.3f}", flush=True)
