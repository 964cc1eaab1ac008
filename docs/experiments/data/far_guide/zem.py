"""Experiment 37 (b), throwaway prototype: far_guide.py's far mode with the lateral velocity reference from ZEM/ZEV
feedback (a = −6 r/t² − 4 v/t over t = time to go − t_end, turned into the velocity the guide's loop would need).

    python docs/experiments/data/far_guide/zem.py '{"margin": 0.8}' ...        # 2,000 starts of seed 1 each
"""
import os, sys, numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import far_guide as FG
from sim.config import PlantConfig
from sim.evaluate import run_episodes

class ZemFar(FG.FarGuide):
    """Far flights: the lateral velocity reference from ZEM/ZEV (a = -6 r/t^2 - 4 v/t over t = ttg - t_end)."""
    def lateral_velocity_reference(self, obs, n_axial, stage2):
        base = FG.BrakingGuide.lateral_velocity_reference(self, obs, n_axial, stage2)
        if self.far.shape != obs[:, 0].shape or not self.far.any():
            return base
        g, p = self.gains, self.p
        t = np.maximum(self.time_to_go(obs[:, 1]) - p.get('t_end', 3.0), p.get('t_min', 4.0))
        kv = np.where(stage2, g.kv_lateral_stage2, g.kv_lateral)
        ax = -6 * obs[:, 0] / t**2 - 4 * obs[:, 3] / t
        az = -6 * obs[:, 2] / t**2 - 4 * obs[:, 5] / t
        vx = obs[:, 3] + ax / kv; vz = obs[:, 5] + az / kv
        return np.where(self.far, vx, base[0]), np.where(self.far, vz, base[1])

def ev(p, n=2000, seed=1):
    res = run_episodes(PlantConfig(), lambda c, k: ZemFar(c, k, p), n, seed)
    r0 = np.hypot(res['initial_obs'][:, 0], res['initial_obs'][:, 2]); ok = res['success']
    b = [round(float(ok[(r0 >= lo) & (r0 < hi)].mean()), 3) for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    print(p, ok.mean(), b, (res['reason'] == 2).sum(), flush=True)
import json
for a in sys.argv[1:]: ev(json.loads(a))
