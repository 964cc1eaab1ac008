"""The policy's mean action flown with the trainer's exploration noise on the increment, std s: a' = clip(a + k·clip(mu + s·N), -1, 1)."""
import os, sys; ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", ".."); sys.path.insert(0, ROOT)
import numpy as np, train.policy as pf
from sim.config import PlantConfig
from sim.evaluate import run_episodes
from train.controller import PolicyController
pol = pf.load(sys.argv[1]); n = int(sys.argv[2])
class Noisy(PolicyController):
    def __init__(self, p, m, s):
        super().__init__(p, m); self.s = s; self.rng = np.random.default_rng(7)
    def act(self, obs, wind=None):
        y = self.network(obs, self.applied, self.features.step(obs))
        y = np.clip(y + self.s * self.rng.standard_normal(y.shape), -1, 1)
        self.applied = np.clip(self.applied + self.k * y, -1.0, 1.0)
        return self.applied
for s in [float(v) for v in sys.argv[3:]]:
    res = run_episodes(PlantConfig(), lambda c, m: Noisy(pol, m, s), n, 1, n)
    print(f"s {s}: success {res['success'].mean():.3f} landed {(res['reason'] == 1).mean():.3f}", flush=True)
