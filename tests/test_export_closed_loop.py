"""Closed loop: the generated controller step function (through cffi) flies 100 plant episodes with the
default (untrained) policy; the golden reference flies the same episodes; trajectories must be bit-identical."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from export import cgen, golden, graph as G, onnx_export
from train import policy as P
from tests.export_helpers import DEFAULT_POLICY, host_lib

N_EPISODES = 100


def _fly(controller_step, reset, seed: int = 11, max_steps: int = 1000) -> tuple[np.ndarray, np.ndarray]:
    from sim.config import PlantConfig
    from sim.core import RocketCore
    core = RocketCore(PlantConfig.from_dict(P.load(DEFAULT_POLICY).spec.plant_config), num_envs=N_EPISODES)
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


def test_closed_loop_trajectories_bit_identical(tmp_path: Path) -> None:
    pol = P.load(DEFAULT_POLICY)
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    am = pol.spec.action_mode
    lib = host_lib(g, tmp_path, step=cgen.StepInfo(am.incremental, am.k, am.reset_action, am.handover))
    states = lib.new_states(N_EPISODES)

    def c_step(obs32: np.ndarray, active: np.ndarray) -> np.ndarray:
        cmd, rc = lib.step(states, obs32, active)
        assert (rc[active] == 0).all()
        return cmd

    ref = golden.Controller(g, am.incremental, am.k, np.array(am.reset_action), N_EPISODES)

    def g_step(obs32: np.ndarray, active: np.ndarray) -> np.ndarray:
        prev = ref.applied.copy()
        cmd, rc = ref.step(obs32)
        ref.applied = np.where(active[:, None], ref.applied, prev)   # finished episodes are not stepped
        return np.where(active[:, None], cmd, prev)

    traj_c, act_c = _fly(c_step, lambda: lib.reset(states, np.ones(N_EPISODES, bool)))
    traj_g, act_g = _fly(g_step, ref.reset)
    assert traj_c.shape == traj_g.shape and len(traj_c) > 5
    assert np.array_equal(act_c.view(np.uint64), act_g.view(np.uint64)), "commands differ"
    assert np.array_equal(traj_c.view(np.uint64), traj_g.view(np.uint64)), "trajectories differ"
    assert len(np.unique(act_c[1], axis=0)) > 50        # the policy really acts differently per episode
