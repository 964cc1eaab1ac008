"""Baseline controller: reference trajectories plus PID loops, batched, on the 13 observations only.

Vertical: a three-segment descent profile vy_ref(y) (planned decelerations a1 with three engines
down to v_sw, where the stage switch happens, a2 with one down to a terminal gate, then an
exponential approach to the touchdown speed) tracked through the commanded axial load; an
integral loop on the measured axial load sets the throttle, so no mass knowledge is needed.
Lateral: a velocity reference −position/τ (τ a fraction of the planned time to go) tracked by a PI
velocity loop gives a desired lateral acceleration, turned into a tilt of the thrust axis (pitch
about z moves x, yaw moves z), limited by the aerodynamic normal force and narrowed near the ground.
Attitude: cascade angle → rate → angular acceleration, capped at the gimbal authority estimated from
the axial load, mapped to body-axis gimbal channels through the roll angle. Roll: PD while the outer
engines burn.

The wind is unobserved. `wind_feedforward=True` (rajs-eval's `baseline-ff`) is the baseline with
nominal-aerodynamics feed-forward, told the true wind: it cancels the nominal aerodynamic lateral force
and moment it predicts from the air-relative velocity. It gains as much with the wind off, so what it
gains comes from feeding forward the nominal aerodynamics, not from knowing the wind.

The stage flag is latched as the plant latches it: set once the measured vy reaches the switch
speed, cleared only by reset().
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .atmosphere import isa
from .config import G0_MPS2, ConfigError, PlantConfig

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class BaselineGains:
    a1_ref_mps2: float = 28.0         # planned stage-1 deceleration (a_max1 ≈ 40: margin for the loop)
    a2_ref_mps2: float = 4.0          # planned stage-2 deceleration (a_max2 ≈ 8)
    touchdown_vy_mps: float = -0.5    # profile end point: centre of the [−1, 0] window
    gate_vy_mps: float = -2.0         # terminal gate: the constant-deceleration segment ends here
    gate_altitude_m: float = 4.0
    kv_vertical: float = 1.2          # 1/s, velocity error to acceleration
    ki_vertical: float = 0.15         # 1/s², integral of velocity error
    k_axial: float = 0.6              # per step, integral gain of the axial-load throttle loop
    tau_fraction: float = 0.5         # lateral position time constant as a fraction of the time to go
    tau_min_s: float = 4.0            # its floor near the ground
    kv_lateral: float = 1.0           # 1/s, lateral velocity error to acceleration (three engines)
    kv_lateral_stage2: float = 0.3    # 1/s, the same with the centre engine only
    ki_lateral: float = 0.03          # 1/s², integral of the lateral velocity error
    tilt_max_deg: float = 15.0
    tilt_min_deg: float = 1.5         # tilt limit at the ground
    tilt_narrow_m: float = 100.0      # altitude over which the tilt limit narrows to tilt_min
    tilt_rate_dps: float = 10.0       # slew limit of the commanded tilt
    att_kp: float = 1.2               # 1/s, attitude error to rate command
    att_krate: float = 8.0            # 1/s, rate error to angular acceleration
    authority_use: float = 0.95       # fraction of the gimbal authority the attitude loop may demand
    roll_wn_radps: float = 2.0
    roll_zeta: float = 0.8

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ConfigError(f"gains.{f.name}: must be finite")
            if not f.name.endswith("vy_mps") and v < 0:
                raise ConfigError(f"gains.{f.name}: must be >= 0, got {v}")
        if not self.gate_vy_mps < self.touchdown_vy_mps < 0:
            raise ConfigError("gains.touchdown_vy_mps: need gate_vy_mps < touchdown_vy_mps < 0")
        if not self.gate_altitude_m > 0:
            raise ConfigError("gains.gate_altitude_m: must be > 0")
        for name in ("a1_ref_mps2", "a2_ref_mps2"):     # the descent profile divides by them
            if not getattr(self, name) > 0:
                raise ConfigError(f"gains.{name}: must be > 0, got {getattr(self, name)}")


class BaselineController:
    """Batched PID baseline; usable as a policy (act on observations) and inside the plant."""

    def __init__(self, config: PlantConfig, num_envs: int, gains: BaselineGains | None = None,
                 wind_feedforward: bool = False):
        self.config = config
        self.gains = gains if gains is not None else BaselineGains()
        self.num_envs = num_envs
        self.wind_feedforward = wind_feedforward
        self.dt = config.timing.control_period_s
        self.int_vy = np.zeros(num_envs)
        self.int_vx = np.zeros(num_envs)
        self.int_vz = np.zeros(num_envs)
        self.tilt_x = np.zeros(num_envs)
        self.tilt_z = np.zeros(num_envs)
        self.mass_kg = np.full(num_envs, config.initial.mass_kg[0])
        self.last_action = np.zeros((num_envs, 4))
        self.stage2 = np.zeros(num_envs, dtype=bool)   # latched: the outer engines are off
        g, e = self.gains, config.engine
        self._v_sw = e.switch_vy_mps
        self._y_sw = g.gate_altitude_m + (e.switch_vy_mps**2 - g.gate_vy_mps**2) / (2 * g.a2_ref_mps2)
        v = config.vehicle
        self._ref_area = math.pi * v.diameter_m**2 / 4
        self._crossflow = config.aero.crossflow_drag_coeff * v.length_m * v.diameter_m / self._ref_area
        self.reset()

    @property
    def privileged(self) -> bool:
        """True for the feed-forward variant, which is told the true wind (for its aerodynamics feed-forward)."""
        return self.wind_feedforward

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        idx = slice(None) if env_indices is None else env_indices
        for arr in (self.int_vy, self.int_vx, self.int_vz, self.tilt_x, self.tilt_z):
            arr[idx] = 0.0
        self.mass_kg[idx] = self.config.initial.mass_kg[0]
        self.last_action[idx] = np.array([0.0, 0.0, 0.0, -1.0])
        self.stage2[idx] = False

    STATE = ("int_vy", "int_vx", "int_vz", "tilt_x", "tilt_z", "mass_kg", "last_action", "stage2")
    """The per-environment arrays: everything the next command depends on besides the observation."""

    def state(self) -> dict[str, np.ndarray]:
        """Copies of the per-environment state arrays (STATE), e.g. for a checkpoint."""
        return {k: getattr(self, k).copy() for k in self.STATE}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore what state() returned (the arrays' first dimension becomes the number of environments)."""
        for k in self.STATE:
            setattr(self, k, np.array(state[k], dtype=getattr(self, k).dtype))
        self.num_envs = int(self.mass_kg.shape[0])

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the environments `keep` (indices, in that order)."""
        self.set_state({k: v[keep] for k, v in self.state().items()})

    def peek(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """act(obs) without advancing the state: the command it would give now."""
        saved = self.state()
        try:
            return self.act(obs, wind)
        finally:
            self.set_state(saved)

    def vy_reference(self, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vy_ref m/s, planned deceleration m/s²) of the descent profile at altitude y.

        Three segments: constant deceleration a1 down to v_sw (three engines), constant deceleration
        a2 down to the terminal gate (y_gate, v_gate), then a gentle exponential approach from the
        gate to the touchdown speed, so that the loop is settled when the legs touch.
        """
        g = self.gains
        h = np.maximum(y_m, 0.0)
        v_gate, v_td = abs(g.gate_vy_mps), abs(g.touchdown_vy_mps)
        k_gate = (v_gate - v_td) / g.gate_altitude_m
        final = v_td + k_gate * h
        low = np.sqrt(v_gate**2 + 2 * g.a2_ref_mps2 * np.maximum(h - g.gate_altitude_m, 0.0))
        high = np.sqrt(self._v_sw**2 + 2 * g.a1_ref_mps2 * np.maximum(h - self._y_sw, 0.0))
        speed = np.where(h > self._y_sw, high, np.where(h > g.gate_altitude_m, low, final))
        decel = np.where(h > self._y_sw, g.a1_ref_mps2, np.where(h > g.gate_altitude_m, g.a2_ref_mps2,
                                                                     k_gate * final))
        return -speed, decel

    def time_to_go(self, y_m: np.ndarray) -> np.ndarray:
        """Planned time (s) from altitude y to touchdown along the vy reference profile."""
        g = self.gains
        v_gate, v_td = abs(g.gate_vy_mps), abs(g.touchdown_vy_mps)
        k_gate = (v_gate - v_td) / g.gate_altitude_m
        h = np.maximum(y_m, 0.0)
        t_final = np.log((v_td + k_gate * np.minimum(h, g.gate_altitude_m)) / v_td) / k_gate
        v_low = np.sqrt(v_gate**2 + 2 * g.a2_ref_mps2 * np.clip(h - g.gate_altitude_m, 0.0, self._y_sw - g.gate_altitude_m))
        v_high = np.sqrt(self._v_sw**2 + 2 * g.a1_ref_mps2 * np.maximum(h - self._y_sw, 0.0))
        return t_final + (v_low - v_gate) / g.a2_ref_mps2 + (v_high - abs(self._v_sw)) / g.a1_ref_mps2

    def handover(self, env_indices: np.ndarray | None, command: np.ndarray) -> None:
        """Take over in env_indices from another controller: its last command becomes this one's (for the
        slew limits and the mass estimate)."""
        idx = slice(None) if env_indices is None else env_indices
        self.last_action[idx] = np.clip(np.asarray(command, dtype=np.float64), -1.0, 1.0)

    def act(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """Commands (N, 4) in [−1, 1] from observations (N, 13) and the controller's own last command.

        wind: (N, 2) true mean wind, used only by the privileged feed-forward variant.
        """
        g, c = self.gains, self.config
        v, e, act_cfg = c.vehicle, c.engine, c.actuator
        dt = self.dt
        prev = self.last_action
        x, y, z, vx, vy, vz = (obs[:, k] for k in range(6))
        pitch, yaw, roll = obs[:, 6] * _DEG, obs[:, 7] * _DEG, obs[:, 8] * _DEG
        pitch_rate, yaw_rate, roll_rate = obs[:, 9] * _DEG, obs[:, 10] * _DEG, obs[:, 11] * _DEG
        n_axial = np.maximum(obs[:, 12], 1.0)
        self.stage2 |= vy >= self._v_sw      # latched, as the plant's flag (the switch is one-way)
        stage2 = self.stage2
        n_engines = np.where(stage2, 1.0, 3.0)
        floor = e.throttle_floor

        # Mass estimate from the controller's own throttle history: ṁ = −T/(Isp·g0).
        thr_prev = floor + (1 - floor) * 0.5 * (prev[:, 3] + 1.0)
        thrust_prev = n_engines * thr_prev * e.max_thrust_per_engine_n
        self.mass_kg = np.maximum(self.mass_kg - thrust_prev / (e.isp_s * G0_MPS2) * dt, v.dry_mass_kg)
        m_hat = self.mass_kg

        # --- vertical: profile tracking through the commanded axial load
        vy_ref, a_plan = self.vy_reference(y)
        err_vy = vy_ref - vy
        self.int_vy = np.clip(self.int_vy + err_vy * dt, -20.0, 20.0)
        a_ff = a_plan * np.clip(vy / np.minimum(vy_ref, -0.1), 0.0, 2.0)
        a_y = a_ff + g.kv_vertical * err_vy + g.ki_vertical * self.int_vy
        cos_tilt = np.maximum(np.sin(pitch) * np.cos(yaw), 0.5)
        n_cmd = (a_y + G0_MPS2) / cos_tilt

        # --- lateral: a velocity reference (the baseline's: −position/τ, τ a fraction of the planned
        # time to go, floored), tracked by a PI velocity loop: two first-order loops, robust to the
        # attitude lag.
        lat = self.lateral_state(obs, m_hat)
        vx_ref, vz_ref = self.lateral_velocity_reference(lat, n_axial, stage2)
        ex, ez = vx_ref - lat[:, 3], vz_ref - lat[:, 5]
        self.int_vx = np.clip(self.int_vx + ex * dt, -20.0, 20.0)
        self.int_vz = np.clip(self.int_vz + ez * dt, -20.0, 20.0)
        # One engine after the switch: a third of the angular authority, so a slower loop.
        kv = np.where(stage2, g.kv_lateral_stage2, g.kv_lateral)
        ax = kv * ex + g.ki_lateral * self.int_vx
        az = kv * ez + g.ki_lateral * self.int_vz
        rho, sound = isa(y)
        speed = np.sqrt(vx * vx + vy * vy + vz * vz) + 1e-9
        qs = 0.5 * rho * speed * speed * self._ref_area
        cna = np.interp(speed / sound, c.aero.mach_table, c.aero.normal_slope_table)
        # Tail first, the normal force opposes a tilt: lateral acceleration per radian of tilt is the
        # axial load less C_Nα·q·S/m, and the crossflow term caps the useful tilt near
        # θ* = k_eff / (2·C_cross·q·S/m). Dynamic pressure from ground speed: the wind is unknown.
        qsm = qs / m_hat if c.aero.enabled else np.zeros_like(qs)
        k_eff = np.maximum(n_axial - cna * qsm, 2.0)
        tilt_aero = k_eff / (2.0 * self._crossflow * qsm + 1e-9)
        torque_ff = None
        if self.wind_feedforward:
            if wind is None:
                raise ValueError("wind: the feed-forward baseline needs the true wind (N, 2)")
            fa_x, fa_z, torque_ff = self.aero_feedforward(obs, wind, m_hat)
            ax = ax - fa_x
            az = az - fa_z
        tilt_max = (g.tilt_min_deg + (g.tilt_max_deg - g.tilt_min_deg) * np.clip(y / g.tilt_narrow_m, 0.0, 1.0)) * _DEG
        tilt_max = np.minimum(tilt_max, np.maximum(tilt_aero, g.tilt_min_deg * _DEG))
        slew = g.tilt_rate_dps * _DEG * dt
        self.tilt_x = np.clip(np.clip(ax / k_eff, -tilt_max, tilt_max), self.tilt_x - slew, self.tilt_x + slew)
        self.tilt_z = np.clip(np.clip(az / k_eff, -tilt_max, tilt_max), self.tilt_z - slew, self.tilt_z + slew)
        pitch_des = 0.5 * math.pi - self.tilt_x
        yaw_des = -self.tilt_z

        # --- attitude: PD on Euler angles, limited to the gimbal authority, rotated by roll
        i_perp, x_cg = v.inertia_perp_kgm2(m_hat), v.cg_height_m(m_hat)
        thrust = np.maximum(m_hat * n_axial, 1.0)          # drag counted as thrust: a conservative gain
        dmax = act_cfg.max_deflection_deg * _DEG
        acc_max = g.authority_use * x_cg * thrust * math.sin(dmax) / i_perp
        # Cascade: angle error -> rate command (capped so the rate can be stopped within the
        # available angular acceleration), rate error -> angular acceleration (capped).
        def channel(err: np.ndarray, rate: np.ndarray) -> np.ndarray:
            rate_cap = np.sqrt(acc_max * np.abs(err)) + 1e-3
            rate_cmd = np.clip(g.att_kp * err, -rate_cap, rate_cap)
            return np.clip(g.att_krate * (rate_cmd - rate), -acc_max, acc_max)

        acc_pitch = channel(pitch_des - pitch, pitch_rate)
        acc_yaw = channel(yaw_des - yaw, yaw_rate)
        sg, cg = np.sin(roll), np.cos(roll)
        cy = np.cos(yaw)
        r_dot = acc_pitch * cy * cg - acc_yaw * sg       # about body z (pitch gimbal)
        q_dot = acc_pitch * cy * sg + acc_yaw * cg       # about body y (yaw gimbal)
        k_gimbal = i_perp / (x_cg * thrust)               # rad of deflection per rad/s² of body acceleration
        d_pitch = k_gimbal * r_dot
        d_yaw = k_gimbal * q_dot
        if torque_ff is not None:
            d_pitch = d_pitch - torque_ff[1] / (x_cg * thrust)
            d_yaw = d_yaw - torque_ff[0] / (x_cg * thrust)
        rwn, rz = g.roll_wn_radps, g.roll_zeta
        acc_roll = -rwn * rwn * roll - 2 * rz * rwn * roll_rate
        i_roll = v.inertia_roll_kgm2(m_hat)
        t_outer = np.maximum(thrust / 3.0, 1.0)
        d_roll = np.where(stage2, 0.0, i_roll * acc_roll / (2 * e.outer_offset_m * t_outer))

        # --- throttle: integral loop on the axial-load error, in units of full-thrust specific force
        n_full = n_engines * e.max_thrust_per_engine_n / m_hat
        thr = np.clip(thr_prev + g.k_axial * (n_cmd - obs[:, 12]) / n_full, floor, 1.0)
        u_thr = 2.0 * (thr - floor) / max(1.0 - floor, 1e-9) - 1.0

        out = np.stack([d_pitch / dmax, d_yaw / dmax, d_roll / dmax, u_thr], axis=1)
        out = np.clip(out, -1.0, 1.0)
        self.last_action = out
        return out

    def lateral_state(self, obs: np.ndarray, m_hat: np.ndarray) -> np.ndarray:
        """The state the lateral loop closes on: the observation itself (the guide uses the CoM's)."""
        return obs

    def lateral_velocity_reference(self, obs: np.ndarray, n_axial: np.ndarray,
                                   stage2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The lateral velocity (vx, vz) the PI loop tracks: −position/τ, τ = max(τ_f·time to go, τ_min)."""
        g = self.gains
        tau = np.maximum(g.tau_fraction * self.time_to_go(obs[:, 1]), g.tau_min_s)
        return -obs[:, 0] / tau, -obs[:, 2] / tau

    def aero_feedforward(self, obs: np.ndarray, wind: np.ndarray, m_hat: np.ndarray):
        """What the told-the-wind variant feeds forward: the nominal aerodynamics (see _aero_feedforward)."""
        return self._aero_feedforward(obs, wind, m_hat)

    def _aero_feedforward(self, obs: np.ndarray, wind: np.ndarray, m_hat: np.ndarray):
        """Nominal aerodynamic lateral acceleration (world x, z) and body moment (y, z) the wind causes."""
        c = self.config
        vrx, vry, vrz = obs[:, 3] - wind[:, 0], obs[:, 4], obs[:, 5] - wind[:, 1]
        speed = np.sqrt(vrx**2 + vry**2 + vrz**2) + 1e-9
        rho, sound = isa(obs[:, 1])
        qs = 0.5 * rho * speed**2 * self._ref_area
        cna = np.interp(speed / sound, c.aero.mach_table, c.aero.normal_slope_table)
        # Near-vertical body: the crossflow is the horizontal air-relative velocity.
        k = -qs / speed * (cna * np.abs(vry) / speed + self._crossflow * np.hypot(vrx, vrz) / speed)
        fx, fz = k * vrx, k * vrz
        arm = c.aero.cp_above_base_m - c.vehicle.cg_height_m(m_hat)
        # Vertical body: body y ≈ −world x, body z ≈ world z; τ = (0, −arm·Fz_b, arm·Fy_b).
        torque = (-arm * fz, arm * -fx)
        return fx / m_hat, fz / m_hat, torque
