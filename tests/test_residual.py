"""Residual policies: the braking-aware guide inside the policy, the network adding a correction to its command.

The policy file's version 3, the controller that flies it (with a zero correction it is the guide, flight for
flight), the trainer's residual mode (the guide's command in the input, the critic warm-up, checkpoints and
resume), and the exporter refusing what it cannot generate yet."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sim.baseline import BaselineController
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.guide import BrakingGuide
from train import checkpoint as ckpt
from train import policy as pf
from train.cli import main as train_main
from train.config import TrainConfigError, preset
from train.controller import PolicyController
from train.ppo import Trainer
from tests.train_helpers import metrics, set_args

TINY = dict(num_envs=16, rollout_steps=8, hidden=(16, 16), minibatch_size=32, update_epochs=2, torch_threads=1)


MODES = ("residual", "residual_incremental")


def tiny_residual(mode: str = "residual", **kw):
    return preset("ppo", **{**TINY, "action_mode": mode, "action_k": 0.25,
                            "features": ("position_integral",), **kw})


def _fly(controller, n: int = 24, seed: int = 5, steps: int = 400) -> np.ndarray:
    """The commands a controller gives along n episodes (steps × n × 4); ended episodes give zeros."""
    plant = PlantConfig()
    core = RocketCore(plant, n)
    core.reset(seed, np.arange(n))
    out = []
    for _ in range(steps):
        obs = core.observation()
        cmd = controller.act(obs)
        out.append(np.where(core.done[:, None], 0.0, cmd))
        core.step(cmd)
        if core.done.all():
            break
    return np.array(out)


def _zero_correction(policy: pf.Policy) -> pf.Policy:
    w = list(policy.weights)
    b = list(policy.biases)
    w[-1], b[-1] = torch.zeros_like(w[-1]), torch.zeros_like(b[-1])
    return pf.Policy(spec=policy.spec, weights=tuple(w), biases=tuple(b), obs_mean=policy.obs_mean,
                     obs_std=policy.obs_std)


@pytest.mark.parametrize("mode", MODES)
def test_a_residual_policy_file_is_version_3_and_round_trips(tmp_path, mode):
    tr = Trainer(tiny_residual(mode))
    p = tr.policy("res")
    assert p.spec.action_mode.residual and p.spec.action_mode.guide == "braking"
    meta = p.spec.to_json()
    extra = 4 if mode == "residual_incremental" else 0
    assert meta["version"] == 3 and meta["obs_dim"] == 13 + 4 + extra + 2 == tr.obs_dim
    assert meta["obs_names"][13:17] == [f"guide_{n}" for n in pf.ACT_NAMES]
    if extra:
        assert meta["obs_names"][17:21] == [f"correction_{n}" for n in pf.ACT_NAMES]
    pf.save(p, tmp_path / "r.pt")
    back = pf.load(tmp_path / "r.pt")
    strip = lambda m: {k: v for k, v in m.items() if k != "plant_config"}
    assert strip(back.spec.to_json()) == strip(meta)
    assert pf.same_plant_config(back.spec.plant_config, p.spec.plant_config)
    assert all(torch.equal(a, b) for a, b in zip(back.weights, p.weights))


def test_mismatched_versions_and_unknown_guides_are_refused(tmp_path):
    p = Trainer(tiny_residual()).policy("res")
    pf.save(p, tmp_path / "r.pt")
    blob = torch.load(tmp_path / "r.pt", weights_only=True)
    meta = json.loads(blob["metadata"])
    for change, match in (({"version": 2}, "action mode 'residual' in a version-2 file"),
                          ({"action_mode": {**meta["action_mode"], "guide": "autopilot"}}, "autopilot")):
        bad = dict(blob, metadata=json.dumps({**meta, **change}))
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(pf.PolicyFileError, match=match):
            pf.load(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="only a residual policy has a guide"):
        pf.ActionMode(mode="incremental", guide="braking")


def test_a_residual_file_records_its_guide_gains_and_flies_them(tmp_path):
    """The file records every gain of its guide, so it flies the guide it was trained with even where
    GuideGains' defaults change; a recorded gain the reader does not know, or an invalid value, is refused."""
    from dataclasses import asdict, fields, replace

    from sim.guide import GuideGains
    p = _zero_correction(Trainer(tiny_residual()).policy("res"))
    recorded = p.spec.to_json()["action_mode"]["guide_gains"]
    assert recorded == asdict(GuideGains()) and len(recorded) == len(fields(GuideGains))
    # a file with other gains (as if the defaults had moved since it was written) flies those gains
    other = {**recorded, "tilt_max_deg": 20.0, "kv_lateral": 0.8}
    spec = replace(p.spec, action_mode=replace(p.spec.action_mode, guide_gains=tuple(other.items())))
    q = pf.Policy(spec=spec, weights=p.weights, biases=p.biases, obs_mean=p.obs_mean, obs_std=p.obs_std)
    pf.save(q, tmp_path / "g.pt")
    back = pf.load(tmp_path / "g.pt")
    assert back.spec.action_mode.gains() == GuideGains(tilt_max_deg=20.0, kv_lateral=0.8)
    n = 16
    got = _fly(PolicyController(back, n), n)
    np.testing.assert_array_equal(got, _fly(BrakingGuide(PlantConfig(), n, gains=back.spec.action_mode.gains()), n))
    assert not np.array_equal(got, _fly(BrakingGuide(PlantConfig(), n), n))
    # gains compare by value: partial or reordered, the same guide is the same action mode
    am = p.spec.action_mode
    assert pf.ActionMode(mode=am.mode, k=am.k, reset_action=am.reset_action, guide="braking",
                         guide_gains=tuple(reversed(am.guide_gains))) == am
    assert pf.ActionMode(mode=am.mode, k=am.k, reset_action=am.reset_action, guide="braking",
                         guide_gains=(("kv_lateral", GuideGains().kv_lateral),)) == am
    blob = torch.load(tmp_path / "g.pt", weights_only=True)
    meta = json.loads(blob["metadata"])
    for gains, match in (({"tilt_max_dg": 20.0}, "unknown gain 'tilt_max_dg'"),
                         ([["kv_lateral", 1.0]], "guide_gains: must be a mapping"),
                         ({"braking_share": 2.0}, "braking_share"),
                         ({"kv_lateral": "fast"}, "guide_gains.kv_lateral: must be a finite number")):
        bad = dict(blob, metadata=json.dumps({**meta, "action_mode": {**meta["action_mode"], "guide_gains": gains}}))
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(pf.PolicyFileError, match=match):
            pf.load(tmp_path / "bad.pt")


@pytest.mark.parametrize("mode", MODES)
def test_with_a_zero_correction_the_residual_controller_flies_the_guide_flight_for_flight(mode):
    p = _zero_correction(Trainer(tiny_residual(mode)).policy("res"))
    n = 24
    got = _fly(PolicyController(p, n), n)
    want = _fly(BrakingGuide(PlantConfig(), n), n)
    assert got.shape == want.shape and got.shape[0] > 100
    np.testing.assert_array_equal(got, want)
    # ... and a non-zero correction changes the commands (the network is in the loop)
    moved = _fly(PolicyController(Trainer(tiny_residual(mode, seed=1)).policy("res"), n), n)
    assert not np.array_equal(moved[:50], want[:50])


def test_a_guide_peek_leaves_its_state_and_compact_keeps_the_rows():
    plant = PlantConfig()
    core = RocketCore(plant, 6)
    core.reset(2, np.arange(6))
    g = BaselineController(plant, 6)
    for _ in range(30):
        core.step(g.act(core.observation()))
    before = g.state()
    obs = core.observation()
    peeked = g.peek(obs)
    after = g.state()
    assert all(np.array_equal(before[k], after[k]) for k in before)
    np.testing.assert_array_equal(peeked, g.act(obs))
    keep = np.array([4, 1])
    full = g.state()
    g.compact(keep)
    assert g.num_envs == 2 and all(np.array_equal(g.state()[k], full[k][keep]) for k in full)


def test_the_trainer_feeds_the_guide_command_and_the_critic_warms_up_alone():
    cfg = tiny_residual(critic_warmup_steps=200, init_std=0.2)
    tr = Trainer(cfg)
    actor0 = [q.detach().clone() for q in tr.agent.actor_mean.parameters()]
    critic0 = [q.detach().clone() for q in tr.agent.critic.parameters()]
    guide = BrakingGuide(tr.plant, cfg.ppo.num_envs)
    obs = tr.core.observation()
    g = guide.act(obs)
    x = tr._policy_input(obs, commit=False)          # the residual guide's look-ahead command, state untouched
    np.testing.assert_array_equal(x[:, 13:17], g)
    tr.iterate()                                      # 128 plant steps: within the warm-up
    assert all(torch.equal(a, b) for a, b in zip(actor0, tr.agent.actor_mean.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, tr.agent.critic.parameters()))
    tr.iterate()                                      # 256 > 200: the actor learns too
    assert not all(torch.equal(a, b) for a, b in zip(actor0, tr.agent.actor_mean.parameters()))


@pytest.mark.parametrize("mode", MODES)
def test_a_residual_run_resumes_bit_for_bit(tmp_path, mode):
    common = ["--preset", "ppo", "--seed", "4", "--no-progress",
              *set_args({**TINY, "action_mode": mode, "action_k": 0.25,
                         "features": ["position_integral", "disturbance_estimate"]})]
    assert train_main([*common, "--steps", "1024", "--out", str(tmp_path / "a")]) == 0
    assert train_main([*common, "--steps", "384", "--out", str(tmp_path / "b")]) == 0
    assert train_main(["--resume", str(tmp_path / "b"), "--steps", "1024", "--no-progress"]) == 0
    a, b = metrics(tmp_path / "a" / "metrics.csv"), metrics(tmp_path / "b" / "metrics.csv")
    assert len(a) == len(b) > 4 and a == b
    pa, pb = pf.load(tmp_path / "a" / "policy.pt"), pf.load(tmp_path / "b" / "policy.pt")
    assert all(torch.equal(x, y) for x, y in zip(pa.weights, pb.weights))
    state = ckpt.load(tmp_path / "b" / "checkpoint.pt")
    assert state.res_guide is not None and state.res_guide.mass_kg.shape == (TINY["num_envs"],)
    if mode == "residual_incremental":
        assert state.res_corr.correction.shape == (TINY["num_envs"], 4)
        assert np.abs(state.res_corr.correction).max() > 0


def test_residual_takes_only_the_braking_guide_and_export_c_refuses_it(tmp_path, capsys):
    with pytest.raises(TrainConfigError, match="action_mode.*'none', or a braking variant"):
        preset("ppo-rajs", **{**TINY, "action_mode": "residual"})
    pf.save(Trainer(tiny_residual()).policy("res"), tmp_path / "r.pt")
    from export.cli import main as export_main
    assert export_main(["c", "--policy", str(tmp_path / "r.pt"), "-o", str(tmp_path / "out")]) == 2
    assert "residual policy" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_at_a_jump_start_handover_the_inner_guide_takes_over_the_fleet_guide_state():
    """The inner guide of a training episode that starts from a guide-fleet snapshot holds exactly the state
    the guide has after flying that episode's first steps alone (so the zero-correction policy continues the
    guide's flight)."""
    cfg = preset("ppo-rajs", **{**TINY, "guide": "braking", "action_mode": "residual", "action_k": 0.25,
                                "fleet_envs": 8, "high_wind_share": 0.0, "snapshots_per_flight": 4})
    tr = Trainer(cfg)
    for j in range(4):
        steps = int(tr.core.steps[j])
        assert steps > 0
        core = RocketCore(tr.plant, 1)
        core.reset(int(tr.core.seeds[j]), np.array([tr.core.episode_ids[j]]))
        guide = BrakingGuide(tr.plant, 1)
        for _ in range(steps):
            core.step(guide.act(core.observation()))
        np.testing.assert_array_equal(core.Y[:, 0], tr.core.Y[:, j])
        want, got = guide.state(), tr.res_guide.state()
        for k in want:
            np.testing.assert_array_equal(got[k][j], want[k][0], err_msg=k)
    with pytest.raises(TrainConfigError, match="guide_fleet"):
        preset("ppo-rajs", **{**TINY, "guide": "braking", "action_mode": "residual", "guide_fleet": False})


def test_the_incremental_correction_integrates_the_network_output():
    """residual_incremental by hand: c' = clip(c + k·y, −1, 1) and a = clip(g + c', −1, 1), c reset to 0."""
    p = Trainer(tiny_residual("residual_incremental", seed=2)).policy("res")
    n = 8
    plant = PlantConfig()
    core = RocketCore(plant, n)
    core.reset(3, np.arange(n))
    ctl = PolicyController(p, n)
    guide = BrakingGuide(plant, n)
    c = np.zeros((n, 4))
    from train.features import FeatureState
    feats = FeatureState(p.spec.features, n, plant.timing.control_period_s)
    for _ in range(20):
        obs = core.observation()
        g = guide.act(obs)
        y = ctl.network(obs, np.concatenate([g, c], axis=1), feats.step(obs))
        c = np.clip(c + 0.25 * y, -1.0, 1.0)
        cmd = ctl.act(obs)
        np.testing.assert_array_equal(cmd, np.clip(g + c, -1.0, 1.0))
        np.testing.assert_array_equal(ctl.correction, c)
        core.step(cmd)
    assert np.abs(c).max() > 1e-4
    ctl.reset(np.array([1, 5]))
    assert not ctl.correction[[1, 5]].any() and ctl.correction[0].any()
