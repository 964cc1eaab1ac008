"""Episode (seed, i) is the same whatever the batch size, chunking or interface."""

import gymnasium as gym
import numpy as np
import pytest

import sim  # noqa: F401  (registers RocketLanding-v0)
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import baseline_factory, run_episodes


def _fly(n: int, ids: np.ndarray, seed: int = 11) -> tuple[np.ndarray, np.ndarray]:
    core = RocketCore(PlantConfig(), n)
    obs0 = core.reset(seed, ids)
    while not core.done.all():
        core.step(np.zeros((n, 4)), use_baseline=np.ones(n, bool))
    return obs0, core.terminal_obs.copy()


def test_initial_state_depends_only_on_seed_and_episode_id():
    big0, big_end = _fly(9, np.arange(9))
    small0, small_end = _fly(3, np.array([6, 7, 8]))
    np.testing.assert_array_equal(small0, big0[6:])
    np.testing.assert_allclose(small_end, big_end[6:], rtol=1e-12, atol=1e-9)
    other0, _ = _fly(3, np.array([6, 7, 8]), seed=12)
    assert not np.allclose(other0, small0)


def test_same_seed_same_result_and_chunking_does_not_matter():
    a = run_episodes(PlantConfig(), baseline_factory, 10, seed=3, batch_size=10)
    b = run_episodes(PlantConfig(), baseline_factory, 10, seed=3, batch_size=4)
    c = run_episodes(PlantConfig(), baseline_factory, 10, seed=3, batch_size=10)
    np.testing.assert_array_equal(a["terminal_obs"], c["terminal_obs"])
    np.testing.assert_allclose(a["terminal_obs"], b["terminal_obs"], rtol=1e-12, atol=1e-9)


def test_gymnasium_env_flies_the_batched_core_episode():
    _, ends = _fly(3, np.arange(3), seed=21)
    env = gym.make("RocketLanding-v0").unwrapped
    env.use_baseline = True
    for k in range(3):
        obs, info = env.reset(seed=21) if k == 0 else env.reset()
        assert info["episode_id"] == k
        done = False
        while not done:
            obs, reward, term, trunc, info = env.step(np.zeros(4))
            done = term or trunc
        np.testing.assert_allclose(obs, ends[k], rtol=1e-12, atol=1e-9)


def test_vector_env_matches_the_core_and_autoresets():
    _, ends = _fly(4, np.arange(4), seed=5)
    venv = gym.make_vec("RocketLanding-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, sim.env.RocketLandingVectorEnv)
    obs, info = venv.reset(seed=5)
    venv.unwrapped.use_baseline[:] = True
    seen = {}
    for _ in range(400):
        obs, reward, term, trunc, infos = venv.step(np.zeros((4, 4)))
        if "final_obs" in infos:
            final = infos["final_info"]
            for i in np.flatnonzero(infos["_final_obs"]):
                assert final["_success"][i] and infos["episode_id"][i] != final["episode_id"][i]
                seen.setdefault(int(final["episode_id"][i]), infos["final_obs"][i])
        if all(k in seen for k in range(4)):
            break
    for k in range(4):
        np.testing.assert_allclose(seen[k], ends[k], rtol=1e-12, atol=1e-9)
    assert set(venv.unwrapped.core.episode_ids) >= {4}   # autoreset started the next episodes


def test_vector_env_reset_without_seed_continues_with_new_episodes():
    venv = sim.env.RocketLandingVectorEnv(num_envs=3)
    first, info = venv.reset(seed=5)
    again, info2 = venv.reset()
    assert list(info2["episode_id"]) == [3, 4, 5]
    assert not np.allclose(first, again)
    third, _ = venv.reset(seed=5)
    np.testing.assert_array_equal(third, first)
    with pytest.raises(RuntimeError, match="reset"):
        sim.env.RocketLandingVectorEnv(num_envs=2).step(np.zeros((2, 4)))


def test_snapshot_restored_into_another_core_continues_bit_for_bit():
    import numpy as np
    from sim.config import PlantConfig
    from sim.core import RocketCore

    cfg = PlantConfig()
    a = RocketCore(cfg, 6)
    a.reset(seed=4)
    mask = np.ones(6, bool)
    for _ in range(37):
        a.step(np.zeros((6, 4)), use_baseline=mask)
    snap = a.snapshot(np.array([4, 1]))
    b = RocketCore(cfg, 3)
    b.reset(seed=9)
    b.restore(np.array([0, 2]), snap)
    rng = np.random.default_rng(0)
    for k in range(80):
        act = rng.uniform(-1, 1, (6, 4))
        guide = k < 20                       # the built-in baseline first (its state was restored too)
        a.step(act, use_baseline=mask if guide else None)
        act_b = np.zeros((3, 4))
        act_b[0], act_b[2] = act[4], act[1]
        b.step(act_b, use_baseline=np.ones(3, bool) if guide else None)
    np.testing.assert_array_equal(b.Y[:, [0, 2]], a.Y[:, [4, 1]])
    np.testing.assert_array_equal(b.observation()[[0, 2]], a.observation()[[4, 1]])
    np.testing.assert_array_equal(b.f2_sum[[0, 2]], a.f2_sum[[4, 1]])


def test_a_core_without_its_builtin_baseline_flies_the_same_and_refuses_use_baseline():
    """builtin_baseline=False (rajs-eval's cores for outside controllers) leaves out only the baseline's
    work: an outside controller's flight is bit for bit the one with the baseline running beside it."""
    cfg = PlantConfig().replace(dispersion=dict(thrust_rel=0.02, latency_max_s=0.05, sensor_noise=True))
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 1, (60, 5, 4))
    acts[:, :, 3] = 0.6                                   # enough thrust to fly a while
    with_b, without = RocketCore(cfg, 5), RocketCore(cfg, 5, builtin_baseline=False)
    for core in (with_b, without):
        core.reset(seed=2)
        for a in acts[:30]:
            core.step(a)
    # a snapshot of a core with its baseline restores into one without (and continues the same)
    small = RocketCore(cfg, 2, builtin_baseline=False)
    small.restore(np.arange(2), with_b.snapshot(np.array([3, 0])))
    for k, a in enumerate(acts[30:]):
        with_b.step(a)
        without.step(a)
        small.step(a[[3, 0]])
    np.testing.assert_array_equal(without.Y, with_b.Y)
    np.testing.assert_array_equal(without.observation(), with_b.observation())
    np.testing.assert_array_equal(small.Y, with_b.Y[:, [3, 0]])
    assert not np.array_equal(with_b.Y[:, 0], with_b.Y[:, 1])
    with pytest.raises(ValueError, match="use_baseline: this core was made without its built-in baseline"):
        without.step(acts[0], use_baseline=np.ones(5, bool))
    # and a core with its baseline cannot restore from one without (the baseline's state is not there)
    with pytest.raises(ValueError, match="missing 'baseline"):
        RocketCore(cfg, 1).restore(np.arange(1), without.snapshot(np.arange(1)))
