"""Experiment 28 (diagnostic, not exportable): does the DAgger copy fall short of its guide because it cannot see
the guide's own state? The recipe's imitate stage (recipes/ppo-rajs-braking-dagger.toml, stage copy), its
rounds exactly (train.imitate.collect and fit), but the network's input widened by the guide's state before
each step's act: the three velocity-error integrals, the two slew-limited tilt commands, the mass estimate and
the latched engine switch (ORACLE=all), or a part of them (ORACLE=integrators, tilt, mass), or nothing (ORACLE=none: the control,
the same pipeline with the exportable input only). The guide flies
alongside every network-flown start for its state only. Each round's copy is flown alone (the guide alongside
again, for its state) on EVAL starts of validation seed 1 with the plant's own wind draw.

    ORACLE=all ROUNDS=12 python docs/experiments/data/imitation/oracle_state.py
"""
import os, sys, time, types
os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", ".."); sys.path.insert(0, ROOT)
import numpy as np, torch
from train import recipe as R, imitate
from train.ppo import Trainer, mlp
from sim.core import RocketCore

E = os.environ.get
which = E("ORACLE", "all")
rec = R.load(os.path.join(ROOT, "recipes", "ppo-rajs-braking-dagger.toml"))
st = rec.stage("copy")
icfg = st.imitate.__class__(**{**st.imitate.__dict__, "rounds": int(E("ROUNDS", st.imitate.rounds)),
                               "starts_per_round": int(E("STARTS", st.imitate.starts_per_round))})
cfg = R.config(rec, "copy", 0)
torch.set_num_threads(2)
tr = Trainer(cfg)
dry, m0 = tr.plant.vehicle.dry_mass_kg, tr.plant.initial.mass_kg[0]
COLS = {"integrators": lambda g: [g.int_vy / 20, g.int_vx / 20, g.int_vz / 20],
        "tilt": lambda g: [g.tilt_x / 0.5, g.tilt_z / 0.5],
        "mass": lambda g: [(g.mass_kg - dry) / (m0 - dry), g.stage2.astype(float)]}
parts = list(COLS) if which == "all" else [] if which == "none" else which.split(",")
extra_dim = sum(len(COLS[p](types.SimpleNamespace(int_vy=0, int_vx=0, int_vz=0, tilt_x=0, tilt_z=0, mass_kg=0,
                                                   stage2=np.zeros(1)))) for p in parts)
net = mlp((tr.obs_dim + extra_dim, *cfg.network.hidden, 4), 0.01)
torch.manual_seed(0)
for a, b in zip([m for m in net if isinstance(m, torch.nn.Linear)],
                [m for m in tr.agent.actor_mean if isinstance(m, torch.nn.Linear)]):
    if a.weight.shape == b.weight.shape:
        a.load_state_dict(b.state_dict())

stash = {}
real_make_guide, real_input, real_core = imitate.make_guide, imitate.policy_input, imitate.RocketCore


def make_guide(*a, **k):
    stash["guide"] = real_make_guide(*a, **k)
    return stash["guide"]


def policy_input(obs, command, feats, incremental):
    x = real_input(obs, command, feats, incremental)
    g = stash["guide"]
    return np.concatenate([x] + [np.stack([np.asarray(c, dtype=np.float64) for c in COLS[p](g)], axis=1)
                                 for p in parts], axis=1)


def core_factory(plant, n):
    stash["core"] = real_core(plant, n)
    return stash["core"]


imitate.make_guide, imitate.policy_input, imitate.RocketCore = make_guide, policy_input, core_factory
obs_dim = tr.obs_dim
fake = types.SimpleNamespace(cfg=cfg, plant=tr.plant, incremental=tr.incremental, guide_file=tr.guide_file,
                             plant_seed=tr.plant_seed, agent=types.SimpleNamespace(actor_mean=net))
fake._normalize = lambda x: np.concatenate([tr._normalize(x[:, :obs_dim]), x[:, obs_dim:]], axis=1)


def evaluate(episodes):
    ev = types.SimpleNamespace(**{**fake.__dict__, "plant_seed": 1,
                                  "cfg": cfg.replace(high_wind_share=0.0)})
    imitate.collect(ev, episodes, 0, 0.0, np.random.default_rng(0))
    res = stash["core"].episode_results(np.arange(episodes))
    return float(res["success"].mean()), float(res["landed"].mean())


opt = torch.optim.Adam(net.parameters(), lr=icfg.learning_rate)
xs, ys, steps, t0 = [], [], 0, time.time()
print(f"oracle {which}: {extra_dim} extra inputs", flush=True)
for r in range(icfg.rounds):
    rng, gen = imitate._seeds(0, r)
    x, y, s = imitate.collect(fake, icfg.starts_per_round, imitate.FIRST_EPISODE + r * icfg.starts_per_round,
                              icfg.guide_share(r), rng)
    xs.append(x); ys.append(y); steps += s
    for gr in opt.param_groups:
        gr["lr"] = icfg.round_lr(r)
    loss = imitate.fit(fake, opt, np.concatenate(xs), np.concatenate(ys), icfg.first_epochs if r == 0 else icfg.epochs,
                       icfg.minibatch_size, gen)
    sr, land = evaluate(int(E("EVAL", 500)))
    print(f"round {r}: loss {loss:.5f}, {steps:,} plant steps, {time.time() - t0:.0f} s; alone on seed 1: "
          f"success {sr:.3f} landed {land:.3f}", flush=True)
