"""Terminal constraints of Table I: errors, success and the paper's log-proximity reward."""

from __future__ import annotations

import enum

import numpy as np

from .config import PlantConfig, RewardConfig, TerminalConfig


class Reason(enum.IntEnum):
    """Why an episode ended (0 while it runs)."""

    RUNNING = 0
    LANDED = 1
    FUEL_EXHAUSTION = 2
    SPEED_REVERSAL = 3
    EARLY_TERMINATION = 4   # kinematic impossibility y <= y_min(vy), a training-time option
    TIME_LIMIT = 5          # reported as truncation, not termination


# Observation layout shared by the plant, the controllers and the exported C.
OBS_NAMES = ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "pitch_deg", "yaw_deg", "roll_deg",
             "pitch_rate_dps", "yaw_rate_dps", "roll_rate_dps", "axial_load_mps2")
OBS_DIM = len(OBS_NAMES)
ACTION_NAMES = ("pitch_gimbal", "yaw_gimbal", "roll_gimbal", "throttle")
ACTION_DIM = len(ACTION_NAMES)

# The constrained terminal states (Table I): name, observation index.
CONSTRAINED = (("x", 0), ("z", 2), ("vx", 3), ("vy", 4), ("vz", 5), ("pitch", 6), ("yaw", 7),
               ("pitch_rate", 9), ("yaw_rate", 10))
CONSTRAINED_NAMES = tuple(n for n, _ in CONSTRAINED)
_CONSTRAINED_IDX = np.array([i for _, i in CONSTRAINED])


def targets_and_ranges(term: TerminalConfig) -> tuple[np.ndarray, np.ndarray]:
    """s_target and s_range per constrained state; vy's one-sided [vy_min, vy_max] becomes its centre ± half."""
    vy_target = 0.5 * (term.vy_min_mps + term.vy_max_mps)
    vy_range = 0.5 * (term.vy_max_mps - term.vy_min_mps)
    targets = np.array([0.0, 0.0, 0.0, vy_target, 0.0, 90.0, 0.0, 0.0, 0.0])
    ranges = np.array([term.x_m, term.z_m, term.vx_mps, vy_range, term.vz_mps, term.pitch_deg,
                       term.yaw_deg, term.pitch_rate_dps, term.yaw_rate_dps])
    return targets, ranges


def normalized_errors(terminal_obs: np.ndarray, term: TerminalConfig) -> np.ndarray:
    """e = |s_T − s_target| / s_range, shape (N, 9); e <= 1 exactly when the constraint holds."""
    targets, ranges = targets_and_ranges(term)
    return np.abs(terminal_obs[:, _CONSTRAINED_IDX] - targets) / ranges


def physical_errors(terminal_obs: np.ndarray) -> np.ndarray:
    """Errors in physical units (m, m/s, deg, deg/s) as Table III reports them; vy's is the touchdown
    speed |vy|, whose tolerance is 1 m/s, the others |s − target| against their Table I range."""
    s = terminal_obs[:, _CONSTRAINED_IDX]
    targets = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0])
    return np.abs(s - targets)


def success(terminal_obs: np.ndarray, landed: np.ndarray, term: TerminalConfig) -> np.ndarray:
    return landed & np.all(normalized_errors(terminal_obs, term) <= 1.0, axis=1)


def terminal_reward(terminal_obs: np.ndarray, landed: np.ndarray, cfg: PlantConfig) -> np.ndarray:
    """r_T = max(b − log(1 + p·max e), 0) on landings, zero on every other ending."""
    rew: RewardConfig = cfg.reward
    e_max = normalized_errors(terminal_obs, cfg.terminal).max(axis=1)
    r = np.maximum(rew.b - np.log1p(rew.p * e_max), 0.0)
    return np.where(landed, r, 0.0)


def y_min_m(vy_mps: np.ndarray, switch_vy_mps: float, a_max1: float, a_max2: float,
            tail_dv_mps: np.ndarray | float = 0.0, touchdown_vy_tol_mps: float = 0.0) -> np.ndarray:
    """The paper's two-stage kinematic bound, as the least altitude from which a landing within the
    touchdown-speed tolerance v_tol (Table I: |vy| <= 1 m/s) can still be reached:

        y_min = (vy² − v_sw²)/(2 a_max1) + (v_sw² − v_tol²)⁺/(2 a_max2)   for vy <= v_sw,
        y_min = (vy² − v_tol²)⁺/(2 a_max2)                                for v_sw < vy < 0,

    with the speed the outer engines' thrust decay can still remove after the switch (tail_dv)
    taken off the single-engine part as if it came at once (its best case), so that the bound stays a
    true impossibility bound. v_tol = 0 gives the paper's stopping distance; with v_tol = 0 every
    touchdown at a non-zero speed would be cut just above the ground, successful ones included.
    """
    v_sw = abs(switch_vy_mps)
    v_tol2 = float(touchdown_vy_tol_mps) ** 2
    stage1 = (vy_mps**2 - v_sw**2) / (2 * a_max1) + np.maximum(
        np.maximum(v_sw - tail_dv_mps, 0.0) ** 2 - v_tol2, 0.0) / (2 * a_max2)
    stage2 = np.maximum(np.maximum(np.abs(vy_mps) - tail_dv_mps, 0.0) ** 2 - v_tol2, 0.0) / (2 * a_max2)
    return np.where(vy_mps <= switch_vy_mps, stage1, np.where(vy_mps < 0, stage2, 0.0))
