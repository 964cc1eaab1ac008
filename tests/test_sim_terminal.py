"""Episode endings: the landing interpolation, each termination reason, errors and reward."""

import numpy as np
import pytest

from sim.config import G0_MPS2, PlantConfig
from sim.core import RocketCore
from sim.terminal import Reason, normalized_errors, terminal_reward, y_min_m
from tests.sim_helpers import engines_off, fixed_initial, hold, vacuum


def _run(cfg: PlantConfig, action, n: int = 1, max_steps: int = 1000):
    core = RocketCore(cfg, n)
    core.reset(seed=0)
    for _ in range(max_steps):
        obs, reward, term, trunc, info = core.step(hold(action, n))
        if core.done.all():
            return core, obs, reward, term, trunc
    raise AssertionError("episode did not end")


def test_landing_is_interpolated_to_the_ground_crossing():
    y0, v0 = 30.0, -20.0
    cfg = engines_off(fixed_initial(vacuum(), y_m=y0, vy_mps=v0, pitch_rate_dps=0.0))
    core, obs, reward, term, trunc = _run(cfg, [0, 0, 0, -1])
    assert term[0] and not trunc[0] and core.reason[0] == Reason.LANDED
    t_cross = (-v0 - np.sqrt(v0 * v0 + 2 * G0_MPS2 * y0)) / -G0_MPS2
    # Linear interpolation within a 10 ms substep: error ≈ g·dt²/8 in time, far below the tolerances
    # (the overshoot alone would be up to g·dt = 0.1 m/s).
    assert obs[0, 4] == pytest.approx(v0 - G0_MPS2 * t_cross, abs=2e-3)
    assert core.time_s[0] == pytest.approx(np.ceil(t_cross / 0.1) * 0.1)
    e_max = max(abs(obs[0, 4] + 0.5) / 0.5, abs(obs[0, 0]) / 5.0, abs(obs[0, 3]) / 1.0)
    assert reward[0] == pytest.approx(max(3.5 - np.log(1 + 0.1 * e_max), 0.0))


def test_fuel_exhaustion_at_the_mass_floor():
    cfg = fixed_initial(vacuum(), mass_kg=40300.0, vy_mps=-300.0)
    core, obs, reward, term, _ = _run(cfg, [0, 0, 0, 1])
    assert core.reason[0] == Reason.FUEL_EXHAUSTION and term[0]
    assert reward[0] == 0.0
    assert core.terminal_mass_kg[0] <= cfg.terminal.mass_floor_kg + 10.0


def test_vertical_speed_reversal():
    cfg = fixed_initial(vacuum(), vy_mps=-20.0)
    core, obs, reward, term, _ = _run(cfg, [0, 0, 0, 1])
    assert core.reason[0] == Reason.SPEED_REVERSAL and term[0] and reward[0] == 0.0
    assert obs[0, 4] > 0.0 and obs[0, 1] > 1000.0


def test_kinematic_early_termination_only_when_enabled():
    base = fixed_initial(PlantConfig(), y_m=300.0, vy_mps=-300.0)
    core, *_ = _run(base.replace(termination={"early_termination": True}), [0, 0, 0, 1])
    assert core.reason[0] == Reason.EARLY_TERMINATION and core.time_s[0] == pytest.approx(0.1)
    core, *_ = _run(base, [0, 0, 0, 1])
    assert core.reason[0] == Reason.LANDED     # off by default: it crashes instead


def test_y_min_is_the_two_stage_stopping_distance():
    a1, a2, vsw = 40.0, 8.0, -60.0
    assert y_min_m(np.array([-60.0]), vsw, a1, a2)[0] == pytest.approx(3600 / 16)
    assert y_min_m(np.array([-300.0]), vsw, a1, a2)[0] == pytest.approx((90000 - 3600) / 80 + 3600 / 16)
    assert y_min_m(np.array([-10.0]), vsw, a1, a2)[0] == pytest.approx(100 / 16)


def test_time_limit_is_truncation_not_termination():
    cfg = PlantConfig().replace(timing={"time_limit_s": 1.0})
    core = RocketCore(cfg, 2)
    core.reset(seed=0)
    for k in range(10):
        obs, reward, term, trunc, info = core.step(np.zeros((2, 4)), use_baseline=np.ones(2, bool))
    assert trunc.all() and not term.any()
    assert (core.reason == Reason.TIME_LIMIT).all() and (reward == 0).all()


def test_finished_environments_stay_frozen():
    cfg = engines_off(fixed_initial(vacuum(), y_m=30.0, vy_mps=-20.0))
    core, obs, *_ = _run(cfg, [0, 0, 0, -1])
    y_frozen = core.Y.copy()
    obs2, reward, term, trunc, _ = core.step(hold([0, 0, 0, -1]))
    np.testing.assert_array_equal(core.Y, y_frozen)
    np.testing.assert_array_equal(obs2, obs)
    assert not term[0] and reward[0] == 0.0


def test_vy_error_is_one_sided():
    term = PlantConfig().terminal
    obs = np.zeros((5, 13))
    obs[:, 6] = 90.0
    obs[:, 4] = [-1.0, 0.0, -0.5, -1.01, 0.01]
    e = normalized_errors(obs, term)[:, 3]
    assert list(e <= 1.0) == [True, True, True, False, False]
    assert e[2] == 0.0


def test_terminal_reward_formula():
    cfg = PlantConfig()
    obs = np.zeros((2, 13))
    obs[:, 6] = 90.0
    obs[:, 4] = -0.5
    obs[0, 0] = 50.0          # x error 10 tolerances -> e_max = 10
    r = terminal_reward(obs, np.array([True, False]), cfg)
    assert r[0] == pytest.approx(3.5 - np.log(1 + 0.1 * 10))
    assert r[1] == 0.0
    obs[0, 0] = 5e6           # far away: clipped at zero, never negative
    assert terminal_reward(obs, np.array([True, True]), cfg)[0] == 0.0


def test_nan_action_raises_naming_the_environments_before_touching_state():
    core = RocketCore(PlantConfig(), 4)
    core.reset(seed=0)
    before = core.Y.copy()
    act = np.zeros((4, 4))
    act[1, 2] = np.nan
    act[3, 0] = np.inf
    with pytest.raises(ValueError, match=r"\[1, 3\]"):
        core.step(act)
    np.testing.assert_array_equal(core.Y, before)
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((3, 4)))


def test_y_min_with_the_touchdown_tolerance_is_zero_inside_it():
    a1, a2, vsw, tol = 40.0, 8.0, -60.0, 1.0
    v = np.array([-0.5, -1.0, -1.5, -10.0, -60.0, -300.0])
    y = y_min_m(v, vsw, a1, a2, 0.0, tol)
    assert y[0] == 0.0 and y[1] == 0.0                        # within tolerance: never cut
    assert y[2] == pytest.approx((2.25 - 1.0) / 16)          # distance to slow from 1.5 to 1 m/s
    assert y[3] == pytest.approx((100 - 1) / 16)
    assert y[4] == pytest.approx((3600 - 1) / 16)
    assert y[5] == pytest.approx((90000 - 3600) / 80 + (3600 - 1) / 16)
    # Always below the full-stop distance, by exactly v_tol²/(2 a_max2) outside the tolerance.
    y0 = y_min_m(v, vsw, a1, a2)
    assert np.all(y <= y0) and y0[3] - y[3] == pytest.approx(1 / 16)


@pytest.mark.parametrize("touchdown_speed", [0.5, 0.9, 0.99])
def test_early_termination_never_cuts_a_touchdown_within_the_speed_tolerance(touchdown_speed):
    # Free fall onto the ground at a speed just inside the 1 m/s tolerance (the edge): it must land.
    v0 = 0.3
    y0 = (touchdown_speed**2 - v0**2) / (2 * G0_MPS2)
    cfg = engines_off(fixed_initial(vacuum(), y_m=y0, vy_mps=-v0, pitch_rate_dps=0.0)).replace(
        termination={"early_termination": True})
    core, obs, reward, term, trunc = _run(cfg, [0, 0, 0, -1])
    assert core.reason[0] == Reason.LANDED
    assert -1.0 <= obs[0, 4] < 0 and obs[0, 4] == pytest.approx(-touchdown_speed, abs=0.01)


def test_early_termination_keeps_every_success_and_cuts_only_failures():
    # Baseline flights, the same episodes with the bound on and off: every success survives with the
    # same end state; each cut episode is one that failed without the bound, and it is cut earlier.
    from sim.evaluate import baseline_factory, run_episodes

    cfg = PlantConfig()
    off = run_episodes(cfg, baseline_factory, 600, seed=21)
    on = run_episodes(cfg.replace(termination={"early_termination": True}), baseline_factory, 600, seed=21)
    assert off["success"].sum() > 30
    np.testing.assert_array_equal(on["success"], off["success"])
    s = off["success"]
    np.testing.assert_array_equal(on["terminal_obs"][s], off["terminal_obs"][s])
    cut = on["reason"] == Reason.EARLY_TERMINATION
    assert cut.any() and not off["success"][cut].any()
    assert np.all(on["time_s"][cut] <= off["time_s"][cut])
