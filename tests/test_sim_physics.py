"""Physics against closed forms."""

import numpy as np
import pytest

from sim.config import G0_MPS2, PlantConfig
from sim.core import RocketCore
from sim.frames import quat_to_dcm
from sim.measure import measure_a_max
from tests.sim_helpers import engines_off, fixed_initial, hold, vacuum


def test_free_fall_matches_closed_form():
    cfg = engines_off(fixed_initial(vacuum(), y_m=2000.0, vy_mps=-100.0, x_m=10.0, vx_mps=3.0,
                                    pitch_rate_dps=0.0))
    core = RocketCore(cfg, 1)
    obs0 = core.reset(seed=0)
    for _ in range(50):
        obs, *_ = core.step(hold([0, 0, 0, -1]))
    t = 5.0
    assert obs[0, 1] == pytest.approx(obs0[0, 1] + obs0[0, 4] * t - 0.5 * G0_MPS2 * t * t, abs=1e-6)
    assert obs[0, 4] == pytest.approx(obs0[0, 4] - G0_MPS2 * t, abs=1e-9)
    assert obs[0, 0] == pytest.approx(obs0[0, 0] + obs0[0, 3] * t, abs=1e-6)
    assert core.Y[13, 0] == pytest.approx(cfg.initial.mass_kg[0], abs=1e-9)   # no thrust, no mass flow


def test_full_thrust_vertical_deceleration_is_the_rocket_equation():
    # Vertical, no aero, a near-instant engine: the CoM follows v(t) = v0 + c·ln(m0/m(t)) − g·t with
    # c = Isp·g0; the observed base moves slower by the CoM's climb in the body, ẋ_cg = (dx_cg/dm)·ṁ.
    cfg = fixed_initial(vacuum(), vy_mps=-300.0).replace(engine={"thrust_lag_s": 1e-4})
    core = RocketCore(cfg, 1)
    obs0 = core.reset(seed=0)
    e, v = cfg.engine, cfg.vehicle
    c = e.isp_s * G0_MPS2
    mdot = 3 * e.max_thrust_per_engine_n / c
    m0 = cfg.initial.mass_kg[0]

    def cg_rate(m: float, flow: float) -> float:
        return (v.cg_propellant_m - v.cg_height_m(m)) / m * -flow

    v_cm0 = obs0[0, 4] + cg_rate(m0, mdot * e.throttle_floor)
    for k in range(1, 41):
        obs, *_ = core.step(hold([0, 0, 0, 1]))
        assert not core.stage2[0]
        t = 0.1 * k
        m = m0 - mdot * t
        # The first substep starts from the throttle floor (lag 1e-4 s): its impulse deficit is tiny.
        expected = v_cm0 + c * np.log(m0 / m) - G0_MPS2 * t - cg_rate(m, mdot)
        assert obs[0, 4] == pytest.approx(expected, abs=0.02)
        assert core.Y[13, 0] == pytest.approx(m, abs=mdot * 0.01)


def test_observed_base_velocity_is_the_derivative_of_the_observed_position():
    cfg = PlantConfig().replace(timing={"control_period_s": 0.01})
    core = RocketCore(cfg, 3)
    obs = [core.reset(seed=2)]
    for _ in range(400):
        o, *_ = core.step(np.zeros((3, 4)), use_baseline=np.ones(3, bool))
        obs.append(o)
    obs = np.array(obs[100:])          # past the start-up transient of the lags
    central = (obs[2:, :, 0:3] - obs[:-2, :, 0:3]) / 0.02
    np.testing.assert_allclose(central, obs[1:-1, :, 3:6], atol=0.02)


def test_measured_a_max_matches_thrust_over_mass():
    # In vacuum the peak deceleration of stage 1 is the thrust over the lightest stage-1 mass, less g.
    a1, a2 = measure_a_max(vacuum())
    e = PlantConfig().engine
    assert 38.0 < a1 < 48.0 and 7.0 < a2 < 10.0     # the paper's 40 and 8 m/s² class
    # In vacuum the stage-1 peak is 3·T/m_end − g at the mass where the switch comes (within 1 %).
    m_end = 3 * e.max_thrust_per_engine_n / (a1 + G0_MPS2)
    assert 44000.0 < m_end < 47000.0


def test_default_early_termination_bound_is_not_below_the_measured_a_max():
    from sim.measure import measure_a_max_envelope

    a1, a2 = measure_a_max_envelope()
    term = PlantConfig().termination
    assert term.a_max1_mps2 >= a1 and term.a_max2_mps2 >= a2


@pytest.mark.parametrize("start", [{}, {"vy_mps": -350.0, "y_m": 1990.0, "mass_kg": 49500.0},
                                   {"vy_mps": -250.0, "y_m": 2010.0, "mass_kg": 50500.0}])
def test_early_termination_never_cuts_off_a_feasible_landing(start):
    # The latest-ignition full-thrust burn stops just above the ground: feasible by construction,
    # and the path that hugs the bound most closely. With early termination on it must still stop.
    from sim.measure import minimum_burn
    from sim.terminal import Reason

    t_ignite = minimum_burn(**start)["ignition_s"]
    cfg = fixed_initial(PlantConfig(), **start).replace(
        wind={"enabled": False}, termination={"early_termination": True}, timing={"control_period_s": 0.01})
    core = RocketCore(cfg, 1)
    core.reset(seed=0)
    while not core.done[0]:
        core.step(hold([0, 0, 0, 1.0 if core.time_s[0] >= t_ignite else -1.0]))
    assert core.reason[0] == Reason.SPEED_REVERSAL      # it stopped: never cut off as impossible
    assert core.terminal_obs[0, 1] < 5.0                  # and it was the tightest such burn


def _momentum_drift(substep_s: float) -> tuple[float, float]:
    cfg = engines_off(fixed_initial(vacuum(), pitch_rate_dps=3.0, yaw_rate_dps=-2.0, roll_rate_dps=40.0,
                                    yaw_deg=10.0)).replace(timing={"max_substep_s": substep_s})
    core = RocketCore(cfg, 1)
    core.reset(seed=0)
    v, m = cfg.vehicle, cfg.initial.mass_kg[0]
    inertia = np.array([v.inertia_roll_kgm2(m), v.inertia_perp_kgm2(m), v.inertia_perp_kgm2(m)])

    def momentum() -> np.ndarray:
        r = np.array([x[0] for x in quat_to_dcm(core.Y[6:10])]).reshape(3, 3)
        return r @ (inertia * core.Y[10:13, 0])

    l0 = momentum()
    w0 = core.Y[10:13, 0].copy()
    for _ in range(100):
        core.step(hold([0, 0, 0, -1]))
    precession = float(np.abs(core.Y[10:13, 0] - w0).max())
    assert np.linalg.norm(core.Y[6:10, 0]) == pytest.approx(1.0, abs=1e-12)
    return float(np.linalg.norm(momentum() - l0) / np.linalg.norm(l0)), precession


def test_torque_free_rotation_conserves_angular_momentum():
    drift, precession = _momentum_drift(0.01)
    assert precession > 1e-3          # the body rates precess (gyroscopic coupling is exercised) ...
    assert drift < 1e-4               # ... while the world-frame angular momentum stays put
    finer, _ = _momentum_drift(0.005)
    assert finer < drift / 3          # and the residual is integration error of a second-order method


def test_mass_lost_equals_integral_of_mass_flow():
    # The spy recomputes ṁ = T/(Isp·g0) from the engine states the plant hands to its force model,
    # independently of the plant's own mass-flow expression, through the stage switch and its decay.
    cfg = PlantConfig()
    core = RocketCore(cfg, 3)
    core.reset(seed=4)
    m0 = core.Y[13].copy()
    flow = np.zeros(3)
    original = core._substep_context
    e = cfg.engine

    def spy(delta, thrust_centre, thrust_outer):
        thrust = (thrust_centre + 2.0 * thrust_outer) * e.max_thrust_per_engine_n
        flow[:] += np.where(core.done, 0.0, thrust / (e.isp_s * G0_MPS2)) * core.dt
        return original(delta, thrust_centre, thrust_outer)

    core._substep_context = spy
    for _ in range(120):
        core.step(np.zeros((3, 4)), use_baseline=np.ones(3, bool))
        if core.done.any():
            break
    assert core.stage2.all()
    np.testing.assert_allclose(m0 - core.Y[13], flow, rtol=1e-10)


def test_gimbal_channels_act_on_pitch_yaw_and_roll():
    cfg = fixed_initial(vacuum())
    for channel, obs_index in ((0, 6), (1, 7), (2, 8)):
        for sign in (1.0, -1.0):
            core = RocketCore(cfg, 1)
            obs0 = core.reset(seed=0)
            command = [0.0, 0.0, 0.0, 0.0]
            command[channel] = sign
            for _ in range(10):
                obs, *_ = core.step(hold(command))
            moved = obs[0, 6:9] - obs0[0, 6:9]
            assert np.sign(moved[obs_index - 6]) == sign and abs(moved[obs_index - 6]) > 1.0
            others = np.delete(moved, obs_index - 6)
            assert np.abs(others).max() < 0.05 * abs(moved[obs_index - 6])


@pytest.mark.parametrize("cp_above_base_m, stable", [(22.0, True), (5.0, False)])
def test_tail_first_flight_is_stable_with_the_centre_of_pressure_above_the_com(cp_above_base_m, stable):
    cfg = engines_off(fixed_initial(PlantConfig().replace(wind={"enabled": False},
                                                         aero={"cp_above_base_m": cp_above_base_m}),
                                    pitch_deg=88.0, vy_mps=-250.0, vx_mps=0.0, pitch_rate_dps=0.0))
    core = RocketCore(cfg, 1)
    core.reset(seed=0)
    pitch = []
    for _ in range(30):
        obs, *_ = core.step(hold([0, 0, 0, -1]))
        pitch.append(obs[0, 6])
    # Falling straight down, 2° off the flow: stable weathercocks back toward 90°, unstable diverges.
    excursion = np.abs(np.array(pitch) - 90.0).max()
    assert (excursion <= 2.0 + 1e-9) == stable and (excursion > 4.0) == (not stable), excursion
    assert (abs(pitch[3] - 90.0) < 2.0) == stable


def test_halving_the_substep_changes_terminal_states_by_under_a_tenth_of_the_tolerances():
    from sim.evaluate import baseline_factory, run_episodes
    from sim.terminal import CONSTRAINED, targets_and_ranges

    cfg = PlantConfig()
    fine = cfg.replace(timing={"max_substep_s": 0.005})
    a = run_episodes(cfg, baseline_factory, 64, seed=5)
    b = run_episodes(fine, baseline_factory, 64, seed=5)
    assert (a["reason"] == b["reason"]).all()
    _, ranges = targets_and_ranges(cfg.terminal)
    idx = [i for _, i in CONSTRAINED]
    diff = np.abs(a["terminal_obs"][:, idx] - b["terminal_obs"][:, idx]) / ranges
    assert diff.max() < 0.1, diff.max(axis=0)
