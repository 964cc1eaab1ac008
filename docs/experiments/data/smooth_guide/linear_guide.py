"""Experiment 37 (e), throwaway prototype: the braking guide with a smooth inner loop, to see whether the guide's
F2 (0.027; the shipped policy's 0.016, issue 21's target 0.0018) can fall without losing its landings.

Three changes to sim/guide.py's BrakingGuide, everything else (its vertical profile, lateral velocity law and
gains, roll loop: inner_loop.py) kept:
- the tilt command passes a critically damped second-order filter (natural frequency wf1 with three engines, wf2
  with one) instead of the slew limit alone, so the attitude reference is smooth to its second derivative;
- the attitude loop is linear: α = θ̈_ref + 2ζω_a(θ̇_ref − θ̇) + ω_a²(θ_ref − θ), with ω_a per phase (wa1, wa2),
  clipped to the gimbal's authority (the guide's: a rate command capped at sqrt(a_max·|error|), bang-bang);
- the throttle's integral gain on the axial-load error is k_axial·ka (ka ≤ 1 smooths the throttle channel).

    python docs/experiments/data/smooth_guide/linear_guide.py EPISODES SEED '{"wf2": 1.5, "wa2": 1.2}' ...
"""
import json
import math
import os
import sys

import numpy as np

from sim.config import PlantConfig
from sim.evaluate import run_episodes

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from inner_loop import InnerLoopGuide  # noqa: E402

_DEG = math.pi / 180.0


class LinearGuide(InnerLoopGuide):
    def __init__(self, config, n, wf1=3.0, wf2=1.5, wa1=3.0, wa2=1.5, zeta=0.8, ka=1.0):
        super().__init__(config, n)
        self.wf = (wf1, wf2); self.wa = (wa1, wa2); self.zeta, self.throttle_gain = zeta, ka
        self.ref = np.zeros((2, n)); self.ref_rate = np.zeros((2, n))

    def reset(self, env_indices=None):
        super().reset(env_indices)
        if hasattr(self, "ref"):
            idx = slice(None) if env_indices is None else env_indices
            self.ref[:, idx] = 0.0; self.ref_rate[:, idx] = 0.0

    def compact(self, keep):
        super().compact(keep); self.ref = self.ref[:, keep]; self.ref_rate = self.ref_rate[:, keep]

    def angular_accelerations(self, axes, k_eff, tilt_max, acc_max, stage2, y):
        """The guide's tilt command through the second-order filter, then the linear attitude loop."""
        dt, slew = self.dt, self.gains.tilt_rate_dps * _DEG
        wf = np.where(stage2, self.wf[1], self.wf[0]); wa = np.where(stage2, self.wa[1], self.wa[0])
        alphas = []
        for k, (_, _, th, om, raw) in enumerate(axes):
            # the reference: a critically damped second-order filter of the raw tilt command, rate-limited
            acc_ref = wf * wf * (raw - self.ref[k]) - 2.0 * wf * self.ref_rate[k]
            self.ref_rate[k] = np.clip(self.ref_rate[k] + acc_ref * dt, -slew, slew)
            self.ref[k] = self.ref[k] + self.ref_rate[k] * dt
            al = acc_ref + 2 * self.zeta * wa * (self.ref_rate[k] - om) + wa * wa * (self.ref[k] - th)
            alphas.append(np.clip(al, -acc_max, acc_max))
        return alphas


def evaluate(kw, n=2000, seed=1):
    res = run_episodes(PlantConfig(), lambda c, k: LinearGuide(c, k, **kw), n, seed)
    r0 = np.hypot(res["initial_obs"][:, 0], res["initial_obs"][:, 2])
    ok = res["success"]
    bins = [float(ok[(r0 >= lo) & (r0 < hi)].mean()) for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    return float(ok.mean()), bins, float(res["f2"].mean()), res


if __name__ == "__main__":
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        s, b, f2, res = evaluate(json.loads(spec), n, seed)
        u, cnt = np.unique(res["reason"], return_counts=True)
        print(f"{spec:55s} {s:.4f} bins " + " ".join(f"{x:.3f}" for x in b) + f" F2 {f2:.4f} "
              f"{dict(zip(u.tolist(), cnt.tolist()))}", flush=True)
