"""The braking-aware guide (sim.guide): its lateral law on hand-computed cases (the braking limit and the
position time constant, the centre-of-mass state), a pure vertical descent, a lateral offset nulled before
touchdown, the tilt limit respected, the told-the-wind variant feeding forward only the wind's part, and
rajs-eval's names for both."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.baseline import BaselineController
from sim.config import ConfigError, PlantConfig
from sim.core import RocketCore
from sim.evaluate import BUILTIN_POLICIES, run_episodes
from sim.guide import BrakingGuide, GuideGains
from tests.sim_helpers import fixed_initial


def _obs(n: int = 1, **values: float) -> np.ndarray:
    names = ("x", "y", "z", "vx", "vy", "vz", "pitch", "yaw", "roll", "pitch_rate", "yaw_rate", "roll_rate", "axial")
    base = dict(y=1000.0, vy=-100.0, pitch=90.0, axial=10.0)
    return np.tile([float(values.get(k, base.get(k, 0.0))) for k in names], (n, 1))


def test_the_reference_is_the_position_law_far_from_the_braking_limit_and_the_braking_law_at_it():
    cfg = PlantConfig().replace(aero={"enabled": False})
    g = GuideGains()
    ctl = BrakingGuide(cfg, 1, g)
    # axial load 10 m/s², no aerodynamics: a_lat = 10·tan(tilt_max), planned braking a_b = braking_share·a_lat
    obs = _obs(x=100.0, y=1000.0, axial=10.0)
    tau = max(g.tau_fraction * ctl.time_to_go(np.array([1000.0]))[0], g.tau_min_s)
    a_b = g.braking_share * 10.0 * math.tan(math.radians(g.tilt_max_deg))
    assert 100.0 / tau < math.sqrt(2 * a_b * 100.0)                  # the position law binds here
    vx, vz = ctl.lateral_velocity_reference(obs, obs[:, 12], np.zeros(1, bool))
    assert vx[0] == pytest.approx(-100.0 / tau, rel=1e-12) and vz[0] == 0.0
    # axial load 2 m/s² (a throttled-down single engine), 600 m out at 1500 m: the braking limit binds
    obs = _obs(x=-360.0, z=480.0, y=1500.0, axial=2.0)
    tau = max(g.tau_fraction * ctl.time_to_go(np.array([1500.0]))[0], g.tau_min_s)
    a_b = g.braking_share * 2.0 * math.tan(math.radians(g.tilt_max_deg))
    v_brake = math.sqrt(2 * a_b * 600.0)
    assert v_brake < 600.0 / tau
    vx, vz = ctl.lateral_velocity_reference(obs, obs[:, 12], np.zeros(1, bool))
    assert math.hypot(vx[0], vz[0]) == pytest.approx(v_brake, rel=1e-12)
    assert (vx[0], vz[0]) == pytest.approx((360.0 / 600.0 * v_brake, -480.0 / 600.0 * v_brake), rel=1e-12)
    # over the pad: no lateral reference at all
    vx, vz = ctl.lateral_velocity_reference(_obs(), np.full(1, 10.0), np.zeros(1, bool))
    assert vx[0] == 0.0 and vz[0] == 0.0


def test_the_lateral_loop_closes_on_the_centre_of_mass():
    cfg = PlantConfig()
    ctl = BrakingGuide(cfg, 1)
    m = np.array([45_000.0])
    x_cg = cfg.vehicle.cg_height_m(m)[0] if np.ndim(cfg.vehicle.cg_height_m(m)) else cfg.vehicle.cg_height_m(m)
    obs = _obs(x=10.0, z=-4.0, vx=2.0, vz=1.0, pitch=80.0, yaw=3.0, pitch_rate=2.0, yaw_rate=-1.0)
    lat = ctl.lateral_state(obs, m)
    assert lat[0, 0] == pytest.approx(10.0 + x_cg * math.radians(10.0), rel=1e-12)
    assert lat[0, 2] == pytest.approx(-4.0 - x_cg * math.radians(3.0), rel=1e-12)
    assert lat[0, 3] == pytest.approx(2.0 - x_cg * math.radians(2.0), rel=1e-12)
    assert lat[0, 5] == pytest.approx(1.0 + x_cg * math.radians(1.0), rel=1e-12)
    assert np.array_equal(lat[:, [1, 4, 6, 7, 8, 9, 10, 11, 12]], obs[:, [1, 4, 6, 7, 8, 9, 10, 11, 12]])
    # the baseline closes on the observation itself
    assert BaselineController(cfg, 1).lateral_state(obs, m) is obs


def _fly(cfg: PlantConfig, ctl, n: int, seed: int = 0):
    core = RocketCore(cfg, n)
    obs = core.reset(seed, np.arange(n))
    tilts, refs = [], []
    while not core.done.all():
        lat = ctl.lateral_state(obs, ctl.mass_kg)
        refs.append(np.hypot(*ctl.lateral_velocity_reference(lat, np.maximum(obs[:, 12], 1.0), ctl.stage2)))
        obs, *_ = core.step(ctl.act(obs))
        tilts.append(np.maximum(np.abs(ctl.tilt_x), np.abs(ctl.tilt_z)))
    return core.episode_results(np.arange(n)), np.array(tilts), np.array(refs)


def test_a_pure_vertical_descent_lands_with_no_lateral_command():
    cfg = fixed_initial(PlantConfig().replace(wind={"enabled": False}), x_m=0.0, z_m=0.0, vx_mps=0.0, vz_mps=0.0)
    res, tilts, refs = _fly(cfg, BrakingGuide(cfg, 2), 2)
    assert res["success"].all(), res["normalized_error"]
    assert np.abs(res["physical_error"][:, [0, 1, 2, 4]]).max() < 0.01   # x, z, vx, vz stay at zero
    assert refs.max() < 1e-3


def test_a_lateral_offset_is_nulled_before_touchdown_within_the_tilt_limit():
    # 400 m out and moving away at 20 m/s: the baseline lands long; the guide brakes in time
    cfg = fixed_initial(PlantConfig().replace(wind={"enabled": False}), x_m=400.0, z_m=0.0, vx_mps=20.0,
                        vz_mps=0.0)
    res, tilts, _ = _fly(cfg, BrakingGuide(cfg, 1), 1)
    assert res["landed"][0] and res["success"][0], res["normalized_error"]
    assert abs(res["physical_error"][0, 0]) < 5.0 and abs(res["physical_error"][0, 2]) < 1.0   # x, vx
    assert tilts.max() <= math.radians(GuideGains().tilt_max_deg) + 1e-12
    base = run_episodes(cfg, lambda c, n: BaselineController(c, n), 1, 0)
    assert not base["success"][0]


def test_the_told_the_wind_variant_feeds_forward_only_the_winds_part():
    cfg = PlantConfig()
    ctl = BrakingGuide(cfg, 3, wind_feedforward=True)
    assert ctl.privileged and not BrakingGuide(cfg, 3).privileged
    obs = _obs(3, vx=5.0, vz=-2.0, y=800.0)
    ax, az, (tx, tz) = ctl.aero_feedforward(obs, np.zeros((3, 2)), np.full(3, 45_000.0))
    assert np.all(ax == 0) and np.all(az == 0) and np.all(tx == 0) and np.all(tz == 0)
    ax, az, _ = ctl.aero_feedforward(obs, np.tile([10.0, 0.0], (3, 1)), np.full(3, 45_000.0))
    assert np.all(ax != 0)


def test_rajs_eval_names_both_variants_and_the_gains_are_validated():
    assert {"guide", "guide-wind"} <= set(BUILTIN_POLICIES)
    res = run_episodes(PlantConfig(), BUILTIN_POLICIES["guide-wind"][0], 16, 3)
    assert res["landed"].mean() >= 0.75            # it flies (held out it lands 0.98: README)
    with pytest.raises(ConfigError, match="braking_share"):
        GuideGains(braking_share=0.0)
