"""The trainer: GAE, the PPO losses and KL control, β annealing and guide horizons, guide steps kept out of
the batch, incremental actions against the exported step function, checkpoints and resume, the CLI."""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import pytest
import torch

from sim.terminal import ACTION_DIM
from train import checkpoint as ckpt
from train import policy as pf
from train.cli import main as train_main
from train.config import TrainConfig, TrainConfigError, preset
from train.curriculum import anneal_beta, sample_guide_steps
from train.ppo import (RunningMeanStd, Trainer, adapt_kl_coef, clipped_surrogate, consecutive_pairs, gae,
                       temporal_smoothness)
from tests.train_helpers import metrics, set_args

TINY = dict(num_envs=16, rollout_steps=8, hidden=(16, 16), minibatch_size=32, update_epochs=2, torch_threads=1,
            fleet_envs=8)


def tiny(name: str = "ppo-rajs", **kw) -> TrainConfig:
    return preset(name, **{**TINY, **kw})


# ------------------------------------------------------------------------------------------ GAE
def test_gae_by_hand_with_a_termination_and_a_truncation():
    g, lam = 0.9, 0.5
    # One column, four steps: step 1 terminates (reward 1), step 3 is truncated (V of its last state 2.0).
    r = np.array([[0.0], [1.0], [0.0], [0.0]])
    v = np.array([[0.5], [0.4], [0.3], [0.2]])
    d = np.array([[0.0], [1.0], [0.0], [1.0]])
    boot = np.array([[0.0], [0.0], [0.0], [2.0]])
    nv = np.array([7.0])                     # V after the rollout: never used (step 3 ended)
    adv, ret = gae(r, v, d, boot, nv, g, lam)
    d3 = 0.0 + g * 2.0 - 0.2                 # truncation bootstraps from V(last state)
    d2 = 0.0 + g * 0.2 - 0.3
    d1 = 1.0 - 0.4                           # termination: no bootstrap
    d0 = 0.0 + g * 0.4 - 0.5
    a3, a2 = d3, d2 + g * lam * d3
    a1, a0 = d1, d0 + g * lam * d1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2, a3])
    np.testing.assert_allclose(ret, adv + v)
    # A running episode at the end of the rollout bootstraps from next_value.
    adv2, _ = gae(np.zeros((1, 1)), np.array([[1.0]]), np.zeros((1, 1)), np.zeros((1, 1)), np.array([3.0]), g, lam)
    assert adv2[0, 0] == pytest.approx(g * 3.0 - 1.0)


# ------------------------------------------------------------------------------------ PPO losses
def test_clipped_surrogate_clips_only_in_the_improving_direction():
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    ratio = torch.tensor([1.5, 0.5, 1.5, 0.5])
    per = [float(clipped_surrogate(ratio[i:i + 1], adv[i:i + 1], 0.2)) for i in range(4)]
    # A > 0: gains capped at 1 + ε, losses not; A < 0: the other way round.
    assert per == pytest.approx([-1.2, -0.5, 1.5, 0.8])


def test_adaptive_kl_coefficient_follows_rllib():
    assert adapt_kl_coef(0.2, 0.05, 0.01) == pytest.approx(0.3)
    assert adapt_kl_coef(0.2, 0.001, 0.01) == pytest.approx(0.1)
    assert adapt_kl_coef(0.2, 0.01, 0.01) == pytest.approx(0.2)


def test_kl_early_stop_ends_the_epochs():
    cfg = tiny("ppo", update_epochs=50, target_kl=1e-9, learning_rate=1e-2)
    tr = Trainer(cfg)
    buf, _ = tr.rollout()
    stats = tr.update(buf)
    n_mb = max(1, round(stats["samples"] / cfg.ppo.minibatch_size))
    assert stats["losses/early_stop"] == 1 and stats["losses/grad_steps"] == n_mb   # stopped after one epoch
    # SB3's reading: checked before every gradient step, so it stops inside the first epoch
    cfg = tiny("ppo", update_epochs=50, target_kl=1e-9, learning_rate=1e-2, kl_mode="early_stop_minibatch")
    tr = Trainer(cfg)
    buf, _ = tr.rollout()
    stats = tr.update(buf)
    assert max(1, round(stats["samples"] / cfg.ppo.minibatch_size)) >= 2
    assert stats["losses/early_stop"] == 1 and stats["losses/grad_steps"] == 1
    cfg = tiny("ppo", update_epochs=3, target_kl=1e9)
    tr = Trainer(cfg)
    buf, _ = tr.rollout()
    stats = tr.update(buf)
    assert stats["losses/early_stop"] == 0 and stats["losses/grad_steps"] == 3 * max(1, round(stats["samples"] / 32))


def test_fast_update_epochs_apply_while_the_gate_success_is_high():
    cfg = tiny("ppo-rajs", update_epochs=3, fast_update_epochs=1, fast_update_min_success=0.6, target_kl=1e9)
    per_epoch = None
    for window, epochs in (([], 3), ([1.0] * 150 + [0.0] * 50, 1), ([1.0] * 110 + [0.0] * 90, 3),
                           ([1.0] * 120 + [0.0] * 80, 1)):
        tr = Trainer(cfg)
        buf, _ = tr.rollout()
        tr.window = list(window)                  # P: undefined (< 100 episodes), 0.75, 0.55, 0.6
        assert tr.update_epochs() == epochs
        stats = tr.update(buf)
        n_mb = max(1, round(stats["samples"] / cfg.ppo.minibatch_size))
        assert stats["losses/grad_steps"] == epochs * n_mb
    # 0 (the default): always update_epochs
    tr = Trainer(tiny("ppo-rajs", update_epochs=3))
    tr.window = [1.0] * 200
    assert tr.update_epochs() == 3
    for bad in (dict(fast_update_epochs=-1), dict(fast_update_epochs=1.5), dict(fast_update_min_success=1.5)):
        with pytest.raises(TrainConfigError, match=next(iter(bad))):
            tiny("ppo-rajs", **bad)


def test_adaptive_penalty_mode_moves_the_coefficient():
    tr = Trainer(tiny("ppo", kl_mode="adaptive_penalty", target_kl=1e-9))
    buf, _ = tr.rollout()
    tr.update(buf)
    assert tr.kl_coef == pytest.approx(0.2 * 1.5)


# ---------------------------------------------------------------------------------- β and H
def test_beta_decreases_only_when_success_reaches_the_threshold_and_never_below_zero():
    cfg = tiny(anneal="success", success_threshold=0.3, anneal_step=0.25)
    assert anneal_beta(1.0, cfg, 0.29, 0) == 1.0
    assert anneal_beta(1.0, cfg, None, 0) == 1.0
    assert anneal_beta(1.0, cfg, 0.3, 0) == 0.75
    assert anneal_beta(0.1, cfg, 0.9, 0) == 0.0
    assert anneal_beta(0.0, cfg, 1.0, 0) == 0.0
    ramp = tiny(anneal="ramp", anneal_ramp_steps=1000)
    assert [anneal_beta(1.0, ramp, None, s) for s in (0, 250, 1000, 5000)] == [1.0, 0.75, 0.0, 0.0]
    assert anneal_beta(0.7, tiny("ppo-jsrl"), 1.0, 10**9) == 0.7      # JSRL: no annealing


@pytest.mark.parametrize("beta", [1.0, 0.37, 0.0])
def test_guide_horizon_stays_within_h_bar_beta(beta):
    cfg = tiny(guide_horizon_max_s=30.0)
    h = sample_guide_steps(np.random.default_rng(0), 100_000, beta, cfg, 0.1)
    assert h.min() >= 0 and h.max() <= 30.0 * beta / 0.1
    if beta > 0:
        assert h.mean() == pytest.approx(15.0 * beta / 0.1, rel=0.02)
    assert (sample_guide_steps(np.random.default_rng(0), 10, 1.0, tiny("ppo"), 0.1) == 0).all()


def test_success_gated_beta_moves_in_training_when_p_passes():
    tr = Trainer(tiny(anneal="success", success_threshold=0.0, anneal_step=0.1, success_window=1))
    tr.window = [0.0]
    tr.iterate()
    assert tr.beta == pytest.approx(0.9)


# ------------------------------------------------------------------------ guide steps excluded
def test_guide_steps_never_enter_the_batch():
    tr = Trainer(tiny(guide_horizon_max_s=30.0, guide_fleet=False))
    tr.guide_steps[:8] = 10**6          # these environments are flown by the guide throughout
    tr.guide_steps[8:] = 0              # these by the policy from the first step
    buf, _ = tr.rollout()
    valid = buf["valid"].astype(bool)
    assert not valid[:, :8].any() and valid[:, 8:].all()
    stats = tr.update(buf)
    assert stats["samples"] == valid.sum() == 8 * tr.cfg.ppo.rollout_steps


def test_all_guided_rollout_gives_an_empty_batch_and_no_update():
    tr = Trainer(tiny(guide_fleet=False))
    tr.guide_steps[:] = 10**6
    before = [p.detach().clone() for p in tr.agent.parameters()]
    buf, log = tr.rollout()
    stats = tr.update(buf)
    assert stats["samples"] == 0
    assert all(torch.equal(a, b) for a, b in zip(before, tr.agent.parameters()))


def test_guide_flies_like_the_plain_baseline_until_the_handover():
    from sim.core import RocketCore

    tr = Trainer(tiny(guide_fleet=False))
    tr.guide_steps[:] = 10**6
    ref = RocketCore(tr.plant, tr.cfg.ppo.num_envs)
    ref.reset(tr.plant_seed, np.arange(tr.cfg.ppo.num_envs))
    tr.rollout()
    for _ in range(tr.cfg.ppo.rollout_steps):
        ref.step(np.zeros((tr.cfg.ppo.num_envs, 4)), use_baseline=np.ones(tr.cfg.ppo.num_envs, bool))
    np.testing.assert_array_equal(tr.core.Y, ref.Y)


@pytest.mark.parametrize("handover", ["time", "time_to_go"])
def test_guide_fleet_hands_over_the_state_the_guide_reaches(handover):
    # Each training episode starts from a fleet snapshot: it must be the state the plain baseline reaches
    # after the recorded number of guide steps from the same initial state (seed, episode id).
    from sim.core import RocketCore

    tr = Trainer(tiny(handover=handover, fleet_envs=8, snapshots_per_flight=4))
    core = tr.core
    n = tr.cfg.ppo.num_envs
    assert (tr.guide_steps == core.steps).all()                  # the policy flies from the first step
    ref = RocketCore(tr.plant, n)
    ref.reset(int(core.seeds[0]), core.episode_ids.copy())
    seen = np.zeros(n, bool)
    for k in range(int(core.steps.max()) + 1):
        at = np.flatnonzero(core.steps == k)
        if at.size:
            snap = ref.snapshot(at)
            np.testing.assert_array_equal(snap["core.Y"], core.Y[:, at].T)
            np.testing.assert_array_equal(snap["baseline.int_vx"], core.baseline.int_vx[at])
            np.testing.assert_array_equal(snap["core.applied"], core.applied[at])
            seen[at] = True
        ref.step(np.zeros((n, 4)), use_baseline=np.ones(n, bool))
    assert seen.all()
    if handover == "time_to_go":
        # At β = 1 the policy gets the last τ <= handover_min_s of the guide's planned time to go.
        ttg = core.baseline.time_to_go(core.observation()[:, 1])
        assert (ttg <= tr.cfg.curriculum.handover_min_s + 1e-9).all()


def test_guide_fleet_batch_has_only_policy_steps_and_counts_the_guide_steps():
    tr = Trainer(tiny(fleet_envs=8))
    buf, _ = tr.rollout()
    assert buf["valid"].all()
    assert tr.global_step > tr.cfg.ppo.num_envs * tr.cfg.ppo.rollout_steps     # guide steps are plant steps too


# ------------------------------------------------------------------------- incremental actions
def test_incremental_policy_matches_the_exported_step_function():
    from export.golden import Controller
    from export.graph import read_model
    from export.onnx_export import to_onnx
    from train.controller import PolicyController

    tr = Trainer(tiny("ppo-rajs", guide="baseline", action_mode="incremental", smooth_coef=0.01))
    for _ in range(2):
        tr.iterate()
    policy = tr.policy()
    assert policy.spec.action_mode.incremental and policy.spec.obs_dim == 17
    n = 64
    rng = np.random.default_rng(3)
    obs = tr.obs_rms.mean[:13] + tr.obs_rms.std[:13] * rng.standard_normal((n, 13))
    applied = rng.uniform(-1, 1, (n, ACTION_DIM))
    ctl = PolicyController(policy, n)
    ctl.handover(None, applied)
    ours = ctl.act(obs)
    # The trainer's own rule on the network's mean output.
    y = ctl.network(obs, applied)
    np.testing.assert_allclose(ours, np.clip(applied + 0.4 * np.clip(y, -1, 1), -1, 1))
    gold = Controller(read_model(to_onnx(policy, dynamo=False)), True, 0.4, np.array(policy.spec.action_mode.reset_action), n, obs_dim=13)
    gold.applied = applied.astype(np.float32)
    cmd, rc = gold.step(obs.astype(np.float32))
    assert (rc == 0).all()
    np.testing.assert_allclose(cmd, ours, atol=2e-5)     # golden: float32 own tanh; ours: torch float32


# -------------------------------------------------------------------------- checkpoints
def test_resume_reproduces_the_uninterrupted_run(tmp_path):
    common = ["--preset", "ppo-rajs", "--seed", "3", "--no-progress",
              *set_args(TINY)]
    # Plant steps per iteration vary with the guide fleet's work, so the runs are sized in steps: b stops
    # at one of a's iteration boundaries (it is the same run), then resumes to a's total.
    assert train_main([*common, "--steps", "2500", "--out", str(tmp_path / "a")]) == 0
    assert train_main([*common, "--steps", "900", "--out", str(tmp_path / "b")]) == 0
    first = len(metrics(tmp_path / "b" / "metrics.csv"))
    assert train_main(["--resume", str(tmp_path / "b"), "--steps", "2500", "--no-progress"]) == 0
    a, b = metrics(tmp_path / "a" / "metrics.csv"), metrics(tmp_path / "b" / "metrics.csv")
    assert 1 <= first < len(a) - 1 and len(a) == len(b)
    assert a == b
    pa, pb = pf.load(tmp_path / "a" / "policy.pt"), pf.load(tmp_path / "b" / "policy.pt")
    assert all(torch.equal(x, y) for x, y in zip(pa.weights, pb.weights))
    assert oct(os.stat(tmp_path / "a" / "policy.pt").st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_corrupt_truncated_and_mismatched_checkpoints_are_refused(tmp_path):
    tr = Trainer(tiny())
    tr.iterate()
    good = tmp_path / "checkpoint.pt"
    ckpt.save(tr, good)
    back = ckpt.load(good)
    assert back.iteration == 1 and back.global_step == tr.global_step
    np.testing.assert_array_equal(back.core.Y, tr.core.Y)
    data = good.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(ckpt.CheckpointError, match="trunc.pt.*corrupt or truncated"):
        ckpt.load(tmp_path / "trunc.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(ckpt.CheckpointError, match="junk.pt"):
        ckpt.load(tmp_path / "junk.pt")
    with pytest.raises(ckpt.CheckpointError, match="preset 'ppo-rajs', not 'ppo'"):
        ckpt.load(good, expect_preset="ppo")
    with pytest.raises(ckpt.CheckpointError, match="no such checkpoint"):
        ckpt.load(tmp_path / "missing.pt")
    # Another plant configuration: refused by name.
    blob = torch.load(good, weights_only=True)
    meta = json.loads(blob["metadata"])
    meta["plant_config"]["engine"]["isp_s"] = 300.0
    blob["metadata"] = json.dumps(meta)
    torch.save(blob, tmp_path / "plant.pt")
    with pytest.raises(ckpt.CheckpointError, match="plant.pt: made with a different plant"):
        ckpt.load(tmp_path / "plant.pt")
    # A tensor of the wrong shape (another run's number of environments).
    blob = torch.load(good, weights_only=True)
    blob["arrays"]["core.Y"] = torch.zeros(14, 3, dtype=torch.float64)
    torch.save(blob, tmp_path / "shape.pt")
    with pytest.raises(ckpt.CheckpointError, match="shape.pt.*core.Y"):
        ckpt.load(tmp_path / "shape.pt")


def test_non_finite_loss_stops_naming_the_iteration():
    tr = Trainer(tiny("ppo"))
    buf, _ = tr.rollout()
    with torch.no_grad():
        tr.agent.actor_mean[0].weight.fill_(float("nan"))
    with pytest.raises(FloatingPointError, match="iteration 1: non-finite loss"):
        tr.update(buf)


# ----------------------------------------------------------------------------------- CLI
def test_cli_smoke_run_writes_an_inspectable_run_folder_and_the_policy_flies(tmp_path, capsys):
    from evaluation.cli import main as eval_main

    out = tmp_path / "run"
    rc = train_main(["--preset", "ppo-rajs", "--steps", "6000", "--out", str(out), "--no-progress",
                     "--set", "num_envs=32", "--set", "rollout_steps=4", "--set", "hidden=[16,16]",
                     "--set", "fleet_envs=16"])
    assert rc == 0
    assert {p.name for p in out.iterdir()} >= {"config.json", "metrics.csv", "checkpoint.pt", "policy.pt"}
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["train_config"]["preset"] == "ppo-rajs" and cfg["steps"] == 6000
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert len(rows) >= 2 and int(rows[-1]["global_step"]) >= 6000 > int(rows[-2]["global_step"])
    assert {"charts/success_rate", "losses/approx_kl", "losses/clipfrac", "losses/explained_variance",
            "losses/entropy", "charts/SPS", "charts/beta", "charts/f2"} <= set(rows[0])
    capsys.readouterr()
    js = tmp_path / "eval.json"
    assert eval_main(["--policy", str(out / "policy.pt"), "--episodes", "8", "--no-progress", "--json", str(js)]) == 0
    stats = json.loads(js.read_text())
    assert stats["episodes"] == 8 and 0.0 <= stats["success_rate"] <= 1.0


@pytest.mark.parametrize("argv, msg", [
    (["--steps", "10", "--out", "X"], "--preset: required"),
    (["--preset", "ppo", "--out", "X"], "--steps and --out"),
    (["--preset", "ppo", "--steps", "10", "--out", "X", "--set", "num_envs=0"], "num_envs"),
    (["--preset", "ppo", "--steps", "10", "--out", "X", "--set", "no_such=1"], "no_such"),
    (["--preset", "ppo-rajs-s", "--steps", "10", "--out", "X"], "--guide"),
    (["--resume", "NOPE"], "nope/checkpoint.pt does not exist"),
])
def test_cli_usage_errors_exit_2_naming_the_problem(tmp_path, capsys, argv, msg):
    argv = [a.replace("X", str(tmp_path / "run")).replace("NOPE", str(tmp_path / "nope")) for a in argv]
    assert train_main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1
    assert not (tmp_path / "run").exists()


def test_cli_refuses_a_non_empty_out_and_a_file(tmp_path, capsys):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    (tmp_path / "file").write_text("x")
    for target, msg in ((tmp_path / "full", "not empty"), (tmp_path / "file", "not a directory")):
        assert train_main(["--preset", "ppo", "--steps", "10", "--out", str(target)]) == 2
        assert msg in capsys.readouterr().err


def test_rajs_eval_says_a_directory_is_not_a_policy_file(tmp_path, capsys):
    from evaluation.cli import main as eval_main

    assert eval_main(["--policy", str(tmp_path), "--episodes", "1", "--no-progress"]) == 2
    assert "is a directory" in capsys.readouterr().err


# ------------------------------------------------------------------------------ config
def test_presets_are_the_paper_methods():
    assert preset("ppo").curriculum.guide == "none" and preset("ppo").curriculum.anneal == "none"
    assert preset("ppo-track").reward.kind == "track"
    assert preset("ppo-jsrl").curriculum.guide == "baseline" and preset("ppo-jsrl").curriculum.anneal == "none"
    assert preset("ppo-rajs").curriculum.anneal in ("success", "ramp")
    s = preset("ppo-rajs-s", guide_policy="x.pt")
    assert s.network.action_mode == "incremental" and s.smoothness.smooth_coef == 0.01 and s.network.action_k == 0.4
    p = preset("paper")
    f = p.flat()
    assert (f["learning_rate"], f["gamma"], f["gae_lambda"], f["update_epochs"], f["clip_coef"], f["target_kl"],
            f["ent_coef"], f["hidden"], f["guide_horizon_max_s"], f["success_threshold"]) == (
        3e-4, 0.995, 0.97, 30, 0.2, 0.01, 0.007, (256, 256), 18.0, 0.3)
    assert p.batch_steps == 20_000 and p.ppo.kl_mode == "adaptive_penalty"
    with pytest.raises(TrainConfigError, match="smoothness.smooth_coef"):
        preset("ppo", smooth_coef=0.1)
    with pytest.raises(TrainConfigError, match="ppo.gamma"):
        preset("ppo", gamma=1.5)


def test_the_configuration_is_in_frozen_sections_with_flat_and_dotted_names():
    import dataclasses
    from train.config import FORK_FIELDS, NETWORK_FIELDS, RUNTIME_FIELDS, SECTION_TYPES, section_of
    cfg = preset("ppo-rajs-s", guide_policy="g.pt", learning_rate=1e-4)
    assert cfg.ppo.learning_rate == 1e-4 and section_of("learning_rate") == "ppo"
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.ppo.learning_rate = 1.0
    assert cfg.replace(**{"ppo.gamma": 0.9}).ppo.gamma == 0.9 == cfg.replace(gamma=0.9).ppo.gamma
    # nested to_dict round-trips; the flat form of older run folders (reward kind named "reward") still reads
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    old = {**cfg.flat(), "reward": "terminal"}
    del old["kind"]
    assert TrainConfig.from_dict(old) == cfg
    with pytest.raises(TrainConfigError, match="ppo.gama: unknown"):
        TrainConfig.from_dict({**cfg.to_dict(), "ppo": {**cfg.to_dict()["ppo"], "gama": 1}})
    with pytest.raises(TrainConfigError, match="gama: unknown"):
        preset("ppo", gama=0.9)
    # the change classes, stated once next to the fields
    assert {"torch_threads", "checkpoint_steps", "checkpoint_minutes"} == RUNTIME_FIELDS
    assert NETWORK_FIELDS == {"hidden", "action_mode", "privileged_critic", "features"}
    assert {"learning_rate", "f2_coef", "high_wind_share", "rollout_steps"} <= FORK_FIELDS
    assert not {"num_envs", "guide", "hidden", "handover", "kind"} & FORK_FIELDS
    assert set(SECTION_TYPES) == {"ppo", "network", "curriculum", "reward", "smoothness", "runtime"}


def test_running_mean_std_matches_numpy():
    rms = RunningMeanStd.zeros(3)
    x = np.random.default_rng(0).normal(5.0, 2.0, (1000, 3))
    for part in np.array_split(x, 7):
        rms.update(part)
    np.testing.assert_allclose(rms.mean, x.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(rms.var, x.var(axis=0), rtol=1e-3)


def test_tracking_reward_penalises_leaving_the_reference():
    tr = Trainer(tiny("ppo-track"))
    obs = tr.core.observation()
    on_ref = obs.copy()
    vy_ref, _ = tr.track_ref.vy_reference(obs[:, 1])
    on_ref[:, 4] = vy_ref
    tau = np.maximum(0.5 * tr.track_ref.time_to_go(obs[:, 1]), 4.0)
    on_ref[:, 3], on_ref[:, 5] = -obs[:, 0] / tau, -obs[:, 2] / tau
    assert np.allclose(tr._tracking_penalty(on_ref), 0.0)
    off = on_ref.copy()
    off[:, 4] += 10.0
    assert (tr._tracking_penalty(off) < 0).all()


def test_guide_shaping_potential_on_hand_computed_states(monkeypatch):
    # Over the pad (x = z = 0) the guide's lateral reference is 0, so an upright vehicle on the vertical
    # profile has Φ = 0, and a lateral drift of (3, 4) m/s costs c·5/10; away from the pad, moving towards
    # it is worth more than moving away.
    c = 2.0
    tr = Trainer(tiny(guide_shaping_coef=c))
    obs = tr.core.true_observation()
    n = obs.shape[0]
    crafted = obs.copy()
    crafted[:, 0] = crafted[:, 2] = 0.0
    crafted[:, 6:12] = [90.0, 0.0, 0.0, 0.0, 0.0, 0.0]           # upright, no rates: the base is the CoM
    crafted[:, 4], _ = tr.shaping_ref.vy_reference(crafted[:, 1])
    crafted[:, 3] = crafted[:, 5] = 0.0
    monkeypatch.setattr(tr.core, "true_observation", lambda: crafted.copy())
    np.testing.assert_allclose(tr.guide_potential(), 0.0, atol=1e-12)
    crafted[:, 3], crafted[:, 5] = 3.0, 4.0
    np.testing.assert_allclose(tr.guide_potential(), -c * 0.5, rtol=1e-12)
    crafted[:, 0], crafted[:, 2] = 200.0, 0.0
    crafted[:, 3], crafted[:, 5] = -5.0, 0.0                      # towards the pad
    towards = tr.guide_potential()
    crafted[:, 3] = 5.0                                            # away
    away = tr.guide_potential()
    assert (towards > away).all() and (towards <= 0).all() and towards.shape == (n,)
    # guide_shaping_vertical = False: only the horizontal velocity counts
    crafted[:, 0] = 0.0
    crafted[:, 3], crafted[:, 4], crafted[:, 5] = 3.0, crafted[:, 4] - 20.0, 4.0
    assert (tr.guide_potential() < -c * 0.5 - 1e-9).all()
    lateral = Trainer(tiny(guide_shaping_coef=c, guide_shaping_vertical=False))
    monkeypatch.setattr(lateral.core, "true_observation", lambda: crafted.copy())
    np.testing.assert_allclose(lateral.guide_potential(), -c * 0.5, rtol=1e-12)


def test_guide_shaping_adds_gamma_phi_next_minus_phi_or_the_penalty_on_flown_steps_only(monkeypatch):
    # the guide flies the first 8 environments' flights in the training core, the policy the others' from
    # their first step; the rollout is long enough for policy flights to end
    base = Trainer(tiny(guide_fleet=False, rollout_steps=300))
    shaped = Trainer(tiny(guide_fleet=False, rollout_steps=300, guide_shaping_coef=1.0))
    for tr in (base, shaped):
        tr.guide_steps[:8], tr.guide_steps[8:] = 10**6, 0
    seen = []
    original = shaped.guide_potential
    monkeypatch.setattr(shaped, "guide_potential", lambda: seen.append(original()) or seen[-1])
    b0, _ = base.rollout()
    b1, _ = shaped.rollout()
    np.testing.assert_array_equal(b0["action"], b1["action"])      # the shaping changes rewards only
    phi, phi_next = np.array(seen[0::2]), np.array(seen[1::2])
    terminated = b1["done"].astype(bool) & (b1["boot"] == 0)
    gamma = shaped.cfg.ppo.gamma
    expect = np.where(b1["valid"].astype(bool), gamma * np.where(terminated, 0.0, phi_next) - phi, 0.0)
    np.testing.assert_allclose(b1["reward"] - b0["reward"], expect, rtol=1e-12, atol=1e-12)
    assert np.abs(expect).max() > 0 and (~b1["valid"].astype(bool)).any() and terminated[:, 8:].any()
    with pytest.raises(TrainConfigError, match="guide_shaping_coef"):
        tiny(guide_shaping_coef=-1.0)
    with pytest.raises(TrainConfigError, match="guide_shaping_kind"):
        tiny(guide_shaping_kind="dense")
    with pytest.raises(TrainConfigError, match="guide_shaping_vertical: must be true or false"):
        tiny(guide_shaping_vertical="no")
    # "penalty": Φ(s')·dt on each flown step instead
    penal = Trainer(tiny(guide_fleet=False, rollout_steps=300, guide_shaping_coef=1.0, guide_shaping_kind="penalty"))
    penal.guide_steps[:8], penal.guide_steps[8:] = 10**6, 0
    seen.clear()
    original = penal.guide_potential
    monkeypatch.setattr(penal, "guide_potential", lambda: seen.append(original()) or seen[-1])
    b2, _ = penal.rollout()
    np.testing.assert_array_equal(b0["action"], b2["action"])
    dt = penal.plant.timing.control_period_s
    expect = np.where(b2["valid"].astype(bool), np.array(seen) * dt, 0.0)
    np.testing.assert_allclose(b2["reward"] - b0["reward"], expect, rtol=1e-12, atol=1e-12)
    assert expect.min() < 0 and expect.max() <= 0
    # "descent": Φ(s')·Δh/100 m, Δh the step's loss of (noise-free) altitude
    desc = Trainer(tiny(guide_fleet=False, rollout_steps=300, guide_shaping_coef=1.0, guide_shaping_kind="descent"))
    desc.guide_steps[:8], desc.guide_steps[8:] = 10**6, 0
    seen.clear()
    heights = []
    original, true_obs = desc.guide_potential, desc.core.true_observation
    monkeypatch.setattr(desc, "guide_potential", lambda *a: seen.append(original(*a)) or seen[-1])
    monkeypatch.setattr(desc.core, "true_observation", lambda: heights.append(true_obs()[:, 1]) or true_obs())
    b3, _ = desc.rollout()
    np.testing.assert_array_equal(b0["action"], b3["action"])
    # per step: the height before the step, then the height after it
    before, after = np.array(heights[0::2]), np.array(heights[1::2])
    expect = np.where(b3["valid"].astype(bool), np.array(seen) * np.maximum(before - after, 0.0) / 100.0, 0.0)
    np.testing.assert_allclose(b3["reward"] - b0["reward"], expect, rtol=1e-12, atol=1e-12)
    assert expect.min() < 0


def test_resume_accepts_only_runtime_overrides(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--preset", "ppo", "--steps", "64", "--out", str(out), "--no-progress",
            "--set", "num_envs=8", "--set", "rollout_steps=4", "--set", "hidden=[8,8]"]
    assert train_main(args) == 0
    assert train_main(["--resume", str(out), "--set", "learning_rate=0.1", "--no-progress"]) == 2
    assert "learning_rate" in capsys.readouterr().err
    assert train_main(["--resume", str(out), "--steps", "96", "--set", "torch_threads=1", "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["steps"] == 96


def test_cascading_jump_start_smoke_with_a_policy_guide(tmp_path):
    # ppo-rajs-s: a policy file guides (here a tiny ppo-rajs policy trained for one iteration, so the
    # handover is by time: it rarely lives to a small time to go), the new
    # policy is incremental with the smoothness loss; the run trains and writes an incremental policy.
    first = Trainer(tiny("ppo-rajs"))
    first.iterate()
    guide = tmp_path / "guide.pt"
    pf.save(first.policy(), guide)
    out = tmp_path / "s"
    rc = train_main(["--preset", "ppo-rajs-s", "--guide", str(guide), "--steps", "600", "--out", str(out),
                     "--no-progress", "--set", 'handover="time"', *set_args(TINY)])
    assert rc == 0
    pol = pf.load(out / "policy.pt")
    assert pol.spec.action_mode.incremental and pol.spec.obs_dim == 17
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert float(rows[-1]["losses/smoothness"]) > 0
    back = ckpt.load(out / "checkpoint.pt")
    assert back.fleet is not None and back.fleet.guide is not None


def test_consecutive_pairs_by_hand():
    # env 0: the guide flies steps 0-1, the policy 2-4, the episode ends at 3 (a new one starts at 4)
    # env 1: the policy flies every step, no end: every step but the rollout's first has a pair
    valid = np.array([[0, 1], [0, 1], [1, 1], [1, 1], [1, 1]], dtype=float)
    done = np.array([[0, 0], [0, 0], [0, 0], [1, 0], [0, 0]], dtype=float)
    pair = consecutive_pairs(valid, done)
    assert pair[:, 0].tolist() == [False, False, False, True, False]
    assert pair[:, 1].tolist() == [False, True, True, True, True]


def test_temporal_smoothness_is_f2_over_k_of_the_commands_it_produces():
    # a' = a + k·μ without saturation: F2 = mean_i |a_t − 2a_{t−1} + a_{t−2}| = k·mean_i |μ_t − μ_{t−1}|
    rng = np.random.default_rng(3)
    k, mu = 0.4, rng.uniform(-0.2, 0.2, size=(50, ACTION_DIM))
    a = np.cumsum(k * mu, axis=0)
    f2 = np.abs(a[2:] - 2 * a[1:-1] + a[:-2]).mean()
    m = torch.as_tensor(mu)
    assert float(temporal_smoothness(m[2:], m[1:-1])) * k == pytest.approx(f2, rel=1e-12)
    # the clamp: means beyond ±1 act as ±1, like the applied increment
    assert float(temporal_smoothness(torch.tensor([[3.0] * 4]), torch.tensor([[1.0] * 4]))) == 0.0
    # a 0/1 weight removes pairs from the sum but not from the count: the kept pair keeps its weight
    pair_b = torch.tensor([[0.5] * 4, [0.0] * 4])
    pair_a = torch.tensor([[0.1] * 4, [0.2] * 4])
    full = temporal_smoothness(pair_b, pair_a)
    assert float(temporal_smoothness(pair_b, pair_a, torch.tensor([1.0, 1.0]))) == pytest.approx(float(full))
    assert float(temporal_smoothness(pair_b, pair_a, torch.tensor([1.0, 0.0]))) == pytest.approx(0.4 / 2)


def _pairs(tr, buf):
    pair = torch.as_tensor(consecutive_pairs(buf["valid"], buf["done"]))
    x = torch.as_tensor(buf["x"])
    return x[:-1][pair[1:]], x[1:][pair[1:]]


def test_f2_coef_lowers_the_f2_term_of_the_same_batch():
    # two trainers of one seed see the same rollout; the update with λ > 0 leaves the F2 term of the
    # batch's consecutive steps smaller than the one without, and logs it
    def after_update(f2_coef):
        tr = Trainer(tiny("ppo-rajs-s", guide="baseline", guide_policy="", f2_coef=f2_coef, smooth_coef=0.0,
                          learning_rate=3e-3, update_epochs=4))
        buf, _ = tr.rollout()
        stats = tr.update(buf)
        with torch.no_grad():
            return float(tr.f2_term(*_pairs(tr, buf))), stats
    plain, s0 = after_update(0.0)
    smooth, s1 = after_update(50.0)
    assert smooth < 0.5 * plain
    assert s0["losses/temporal_smoothness"] == 0.0 and s1["losses/temporal_smoothness"] > 0
    with pytest.raises(TrainConfigError, match="f2_coef"):
        tiny("ppo", f2_coef=1.0)


def _f2_gated_update(**kw):
    """One rollout and update of a tiny ppo-rajs-s run with the given F2 settings: (parameters after it, the
    update's stats, the offset and altitude of the policy's steps). Checks the gates' inputs on the way: the
    rollout records y (m, > 0 on every policy step) and hypot(x, z), the metres from the pad."""
    tr = Trainer(tiny("ppo-rajs-s", guide="baseline", guide_policy="", smooth_coef=0.0, **kw))
    obs0 = tr.core.observation()
    buf, _ = tr.rollout()
    flown = buf["valid"].astype(bool)
    assert buf["altitude_m"][flown].min() > 0
    assert np.array_equal(buf["offset_m"][0], np.hypot(obs0[:, 0], obs0[:, 2]))
    stats = tr.update(buf)
    return (torch.cat([p.detach().flatten() for p in tr.agent.parameters()]), stats,
            buf["offset_m"][flown], buf["altitude_m"][flown])


def test_f2_min_altitude_m_limits_the_f2_loss_to_steps_flown_above_it():
    # the same rollout updated three ways: with the gate above every altitude the F2 loss has no pair and
    # the update equals the one without it, bit for bit; with the gate at 0 m it acts and the update differs
    off, _, _, _ = _f2_gated_update(f2_coef=0.0)
    gated, s_gated, _, _ = _f2_gated_update(f2_coef=5.0, f2_min_altitude_m=1e6)
    on, s_on, _, _ = _f2_gated_update(f2_coef=5.0, f2_min_altitude_m=0.0)
    assert torch.equal(gated, off) and s_gated["losses/temporal_smoothness"] == 0.0
    assert not torch.equal(on, off) and s_on["losses/temporal_smoothness"] > 0
    with pytest.raises(TrainConfigError, match="f2_min_altitude_m"):
        tiny("ppo-rajs-s", guide="baseline", guide_policy="", f2_min_altitude_m=-1.0)


def test_f2_max_offset_m_limits_the_f2_loss_to_steps_flown_near_the_pad():
    # a gate closer than any step leaves no pair (the update equals the one without the loss, bit for bit);
    # a gate beyond every step keeps every pair (it equals the ungated loss's update, bit for bit); a gate
    # between acts on part of the pairs and differs from both; with f2_min_altitude_m both gates must hold
    no_loss, _, dist_m, alt_m = _f2_gated_update(f2_coef=0.0)
    none, s_none, _, _ = _f2_gated_update(f2_coef=5.0, f2_max_offset_m=1e-3)
    every, _, _, _ = _f2_gated_update(f2_coef=5.0, f2_max_offset_m=1e6)
    ungated, _, _, _ = _f2_gated_update(f2_coef=5.0)
    mid_d, mid_a = float(np.median(dist_m)), float(np.median(alt_m))
    part, s_part, _, _ = _f2_gated_update(f2_coef=5.0, f2_max_offset_m=mid_d)
    assert torch.equal(none, no_loss) and s_none["losses/temporal_smoothness"] == 0.0
    assert torch.equal(every, ungated) and not torch.equal(every, no_loss)
    assert not torch.equal(part, no_loss) and not torch.equal(part, ungated) and s_part["losses/temporal_smoothness"] > 0
    both, _, _, _ = _f2_gated_update(f2_coef=5.0, f2_max_offset_m=mid_d, f2_min_altitude_m=mid_a)
    alt_only, _, _, _ = _f2_gated_update(f2_coef=5.0, f2_min_altitude_m=mid_a)
    assert not torch.equal(both, part) and not torch.equal(both, alt_only) and not torch.equal(both, no_loss)
    disjoint, _, _, _ = _f2_gated_update(f2_coef=5.0, f2_max_offset_m=1e-3, f2_min_altitude_m=mid_a)
    assert torch.equal(disjoint, no_loss)
    with pytest.raises(TrainConfigError, match="f2_max_offset_m"):
        tiny("ppo-rajs-s", guide="baseline", guide_policy="", f2_max_offset_m=-1.0)


def test_deterministic_successor_rebuilds_the_input_the_mean_policy_sees():
    # with no exploration noise the rollout IS the mean policy's flight: the rebuilt next input equals the
    # batch's (up to float32), and with noise it differs only in the applied-command columns
    tr = Trainer(tiny("ppo-rajs-s", guide="baseline", guide_policy="", f2_coef=1.0))
    tr.iterate()                                   # a non-trivial normalizer and policy
    with torch.no_grad():
        tr.agent.actor_logstd.fill_(-30.0)
    buf, _ = tr.rollout()
    xp, x = _pairs(tr, buf)
    assert len(x) > 20
    with torch.no_grad():
        xh = tr.deterministic_successor(xp, x, tr.agent.actor_mean(xp))
    assert torch.allclose(xh, x, atol=1e-4)
    with torch.no_grad():
        tr.agent.actor_logstd.fill_(math.log(0.3))
    buf, _ = tr.rollout()
    xp, x = _pairs(tr, buf)
    with torch.no_grad():
        xh = tr.deterministic_successor(xp, x, tr.agent.actor_mean(xp))
    assert torch.equal(xh[:, :-ACTION_DIM], x[:, :-ACTION_DIM])
    assert (xh[:, -ACTION_DIM:] - x[:, -ACTION_DIM:]).abs().max() > 1e-2


def test_a_fork_of_an_older_run_keeps_its_rows_under_the_new_metrics_header(tmp_path):
    from train.cli import METRIC_KEYS, _truncate_metrics
    old_keys = [k for k in METRIC_KEYS if k != "losses/temporal_smoothness"]
    f = tmp_path / "metrics.csv"
    f.write_text(",".join(old_keys) + "\n" + "\n".join(",".join(str(i if k == "iteration" else i * 10 if k ==
                                                     "global_step" else 0.5) for k in old_keys) for i in (1, 2, 3)) + "\n")
    _truncate_metrics(f, 2)
    rows = list(csv.DictReader(open(f)))
    assert list(rows[0]) == list(METRIC_KEYS) and [r["global_step"] for r in rows] == ["10", "20"]
    assert rows[0]["losses/temporal_smoothness"] == "" and rows[1]["charts/f2"] == "0.5"


def test_plot_draws_learning_curves_from_run_folders(tmp_path):
    from train.plot import main as plot_main

    out = tmp_path / "run"
    assert train_main(["--preset", "ppo", "--steps", "64", "--out", str(out), "--no-progress",
                       "--set", "num_envs=8", "--set", "rollout_steps=4", "--set", "hidden=[8,8]"]) == 0
    png = tmp_path / "curve.png"
    assert plot_main([str(out), "--f2", "--max-steps", "1e9", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot_main([str(tmp_path / "missing"), "-o", str(png)]) == 2


def test_seed_band_averages_seeds_on_their_common_steps(tmp_path):
    from train.plot import main as plot_main, seed_band

    # y = x and y = x + 2 sampled on different grids: mean x + 1, band [x, x + 2], over x in [1, 9]
    a = ([0.0, 2.0, 4.0, 6.0, 8.0, 10.0], [0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    b = ([1.0, 3.0, 9.0], [3.0, 5.0, 11.0])
    x, mean, lo, hi = seed_band([a, (b[0], b[1])], points=9)
    assert x[0] == 1.0 and x[-1] == 9.0
    np.testing.assert_allclose(mean, x + 1.0)
    np.testing.assert_allclose(lo, x)
    np.testing.assert_allclose(hi, x + 2.0)
    # undefined (NaN) rows are dropped; seeds with no common range are refused
    x, mean, _, _ = seed_band([([0.0, 1.0, 2.0], [float("nan"), 1.0, 2.0]), ([0.0, 2.0], [0.0, 2.0])], points=3)
    assert x[0] == 1.0 and np.isfinite(mean).all()
    with pytest.raises(ValueError, match="common range"):
        seed_band([([0.0, 1.0], [0.0, 1.0]), ([2.0, 3.0], [0.0, 1.0])])
    # through the command: two runs under one label draw as seeds
    runs = []
    for seed in (0, 1):
        out = tmp_path / f"s{seed}"
        assert train_main(["--preset", "ppo", "--seed", str(seed), "--steps", "64", "--out", str(out), "--no-progress",
                           "--set", "num_envs=8", "--set", "rollout_steps=2", "--set", "hidden=[8,8]"]) == 0
        rows = (out / "metrics.csv").read_text().splitlines()
        # a tiny run has no moving success rate yet (fewer than 100 episodes): give it one to draw
        head = rows[0].split(",")
        col = head.index("charts/success_rate")
        body = []
        for i, r in enumerate(rows[1:]):
            f = r.split(",")
            f[col] = str(0.1 * i + seed)
            body.append(",".join(f))
        (out / "metrics.csv").write_text("\n".join([rows[0], *body]) + "\n")
        runs.append(str(out))
    png = tmp_path / "seeds.png"
    assert plot_main([*runs, "--label", "ppo", "--label", "ppo", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_landing_shaping_adds_the_bonus_and_the_constraint_sum_on_landings_only():
    from sim.terminal import Reason
    tr = Trainer(tiny("ppo-rajs", success_bonus=2.0, constraint_reward=0.5))
    core = tr.core
    idx = np.array([0, 1, 2])
    target = np.zeros(13)
    target[4], target[6] = -0.5, 90.0                     # every constrained state on target
    tilted = target.copy()
    tilted[6] = 90.0 + 2 * 3.0                            # pitch off by two tolerances: landed, no success
    core.terminal_obs[idx] = np.stack([target, tilted, target])
    core.reason[idx] = [Reason.LANDED, Reason.LANDED, Reason.FUEL_EXHAUSTION]
    core.done[idx] = True
    extra = tr._landing_shaping(idx)
    b, p = tr.plant.reward.b, tr.plant.reward.p
    # the on-target landing: vy's normalized error is 0 at its centre, so Σ log(1 + p·e) = 0
    assert extra[0] == pytest.approx(2.0 + 0.5 * b)
    assert extra[1] == pytest.approx(0.5 * (b - math.log1p(p * 2.0)))
    assert extra[2] == 0.0 and (extra[3:] == 0.0).all()
    assert (Trainer(tiny("ppo-rajs"))._landing_shaping(idx) == 0.0).all()      # the paper's reward: no terms


def _end_episodes(tr, idx, terminal_obs, reasons):
    """Mark the episodes idx of tr's plant as ended in these terminal states and reasons."""
    tr.core.terminal_obs[idx] = np.stack(terminal_obs)
    tr.core.reason[idx] = reasons
    tr.core.done[idx] = True


def test_propellant_bonus_pays_per_tonne_left_on_successful_landings_only():
    from sim.terminal import Reason
    tr = Trainer(tiny("ppo-rajs", propellant_bonus_per_t=0.8, success_bonus=0.0, constraint_reward=0.0))
    core = tr.core
    idx = np.array([0, 1, 2, 3])
    target = np.zeros(13)
    target[4], target[6] = -0.5, 90.0                     # every constrained state on target
    tilted = target.copy()
    tilted[6] = 90.0 + 2 * 3.0                            # landed, pitch off by two tolerances: no success
    _end_episodes(tr, idx, [target, tilted, target, target],
                  [Reason.LANDED, Reason.LANDED, Reason.FUEL_EXHAUSTION, Reason.LANDED])
    dry = tr.plant.vehicle.dry_mass_kg
    core.terminal_mass_kg[idx] = [dry + 1500.0, dry + 1500.0, dry, dry + 250.0]
    extra = tr._landing_shaping(idx)
    assert extra[0] == pytest.approx(0.8 * 1.5) and extra[3] == pytest.approx(0.8 * 0.25)
    assert extra[1] == 0.0 and extra[2] == 0.0 and (extra[4:] == 0.0).all()
    with pytest.raises(TrainConfigError, match="propellant_bonus_per_t"):
        tiny("ppo-rajs", propellant_bonus_per_t=-1.0)


def test_success_margin_pays_the_bonus_only_inside_the_narrowed_tolerances():
    from sim.terminal import Reason
    tr = Trainer(tiny("ppo-rajs", success_bonus=2.0, constraint_reward=0.0, success_margin=0.5))
    core = tr.core
    idx = np.array([0, 1, 2, 3])
    target = np.zeros(13)
    target[4], target[6] = -0.5, 90.0                     # every constrained state on target
    edge = target.copy()
    edge[0] = 0.8 * tr.plant.terminal.x_m                 # x at 0.8 tolerances: a success, but outside the margin
    inside = target.copy()
    inside[0] = 0.4 * tr.plant.terminal.x_m               # x at 0.4 tolerances: inside the margin
    ends = ([target, edge, inside, target], [Reason.LANDED, Reason.LANDED, Reason.LANDED, Reason.FUEL_EXHAUSTION])
    _end_episodes(tr, idx, *ends)
    assert core.episode_results(idx)["success"][:3].all()
    extra = tr._landing_shaping(idx)
    assert extra[0] == pytest.approx(2.0) and extra[2] == pytest.approx(2.0)
    assert extra[1] == 0.0 and extra[3] == 0.0
    full = Trainer(tiny("ppo-rajs", success_bonus=2.0, constraint_reward=0.0))   # margin 1: every success paid
    _end_episodes(full, idx, *ends)
    assert full._landing_shaping(idx)[:3] == pytest.approx([2.0, 2.0, 2.0])
    for bad in (0.0, 1.5):
        with pytest.raises(TrainConfigError, match="success_margin"):
            tiny("ppo-rajs", success_margin=bad)


def test_fork_starts_a_new_run_from_a_checkpoint_with_changed_update_fields(tmp_path, capsys):
    src, dst = tmp_path / "src", tmp_path / "dst"
    args = ["--preset", "ppo", "--steps", "64", "--out", str(src), "--no-progress",
            "--set", "num_envs=8", "--set", "rollout_steps=4", "--set", "hidden=[8,8]"]
    assert train_main(args) == 0
    before = (src / "checkpoint.pt").read_bytes()
    # what shapes the state cannot change in a fork; a missing --out, or the source as --out, is refused
    assert train_main(["--fork", str(src), "--out", str(dst), "--set", "num_envs=16", "--no-progress"]) == 2
    assert "num_envs" in capsys.readouterr().err
    assert train_main(["--fork", str(src), "--no-progress"]) == 2
    assert train_main(["--fork", str(src), "--out", str(src), "--no-progress"]) == 2
    assert not dst.exists()
    assert train_main(["--fork", str(src), "--out", str(dst), "--steps", "128", "--no-progress",
                       "--set", "learning_rate=1e-4", "--set", "success_bonus=2.0"]) == 0
    assert (src / "checkpoint.pt").read_bytes() == before          # the source run is left as it was
    cfg = json.loads((dst / "config.json").read_text())
    assert cfg["train_config"]["ppo"]["learning_rate"] == 1e-4 and cfg["train_config"]["reward"]["success_bonus"] == 2.0
    assert cfg["forked_from"]["global_step"] == 64 and cfg["forked_from"]["changes"]["learning_rate"] == 1e-4
    rows = list(csv.DictReader(open(dst / "metrics.csv")))
    src_rows = list(csv.DictReader(open(src / "metrics.csv")))
    assert rows[:len(src_rows)] == src_rows and int(rows[-1]["global_step"]) >= 128
    assert float(rows[-1]["charts/learning_rate"]) == 1e-4         # Adam's stored lr was replaced
    back = ckpt.load(dst / "checkpoint.pt")
    assert back.cfg.ppo.learning_rate == 1e-4 and back.global_step == int(rows[-1]["global_step"])
    # a resumed fork keeps its record of the source
    assert train_main(["--resume", str(dst), "--steps", "160", "--no-progress"]) == 0
    forked = json.loads((dst / "config.json").read_text())["forked_from"]
    assert forked["run"] == "../src"            # relative to the run folder, never absolute
    assert forked["checkpoint_sha256"] and len(forked["checkpoint_sha256"]) == 64


def test_start_std_sets_the_exploration_std_once_when_a_fork_begins(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    assert train_main(["--preset", "ppo", "--steps", "64", "--out", str(src), "--no-progress", "--set", "num_envs=8",
                       "--set", "rollout_steps=4", "--set", "hidden=[8,8]", "--set", "init_std=0.3"]) == 0
    # every update from the first: the fork's first iteration is flown with the new std
    assert train_main(["--fork", str(src), "--out", str(dst), "--steps", "96", "--no-progress",
                       "--set", "start_std=0.05", "--set", "learning_rate=1e-9"]) == 0
    rows = list(csv.DictReader(open(dst / "metrics.csv")))
    src_rows = list(csv.DictReader(open(src / "metrics.csv")))
    assert float(src_rows[-1]["charts/action_std"]) == pytest.approx(0.3, rel=1e-3)
    assert float(rows[len(src_rows)]["charts/action_std"]) == pytest.approx(0.05, rel=1e-3)
    # a resume keeps the std the run has reached, never start_std again: put 0.2 into the fork's checkpoint
    blob = torch.load(dst / "checkpoint.pt", weights_only=False)
    blob["agent"]["actor_logstd"] = torch.full_like(blob["agent"]["actor_logstd"], math.log(0.2))
    torch.save(blob, dst / "checkpoint.pt")
    n = len(list(csv.DictReader(open(dst / "metrics.csv"))))
    assert train_main(["--resume", str(dst), "--steps", "160", "--no-progress"]) == 0
    rows = list(csv.DictReader(open(dst / "metrics.csv")))
    assert len(rows) > n and float(rows[n]["charts/action_std"]) == pytest.approx(0.2, rel=1e-3)
    assert ckpt.load(dst / "checkpoint.pt").cfg.ppo.start_std == 0.05
    with pytest.raises(TrainConfigError, match="start_std"):
        tiny("ppo-rajs", start_std=-0.1)


def test_full_flight_share_grows_as_beta_falls_below_full_flight_beta():
    from train.ppo import sample_handover_tau
    cfg = preset("ppo-rajs", full_flight_beta=0.2)
    rng = np.random.default_rng(0)
    for beta, share in ((0.5, 0.0), (0.2, 0.0), (0.1, 0.5), (0.02, 0.9), (0.0, 1.0)):
        tau = sample_handover_tau(rng, 20000, beta, cfg)
        whole = np.isinf(tau)
        assert abs(whole.mean() - share) < 0.02, (beta, whole.mean())
        assert (tau[~whole] >= 0).all() and (tau[~whole] <= 2.0 + 28.0 * (1 - beta)).all()
    off = sample_handover_tau(np.random.default_rng(0), 1000, 0.01, preset("ppo-rajs"))
    assert not np.isinf(off).any()                      # 0 (the default): no whole flights before β = 0
    with pytest.raises(TrainConfigError, match="full_flight_beta"):
        preset("ppo-rajs", full_flight_beta=1.5)


def test_full_flight_share_flies_a_fixed_share_whole_at_every_beta():
    from train.ppo import sample_handover_tau
    cfg = preset("ppo-rajs", full_flight_share=0.3, handover_min_s=10.0)
    for beta in (1.0, 0.6):
        tau = sample_handover_tau(np.random.default_rng(1), 20000, beta, cfg)
        whole = np.isinf(tau)
        assert abs(whole.mean() - 0.3) < 0.02, (beta, whole.mean())
        assert (tau[~whole] <= 10.0 + 20.0 * (1 - beta)).all()
    # off (the default) draws nothing more: an old run's handovers are unchanged
    a = sample_handover_tau(np.random.default_rng(2), 100, 0.5, preset("ppo-rajs"))
    b = sample_handover_tau(np.random.default_rng(2), 100, 0.5, preset("ppo-rajs", full_flight_share=0.0))
    assert np.array_equal(a, b) and not np.isinf(a).any()
    with pytest.raises(TrainConfigError, match="full_flight_share"):
        preset("ppo-rajs", full_flight_share=1.0)
    with pytest.raises(TrainConfigError, match="full_flight_share"):
        preset("ppo-rajs", full_flight_share=0.2, handover="time")


def test_high_wind_share_redraws_the_training_wind_and_only_that():
    speed = lambda core: np.hypot(core.wind_mps[:, 0], core.wind_mps[:, 1])
    tr = Trainer(tiny("ppo-rajs", high_wind_share=1.0, high_wind_min_mps=12.0))
    plain = Trainer(tiny("ppo-rajs"))
    for t in (tr, plain):                       # the training core's episodes and the guide fleet's
        for _ in range(3):
            t.iterate()
    for core in (tr.core, tr.fleet.core):
        assert (speed(core) >= 12.0).all() and (speed(core) <= 15.0).all()
    assert (speed(plain.core) < 12.0).any() and (speed(plain.fleet.core) < 12.0).any()
    # the heading is the plant's own draw
    h = lambda core: np.arctan2(core.wind_mps[:, 1], core.wind_mps[:, 0])
    fresh = Trainer(tiny("ppo-rajs", high_wind_share=1.0, high_wind_min_mps=12.0))
    base = Trainer(tiny("ppo-rajs"))
    assert np.allclose(h(fresh.fleet.core), h(base.fleet.core))
    # share 0 (the default) draws nothing: a run without it is the run it was
    a = Trainer(tiny("ppo-rajs", high_wind_share=0.0))
    b = Trainer(tiny("ppo-rajs"))
    assert np.array_equal(a.iterate()["losses/policy_loss"], b.iterate()["losses/policy_loss"])
    assert np.array_equal(a.core.wind_mps, b.core.wind_mps)
    # a half share re-draws about half of them
    half = Trainer(tiny("ppo-rajs", fleet_envs=4000, high_wind_share=0.5, high_wind_min_mps=14.0))
    assert abs((speed(half.fleet.core) >= 14.0).mean() - (0.5 + 0.5 / 15)) < 0.03
    for bad_share in (-0.1, 1.5):
        with pytest.raises(TrainConfigError, match="high_wind_share"):
            preset("ppo-rajs", high_wind_share=bad_share)
    with pytest.raises(TrainConfigError, match="high_wind_min_mps"):
        preset("ppo-rajs", high_wind_min_mps=-1.0)


def test_far_start_share_redraws_the_initial_offset_outside_the_radius_and_only_that():
    from train.curriculum import redraw_start
    radius = lambda core: np.hypot(core.observation()[:, 0], core.observation()[:, 2])
    tr = Trainer(tiny("ppo-rajs", fleet_envs=400, far_start_share=1.0, far_start_min_m=500.0))
    base = Trainer(tiny("ppo-rajs", fleet_envs=400))
    for t in (tr, base):                                       # fresh guide-fleet flights, not yet flown
        t.fleet.start(np.arange(400), 1.0)
    core, ref = tr.fleet.core, base.fleet.core
    assert (radius(core) >= 500.0).all() and (radius(ref) < 500.0).mean() > 0.5
    box = core.config.initial
    obs = core.observation()
    assert (np.abs(obs[:, 0] - box.x_m[0]) <= box.x_m[1] + 1e-9).all()
    assert (np.abs(obs[:, 2] - box.z_m[0]) <= box.z_m[1] + 1e-9).all()
    # everything but the horizontal offset is the plant's own draw
    keep = [1, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    assert np.allclose(obs[:, keep], ref.observation()[:, keep], rtol=0, atol=1e-9)
    assert np.array_equal(core.wind_mps, ref.wind_mps) and np.array_equal(core.Y[13], ref.Y[13])
    # without a guide fleet: the PPO core's own fresh flights
    solo = Trainer(tiny("ppo", far_start_share=1.0, far_start_min_m=500.0))
    assert (radius(solo.core) >= 500.0).all()
    # share 0 (the default) draws nothing: a run without it is the run it was
    a = Trainer(tiny("ppo-rajs", far_start_share=0.0))
    b = Trainer(tiny("ppo-rajs"))
    assert np.array_equal(a.iterate()["losses/policy_loss"], b.iterate()["losses/policy_loss"])
    # a half share re-draws about half; the same seed, the same draws
    half, plain, again = (Trainer(tiny("ppo-rajs", fleet_envs=4000, **kw)) for kw in (
        {"far_start_share": 0.5, "far_start_min_m": 600.0}, {}, {"far_start_share": 0.5, "far_start_min_m": 600.0}))
    for t in (half, plain, again):
        t.fleet.start(np.arange(4000), 1.0)
    far = lambda c: (radius(c) >= 600.0).mean()
    assert abs(far(half.fleet.core) - (0.5 + 0.5 * far(plain.fleet.core))) < 0.03
    assert np.array_equal(again.fleet.core.Y, half.fleet.core.Y)
    assert core.config.initial.farthest_offset_m() == pytest.approx(np.hypot(550.0, 500.0))
    # share 0 consumes no random numbers and moves nothing
    zero = Trainer(tiny("ppo-rajs", fleet_envs=64, far_start_share=0.5, far_start_min_m=500.0))
    cfg0 = tiny("ppo-rajs", fleet_envs=64, far_start_share=0.0, far_start_min_m=500.0)
    zero.fleet.start(np.arange(64), 1.0)                           # fresh flights, not yet flown
    c = zero.fleet.core
    y0, rng = c.Y.copy(), np.random.default_rng(5)
    state = rng.bit_generator.state
    redraw_start(c, np.arange(64), cfg0, c.config, rng)
    assert rng.bit_generator.state == state and np.array_equal(c.Y, y0)
    redraw_start(c, np.arange(64), zero.cfg, c.config, rng)         # the same call with a share moves some
    assert rng.bit_generator.state != state and not np.array_equal(c.Y, y0)
    for kw, needle in (({"far_start_share": 1.5}, "far_start_share"),
                       ({"far_start_share": 0.5, "far_start_min_m": 800.0}, "far_start_min_m"),
                       ({"far_start_min_m": -1.0}, "far_start_min_m")):
        with pytest.raises(TrainConfigError, match=needle):
            preset("ppo-rajs", **kw)


def test_moving_a_start_sideways_moves_its_whole_flight_sideways():
    """RocketCore.set_horizontal_offset: the base is where it was put, and under a fixed command (windless:
    the plant is the same everywhere horizontally) the flight is the original's, translated."""
    from sim.config import PlantConfig
    from sim.core import RocketCore
    cfg = PlantConfig().replace(wind={"enabled": False})
    a, b = RocketCore(cfg, 5), RocketCore(cfg, 5)
    a.reset(4), b.reset(4)
    x0, z0 = a.observation()[:, 0].copy(), a.observation()[:, 2].copy()
    to_x, to_z = np.linspace(-400, 500, 5), np.linspace(450, -300, 5)
    b.set_horizontal_offset(np.arange(5), to_x, to_z)
    assert np.allclose(b.observation()[:, 0], to_x, atol=1e-9) and np.allclose(b.observation()[:, 2], to_z, atol=1e-9)
    cmd = np.tile([0.5, 0.2, -0.3, 0.1], (5, 1))
    for _ in range(20):
        a.step(cmd), b.step(cmd)
    oa, ob = a.observation(), b.observation()
    assert np.allclose(ob[:, 0] - oa[:, 0], to_x - x0, atol=1e-6) and np.allclose(ob[:, 2] - oa[:, 2], to_z - z0, atol=1e-6)
    assert np.allclose(np.delete(ob, [0, 2], axis=1), np.delete(oa, [0, 2], axis=1), atol=1e-6)


def test_every_checkpoint_keeps_its_policy(tmp_path):
    out = tmp_path / "run"
    assert train_main(["--preset", "ppo", "--steps", "64", "--out", str(out), "--no-progress",
                       "--set", "num_envs=8", "--set", "rollout_steps=4", "--set", "hidden=[8,8]"]) == 0
    kept = sorted((out / "policies").glob("policy-*.pt"))
    assert [p.name for p in kept] == ["policy-000000000064.pt"]
    assert kept[0].read_bytes() == (out / "policy.pt").read_bytes()
    pf.load(kept[0])


def test_init_starts_a_new_runs_networks_from_another_runs_checkpoint(tmp_path, capsys):
    # the cascading jump start's learner: a ppo-rajs-s run whose actor, critic and normalizer begin as the
    # guide run's, with its own fresh optimizer, β and counters
    src, dst = tmp_path / "src", tmp_path / "dst"
    sets = set_args({**TINY, "fleet_envs": 8})
    assert train_main(["--preset", "ppo-rajs", "--steps", "300", "--out", str(src), "--no-progress", *sets]) == 0
    source = ckpt.load(src / "checkpoint.pt")
    guide = src / "policy.pt"
    common = ["--preset", "ppo-rajs-s", "--guide", str(guide), "--out", str(dst), "--no-progress",
              "--set", 'handover="time"', *sets]
    # networks of another shape are refused naming the file and the field, before the run folder exists
    assert train_main([*common, "--steps", "64", "--init", str(src), "--set", "hidden=[8,8]"]) == 2
    err = capsys.readouterr().err
    assert "checkpoint.pt" in err and "hidden" in err and not dst.exists()
    assert train_main([*common, "--steps", "64", "--init", str(tmp_path / "nowhere")]) == 2
    assert "--init" in capsys.readouterr().err and not dst.exists()
    # what is copied: every network tensor and the normalizer; the run itself starts at step 0
    tr = Trainer(tiny("ppo-rajs-s", guide_policy=str(guide), handover="time"))
    info = ckpt.warm_start(tr, src / "checkpoint.pt")
    assert info["global_step"] == source.global_step and tr.global_step == 0 and tr.beta == 1.0
    for k, v in source.agent.state_dict().items():
        assert torch.equal(tr.agent.state_dict()[k], v), k
    moments = source.optimizer.state_dict()["state"]
    assert moments and all(torch.equal(tr.optimizer.state_dict()["state"][i]["exp_avg_sq"], m["exp_avg_sq"])
                           for i, m in moments.items())
    assert tr.optimizer.param_groups[0]["lr"] == tr.cfg.ppo.learning_rate
    assert np.array_equal(tr.obs_rms.mean, source.obs_rms.mean) and tr.obs_rms.count == source.obs_rms.count
    # through the CLI: the record in config.json, kept on resume
    assert train_main([*common, "--steps", "64", "--init", str(src)]) == 0
    cfg = json.loads((dst / "config.json").read_text())
    assert cfg["initialized_from"]["global_step"] == source.global_step
    assert train_main(["--resume", str(dst), "--steps", "128", "--no-progress"]) == 0
    assert json.loads((dst / "config.json").read_text())["initialized_from"]["preset"] == "ppo-rajs"
    # the learning curve of the cascade counts the source's steps first
    from train.plot import step_offset
    assert step_offset(dst) == source.global_step and step_offset(src) == 0
    # a fork of the warm-started run keeps the record (its rows continue dst's)
    fork = tmp_path / "fork"
    assert train_main(["--fork", str(dst), "--out", str(fork), "--steps", "160", "--no-progress"]) == 0
    assert step_offset(fork) == source.global_step
    # a cascade one level further (--init from the warm-started run) counts both sources' steps
    third = tmp_path / "third"
    assert train_main(["--preset", "ppo-rajs-s", "--guide", str(dst / "policy.pt"), "--out", str(third),
                       "--no-progress", "--set", 'handover="time"', *sets, "--steps", "64", "--init", str(dst)]) == 0
    dst_steps = ckpt.load(dst / "checkpoint.pt").global_step
    assert step_offset(third) == dst_steps + source.global_step
    # the figure's own --offset overrides the record, one per run
    from train.plot import main as plot_main
    assert plot_main([str(third), str(src), "--offset", "5", "-o", str(tmp_path / "c.png")]) == 2
    assert plot_main([str(third), str(src), "--offset", "5", "--offset", "0", "-o", str(tmp_path / "c.png")]) == 0
    # --init belongs to new runs only
    assert train_main(["--resume", str(dst), "--init", str(src), "--no-progress"]) == 2


def test_the_braking_guide_flies_the_jump_start_in_the_fleet_and_in_the_training_core(tmp_path):
    from sim.guide import BrakingGuide
    for kw in ({}, {"guide_fleet": False, "handover": "time"}):
        tr = Trainer(tiny("ppo-rajs", guide="braking", **kw))
        guide = tr.fleet.guide if tr.fleet is not None else tr.guide
        assert isinstance(guide, BrakingGuide)
        tr.iterate()
        ckpt.save(tr, tmp_path / "c.pt")
        back = ckpt.load(tmp_path / "c.pt")
        assert _drop_time(tr.iterate()) == _drop_time(back.iterate())


def _drop_time(m: dict) -> dict:
    return {k: repr(v) for k, v in m.items() if not k.startswith("time/") and k != "charts/SPS"}   # NaN == NaN


# ---------------------------------------------------------------------------- domain randomization
ROBUST = {"dispersion": {"thrust_rel": 0.02, "latency_max_s": 0.05, "gimbal_gain_rel": 0.1},
          "wind": {"speed_max_mps": 20.0}}


def test_the_training_plant_randomizes_the_environments_and_the_guide_fleet(tmp_path):
    tr = Trainer(tiny("ppo-rajs", guide="braking", plant=ROBUST))
    assert tr.plant == tr.cfg.training_plant() and tr.plant.wind.speed_max_mps == 20.0
    for core in (tr.core, tr.fleet.core):
        assert core.config.dispersion.latency_max_s == 0.05
        assert np.unique(core.p.thrust_scale).size > 1 and np.unique(core.p.latency_substeps).size > 1
    assert tr.plant.termination.early_termination == tr.cfg.reward.early_termination
    tr.iterate()
    # a checkpoint resumes on the same randomized plant, bit for bit
    ckpt.save(tr, tmp_path / "c.pt")
    back = ckpt.load(tmp_path / "c.pt")
    assert back.plant == tr.plant
    assert _drop_time(tr.iterate()) == _drop_time(back.iterate())
    # the policy file records the plant it was trained on
    assert tr.policy().spec.plant_config["dispersion"]["latency_max_s"] == 0.05


def test_a_fork_may_randomize_the_plant_of_a_nominal_run(tmp_path):
    tr = Trainer(tiny("ppo-rajs", guide="braking"))
    tr.iterate()
    ckpt.save(tr, tmp_path / "c.pt")
    forked = ckpt.load(tmp_path / "c.pt", runtime={"plant": ROBUST})
    assert forked.plant.dispersion.gimbal_gain_rel == 0.1 and tr.plant.dispersion.gimbal_gain_rel == 0.0
    forked.iterate()


def test_a_bad_training_plant_is_refused_naming_the_field():
    for bad, needle in (({"nosuch": {}}, "nosuch"), ({"wind": {"bogus": 1}}, "bogus"), ({"wind": 3}, "wind"),
                        ({"dispersion": {"latency_max_s": 0.5}}, "latency_max_s")):
        with pytest.raises(TrainConfigError, match="curriculum.plant") as e:
            tiny(plant=bad)
        assert needle in str(e.value)


def test_a_checkpoint_from_before_the_later_plant_parameters_resumes_bit_for_bit(tmp_path):
    """Checkpoints written before the plant had its later per-environment parameters (sim.core.LATER_PARAMETERS,
    e.g. inertia or latency dispersions) hold none of them, in the environments or the queued snapshots;
    they resume as if those were nominal, which they were."""
    from sim.core import LATER_PARAMETERS
    tr = Trainer(tiny("ppo-rajs", guide="braking"))
    tr.iterate()
    ckpt.save(tr, tmp_path / "new.pt")
    blob = torch.load(tmp_path / "new.pt", weights_only=True)
    old = {k: v for k, v in blob["arrays"].items() if k.rpartition(".")[2] not in LATER_PARAMETERS}
    assert len(old) < len(blob["arrays"]) and any(k.startswith("queue.p.") for k in blob["arrays"])
    torch.save({**blob, "arrays": old}, tmp_path / "old.pt")
    a, b = ckpt.load(tmp_path / "new.pt"), ckpt.load(tmp_path / "old.pt")
    assert _drop_time(a.iterate()) == _drop_time(b.iterate())


def test_guide_flight_normalizer_covers_the_whole_flight_and_stays_fixed(tmp_path):
    # the running normalizer fits the states the policy flies (at β = 1 only the last seconds); the
    # guide-flight normalizer is fitted on whole guide flights before the first iteration and then fixed
    from sim.core import RocketCore
    from train.ppo import guide_flight_normalizer
    cfg = tiny(guide="braking", normalizer="guide_flights", normalizer_flights=8, action_mode="incremental")
    tr = Trainer(cfg)
    mean0, var0 = tr.obs_rms.mean.copy(), tr.obs_rms.var.copy()
    again = guide_flight_normalizer(cfg, tr.plant, None, tr.plant_seed)
    assert np.array_equal(again.mean, mean0) and np.array_equal(again.var, var0)       # deterministic
    # Table I's initial states (a fresh core's) normalize within the clip on every observation channel
    core = RocketCore(tr.plant, 64)
    core.reset(12345, np.arange(64))
    obs = core.observation()
    z = (obs - mean0[:obs.shape[1]]) / tr.obs_rms.std[:obs.shape[1]]
    assert np.abs(z).max() < cfg.network.obs_clip
    assert mean0[1] > 200.0          # the altitude's mean is a whole flight's, not the last seconds'
    # the command channels keep a usable scale even where the guide never moves them (roll)
    assert (tr.obs_rms.std[13:17] >= 0.5 - 1e-9).all()
    for _ in range(2):
        tr.iterate()
    assert np.array_equal(tr.obs_rms.mean, mean0) and np.array_equal(tr.obs_rms.var, var0)
    # a checkpoint carries it; the running normalizer, by contrast, moves with the batch
    ckpt.save(tr, tmp_path / "c.pt")
    back = ckpt.load(tmp_path / "c.pt")
    assert np.array_equal(back.obs_rms.mean, mean0)
    back.iterate()
    assert np.array_equal(back.obs_rms.mean, mean0)
    run = Trainer(tiny(guide="braking", action_mode="incremental"))
    before = run.obs_rms.mean.copy()
    run.iterate(), run.iterate()
    assert not np.array_equal(run.obs_rms.mean, before)
    with pytest.raises(TrainConfigError, match="normalizer"):
        tiny(guide="none", anneal="none", normalizer="guide_flights")
    with pytest.raises(TrainConfigError, match="normalizer"):
        tiny(normalizer="batch")


def test_tracking_normalizer_follows_the_inputs_and_keeps_the_networks_function(tmp_path):
    # normalizer = "tracking": the moments cover a sliding window, and each change rewrites the first layers
    # so that actor and critic compute the same function of the raw input wherever nothing clips
    from train.ppo import refit_first_layer
    cfg = tiny(normalizer="tracking", normalizer_window_steps=1000, action_mode="incremental")
    tr = Trainer(cfg)
    tr.iterate()                      # the first merge only fits (placeholder moments before it)
    tr.iterate()
    d = tr.obs_dim
    rng = np.random.default_rng(3)
    x = tr.obs_rms.mean + rng.standard_normal((256, d)) * tr.obs_rms.std       # raw inputs, within the clip
    extra = rng.standard_normal((256, tr.critic_extra))

    def outputs(t):
        xn = torch.as_tensor((x - t.obs_rms.mean) / t.obs_rms.std, dtype=torch.float32)
        with torch.no_grad():
            return t.agent.actor_mean(xn), t.agent.critic(torch.cat([xn, torch.as_tensor(extra, dtype=torch.float32)], 1))

    a0, v0 = outputs(tr)
    m0, s0 = tr.obs_rms.mean.copy(), tr.obs_rms.std.copy()
    # a wider, shifted batch (as when a curriculum reaches further up the flight), larger than the window
    tr.pending = (m0 + 0.5 * s0, (1.7 * s0) ** 2, 2000)
    tr._track_normalizer()
    np.testing.assert_allclose(tr.obs_rms.mean, m0 + 0.5 * s0)            # the old moments are forgotten
    np.testing.assert_allclose(tr.obs_rms.std, 1.7 * s0, rtol=1e-6)
    a1, v1 = outputs(tr)
    assert (x - tr.obs_rms.mean).__abs__().max() > 0                       # the normalized inputs did change
    torch.testing.assert_close(a1, a0, atol=2e-5, rtol=1e-4)
    torch.testing.assert_close(v1, v0, atol=2e-5, rtol=1e-4)
    # within the window, the old moments keep their weight: a batch of half the window moves the mean halfway
    tr.pending = (tr.obs_rms.mean + 2.0, tr.obs_rms.var, 500)
    m1 = tr.obs_rms.mean.copy()
    tr._track_normalizer()
    np.testing.assert_allclose(tr.obs_rms.mean, m1 + 1.0)
    # Adam's moments follow the columns into the new parametrization
    lin = torch.nn.Linear(3, 2)
    state = {lin.weight: {"exp_avg": torch.ones(2, 3), "exp_avg_sq": torch.ones(2, 3)}}
    old = RunningMeanStd(np.zeros(2), np.ones(2), 10.0)
    refit_first_layer(lin, 2, old, np.zeros(2), np.array([2.0, 4.0]), state)
    torch.testing.assert_close(state[lin.weight]["exp_avg"], torch.tensor([[0.5, 0.25, 1.0]] * 2))
    torch.testing.assert_close(state[lin.weight]["exp_avg_sq"], torch.tensor([[0.25, 0.0625, 1.0]] * 2))
    # a checkpoint carries the state, and a resumed run goes on tracking
    ckpt.save(tr, tmp_path / "c.pt")
    back = ckpt.load(tmp_path / "c.pt")
    np.testing.assert_array_equal(back.obs_rms.mean, tr.obs_rms.mean)
    assert back.obs_rms.count == tr.obs_rms.count
    with pytest.raises(TrainConfigError, match="normalizer_window_steps"):
        tiny(normalizer="tracking", normalizer_window_steps=0)


def test_the_frontier_gate_counts_only_the_long_handovers_and_resumes_bit_for_bit(tmp_path):
    """gate_frontier_share = s: P is the success of the episodes the policy took over at a planned time to go
    ≥ s·τ̄(β) (whole flights always); a run with it resumes on the same curve; an old checkpoint without the
    takeover times still loads."""
    from train import checkpoint as ckpt
    from train.ppo import Trainer
    from train.curriculum import handover_window_s
    cfg = preset("ppo-rajs", num_envs=16, rollout_steps=8, hidden=(16, 16), minibatch_size=32, update_epochs=1,
                 torch_threads=1, fleet_envs=8, guide="braking", gate_frontier_share=0.5, success_window=150)
    tr = Trainer(cfg)
    tr.window = [1.0] * 100 + [0.0] * 100 + [1.0] * 100
    tr.window_ttg = [1.0] * 100 + [20.0] * 100 + [float("inf")] * 100
    tr.beta = 0.5                                   # τ̄ = 2 + 28·0.5 = 16 s: the threshold is 8 s
    assert handover_window_s(0.5, cfg) == 16.0
    assert tr.gate_success() == 0.5                 # the 200 long ones: half succeed; the short ones left out
    tr.window_ttg = [1.0] * 250 + [20.0] * 50
    assert tr.gate_success() is None                # fewer than 100 count: β holds
    with pytest.raises(TrainConfigError, match="gate_frontier_share"):
        preset("ppo-rajs", gate_frontier_share=1.5)
    with pytest.raises(TrainConfigError, match="gate_frontier_share"):
        preset("ppo-rajs", gate_frontier_share=0.5, handover="time")
    # a run's takeover times are real: every policy-flown episode gets its planned time to go
    fresh = Trainer(cfg)
    for _ in range(3):
        fresh.iterate()
    assert len(fresh.window_ttg) == len(fresh.window) > 0
    assert all(t > 0 for t in fresh.window_ttg)
    saved = list(fresh.window)
    ckpt.save(fresh, tmp_path / "c.pt")
    back = ckpt.load(tmp_path / "c.pt")
    assert back.window_ttg == fresh.window_ttg and np.array_equal(back.takeover_ttg, fresh.takeover_ttg)
    for t in (fresh, back):
        t.iterate()
    assert back.window == fresh.window and back.beta == fresh.beta
    # a checkpoint written before the gate existed (no takeover arrays) loads, its window counted as short
    blob = torch.load(tmp_path / "c.pt", weights_only=False)
    del blob["arrays"]["trainer.window_ttg"], blob["arrays"]["trainer.takeover_ttg"]
    torch.save(blob, tmp_path / "old.pt")
    old = ckpt.load(tmp_path / "old.pt")
    assert old.window == saved and len(old.window_ttg) == len(saved) > 0 and all(t == 0.0 for t in old.window_ttg)
    assert not old.takeover_ttg.any()


def test_upper_flight_segments_fly_from_the_start_are_cut_where_the_window_begins_and_stay_out_of_p(tmp_path):
    """upper_flight_share: those episodes start fresh (step 0, the policy flying), end as a truncation (the
    critic's value bootstrapped) once the planned time to go falls to τ̄(β), and count neither in the gate's
    window nor in the episode statistics; the flags survive a checkpoint."""
    from train import checkpoint as ckpt
    from train.ppo import Trainer
    from train.curriculum import handover_window_s
    with pytest.raises(TrainConfigError, match="upper_flight_share"):
        tiny(upper_flight_share=1.0)
    with pytest.raises(TrainConfigError, match="upper_flight_share"):
        tiny(upper_flight_share=0.5, handover="time")
    cfg = tiny(guide="braking", upper_flight_share=0.5, num_envs=32, rollout_steps=80)
    tr = Trainer(cfg)
    tr.beta = 0.3                                   # τ̄ = 2 + 28·0.7 = 21.6 s; a flight starts at about 26.8 s to go
    seg = tr.segment.copy()
    assert 0 < seg.sum() < seg.size
    assert (tr.core.steps[seg] == 0).all() and (tr.guide_steps[seg] == 0).all()
    assert (tr.core.steps[~seg] > 0).any()           # the others start from the guide fleet's handovers
    window0 = len(tr.window)
    seg_steps = []                                  # segment steps the policy flies, counted at each plant step
    step = tr.core.step
    def counting_step(*a, **k):
        seg_steps.append(int((tr.segment & (tr.core.steps >= tr.guide_steps)).sum()))
        return step(*a, **k)
    tr.core.step = counting_step
    buf, log = tr.rollout()
    # the running normalizer's moments leave the segments' inputs out
    assert sum(seg_steps) > 0 and tr.pending[2] == int(buf["valid"].sum()) - sum(seg_steps)
    w = handover_window_s(0.3, cfg)
    ttg = tr.core.baseline.time_to_go
    cut = 0
    for e in np.flatnonzero(seg):
        assert buf["valid"][:, e][0]                 # the policy flies its first step
        ends = np.flatnonzero(buf["done"][:, e])
        if not ends.size:
            continue
        t = ends[0]
        assert (ttg(buf["altitude_m"][1:t + 1, e]) > w).all()   # not cut before ...
        if buf["boot"][t, e] != 0:                   # ... and cut (a truncation) once at or below τ̄
            cut += 1
    assert cut > 0
    ended_policy_episodes = len(log.success)
    assert log.segments >= cut
    assert len(tr.window) - window0 == ended_policy_episodes
    ckpt.save(tr, tmp_path / "c.pt")
    back = ckpt.load(tmp_path / "c.pt")
    assert np.array_equal(back.segment, tr.segment)
    blob = torch.load(tmp_path / "c.pt", weights_only=False)
    del blob["arrays"]["trainer.segment"]           # a checkpoint from before the segments loads, none flagged
    torch.save(blob, tmp_path / "old.pt")
    assert not ckpt.load(tmp_path / "old.pt").segment.any()


def test_the_critic_warm_up_leaves_the_policy_alone_with_the_smoothness_and_f2_losses_on():
    # every loss on the policy waits for the warm-up's end, the smoothness and F2 terms with the surrogate:
    # they would reshape a warm-started policy (an imitation copy) before the critic knows its returns
    cfg = tiny(critic_warmup_steps=3000, smooth_coef=0.25, f2_coef=5.0)
    tr = Trainer(cfg)
    actor0 = [q.detach().clone() for q in [*tr.agent.actor_mean.parameters(), tr.agent.actor_logstd]]
    critic0 = [q.detach().clone() for q in tr.agent.critic.parameters()]
    tr.iterate()                                      # the guide fleet's steps count: about 2,100 plant steps
    assert 0 < tr.global_step <= cfg.ppo.critic_warmup_steps
    assert all(torch.equal(a, b) for a, b in zip(actor0, [*tr.agent.actor_mean.parameters(), tr.agent.actor_logstd]))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, tr.agent.critic.parameters()))
    while tr.global_step <= cfg.ppo.critic_warmup_steps:
        tr.iterate()                                  # the update past the warm-up moves the actor
    assert not all(torch.equal(a, b) for a, b in zip(actor0, tr.agent.actor_mean.parameters()))
