import numpy as np
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.guide import BrakingGuide
plant = PlantConfig(); n = 1500
for s in (0.0, 0.005, 0.01, 0.02, 0.04):
    core = RocketCore(plant, n); core.reset(1, np.arange(n)); guide = BrakingGuide(plant, n)
    rng = np.random.default_rng(0); r = np.zeros((n, 4)); done = np.zeros(n, bool)
    while not done.all():
        obs = core.observation(); g = guide.act(obs)
        r = np.clip(r + s * rng.standard_normal((n, 4)), -0.5, 0.5)
        _, _, term, trunc, _ = core.step(np.clip(g + r, -1, 1)); done |= term | trunc
    res = core.episode_results(np.arange(n))
    print(s, round(res["success"].mean(), 4), round(res["f2"].mean(), 4), flush=True)
