"""Experiment 37 (b): the braking guide with some of its gains changed, on the same episodes.

    python docs/experiments/data/far_guide/gains.py 2000 1 '{}' '{"a1_ref_mps2": 32}' '{"a2_ref_mps2": 3.0}'

Each JSON argument is GuideGains keyword arguments; prints the success and the success by |r0| bin."""
import sys, numpy as np, json
from sim.config import PlantConfig
from sim.guide import BrakingGuide, GuideGains
from sim.evaluate import run_episodes
cfg = PlantConfig()
n = int(sys.argv[1]); seed = int(sys.argv[2])
for spec in sys.argv[3:]:
    kw = json.loads(spec)
    g = GuideGains(**kw)
    res = run_episodes(cfg, lambda c, k: BrakingGuide(c, k, g), n, seed)
    r0 = np.hypot(res['initial_obs'][:, 0], res['initial_obs'][:, 2])
    ok = res['success']
    bins = [ok[(r0 >= lo) & (r0 < hi)].mean() for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    fuel = int((res['reason'] == 2).sum())
    print(f"{spec:50s} {ok.mean():.4f} bins " + " ".join(f"{b:.3f}" for b in bins) + f" out of propellant {fuel}", flush=True)
