"""Experiment 37 (b): the far mode's own flights (those its trigger takes at margin 0.8, 2,000 starts of seed 1),
flown by the guide and by far-mode variants with other guide gains.

    python docs/experiments/data/far_guide/subset.py '{}' '{"g": {"kv_lateral_stage2": 0.3}}' ...
"""
import os, sys, json, numpy as np
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import far_guide as FG
from sim.config import PlantConfig
from sim.guide import BrakingGuide, GuideGains
from sim.evaluate import run_episodes
cfg = PlantConfig(); N = 2000
def make(p, gains):
    def f(c, n):
        g = FG.FarGuide(c, n, p)
        if gains: g.gains = GuideGains(**gains)      # loop gains only: the profile's derived values stay
        return g
    return f
# the flagged set: far mode on, record far flags via a probe
flags = []
class Probe(FG.FarGuide):
    def act(self, obs, wind=None):
        fresh = self.fresh.any(); out = super().act(obs, wind)
        if fresh: flags.append(self.far.copy())
        return out
run_episodes(cfg, lambda c, n: Probe(c, n, {'margin': 0.8}), N, 1)
far = np.concatenate(flags); print('flagged', far.sum(), 'of', far.size)
base = run_episodes(cfg, make({'margin': 0.0}, None), N, 1)['success']
print('default guide on flagged', base[far].mean(), 'elsewhere', base[~far].mean())
for a in sys.argv[1:]:
    spec = json.loads(a); p = dict(spec.get('p', {}), margin=0.8)
    s = run_episodes(cfg, make(p, spec.get('g')), N, 1)
    print(a, 'flagged', round(s['success'][far].mean(), 3), 'fuel', int((s['reason'][far] == 2).sum()), flush=True)
