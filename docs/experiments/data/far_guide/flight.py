"""Experiment 37 (b): one flight of far_guide.py's guide, printed every 2.5 s (true state, command, mass).

    python docs/experiments/data/far_guide/flight.py EPISODE '{"margin": 0.8, "tau_f": 0.6}' [SEED]
"""
import os, sys, json, numpy as np, math
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from far_guide import FarGuide
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import fly
cfg = PlantConfig()
i = int(sys.argv[1]); p = json.loads(sys.argv[2]); seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
core = RocketCore(cfg, 1, builtin_baseline=False); core.reset(seed, np.array([i]))
pol = FarGuide(cfg, 1, p)
rows = []
fly(core, pol, lambda a: rows.append((core.true_observation()[0].copy(), a[0].copy(), core.Y[13, 0])))
res = core.episode_results(); print('far', pol.far, 'success', res['success'], 'reason', res['reason'], 'err', np.round(res['normalized_error'][0], 2))
for k in list(range(0, len(rows), 25)) + [len(rows) - 1]:
    o, a, m = rows[k]
    r = math.hypot(o[0], o[2]); vr = (o[0]*o[3] + o[2]*o[5]) / max(r, 1e-6)
    tilt = math.degrees(math.acos(max(-1, min(1, math.sin(math.radians(o[6])) * math.cos(math.radians(o[7]))))))
    print(f"  t={(k + 1)*0.1:5.1f} h={o[1]:6.0f} vy={o[4]:6.1f} r={r:5.0f} vr={vr:6.1f} tilt={tilt:4.0f} thr={0.4+0.3*(a[3]+1):.2f} m={m:.0f}")
