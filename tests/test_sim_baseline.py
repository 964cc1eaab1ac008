"""The PID baseline: calibrated success range, policy-object use and the per-environment switch."""

import numpy as np
import pytest

from sim.baseline import BaselineController, BaselineGains
from sim.config import ConfigError, PlantConfig
from sim.core import RocketCore
from sim.evaluate import baseline_factory, privileged_baseline_factory, run_episodes, table_iii


@pytest.fixture(scope="module")
def baseline_stats():
    return table_iii(run_episodes(PlantConfig(), baseline_factory, 1000, seed=2026))


def test_baseline_success_rate_is_in_the_papers_range(baseline_stats):
    assert 0.03 <= baseline_stats["success_rate"] <= 0.15
    assert baseline_stats["landing_rate"] >= 0.9        # it fails by missing constraints, not by crashing


def test_baseline_misses_constraints_rather_than_flying_wildly(baseline_stats):
    c = baseline_stats["constraints"]
    assert c["pitch"]["satisfaction_rate"] > 0.9 and c["yaw"]["satisfaction_rate"] > 0.9
    assert c["vy"]["satisfaction_rate"] > 0.5
    assert min(c[k]["satisfaction_rate"] for k in ("x", "z", "vx", "vz")) < 0.6


def test_privileged_and_windless_variants_run_and_land():
    ff = table_iii(run_episodes(PlantConfig(), privileged_baseline_factory, 200, seed=7))
    calm = table_iii(run_episodes(PlantConfig().replace(wind={"enabled": False}), baseline_factory, 200, seed=7))
    assert ff["landing_rate"] >= 0.9 and calm["landing_rate"] >= 0.9
    assert ff["success_rate"] > 0 and calm["success_rate"] > 0


def test_policy_object_equals_the_builtin_baseline():
    cfg = PlantConfig()
    a, b = RocketCore(cfg, 5), RocketCore(cfg, 5)
    obs_a, obs_b = a.reset(seed=9), b.reset(seed=9)
    ctl = BaselineController(cfg, 5)
    while not a.done.all():
        obs_a, *_ = a.step(ctl.act(obs_a))
        obs_b, *_ = b.step(np.zeros((5, 4)), use_baseline=np.ones(5, bool))
    np.testing.assert_array_equal(a.terminal_obs, b.terminal_obs)


def test_control_source_mask_switches_each_environment_at_its_own_step():
    cfg = PlantConfig()
    n = 4
    handover = np.array([0, 30, 60, 10_000])       # env k: baseline for handover[k] steps, then zeros
    core = RocketCore(cfg, n)
    obs = core.reset(seed=1)
    step = 0
    while not core.done.all():
        obs, *_ = core.step(np.zeros((n, 4)), use_baseline=step < handover)
        step += 1
    for k in range(n):
        single = RocketCore(cfg, 1)
        single.reset(seed=1, episode_ids=np.array([k]))
        s = 0
        while not single.done.all():
            single.step(np.zeros((1, 4)), use_baseline=np.array([s < handover[k]]))
            s += 1
        np.testing.assert_allclose(single.terminal_obs[0], core.terminal_obs[k], rtol=1e-12, atol=1e-9)
    assert not np.allclose(core.terminal_obs[1], core.terminal_obs[3])


def test_nan_actions_are_allowed_where_the_baseline_flies():
    core = RocketCore(PlantConfig(), 2)
    core.reset(seed=0)
    act = np.array([[np.nan] * 4, [0.0] * 4])
    core.step(act, use_baseline=np.array([True, False]))
    with pytest.raises(ValueError, match=r"\[0\]"):
        core.step(act, use_baseline=np.array([False, False]))


def test_gains_are_validated():
    with pytest.raises(ConfigError, match="gains.kv_lateral"):
        BaselineGains(kv_lateral=-1.0)
    with pytest.raises(ConfigError, match="touchdown_vy_mps"):
        BaselineGains(touchdown_vy_mps=-3.0)


def test_feed_forward_variant_uses_the_wind_and_only_it_is_told():
    cfg = PlantConfig()
    core = RocketCore(cfg, 8)
    obs = core.reset(seed=3)
    for _ in range(20):
        obs, *_ = core.step(np.zeros((8, 4)), use_baseline=np.ones(8, bool))
    ff = BaselineController(cfg, 8, wind_feedforward=True)
    plain = BaselineController(cfg, 8)
    assert ff.privileged and not plain.privileged
    ff.handover(None, core.applied)
    with_wind = ff.act(obs, wind=core.wind_mps)
    ff.reset()
    ff.handover(None, core.applied)
    calm = ff.act(obs, wind=np.zeros((8, 2)))
    assert np.abs(with_wind[:, :2] - calm[:, :2]).max() > 1e-3
    with pytest.raises(ValueError, match="wind"):
        ff.act(obs)


def test_stage_flag_is_latched_like_the_plants():
    """Once the measured vy reaches the switch speed the baseline stays in stage 2 (one engine: no roll
    command from the outer engines) even if vy falls back below it; reset() clears the latch."""
    cfg = PlantConfig()
    v_sw = cfg.engine.switch_vy_mps
    obs = RocketCore(cfg, 1).reset(seed=3)
    obs[:, 8] = 5.0                                  # a roll angle, so stage 1 commands roll
    fast, slow = obs.copy(), obs.copy()
    fast[:, 4] = v_sw - 5.0                          # faster than the switch speed: stage 1
    slow[:, 4] = v_sw + 1.0                          # the switch speed reached: stage 2
    ctl = BaselineController(cfg, 1)
    assert ctl.act(fast)[0, 2] != 0.0 and not ctl.stage2[0]
    ctl.act(slow)
    assert ctl.stage2[0]
    assert ctl.act(fast)[0, 2] == 0.0 and ctl.stage2[0]      # latched: vy back below v_sw changes nothing
    ctl.reset(np.array([0]))
    assert not ctl.stage2[0] and ctl.act(fast)[0, 2] != 0.0
