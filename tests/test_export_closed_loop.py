"""Closed loop: the generated controller step function (through cffi) flies 100 plant episodes with the
shipped policy (its input features computed inside the step function); the golden reference flies the same
episodes; trajectories must be bit-identical."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from export import cgen, golden, graph as G, onnx_export
from train import policy as P
from tests.export_helpers import DEFAULT_POLICY, V1_POLICY, host_lib

N_EPISODES = 100


def _fly(pol: P.Policy, controller_step, reset, seed: int = 11, max_steps: int = 1000) -> tuple[np.ndarray, np.ndarray]:
    from sim.config import PlantConfig
    from sim.core import RocketCore
    core = RocketCore(PlantConfig.from_dict(pol.spec.plant_config), num_envs=N_EPISODES)
    obs = core.reset(seed=seed, episode_ids=np.arange(N_EPISODES))
    reset()
    traj, acts = [obs.copy()], []
    for _ in range(max_steps):
        active = ~core.done
        cmd = controller_step(obs.astype(np.float32), active)       # float64 plant obs -> float32 -> C
        action = np.where(active[:, None], cmd.astype(np.float64), 0.0)   # float32 command -> float64 plant
        obs, *_ = core.step(action)
        traj.append(obs.copy())
        acts.append(action)
        if core.done.all():
            break
    return np.stack(traj), np.stack(acts)


@pytest.mark.parametrize("path", [DEFAULT_POLICY, V1_POLICY], ids=["shipped", "version-1"])
def test_closed_loop_trajectories_bit_identical(path: Path, tmp_path: Path) -> None:
    pol = P.load(path)
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    lib = host_lib(g, tmp_path, step=cgen.StepInfo.from_spec(pol.spec))
    states = lib.new_states(N_EPISODES)

    def c_step(obs32: np.ndarray, active: np.ndarray) -> np.ndarray:
        cmd, rc = lib.step(states, obs32, active)
        assert (rc[active] == 0).all()
        return cmd

    ref = golden.Controller.from_spec(g, pol.spec, N_EPISODES)

    def g_step(obs32: np.ndarray, active: np.ndarray) -> np.ndarray:
        prev = ref.applied.copy()
        cmd, rc = ref.step(obs32)
        ref.applied = np.where(active[:, None], ref.applied, prev)   # finished episodes are not stepped
        return np.where(active[:, None], cmd, prev)

    traj_c, act_c = _fly(pol, c_step, lambda: lib.reset(states, np.ones(N_EPISODES, bool)))
    traj_g, act_g = _fly(pol, g_step, ref.reset)
    assert traj_c.shape == traj_g.shape and len(traj_c) > 5
    assert np.array_equal(act_c.view(np.uint64), act_g.view(np.uint64)), "commands differ"
    assert np.array_equal(traj_c.view(np.uint64), traj_g.view(np.uint64)), "trajectories differ"
    assert len(np.unique(act_c[1], axis=0)) > 50        # the policy really acts differently per episode


def test_absolute_mode_step_clips_to_unit_range(tmp_path: Path) -> None:
    """Absolute action mode with action_clip 3: the network outputs beyond [-1, 1]; the C step and the
    golden Controller both clip the applied command to [-1, 1], bit for bit."""
    spec = P.PolicySpec(hidden=(16,), action_clip=3.0, action_mode=P.ActionMode(mode="absolute"), seed=3)
    pol = P.untrained(spec, 3)
    pol = P.Policy(spec, pol.weights[:-1] + (pol.weights[-1] * 40,), pol.biases, pol.obs_mean, pol.obs_std)
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    lib = host_lib(g, tmp_path, step=cgen.StepInfo.from_spec(spec))
    n = 500
    obs = (pol.obs_mean.numpy() + pol.obs_std.numpy() * np.random.default_rng(0).normal(size=(n, 13))).astype(np.float32)
    states = lib.new_states(n)
    lib.reset(states, np.ones(n, bool))
    cmd, rc = lib.step(states, obs, np.ones(n, bool))
    ref = golden.Controller.from_spec(g, spec, n)
    gcmd, grc = ref.step(obs)
    raw, _ = golden.forward(g, obs)
    assert (rc == 0).all() and (grc == 0).all()
    assert (np.abs(raw) > 1).mean() > 0.2                 # the network really leaves [-1, 1]
    assert np.abs(cmd).max() <= 1.0
    assert np.array_equal(cmd.view(np.uint32), gcmd.view(np.uint32))
    inside = np.abs(raw) <= 1
    assert np.array_equal(cmd[inside], raw[inside])


@pytest.mark.parametrize("handover", ["guide_command", "reset_action"])
def test_handover_matches_golden(handover: str, tmp_path: Path) -> None:
    """NAME_handover against the golden Controller: in-range, out-of-range, -0.0, NaN and Inf guide values."""
    spec = P.PolicySpec(hidden=(8,), action_mode=P.ActionMode(handover=handover), seed=1)
    g = G.read_model(onnx_export.to_onnx(P.untrained(spec, 1), dynamo=False))
    am = spec.action_mode
    lib = host_lib(g, tmp_path, step=cgen.StepInfo.from_spec(spec))
    guide = np.array([[0.1, -0.7, 0.0, 0.9], [1.5, -3.0, -0.0, 1.0], [np.nan, 0.2, -0.3, 0.4],
                      [0.5, np.inf, -np.inf, np.nan], [-1.0, 1e-40, 0.999999, -1.0000001]], np.float32)
    n = len(guide)
    states = lib.new_states(n)
    lib.reset(states, np.ones(n, bool))
    rc = lib.handover(states, guide)
    ref = golden.Controller.from_spec(g, spec, n)
    grc = ref.handover(guide)
    assert rc.tolist() == grc.tolist() == [0, 0, 1, 1, 0]
    got = lib.applied(states, n)
    assert np.array_equal(got.view(np.uint32), ref.applied.view(np.uint32)), (got, ref.applied)
    if handover == "guide_command":
        assert got[2, 0] == am.reset_action[0] and got[2, 1] == np.float32(0.2)   # NaN channel: reset value
        assert got[1].tolist() == [1.0, -1.0, 0.0, 1.0]
    else:
        assert (got == np.array(am.reset_action, np.float32)).all()


@pytest.mark.parametrize("mode", ["incremental", "absolute"])
def test_invalid_state_is_reset_and_matches_golden(mode: str, tmp_path: Path) -> None:
    """A state never reset or corrupted (NaN, +-Inf, outside [-1, 1], random bits): NAME_step resets it,
    returns ERR_INVALID_STATE with the reset command (finite, in [-1, 1]), and the golden Controller
    does the same bit for bit; the next step flies normally from the reset state."""
    spec = P.PolicySpec(hidden=(8,), action_mode=P.ActionMode(mode=mode), seed=2)
    pol = P.untrained(spec, 2)
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    am = spec.action_mode
    lib = host_lib(g, tmp_path, step=cgen.StepInfo.from_spec(spec))
    rng = np.random.default_rng(5)
    applied = np.concatenate([
        np.array([[np.nan, 0, 0, 0], [0, np.inf, 0, 0], [0, 0, -np.inf, 0], [0, 0, 0, 1.0000001],
                  [-1.5, 0, 0, 0], [3e38, 0, 0, 0.5], [1, -1, 0, -0.0], [0, 0, 0, 0.5]], np.float32),
        rng.integers(0, 2**32, size=(8, 4), dtype=np.uint64).astype(np.uint32).view(np.float32),
    ])
    n = len(applied)
    with np.errstate(invalid="ignore"):
        valid = (np.isfinite(applied) & (np.abs(applied) <= 1)).all(axis=1)
    assert valid[6] and valid[7] and not valid[:6].any() and (~valid[8:]).sum() >= 4
    states = lib.new_states(n)
    lib.ffi.memmove(states, applied.tobytes(), applied.nbytes)        # what an unreset state might hold
    assert np.array_equal(lib.applied(states, n).view(np.uint32), applied.view(np.uint32))
    obs = (pol.obs_mean.numpy()[:13] + pol.obs_std.numpy()[:13] * rng.normal(size=(n, 13))).astype(np.float32)
    obs[0, 3] = np.nan          # bad state and bad observation: the state is checked first
    obs[7, 3] = np.inf          # good state, bad observation: the command is held
    cmd, rc = lib.step(states, obs, np.ones(n, bool))
    ref = golden.Controller.from_spec(g, spec, n)
    ref.applied = applied.copy()
    gcmd, grc = ref.step(obs)
    reset = np.array(am.reset_action, np.float32)
    assert rc.tolist() == grc.tolist()
    assert (rc[~valid] == golden.ERR_INVALID_STATE).all() and rc[7] == golden.ERR_NONFINITE_INPUT and rc[6] == 0
    assert np.array_equal(cmd.view(np.uint32), gcmd.view(np.uint32))
    assert (cmd[~valid] == reset).all() and np.array_equal(cmd[7], applied[7])
    assert np.isfinite(cmd).all() and np.abs(cmd).max() <= 1.0
    assert np.array_equal(lib.applied(states, n).view(np.uint32), ref.applied.view(np.uint32))
    obs[0, 3] = obs[7, 3] = 0.0
    cmd2, rc2 = lib.step(states, obs, np.ones(n, bool))
    gcmd2, grc2 = ref.step(obs)
    assert (rc2 == 0).all() and (grc2 == 0).all()
    assert np.array_equal(cmd2.view(np.uint32), gcmd2.view(np.uint32))
