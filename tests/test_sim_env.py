"""Gymnasium conformance."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401


def test_env_checker_passes():
    env = gym.make("RocketLanding-v0")
    check_env(env.unwrapped, skip_render_check=True)


def test_reward_is_zero_until_a_landing():
    env = gym.make("RocketLanding-v0").unwrapped
    env.reset(seed=0)
    env.use_baseline = True
    rewards, info = [], {}
    done = False
    while not done:
        _, r, term, trunc, info = env.step(np.zeros(4))
        rewards.append(r)
        done = term or trunc
    assert all(r == 0.0 for r in rewards[:-1])
    assert info["reason"] == "landed" and 0.0 <= rewards[-1] <= 3.5
    assert set(info) >= {"success", "normalized_error", "physical_error", "f2"}
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
