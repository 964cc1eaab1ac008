"""Gymnasium interfaces over the batched core: a single env and a vector env (the fast path).

Episode k after `reset(seed=S)` is the core's episode (S, k): the first reset with a seed starts
episode 0, each later reset without a seed the next one, so the single env and the batched core fly
the same episode for the same (seed, i). `options={"episode_id": i}` jumps to episode i.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from .config import PlantConfig
from .core import RocketCore
from .terminal import ACTION_DIM, OBS_DIM, Reason

# Finite bounds far beyond any physical value (m, m/s, deg, deg/s, m/s²), as the env checker asks.
_OBS_BOUND = 1.0e6
_OBS_SPACE = spaces.Box(low=-_OBS_BOUND, high=_OBS_BOUND, shape=(OBS_DIM,), dtype=np.float64)
_ACT_SPACE = spaces.Box(low=-1.0, high=1.0, shape=(ACTION_DIM,), dtype=np.float64)


def _end_info(core: RocketCore, idx: np.ndarray) -> dict[str, Any]:
    res = core.episode_results(idx)
    return {"success": res["success"], "normalized_error": res["normalized_error"],
            "physical_error": res["physical_error"], "f2": res["f2"], "terminal_obs": res["terminal_obs"]}


class RocketLandingEnv(gym.Env):
    """One rocket landing. Reward: zero until the end, then max(b − log(1 + p·max e), 0) on landings.

    Set `use_baseline = True` to let the built-in PID baseline fly the next steps (the action passed
    to step is then ignored): the control source may change at any step.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: PlantConfig | None = None, render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f"render_mode: {render_mode!r} is not supported")
        self.config = config if config is not None else PlantConfig()
        self.core = RocketCore(self.config, 1)
        self.observation_space = _OBS_SPACE
        self.action_space = _ACT_SPACE
        self.use_baseline = False
        self._seed: int | None = None
        self._episode = -1

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._seed, self._episode = int(seed), 0
        else:
            if self._seed is None:
                self._seed = int(self.np_random.integers(0, 2**31 - 1))
            self._episode += 1
        if options and "episode_id" in options:
            self._episode = int(options["episode_id"])
        obs = self.core.reset(self._seed, np.array([self._episode]))
        return obs[0].copy(), {"episode_id": self._episode, "seed": self._seed}

    def step(self, action):
        if self.core.done[0]:
            raise RuntimeError("step: the episode has ended; call reset() first")
        a = np.asarray(action, dtype=np.float64).reshape(1, ACTION_DIM)
        mask = np.array([bool(self.use_baseline)])
        obs, reward, terminated, truncated, info = self.core.step(a, use_baseline=mask)
        out = {"reason": Reason(int(info["reason"][0])).name.lower(), "applied_action": info["applied_action"][0]}
        if terminated[0] or truncated[0]:
            out.update({k: v[0] for k, v in _end_info(self.core, np.array([0])).items()})
        return obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), out


class RocketLandingVectorEnv(VectorEnv):
    """N landings stepped together by the batched core, with same-step autoreset.

    An environment whose episode ends in a step is reset within that step: the returned observation
    is the new episode's first, the end state is in infos["final_obs"] (masked by infos["_final_obs"]).
    Episodes are numbered in the order they start: 0..N−1 at reset, then one more per autoreset, so
    each episode's initial state and wind depend only on (seed, episode id). infos["reason"] holds
    sim.terminal.Reason codes (ints); the single env names them.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, config: PlantConfig | None = None, render_mode: str | None = None,
                 **_: Any):
        if render_mode is not None:
            raise ValueError(f"render_mode: {render_mode!r} is not supported")
        self.num_envs = int(num_envs)
        self.config = config if config is not None else PlantConfig()
        self.core = RocketCore(self.config, self.num_envs)
        self.single_observation_space = _OBS_SPACE
        self.single_action_space = _ACT_SPACE
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, (self.num_envs, OBS_DIM), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (self.num_envs, ACTION_DIM), np.float64)
        self.use_baseline = np.zeros(self.num_envs, dtype=bool)
        self._seed: int | None = None
        self._next_episode = 0

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """With a seed: episodes (seed, 0..N−1). Without: the next N episodes of the current seed."""
        if isinstance(seed, (list, tuple, np.ndarray)):
            # Gymnasium allows a seed per sub-env; one plant seed numbers all episodes here.
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seed)}")
            seed = seed[0]
        if seed is not None:
            self._seed, self._next_episode = int(seed), 0
        elif self._seed is None:
            self._seed, self._next_episode = int(np.random.SeedSequence().entropy % (2**31)), 0
        ids = self._next_episode + np.arange(self.num_envs)
        self._next_episode += self.num_envs
        obs = self.core.reset(self._seed, ids)
        return obs, {"episode_id": ids.copy()}

    def step(self, actions):
        if self._seed is None:
            raise RuntimeError("step: call reset() first")
        obs, reward, terminated, truncated, info = self.core.step(actions, use_baseline=self.use_baseline)
        ended = terminated | truncated
        infos: dict[str, Any] = {"reason": info["reason"]}
        if ended.any():
            idx = np.flatnonzero(ended)
            infos["final_obs"] = obs.copy()
            infos["_final_obs"] = ended
            # Per-key arrays over all sub-envs with their own masks, as Gymnasium's vector envs do.
            results = _end_info(self.core, idx)
            final: dict[str, Any] = {"episode_id": np.zeros(self.num_envs, dtype=np.int64),
                                     "_episode_id": ended}
            final["episode_id"][idx] = self.core.episode_ids[idx]
            for key, values in results.items():
                full = np.zeros((self.num_envs,) + values.shape[1:], dtype=values.dtype)
                full[idx] = values
                final[key], final["_" + key] = full, ended
            infos["final_info"] = final
            infos["_final_info"] = ended
            ids = self._next_episode + np.arange(idx.size)
            self._next_episode += idx.size
            obs = self.core.reset(self._seed, ids, env_indices=idx)
        infos["episode_id"] = self.core.episode_ids.copy()   # the episode each returned obs belongs to
        return obs, reward, terminated, truncated, infos
