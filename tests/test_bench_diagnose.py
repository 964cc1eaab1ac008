"""bench/diagnose_handover.py --prefix-s: the guide flies the first T seconds, then the run's policy. T = 0 is the
policy's own whole flight and a T beyond the flight is the guide alone, episode for episode."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sim.core import RocketCore
from sim.evaluate import run_episodes
from sim.guide import BrakingGuide
from train import checkpoint as ckpt
from train.cli import main as train_main
from train.controller import PolicyController
from tests.bench_helpers import bench_module
from tests.train_helpers import set_args

TINY = dict(num_envs=16, rollout_steps=8, hidden=(16, 16), minibatch_size=32, update_epochs=2, torch_threads=1,
            fleet_envs=8, guide="braking", features=("position_integral",))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("diag") / "run"
    assert train_main(["--preset", "ppo-rajs", "--seed", "3", "--no-progress", "--steps", "600", "--out", str(out),
                       *set_args(TINY)]) == 0
    return out


def test_prefix_zero_is_the_policy_alone_and_a_long_prefix_is_the_guide_alone(run):
    bench = bench_module("diagnose_handover")
    tr = ckpt.load(run / "checkpoint.pt")
    plant = tr.plant.replace(termination={"early_termination": False})
    rows = bench.prefix(tr, plant, [0.0, 3.0, 200.0], episodes=6, seed=1)
    policy = tr.policy()
    alone = run_episodes(plant, lambda c, n: PolicyController(policy, n), 6, 1)
    guide = run_episodes(plant, lambda c, n: BrakingGuide(c, n), 6, 1)
    assert np.array_equal(rows[0]["time_s"], alone["time_s"]) and np.array_equal(rows[0]["success"], alone["success"])
    assert np.array_equal(rows[2]["time_s"], guide["time_s"]) and np.array_equal(rows[2]["success"], guide["success"])
    assert not np.array_equal(rows[1]["time_s"], alone["time_s"])     # 3 s of the guide change the flight
    landed = guide["landed"].astype(bool)                             # the guide lands most of its flights
    assert landed.any()
    np.testing.assert_array_equal(rows[2]["within"], (guide["normalized_error"][landed] <= 1.0).mean(0))
    # the policy starts from the command the guide left after its 30 steps (the reset action at T = 0)
    core = RocketCore(plant, 6)
    core.reset(1, np.arange(6))
    g = BrakingGuide(plant, 6)
    g.reset()
    for _ in range(30):
        core.step(g.act(core.observation()))
    assert np.array_equal(rows[1]["start_command"], np.clip(core.applied, -1.0, 1.0))
    assert np.array_equal(rows[0]["start_command"], np.tile(policy.spec.action_mode.reset_action, (6, 1)))


def test_cli_prints_each_prefix_and_refuses_bad_input(run, capsys, tmp_path):
    bench = bench_module("diagnose_handover")
    threads = torch.get_num_threads()
    try:
        rows = bench.main([str(run), "--prefix-s", "0", "2", "--episodes", "4"])
    finally:
        torch.set_num_threads(threads)
    assert [r["prefix_s"] for r in rows] == [0.0, 2.0]
    out = capsys.readouterr().out
    assert out.count("then the policy") == 2 and "within tolerance" in out and "pitch_rate" in out
    assert out.count("flight time median") == 2
    for argv, msg in (([str(tmp_path)], "no checkpoint"), ([str(run), "--episodes", "0"], "--episodes"),
                      ([str(run), "--prefix-s", "-1"], "--prefix-s"), ([str(run), "--prefix-s", "nan"], "--prefix-s"),
                      ([str(run), "--beta", "2"], "--beta")):
        with pytest.raises(SystemExit) as e:
            bench.main(argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
