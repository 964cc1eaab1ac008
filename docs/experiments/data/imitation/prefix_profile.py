"""Prefix profile of a policy file: the searched braking guide flies the first T s of 500 starts of validation seed 1, the policy the rest
(its feature state reset at the handover). python prefix_profile.py POLICY [EPISODES]"""
import os, sys; ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", ".."); sys.path.insert(0, ROOT); sys.path.insert(0, os.path.join(ROOT, "bench"))
import numpy as np, train.policy as pf
from diagnose_handover import fly
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.guide import BrakingGuide
from train.controller import PolicyController
pol = pf.load(sys.argv[1]); plant = PlantConfig(); n = int(sys.argv[2]) if len(sys.argv) > 2 else 500
for t in [0, 8, 12, 16, 20, 24]:
    core = RocketCore(plant, n); core.reset(1, np.arange(n))
    g = BrakingGuide(plant, n); g.reset(); ctl = PolicyController(pol, n); ctl.reset()
    for _ in range(int(round(t / 0.1))):
        if core.done.all(): break
        core.step(g.act(core.observation()))
    if t > 0: ctl.handover(None, core.applied.copy())
    res = fly(core, lambda obs: core.step(ctl.act(obs)))
    land = res["landed"].astype(bool)
    print(f"T {t:4.0f}: success {res['success'].mean():.3f} landed {land.mean():.3f} within {np.round((res['normalized_error'][land] <= 1).mean(0), 2)}", flush=True)
