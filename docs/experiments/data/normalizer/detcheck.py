"""Training success of a checkpoint's curriculum flown with the policy's exploration noise and with its mean
action (experiment 21).

    python docs/experiments/data/normalizer/detcheck.py CHECKPOINT [ITERATIONS]

Loads CHECKPOINT (a train stage's checkpoint.pt; give it a copy if the run is still writing it) twice: once
as it is, once with the exploration noise set to σ = 1e-6 (the mean action), and collects ITERATIONS (3)
rollouts of each with Trainer.rollout(): the same guide handovers, β and plant as the run's next
iterations. Prints the success of the policy-flown episodes of each. Nothing is written.
"""
import math
import sys

import numpy as np
import torch

from train import checkpoint as ckpt

path, iters = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 3
for label, sigma in (("with noise", None), ("mean action", 1e-6)):
    tr = ckpt.load(path)
    if sigma is not None:
        with torch.no_grad():
            tr.agent.actor_logstd.fill_(math.log(sigma))
    success: list = []
    for _ in range(iters):
        _, log = tr.rollout()
        success += list(log.success)
    sd = float(tr.agent.actor_logstd.detach().exp().mean())
    print(f"{label}: beta {tr.beta:.3f}, sigma {sd:.3g}, {len(success)} episodes, success {np.mean(success):.3f}")
