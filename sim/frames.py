"""Attitude kinematics in the paper's frame and the launch-vehicle Euler sequence.

World frame: origin on the ground, x north, y up, z east. Body frame: x along the long axis (base to
nose), y and z lateral. The body-to-world rotation is R = Rz(pitch) · Ry(yaw) · Rx(roll), so the body
axis points along (cos φ cos ψ, sin φ cos ψ, −sin ψ): vertical is φ = 90°, and the only singularity
is ψ = ±90°. Quaternions are (w, x, y, z), body to world, stored as rows of a (4, N) array.
"""

from __future__ import annotations

import numpy as np


def euler_to_quat(pitch_rad: np.ndarray, yaw_rad: np.ndarray, roll_rad: np.ndarray) -> np.ndarray:
    """q = qz(pitch) ⊗ qy(yaw) ⊗ qx(roll), returned as (4, N)."""
    cp, sp = np.cos(pitch_rad / 2), np.sin(pitch_rad / 2)
    cy, sy = np.cos(yaw_rad / 2), np.sin(yaw_rad / 2)
    cr, sr = np.cos(roll_rad / 2), np.sin(roll_rad / 2)
    w = cp * cy * cr + sp * sy * sr
    x = cp * cy * sr - sp * sy * cr
    y = cp * sy * cr + sp * cy * sr
    z = sp * cy * cr - cp * sy * sr
    return np.stack([w, x, y, z])


def quat_to_dcm(q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Body-to-world rotation entries (R00, R01, ..., R22) of a (4, N) quaternion array."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
        2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
        2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
    )


def dcm_to_euler(r: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pitch, yaw, roll) in rad from R = Rz(φ) Ry(ψ) Rx(γ); roll wrapped to (−π, π]."""
    r00, _, _, r10, _, _, r20, r21, r22 = r
    pitch = np.arctan2(r10, r00)
    yaw = np.arcsin(np.clip(-r20, -1.0, 1.0))
    roll = np.arctan2(r21, r22)
    roll = np.where(roll <= -np.pi, np.pi, roll)     # (−π, π]: atan2(−0.0, x<0) gives −π
    return pitch, yaw, roll


def body_rates_to_euler_rates(p: np.ndarray, q: np.ndarray, r: np.ndarray, yaw: np.ndarray,
                              roll: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler-angle rates (φ̇, ψ̇, γ̇) from body rates (about body x, y, z).

    From ω_b = Rxᵀ Ryᵀ (0, 0, φ̇) + Rxᵀ (0, ψ̇, 0) + (γ̇, 0, 0):
    p = γ̇ − φ̇ sin ψ,  q = φ̇ cos ψ sin γ + ψ̇ cos γ,  r = φ̇ cos ψ cos γ − ψ̇ sin γ.
    """
    sg, cg = np.sin(roll), np.cos(roll)
    sy, cy = np.sin(yaw), np.cos(yaw)
    pitch_rate = (q * sg + r * cg) / cy
    yaw_rate = q * cg - r * sg
    roll_rate = p + pitch_rate * sy
    return pitch_rate, yaw_rate, roll_rate


def euler_rates_to_body_rates(pitch_rate: np.ndarray, yaw_rate: np.ndarray, roll_rate: np.ndarray,
                              yaw: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Inverse of body_rates_to_euler_rates, as a (3, N) array."""
    sg, cg = np.sin(roll), np.cos(roll)
    sy, cy = np.sin(yaw), np.cos(yaw)
    p = roll_rate - pitch_rate * sy
    q = pitch_rate * cy * sg + yaw_rate * cg
    r = pitch_rate * cy * cg - yaw_rate * sg
    return np.stack([p, q, r])
