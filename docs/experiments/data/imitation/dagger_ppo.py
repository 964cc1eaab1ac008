"""Experiment 27 (throwaway): DAgger copy of the searched braking guide under the fixed guide-flight normalizer,
then PPO in the cascade's warm-start form (beta fixed at 1: tau ~ U(0, 10 s) handovers from the guide, plus a
share of whole flights), small initial std, critic warm-up. Prints metrics; saves policies; evaluates the mean
action on held-out validation seed 1 (500 starts) every EVAL_EVERY plant steps."""
import os, sys, time, csv, json
os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", ".."); sys.path.insert(0, ROOT)
import numpy as np, torch
from train import recipe as R
from train.ppo import Trainer
from train.controller import PolicyController
import train.policy as pf
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dagger import dagger_round
from sim.config import PlantConfig
from sim.evaluate import run_episodes

E = os.environ.get
rounds, n, epochs = int(E("BC_ROUNDS", 3)), int(E("BC_N", 512)), int(E("BC_EPOCHS", 20))
total, warm = float(E("STEPS", 30e6)), float(E("WARM", 2e6))
rec = R.load(os.path.join(ROOT, "recipes", "ppo-rajs-braking-descent.toml"))
cfg = R.config(rec, "rajs", 0).replace(
    normalizer="guide_flights", init_std=float(E("STD", 0.05)), critic_warmup_steps=int(warm),
    anneal="none", handover_min_s=float(E("HMIN", 10.0)), full_flight_share=float(E("FULL", 0.3)),
    learning_rate=float(E("LR", 1e-4)), anneal_lr=False, imitation_coef=float(E("IMIT", 0.0)),
    guide_shaping_coef=float(E("SHAPE", 2.0)), smooth_coef=float(E("SMOOTH", 0.25)), f2_coef=float(E("F2", 5.0)), kl_mode=E("KLMODE", "early_stop"), features=tuple(E("FEATS", "position_integral,disturbance_estimate").split(",")))
torch.set_num_threads(2)
tr = Trainer(cfg)
rng = np.random.default_rng(123)
X, Y = [], []
opt = torch.optim.Adam(tr.agent.actor_mean.parameters(), lr=1e-3)
names = ["x", "z", "vx", "vy", "vz", "pitch", "yaw", "pr", "yr"]

def evaluate(tag, episodes=500):
    pol = tr.policy("bcp")
    res = run_episodes(PlantConfig(), lambda c, m: PolicyController(pol, m), episodes, 1, episodes)
    e = res["normalized_error"]; land = res["reason"] == 1
    fails = {nm: round(float((e[land, j] > 1).mean()), 3) for j, nm in enumerate(names)}
    print(f"   [{tag}] alone on seed 1 ({episodes}): success {res['success'].mean():.3f} landed {land.mean():.3f} fails {fails}", flush=True)
    return float(res["success"].mean())

t0 = time.time(); plant_steps = 0; next_id = 0
if E("BC_LOAD"):
    src = pf.load(E("BC_LOAD")); lins = [m for m in tr.agent.actor_mean if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for l, w, b in zip(lins, src.weights, src.biases):
            l.weight.copy_(w); l.bias.copy_(b)
    assert np.allclose(src.obs_mean.numpy(), tr.obs_rms.mean.astype(np.float32)), "normalizer differs"
    rounds = 0; evaluate("loaded")
for r in range(rounds):
    p_guide = 1.0 if r == 0 else 0.5 ** r
    plant_steps += dagger_round(tr, n, next_id, p_guide, rng, X, Y); next_id += n
    Xa, Ya = np.concatenate(X), np.concatenate(Y)
    xn = torch.as_tensor(np.clip((Xa - tr.obs_rms.mean) / tr.obs_rms.std, -cfg.network.obs_clip, cfg.network.obs_clip), dtype=torch.float32)
    if r >= int(E("BC_LR_DROP_ROUND", 99)):
        for gr in opt.param_groups: gr["lr"] = float(E("BC_LR_LATE", 2e-4))
    yt = torch.as_tensor(Ya); alt = torch.as_tensor(Xa[:, 1]); wt = 1.0 + float(E("WLOW", 0.0)) * (alt < float(E("WLOW_M", 100.0))).float(); wt = wt / wt.mean(); gen = torch.Generator().manual_seed(r)
    for ep in range(epochs if r == 0 else int(E("BC_EPOCHS_LATER", epochs))):
        perm = torch.randperm(len(xn), generator=gen); tot = 0.0
        for i in range(0, len(xn), 1024):
            b = perm[i:i + 1024]
            loss = (((tr.agent.actor_mean(xn[b]) - yt[b]) ** 2).mean(1) * wt[b]).mean()
            opt.zero_grad(); loss.backward(); opt.step(); tot += float(loss.detach()) * len(b)
    pf.save(tr.policy("bc"), f"bc-round{r}.pt")
    print(f"round {r}: p_guide {p_guide:.3f}, {len(xn):,} samples, loss {tot/len(xn):.5f}, {time.time()-t0:.0f} s, plant steps {plant_steps:,}", flush=True)
    evaluate(f"bc round {r}")
if rounds: pf.save(tr.policy("bc"), E("BC_OUT", "bc.pt"))
print(f"BC done {time.time()-t0:.0f} s, {plant_steps:,} plant steps", flush=True)

tr.beta = 1.0
out = open("metrics.csv", "w"); w = None; next_eval = float(E("EVAL_EVERY", 3e6)); t1 = time.time()
while tr.global_step < total:
    m = tr.iterate()
    if w is None:
        w = csv.DictWriter(out, fieldnames=list(m)); w.writeheader()
    w.writerow(m); out.flush()
    if tr.iteration % 5 == 0:
        print(f"it {tr.iteration} step {tr.global_step:,} P {m['charts/success_rate']:.3f} ep_succ {m['charts/episode_success']:.3f} "
              f"landed {m['charts/landed']:.3f} guided {m['charts/guided_s']:.1f} std {m['charts/action_std']:.3f} ev {m['losses/explained_variance']:.2f} "
              f"kl {m['losses/approx_kl']:.4f} SPS {m['charts/SPS']:.0f} {time.time()-t1:.0f}s", flush=True)
    if tr.global_step >= next_eval:
        next_eval += float(E("EVAL_EVERY", 3e6))
        pf.save(tr.policy("bcp"), f"bcp-{tr.global_step/1e6:.1f}M.pt")
        evaluate(f"{tr.global_step/1e6:.1f}M")
pf.save(tr.policy("bcp"), "bcp-final.pt")
