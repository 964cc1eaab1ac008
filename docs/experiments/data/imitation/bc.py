"""Feasibility: DAgger imitation of the braking guide into the recipe's policy network, then fly it alone."""
import os, sys, time, json
os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", ".."); sys.path.insert(0, ROOT)
import numpy as np, torch
from train import recipe as R
from train.ppo import Trainer
from train.controller import PolicyController
from sim.config import PlantConfig
from sim.evaluate import run_episodes
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dagger import dagger_round

rounds = int(os.environ.get("BC_ROUNDS", 4))
n = int(os.environ.get("BC_N", 512))
epochs = int(os.environ.get("BC_EPOCHS", 20))
rec = R.load(os.path.join(ROOT, "recipes", "ppo-rajs-braking.toml"))
cfg = R.config(rec, "rajs", 0)
torch.set_num_threads(1)
tr = Trainer(cfg)
rng = np.random.default_rng(123)
X, Y = [], []
opt = torch.optim.Adam(tr.agent.actor_mean.parameters(), lr=1e-3)
next_id = 0
t_start = time.time()
plant_steps = 0
for r in range(rounds):
    p_guide = 1.0 if r == 0 else 0.5 ** r
    plant_steps += dagger_round(tr, n, next_id, p_guide, rng, X, Y); next_id += n
    Xa, Ya = np.concatenate(X), np.concatenate(Y)
    if r == 0:
        tr.obs_rms.mean = Xa.mean(0).astype(np.float64); tr.obs_rms.var = Xa.var(0).astype(np.float64); tr.obs_rms.count = len(Xa)
    xn = torch.as_tensor(np.clip((Xa - tr.obs_rms.mean) / tr.obs_rms.std, -cfg.network.obs_clip, cfg.network.obs_clip), dtype=torch.float32)
    yt = torch.as_tensor(Ya)
    g = torch.Generator().manual_seed(r)
    for ep in range(epochs):
        perm = torch.randperm(len(xn), generator=g)
        tot = 0.0
        for i in range(0, len(xn), 1024):
            b = perm[i:i + 1024]
            loss = ((tr.agent.actor_mean(xn[b]) - yt[b]) ** 2).mean()
            opt.zero_grad(); loss.backward(); opt.step()
            tot += float(loss.detach()) * len(b)
    print(f"round {r}: p_guide {p_guide:.3f}, {len(xn):,} samples, loss {tot/len(xn):.5f}, {time.time()-t_start:.0f} s, plant steps {plant_steps:,}", flush=True)
    pol = tr.policy("bc")
    res = run_episodes(PlantConfig(), lambda c, m: PolicyController(pol, m), 500, 1, 500)
    e = res['normalized_error']; land = res['reason'] == 1
    names = ["x","z","vx","vy","vz","pitch","yaw","pr","yr"]
    fails = {nm: round(float((e[land, j] > 1).mean()), 3) for j, nm in enumerate(names)}
    with torch.no_grad():
        per = ((tr.agent.actor_mean(xn) - yt) ** 2).mean(0).numpy().round(4)
    print(f"   alone on seed 1 (500): success {res['success'].mean():.3f} landed {land.mean():.3f} fails {fails} per-channel {per}", flush=True)
import train.policy as pf
pf.save(pol, "bc.pt")
