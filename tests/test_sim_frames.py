"""Attitude conventions: the launch-vehicle sequence, Euler rates and the roll wrap."""

import numpy as np

from sim.frames import (body_rates_to_euler_rates, dcm_to_euler, euler_rates_to_body_rates, euler_to_quat,
                        quat_to_dcm)


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def test_quaternion_is_rz_ry_rx_and_round_trips():
    rng = np.random.default_rng(0)
    pitch, yaw, roll = rng.uniform(-3, 3, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-3, 3, 50)
    r = np.array(quat_to_dcm(euler_to_quat(pitch, yaw, roll)))
    for k in range(50):
        np.testing.assert_allclose(r[:, k].reshape(3, 3), _rz(pitch[k]) @ _ry(yaw[k]) @ _rx(roll[k]), atol=1e-12)
    p2, y2, g2 = dcm_to_euler(tuple(r))
    np.testing.assert_allclose(np.angle(np.exp(1j * (p2 - pitch))), 0, atol=1e-9)
    np.testing.assert_allclose(y2, yaw, atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (g2 - roll))), 0, atol=1e-9)


def test_vertical_is_pitch_ninety():
    r = quat_to_dcm(euler_to_quat(np.array([np.pi / 2]), np.array([0.0]), np.array([0.0])))
    np.testing.assert_allclose([r[0][0], r[3][0], r[6][0]], [0, 1, 0], atol=1e-15)   # body axis = world y


def test_euler_rates_round_trip_and_match_finite_differences():
    rng = np.random.default_rng(1)
    yaw, roll = rng.uniform(-1.2, 1.2, 20), rng.uniform(-3, 3, 20)
    rates = rng.normal(size=(3, 20))
    body = euler_rates_to_body_rates(*rates, yaw, roll)
    np.testing.assert_allclose(body_rates_to_euler_rates(*body, yaw, roll), rates, atol=1e-12)
    # Finite difference of the Euler angles of R(t + h) = R(t)·exp(h·[ω]×).
    pitch = rng.uniform(-3, 3, 20)
    h = 1e-6
    for k in range(20):
        r0 = _rz(pitch[k]) @ _ry(yaw[k]) @ _rx(roll[k])
        w = body[:, k]
        skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        r1 = r0 @ (np.eye(3) + h * skew + 0.5 * h * h * skew @ skew)
        e0 = np.array(dcm_to_euler(tuple(r0.reshape(9, 1))))[:, 0]
        e1 = np.array(dcm_to_euler(tuple(r1.reshape(9, 1))))[:, 0]
        np.testing.assert_allclose(np.angle(np.exp(1j * (e1 - e0))) / h, rates[:, k], atol=1e-4)


def test_roll_is_wrapped_to_minus_180_exclusive():
    r = [np.array([v]) for v in (1.0, 0, 0, 0, -1.0, 0, 0, -0.0, -1.0)]     # roll of exactly 180°
    _, _, roll = dcm_to_euler(tuple(r))
    assert roll[0] == np.pi
