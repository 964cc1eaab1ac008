"""Experiment 37 (d), throwaway prototype: the braking guide with its lateral velocity loop, tilt command and
attitude cascade replaced by one receding-horizon law per horizontal axis that plans for the attitude dynamics.

Per axis the centre of mass's lateral position r, velocity v, acceleration a = k_eff·θ (θ the body tilt, k_eff
the lateral acceleration per radian of tilt, as the guide computes it) and jerk j = k_eff·ω form a chain of four
integrators driven by the snap u = k_eff·α (α the angular acceleration the gimbal gives). Each control period the
law takes the minimum-∫u² control that brings (r, v, a, j) to zero in T = max(frac·time to go − t_end, t_min) (the
time to go from the guide's descent profile) and applies its first value:

    u = −(k1·r/T⁴ + k2·v/T³ + k3·a/T² + k4·j/T),      α = u / k_eff, clipped to the gimbal's authority,

with k = (840, 480, 120, 16) computed below from the controllability Gramian (n = 2 gives ZEM/ZEV's 6 and 4).
The tilt is kept inside the guide's tilt limit by a guard on α. The vertical loop, the throttle and the roll loop
are the guide's (inner_loop.py). Long times to go make small, smooth commands; the plan re-made every step absorbs the wind.

    python docs/experiments/data/smooth_guide/snap_guide.py EPISODES SEED '{"t_end": 2.0}' ...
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


def min_energy_gains(n: int) -> np.ndarray:
    """k of u = −Σ k_i x_i / T^(n−i) (x = position … (n−1)th derivative) for the chain of n integrators, T = 1."""
    p = np.arange(n - 1, -1, -1)                       # powers of s in e^{As}B = [s^(n-1)/(n-1)!, ..., 1]
    f = np.array([math.factorial(int(q)) for q in p], dtype=float)
    W = 1.0 / (f[:, None] * f[None, :] * (p[:, None] + p[None, :] + 1))
    Phi = np.array([[1.0 / math.factorial(j - i) if j >= i else 0.0 for j in range(n)] for i in range(n)])
    g = 1.0 / f                                        # B' e^{A'T} at T = 1
    return g @ np.linalg.solve(W, Phi)


class SnapGuide(InnerLoopGuide):
    def __init__(self, config, n, t_end=2.0, t_min=3.0, guard_kp=1.0, guard_kd=2.0, auth=1.0, frac=1.0):
        super().__init__(config, n)
        self.k = min_energy_gains(4)
        self.t_end, self.t_min, self.kp, self.kd, self.authority, self.frac = t_end, t_min, guard_kp, guard_kd, auth, frac

    def angular_accelerations(self, axes, k_eff, tilt_max, acc_max, stage2, y):
        """The receding-horizon minimum-snap law per axis (the guide's tilt command unused)."""
        T = np.maximum(self.frac * self.time_to_go(y) - self.t_end, self.t_min)
        k1, k2, k3, k4 = self.k
        alphas = []
        for r, vv, th, om, _ in axes:
            a, j = k_eff * th, k_eff * om
            u = -(k1 * r / T**4 + k2 * vv / T**3 + k3 * a / T**2 + k4 * j / T)
            al = u / k_eff
            hi = self.kp * (tilt_max - th) - self.kd * om
            lo = self.kp * (-tilt_max - th) - self.kd * om
            alphas.append(np.clip(np.clip(al, lo, hi), -acc_max, acc_max))
        return alphas


def evaluate(kw, n=2000, seed=1):
    res = run_episodes(PlantConfig(), lambda c, k: SnapGuide(c, k, **kw), n, seed)
    r0 = np.hypot(res["initial_obs"][:, 0], res["initial_obs"][:, 2])
    ok = res["success"]
    bins = [float(ok[(r0 >= lo) & (r0 < hi)].mean()) for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    return float(ok.mean()), bins, float(res["f2"].mean()), res


if __name__ == "__main__":
    print("min-energy gains n=2:", min_energy_gains(2), " n=4:", min_energy_gains(4))
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        s, b, f2, res = evaluate(json.loads(spec), n, seed)
        u, cnt = np.unique(res["reason"], return_counts=True)
        print(f"{spec:40s} {s:.4f} bins " + " ".join(f"{x:.3f}" for x in b) + f" F2 {f2:.4f} "
              f"{dict(zip(u.tolist(), cnt.tolist()))} err>1 " + str(np.round((res['normalized_error'] > 1).mean(0), 3)), flush=True)
