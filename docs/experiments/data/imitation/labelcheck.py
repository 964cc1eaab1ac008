import os, sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", ".."))
import numpy as np
from sim.core import RocketCore
from sim.config import PlantConfig
from sim.guide import BrakingGuide
plant = PlantConfig(); n = 500; k = 0.4
for mode in ["plain", "handover", "label"]:
    core = RocketCore(plant, n); core.reset(1, np.arange(n))
    g = BrakingGuide(plant, n); g.reset(None)
    big = 0
    while not core.done.all():
        obs = core.observation()
        if mode != "plain":
            g.handover(None, core.applied)
        c = g.act(obs)
        if mode == "label":
            d = c - core.applied
            big += int((np.abs(d) > k + 1e-9).any(axis=1)[~core.done].sum())
            c = np.clip(core.applied + k * np.clip(d / k, -1, 1), -1, 1)
        core.step(c)
    r = core.episode_results()
    print(mode, r["success"].mean(), "steps with |delta|>k:", big)
core = RocketCore(plant, n); core.reset(1, np.arange(n)); g = BrakingGuide(plant, n); g.reset(None)
D = []; H = []
while not core.done.all():
    obs = core.observation(); c = g.act(obs); run = ~core.done
    D.append(np.abs(c - core.applied)[run]); H.append(obs[run, 1]); core.step(c)
D = np.concatenate(D); H = np.concatenate(H)
print("per-channel frac |d|>k:", (D > k).mean(0).round(4), "p99:", np.percentile(D, 99, axis=0).round(3))
for lo, hi in [(0, 10), (10, 50), (50, 300), (300, 3000)]:
    m = (H >= lo) & (H < hi)
    print(lo, hi, "frac>k", (D[m] > k).mean(0).round(3), "mean|d|", D[m].mean(0).round(3))
