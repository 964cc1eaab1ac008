"""Experiment 37 (a): the solved flight (bench/landability.py's optimizer, nominal gimbal) from episodes of seed 0,
printed every third shooting node: time, centre-of-mass altitude, vertical speed, distance to the pad, speed
away from it, body tilt, throttle, mass.

    python docs/experiments/data/far_guide/optimum_flight.py 168 [EPISODE ...]
"""
import os, sys, numpy as np, math
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "..", "bench"))
from sim.config import PlantConfig
import landability as L
cfg = PlantConfig()
starts = L.initial_states(cfg, 2000, 0)
P = L.Problem(cfg, 8.0)
for i in map(int, sys.argv[1:]):
    res = P.solve(starts[i]); d = P.opti.debug
    X = np.hstack([d.value(P.X1), d.value(P.X2)[:, 1:]]); U = np.hstack([d.value(P.U1), d.value(P.U2)])
    t = np.concatenate([np.linspace(0, res['t1_s'], L.N1 + 1), res['t1_s'] + np.linspace(0, res['t2_s'], L.N2 + 1)[1:]])
    print(i, res['propellant_left_kg'], res['t1_s'], res['t2_s'])
    for k in range(0, X.shape[1], 3):
        r = math.hypot(X[0, k], X[2, k]); vr = (X[0, k]*X[3, k] + X[2, k]*X[5, k]) / max(r, 1e-6)
        th = U[0, min(k, U.shape[1]-1)]
        print(f"  t={t[k]:5.1f} h={X[1,k]:6.0f} vy={X[4,k]:6.1f} r={r:5.0f} vr={vr:6.1f} tilt={math.degrees(math.acos(min(1,X[8,k]))):4.0f} thr={th:.2f} m={X[6,k]:.0f}")
