"""The imitation loss on the guide fleet's own steps (curriculum.imitation_coef).

Its targets reproduce the guide's commands through the policy's action mode, its inputs are what the policy
would see flying the guide's flight from the start, the loss pulls the network's mean towards them (scaled by
β), and a run with it resumes bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sim.core import RocketCore
from sim.guide import BrakingGuide
from train import checkpoint as ckpt
from train.cli import main as train_main
from train.config import TrainConfigError, preset
from train.curriculum import GuideFleet
from train.features import FeatureState, policy_input
from train.ppo import Trainer, imitation_loss
from tests.train_helpers import metrics, set_args

TINY = dict(num_envs=16, rollout_steps=8, hidden=(16, 16), minibatch_size=32, update_epochs=2, torch_threads=1,
            fleet_envs=8, guide="braking", features=("position_integral", "disturbance_estimate"))


def tiny(**kw):
    return preset("ppo-rajs", **{**TINY, "imitation_coef": 1.0, "imitation_buffer_steps": 500, **kw})


def test_targets_reproduce_the_guide_commands_and_inputs_follow_its_flight_from_the_start():
    tr = Trainer(tiny())
    fleet = GuideFleet(tr.cfg, tr.plant, np.random.default_rng(0), 1.0, None, 123, imitation_dim=tr.obs_dim)
    buf = fleet.imitation
    k = tr.cfg.network.action_k
    # a twin of the fleet flown by hand: same initial states, the same guide, features from the flight's start
    twin = RocketCore(tr.plant, fleet.g)
    twin.restore(np.arange(fleet.g), fleet.core.snapshot(np.arange(fleet.g)))
    guide = BrakingGuide(tr.plant, fleet.g)
    feats = FeatureState(tr.cfg.network.features, fleet.g, tr.plant.timing.control_period_s)
    want_x, want_cmd, applied = [], [], []
    assert len(buf) == 0
    steps = 30
    for _ in range(steps):
        obs = twin.observation()
        want_x.append(policy_input(obs, twin.applied, feats, True))
        applied.append(twin.applied.copy())
        cmd = guide.act(obs)
        want_cmd.append(cmd)
        twin.step(cmd)
        fleet.fly(1.0)
    assert not fleet.core.done.any() and len(buf) == steps * fleet.g
    x = buf.x[:len(buf)].reshape(steps, fleet.g, -1)
    y = buf.y[:len(buf)].reshape(steps, fleet.g, -1).astype(np.float64)
    np.testing.assert_array_equal(x, np.array(want_x, dtype=np.float32))
    # applied + k·y* is the guide's command wherever the increment fits in one step
    got = np.clip(np.array(applied) + k * y, -1.0, 1.0)
    fits = np.abs(np.array(want_cmd) - np.array(applied)) < k - 1e-6
    assert fits.mean() > 0.9
    np.testing.assert_allclose(got[fits], np.array(want_cmd)[fits], atol=1e-6)
    # the ring keeps the newest steps: the last period's rows are where the cursor left them
    for _ in range(60):
        fleet.fly(1.0)
    assert len(buf) == 500 and int(buf.cursor[0]) == (90 * fleet.g) % 500
    import copy
    feats = copy.deepcopy(buf.features)
    want = policy_input(fleet.core.observation(), fleet.core.applied.copy(), feats, True).astype(np.float32)
    fleet.fly(1.0)
    rows = (int(buf.cursor[0]) - fleet.g + np.arange(fleet.g)) % 500
    assert not fleet.core.done.any()
    np.testing.assert_array_equal(buf.x[rows], want)


def test_the_loss_pulls_the_mean_towards_the_guide_and_fades_with_beta():
    """Two runs of the same seed, with and without the loss: on the same guide steps (a fixed normalizer, so
    the inputs stay put) the run with it moves its mean towards the guide's outputs, the other does not."""
    after = {}
    for coef in (5.0, 0.0):
        tr = Trainer(tiny(imitation_coef=5.0, learning_rate=3e-3, update_epochs=4, normalizer="guide_flights",
                          normalizer_flights=8, imitation_buffer_steps=5000))
        if coef == 0.0:              # the same buffer, the loss off
            tr.cfg = tr.cfg.replace(imitation_coef=0.0)
        for _ in range(40):
            tr.fleet.fly(tr.beta)
        buf = tr.fleet.imitation
        x = torch.as_tensor(tr._normalize(buf.x[:len(buf)]), dtype=torch.float32)
        y = torch.as_tensor(buf.y[:len(buf)].copy())
        with torch.no_grad():
            before = float(imitation_loss(tr.agent.actor_mean(x), y))
        for _ in range(10):
            m = tr.iterate()
        assert (m["losses/imitation"] > 0) == (coef > 0)
        with torch.no_grad():
            after[coef] = float(imitation_loss(tr.agent.actor_mean(x), y))
        if coef > 0:
            assert after[coef] < 0.97 * before
            tr.beta = 0.0                    # at β = 0 the loss is off
            assert tr.iterate()["losses/imitation"] == 0.0
    assert after[5.0] < 0.9 * after[0.0]
    assert Trainer(tiny(imitation_coef=0.0)).fleet.imitation is None       # no option, no buffer


def test_the_imitation_term_is_c_times_beta_times_the_loss():
    tr = Trainer(tiny(imitation_coef=3.0))
    buf, _ = tr.rollout()
    from train.ppo import gae
    adv, ret = gae(buf["reward"], buf["value"], buf["done"], buf["boot"], buf["next_value"], 0.99, 0.95)
    b = tr.policy_batch(buf, adv, ret)
    imit = tr.fleet.imitation
    b["imitation_x"] = torch.as_tensor(tr._normalize(imit.x[:len(imit)]), dtype=torch.float32)
    b["imitation_y"] = torch.as_tensor(imit.y[:len(imit)])
    i = torch.arange(b["x"].shape[0])
    mean, logstd = tr.agent.dist(b["x"])
    ratio = torch.ones(i.shape[0])
    out = {}
    for beta in (1.0, 0.25, 0.0):
        tr.beta = beta
        tr.gen.manual_seed(7)               # the same sampled guide steps each time
        with torch.no_grad():
            out[beta] = tr.minibatch_losses(b, i, mean, logstd, ratio, mean, logstd)
    assert float(out[1.0]["imitation"]) > 0 and float(out[1.0]["imitation"]) == float(out[0.25]["imitation"])
    for beta in (1.0, 0.25):
        np.testing.assert_allclose(float(out[beta]["loss"] - out[0.0]["loss"]),
                                   3.0 * beta * float(out[beta]["imitation"]), rtol=1e-5)


def test_imitation_needs_a_fleet_guide_and_a_plain_action_mode():
    for kw, match in (({"guide": "baseline"}, "guide is 'baseline'"),
                      ({"guide_fleet": False}, "guide_fleet False"),
                      ({"imitation_coef": -1.0}, "imitation_coef: must be >= 0"),
                      ({"imitation_buffer_steps": 0}, "imitation_buffer_steps: must be a positive integer"),
                      ({"imitation_buffer_steps": 7}, "at least one control period of the guide fleet")):
        with pytest.raises(TrainConfigError, match=match):
            tiny(**kw)


def test_a_run_with_imitation_resumes_bit_for_bit_and_a_fork_may_switch_it_on(tmp_path):
    cfg = {**TINY, "imitation_coef": 1.0, "imitation_buffer_steps": 300}
    common = ["--preset", "ppo-rajs", "--seed", "2", "--no-progress",
              *set_args(cfg)]
    assert train_main([*common, "--steps", "2500", "--out", str(tmp_path / "a")]) == 0
    assert train_main([*common, "--steps", "900", "--out", str(tmp_path / "b")]) == 0
    first = len(metrics(tmp_path / "b" / "metrics.csv"))
    assert train_main(["--resume", str(tmp_path / "b"), "--steps", "2500", "--no-progress"]) == 0
    a, b = metrics(tmp_path / "a" / "metrics.csv"), metrics(tmp_path / "b" / "metrics.csv")
    assert 1 <= first < len(a) - 1 and a == b
    assert float(a[-1]["losses/imitation"]) > 0
    back = ckpt.load(tmp_path / "b" / "checkpoint.pt")
    assert len(back.fleet.imitation) == 300
    # a fork of a run without the loss switches it on with an empty buffer
    tr = Trainer(tiny(imitation_coef=0.0))
    tr.iterate()
    ckpt.save(tr, tmp_path / "plain.pt")
    forked = ckpt.load(tmp_path / "plain.pt", runtime={"imitation_coef": 2.0})
    assert forked.fleet.imitation is not None and len(forked.fleet.imitation) == 0
    forked.iterate()
    assert len(forked.fleet.imitation) > 0
