"""Batched 6-DOF rocket landing plant: N environments stepped at once in numpy (the training path).

State per environment (rows of a (14, N) array, so each variable is contiguous):
  0-2 CoM position (m, world), 3-5 CoM velocity (m/s), 6-9 attitude quaternion (w, x, y, z, body to
  world), 10-12 body rates p, q, r (rad/s, about body x, y, z), 13 mass (kg).
Hidden states beside it: three gimbal-channel deflections (rad), centre and outer engine thrust as a
fraction of full thrust, the latched stage flag, wind and turbulence. None is observed.

Integration: the policy's command is held for a control period; each substep first advances the servo
and engine lags exactly (first-order, rate-limited), then the rigid body with Heun's method (RK2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import seeding
from .atmosphere import isa
from .baseline import BaselineController
from .config import G0_MPS2, PARAMETER_DISPERSIONS, PlantConfig
from .frames import (body_rates_to_euler_rates, dcm_to_euler, euler_rates_to_body_rates, euler_to_quat,
                     quat_to_dcm)
from .terminal import ACTION_DIM, OBS_DIM, Reason, normalized_errors, physical_errors, success, \
    terminal_reward, y_min_m

# Random streams: one per sampled quantity, so adding one never shifts the others.
_STREAMS = {"x": 1, "y": 2, "z": 3, "vx": 4, "vy": 5, "vz": 6, "pitch": 7, "yaw": 8, "roll": 9,
            "pitch_rate": 10, "yaw_rate": 11, "roll_rate": 12, "mass": 13, "wind_speed": 14,
            "wind_heading": 15, "thrust": 16, "isp": 17, "drag": 18, "cp": 19, "mass_dispersion": 21,
            "inertia": 22, "cg": 23, "normal": 24, "engine_lag": 25, "servo_lag": 26, "misalignment": 27,
            "gimbal_gain": 29, "latency": 80, "shear": 81, "gimbal_gain_spread": 82,
            "turb": 30, "noise": 40, "bias": 60}
N_STATE = 14
_DEG = math.pi / 180.0


@dataclass
class _Params:
    """Per-environment constants sampled at reset (dispersions and wind); scales are 1 and offsets 0 when
    a dispersion is off."""

    thrust_scale: np.ndarray
    isp_scale: np.ndarray
    drag_scale: np.ndarray
    cp_offset_m: np.ndarray
    wind_x_mps: np.ndarray
    wind_z_mps: np.ndarray
    inertia_scale: np.ndarray
    cg_offset_m: np.ndarray
    normal_scale: np.ndarray
    engine_lag_scale: np.ndarray
    servo_lag_scale: np.ndarray
    misalignment_rad: np.ndarray          # (N, 2): pitch and yaw of the thrust vector against the gimbal's
    sensor_bias: np.ndarray               # (N, 13): added to the readings of running episodes
    gimbal_gain: np.ndarray
    latency_substeps: np.ndarray          # integer-valued: substeps of each period the previous command acts
    shear_on: np.ndarray                  # 1.0 where the episode flies the log-law shear (wind.shear_share)

    @classmethod
    def nominal(cls, n: int) -> "_Params":
        ones = ("thrust_scale", "isp_scale", "drag_scale", "inertia_scale", "normal_scale", "engine_lag_scale",
                "servo_lag_scale", "gimbal_gain")
        shapes = {"misalignment_rad": (n, 2), "sensor_bias": (n, OBS_DIM)}
        return cls(**{f: (np.ones(n) if f in ones else np.zeros(shapes.get(f, n))) for f in _PARAMS})


_PARAMS = ("thrust_scale", "isp_scale", "drag_scale", "cp_offset_m", "wind_x_mps", "wind_z_mps", "inertia_scale",
           "cg_offset_m", "normal_scale", "engine_lag_scale", "servo_lag_scale", "misalignment_rad", "sensor_bias",
           "gimbal_gain", "latency_substeps", "shear_on")


LATER_PARAMETERS = tuple(_PARAMS[6:])
"""Per-environment parameters newer than the first snapshots and checkpoints: a record without one reads
as that parameter's nominal value (its dispersion was off)."""


def nominal_parameter(name: str, n: int) -> np.ndarray:
    """The nominal (dispersion off) values of per-environment parameter `name` for n environments."""
    return getattr(_Params.nominal(n), name)


# Every per-environment array of the plant: (holder, attribute, environment axis). Everything else in a
# RocketCore is configuration. snapshot/restore copy exactly these, so a restored environment continues
# bit for bit as the one it was taken from would have.
_ENV_STATE = tuple(("core", a, 1) for a in ("Y", "delta", "turb", "_Y_term")) + tuple(
    ("core", a, 0) for a in ("thrust_centre", "thrust_outer", "stage2", "axial_load", "mdot", "time_s", "steps",
                             "seeds", "episode_ids", "reason", "done", "applied", "_applied_prev", "_pending",
                             "f2_sum", "terminal_obs", "terminal_mass_kg", "_obs")) + tuple(
    ("p", a, 0) for a in _PARAMS) + tuple(
    ("baseline", a, 0) for a in ("int_vy", "int_vx", "int_vz", "tilt_x", "tilt_z", "mass_kg", "last_action",
                                    "stage2"))


class RocketCore:
    """Steps N rocket landings at once. Finished environments stay frozen until they are reset."""

    def __init__(self, config: PlantConfig | None = None, num_envs: int = 1, *, builtin_baseline: bool = True):
        """builtin_baseline: keep the built-in baseline controller (step's use_baseline) running beside the
        plant. A core whose every command comes from an outside controller can leave it out: the plant's
        results are the same, without the baseline's work each step (it then refuses use_baseline)."""
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: must be a positive integer, got {num_envs!r}")
        self.config = config if config is not None else PlantConfig()
        if not isinstance(self.config, PlantConfig):
            raise TypeError(f"config: expected PlantConfig, got {type(self.config).__name__}")
        self.num_envs = n = int(num_envs)
        c = self.config
        self.dt = c.timing.substep_s
        self.substeps = c.timing.substeps
        self._ref_area = math.pi * c.vehicle.diameter_m**2 / 4.0
        # Jorgensen's crossflow term uses the planform area L·D against the base reference area.
        self._crossflow = c.aero.crossflow_drag_coeff * c.vehicle.length_m * c.vehicle.diameter_m / self._ref_area
        self._mach = np.asarray(c.aero.mach_table)
        self._ca = np.asarray(c.aero.axial_coeff_table)
        self._cna = np.asarray(c.aero.normal_slope_table)
        self._delta_max = c.actuator.max_deflection_deg * _DEG
        self._delta_limit = self._delta_max * c.actuator.travel_rel
        self._servo_alpha = -math.expm1(-self.dt / c.actuator.lag_s)
        self._servo_step = c.actuator.max_rate_dps * _DEG * self.dt
        self._engine_alpha = -math.expm1(-self.dt / c.engine.thrust_lag_s)
        self._decay_alpha = -math.expm1(-self.dt / c.engine.shutdown_decay_s)
        # Mean over a substep of a first-order response's remaining fraction e^(−t/τ).
        self._engine_mean = self._engine_alpha * c.engine.thrust_lag_s / self.dt
        self._decay_mean = self._decay_alpha * c.engine.shutdown_decay_s / self.dt

        self.Y = np.zeros((N_STATE, n))
        self.Y[6] = 1.0
        self.Y[13] = c.initial.mass_kg[0]
        self.delta = np.zeros((3, n))
        self.thrust_centre = np.zeros(n)
        self.thrust_outer = np.zeros(n)
        self.stage2 = np.zeros(n, dtype=bool)
        self.turb = np.zeros((3, n))
        self.axial_load = np.zeros(n)
        self.mdot = np.zeros(n)                     # propellant flow of the last substep, kg/s
        self.time_s = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.seeds = np.zeros(n, dtype=np.int64)
        self.episode_ids = np.zeros(n, dtype=np.int64)
        self.reason = np.zeros(n, dtype=np.int8)
        self.done = np.ones(n, dtype=bool)          # nothing to step until reset
        self.applied = np.zeros((n, ACTION_DIM))
        self._applied_prev = np.zeros((n, ACTION_DIM))
        self._pending = np.zeros((n, ACTION_DIM))
        self.f2_sum = np.zeros(n)
        self.terminal_obs = np.full((n, OBS_DIM), np.nan)
        self.terminal_mass_kg = np.full(n, np.nan)
        self._Y_term = np.zeros((N_STATE, n))
        self._obs = np.zeros((n, OBS_DIM))
        self.p = _Params.nominal(n)
        d = c.dispersion
        self._disp = {k: bool(getattr(d, k)) for k in PARAMETER_DISPERSIONS}
        self._bias = any(self._disp[k] for k in ("position_bias_m", "velocity_bias_mps", "angle_bias_deg",
                                                 "rate_bias_dps"))
        self._latency_dispersed = d.latency_max_s > 0
        self._gain_dispersed = d.gimbal_gain_rel > 0 or d.gimbal_gain_spread_rel > 0
        self.baseline = BaselineController(self.config, n) if builtin_baseline else None

    # ----------------------------------------------------------------------------------------- reset
    def reset(self, seed: int, episode_ids: np.ndarray | None = None,
              env_indices: np.ndarray | None = None) -> np.ndarray:
        """Start episodes (seed, episode_ids[k]) in environments env_indices[k] (default: all, ids 0..N-1).

        Returns the full (N, 13) observation array.
        """
        n = self.num_envs
        idx = np.arange(n) if env_indices is None else np.asarray(env_indices, dtype=np.int64)
        ids = np.arange(idx.size) if episode_ids is None else np.asarray(episode_ids, dtype=np.int64)
        if ids.shape != idx.shape:
            raise ValueError(f"episode_ids: shape {ids.shape} does not match env_indices {idx.shape}")
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ValueError(f"env_indices: must lie in [0, {n})")
        seed = int(seed)
        c, ini = self.config, self.config.initial

        def draw(name: str, rng: tuple[float, float]) -> np.ndarray:
            return seeding.centred(seed, ids, _STREAMS[name], *rng)

        base = np.stack([draw("x", ini.x_m), draw("y", ini.y_m), draw("z", ini.z_m)])
        vbase = np.stack([draw("vx", ini.vx_mps), draw("vy", ini.vy_mps), draw("vz", ini.vz_mps)])
        pitch, yaw, roll = (draw(k, getattr(ini, f)) * _DEG for k, f in
                            (("pitch", "pitch_deg"), ("yaw", "yaw_deg"), ("roll", "roll_deg")))
        rates = [draw(k, getattr(ini, f)) * _DEG for k, f in
                 (("pitch_rate", "pitch_rate_dps"), ("yaw_rate", "yaw_rate_dps"), ("roll_rate", "roll_rate_dps"))]
        mass = draw("mass", ini.mass_kg)
        d = c.dispersion

        def gauss(stream: int) -> np.ndarray:
            if d.fixed_draw:
                return np.full(idx.size, float(d.at_sigma))
            return np.clip(seeding.normal(seed, ids, stream), -3.0, 3.0)

        if d.initial_mass_kg > 0:
            mass = np.maximum(mass + d.initial_mass_kg * gauss(_STREAMS["mass_dispersion"]), c.terminal.mass_floor_kg + 1.0)
        self._draw_dispersions(idx, gauss, lambda stream: seeding.uniform01(seed, ids, stream))
        q = euler_to_quat(pitch, yaw, roll)
        w_b = euler_rates_to_body_rates(*rates, yaw, roll)
        r = quat_to_dcm(q)
        x_cg = self._cg_height(mass, idx)
        # CoM = base + x_cg·(body axis); v_cm = v_base − ω × (−x_cg·e_x), written in world axes.
        cm = base + x_cg * np.stack([r[0], r[3], r[6]])
        rel_b = np.stack([np.zeros_like(x_cg), -x_cg * w_b[2], x_cg * w_b[1]])   # ω_b × (−x_cg e_x)
        rel_w = np.stack([r[0] * rel_b[0] + r[1] * rel_b[1] + r[2] * rel_b[2],
                          r[3] * rel_b[0] + r[4] * rel_b[1] + r[5] * rel_b[2],
                          r[6] * rel_b[0] + r[7] * rel_b[1] + r[8] * rel_b[2]])
        self.Y[0:3, idx] = cm
        self.Y[3:6, idx] = vbase - rel_w
        self.Y[6:10, idx] = q
        self.Y[10:13, idx] = w_b
        self.Y[13, idx] = mass

        w = c.wind
        if w.enabled:
            speed = w.speed_min_mps + (w.speed_max_mps - w.speed_min_mps) * seeding.uniform01(seed, ids, _STREAMS["wind_speed"])
        else:
            speed = np.zeros(idx.size)
        heading = 2 * math.pi * seeding.uniform01(seed, ids, _STREAMS["wind_heading"])
        self.p.wind_x_mps[idx] = speed * np.cos(heading)
        self.p.wind_z_mps[idx] = speed * np.sin(heading)

        # Engines start lit at the throttle floor: the landing burn is being commanded when control begins.
        floor = c.engine.throttle_floor
        self.delta[:, idx] = 0.0
        self.thrust_centre[idx] = floor
        self.thrust_outer[idx] = floor
        self.stage2[idx] = False
        self.turb[:, idx] = 0.0
        self.time_s[idx] = 0.0
        self.steps[idx] = 0
        self.seeds[idx] = seed
        self.episode_ids[idx] = ids
        self.reason[idx] = Reason.RUNNING
        self.done[idx] = False
        initial_action = np.array([0.0, 0.0, 0.0, -1.0])
        self.applied[idx] = initial_action
        self._applied_prev[idx] = initial_action
        self._pending[idx] = initial_action
        self.f2_sum[idx] = 0.0
        self.terminal_obs[idx] = np.nan
        self.terminal_mass_kg[idx] = np.nan
        if self.baseline is not None:
            self.baseline.reset(idx)
        self.axial_load[idx], self.mdot[idx] = self._axial_load_now(idx)
        # The CoM also moves in the body as propellant burns: v_cm = v_base + ... + ẋ_cg·(body axis).
        self.Y[3:6, idx] += self._cg_rate(mass, self.mdot[idx]) * np.stack([r[0], r[3], r[6]])
        self._obs[idx] = self._observe(self.Y[:, idx], self.axial_load[idx], self.mdot[idx], idx)
        return self.observation()

    def _draw_dispersions(self, idx: np.ndarray, gauss: Callable[[int], np.ndarray],
                          uniform: Callable[[int], np.ndarray]) -> None:
        """The per-environment parameters of environments idx; gauss(stream) gives sigmas per environment,
        uniform(stream) U(0, 1) draws."""
        d, p, s = self.config.dispersion, self.p, _STREAMS
        p.thrust_scale[idx] = 1.0 + d.thrust_rel * gauss(s["thrust"])
        p.isp_scale[idx] = 1.0 + d.isp_rel * gauss(s["isp"])
        p.drag_scale[idx] = np.maximum(1.0 + d.drag_rel * gauss(s["drag"]), 0.0)
        p.cp_offset_m[idx] = d.cp_offset_m * gauss(s["cp"])
        # The draws below exist only when their dispersion is on, so a plant without them is unchanged.
        on = self._disp
        if on["inertia_rel"]:
            p.inertia_scale[idx] = 1.0 + d.inertia_rel * gauss(s["inertia"])
        if on["cg_offset_m"]:
            p.cg_offset_m[idx] = d.cg_offset_m * gauss(s["cg"])
        if on["normal_rel"]:
            p.normal_scale[idx] = 1.0 + d.normal_rel * gauss(s["normal"])
        if on["engine_lag_rel"]:
            p.engine_lag_scale[idx] = 1.0 + d.engine_lag_rel * gauss(s["engine_lag"])
        if on["servo_lag_rel"]:
            p.servo_lag_scale[idx] = 1.0 + d.servo_lag_rel * gauss(s["servo_lag"])
        if on["misalignment_deg"]:
            p.misalignment_rad[idx] = d.misalignment_deg * _DEG * np.stack(
                [gauss(s["misalignment"]), gauss(s["misalignment"] + 1)], axis=1)
        if on["gimbal_gain_rel"]:
            p.gimbal_gain[idx] = 1.0 + d.gimbal_gain_rel * gauss(s["gimbal_gain"])
        if d.gimbal_gain_spread_rel > 0:
            p.gimbal_gain[idx] = 1.0 + d.gimbal_gain_spread_rel * (2.0 * uniform(s["gimbal_gain_spread"]) - 1.0)
        if self.config.wind.shear_share > 0:
            p.shear_on[idx] = (uniform(s["shear"]) < self.config.wind.shear_share).astype(np.float64)
        if self._latency_dispersed:
            # U(0, max) in whole substeps: floor(u·(k_max + 1)) is uniform on 0..k_max
            k_max = int(math.floor(d.latency_max_s / self.dt + 1e-9))
            u = uniform(s["latency"])
            p.latency_substeps[idx] = np.minimum(np.floor(u * (k_max + 1)), k_max)
        if self._bias:
            sig = np.array([d.position_bias_m] * 3 + [d.velocity_bias_mps] * 3 + [d.angle_bias_deg] * 3
                           + [d.rate_bias_dps] * 3 + [0.0])
            p.sensor_bias[idx] = np.stack([gauss(s["bias"] + k) for k in range(OBS_DIM)], axis=1) * sig

    # ------------------------------------------------------------------------------------------ step
    def step(self, action: np.ndarray, use_baseline: np.ndarray | None = None):
        """Advance every running environment one control period.

        action: (N, 4) commands in [−1, 1] (clipped); use_baseline: optional (N,) mask of environments
        that fly the built-in baseline controller this step instead of `action` (may change every step).
        Returns obs (N, 13), reward (N,), terminated (N,), truncated (N,), info.
        """
        n = self.num_envs
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (n, ACTION_DIM):
            raise ValueError(f"action: expected shape ({n}, {ACTION_DIM}), got {a.shape}")
        if use_baseline is not None and self.baseline is None:
            raise ValueError("use_baseline: this core was made without its built-in baseline (builtin_baseline=False)")
        mask = np.zeros(n, dtype=bool) if use_baseline is None else np.asarray(use_baseline, dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"use_baseline: expected shape ({n},), got {mask.shape}")
        bad = ~np.isfinite(a).all(axis=1) & ~mask
        if bad.any():
            raise ValueError(f"action: NaN or Inf for environment indices {np.flatnonzero(bad).tolist()}")
        # The built-in baseline observes every step (its integrators stay current) and keeps its own
        # command state, like every controller (unprivileged: no wind).
        if self.baseline is not None:
            guide = self.baseline.act(self.observation())
            a = np.where(mask[:, None], guide, a)
        a = np.clip(a, -1.0, 1.0)
        c = self.config
        if c.dispersion.computation_delay:
            a, self._pending = self._pending, a.copy()
        active = ~self.done
        # F2 per control period: |a_t + a_{t−2} − 2 a_{t−1}|, averaged over the four channels, for
        # t >= 2 of the episode's own commands (the paper's (1/(T−2))·Σ_{t=2}^{T−1}).
        second = np.abs(a + self._applied_prev - 2.0 * self.applied).mean(axis=1)
        self.f2_sum += np.where(active & (self.steps >= 2), second, 0.0)
        self._applied_prev = np.where(active[:, None], self.applied, self._applied_prev)
        self.applied = np.where(active[:, None], a, self.applied)

        floor = c.engine.throttle_floor
        gain = c.actuator.gimbal_gain

        if self._gain_dispersed:
            gain = gain * self.p.gimbal_gain

        def actuator_commands(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """(gimbal deflections commanded, throttle commanded) of an (N, 4) command."""
            d = a[:, :3].T * self._delta_max
            return (d if np.isscalar(gain) and gain == 1.0 else d * gain), floor + (1.0 - floor) * 0.5 * (a[:, 3] + 1.0)

        new_cmd = actuator_commands(self.applied)
        # Latency: the previous command still acts for the first latency_substeps of the period (per
        # environment when the latency is dispersed).
        held = c.timing.latency_substeps
        held_env = held + self.p.latency_substeps if self._latency_dispersed else None
        old_cmd = actuator_commands(self._applied_prev) if held or held_env is not None else new_cmd
        if c.wind.turbulence:
            self._advance_turbulence()
        newly = np.zeros(n, dtype=bool)
        dt = self.dt
        servo_alpha, engine_alpha, engine_mean = self._lag_factors()
        for k in range(self.substeps):
            if held_env is not None:
                late = k < held_env
                delta_cmd = np.where(late[None, :], old_cmd[0], new_cmd[0])
                throttle_cmd = np.where(late, old_cmd[1], new_cmd[1])
            else:
                delta_cmd, throttle_cmd = old_cmd if k < held else new_cmd
            # Lags advance exactly over the substep; the forces use their substep averages, so the
            # thrust impulse and mass flow are integrated to second order like the rigid body.
            step = np.clip((delta_cmd - self.delta) * servo_alpha, -self._servo_step, self._servo_step)
            delta_new = np.clip(self.delta + step, -self._delta_limit, self._delta_limit)
            delta_avg = 0.5 * (self.delta + delta_new)
            self.delta = delta_new
            thr_c_avg = throttle_cmd + (self.thrust_centre - throttle_cmd) * engine_mean
            self.thrust_centre += (throttle_cmd - self.thrust_centre) * engine_alpha
            outer_target = np.where(self.stage2, 0.0, throttle_cmd)
            outer_alpha = np.where(self.stage2, self._decay_alpha, engine_alpha)
            outer_mean = np.where(self.stage2, self._decay_mean, engine_mean)
            thr_o_avg = outer_target + (self.thrust_outer - outer_target) * outer_mean
            self.thrust_outer += (outer_target - self.thrust_outer) * outer_alpha
            ctx = self._substep_context(delta_avg, thr_c_avg, thr_o_avg)
            y_prev, nx_prev, mdot_prev = self.Y, self.axial_load, self.mdot
            self.mdot = ctx["mdot"]
            k1, _ = self._derivatives(y_prev, ctx)
            y_pred = y_prev + dt * k1
            k2, f_aero = self._derivatives(y_pred, ctx)
            y_new = y_prev + (0.5 * dt) * (k1 + k2)
            y_new[6:10] /= np.sqrt((y_new[6:10] ** 2).sum(axis=0))
            # The sensor reads the end-of-substep thrust (not the substep average the forces use).
            self.Y = y_new
            self.axial_load = (self._axial_thrust(self.delta, self.thrust_centre, self.thrust_outer) + f_aero) / y_new[13]
            base_y, base_vy = self._base_vertical(y_new, self.mdot)
            switching = ~self.stage2 & (base_vy >= c.engine.switch_vy_mps)
            if switching.any():
                # The switch happened inside this substep: decay the outer engines over the part of it
                # since the crossing, so the switch time does not snap to the substep grid.
                _, vy0 = self._base_vertical(y_prev[:, switching], mdot_prev[switching], switching)
                v1 = base_vy[switching]
                frac = np.clip((c.engine.switch_vy_mps - vy0) / np.maximum(v1 - vy0, 1e-12), 0.0, 1.0)
                self.thrust_outer[switching] *= np.exp(-(1.0 - frac) * dt / c.engine.shutdown_decay_s)
                self.stage2 |= switching
            running = active & ~newly
            landed = running & (base_y <= 0.0)
            fuel = running & ~landed & (y_new[13] <= c.terminal.mass_floor_kg)
            rev = running & ~landed & ~fuel & (base_vy > 0.0)
            ended = landed | fuel | rev
            if c.termination.early_termination:
                # Speed the outer engines' decay can still take off: all of it (full throttle, lightest
                # mass) before the switch, what their remaining thrust gives after it.
                tmax = c.engine.max_thrust_per_engine_n * self.p.thrust_scale
                tail = 2.0 * tmax * c.engine.shutdown_decay_s * np.where(
                    self.stage2, self.thrust_outer / y_new[13], 1.0 / c.terminal.mass_floor_kg)
                ymin = y_min_m(base_vy, c.engine.switch_vy_mps, c.termination.a_max1_mps2,
                               c.termination.a_max2_mps2, tail, -c.terminal.vy_min_mps)
                early = running & ~ended & (base_y <= ymin)
                ended |= early
            else:
                early = None
            if ended.any():
                self._record_ends(y_prev, nx_prev, mdot_prev, landed, fuel, rev, early)
                newly |= ended
        self.time_s += np.where(active, c.timing.control_period_s, 0.0)
        self.steps += active
        truncated = active & ~newly & (self.time_s >= c.timing.time_limit_s - 1e-9)
        if truncated.any():
            tidx = np.flatnonzero(truncated)
            self.reason[tidx] = Reason.TIME_LIMIT
            self._Y_term[:, tidx] = self.Y[:, tidx]
            self.terminal_obs[tidx] = self._observe(self.Y[:, tidx], self.axial_load[tidx], self.mdot[tidx], tidx)
            self.terminal_mass_kg[tidx] = self.Y[13, tidx]
        self.done |= newly | truncated
        if self.done.any():
            self.Y[:, self.done] = self._Y_term[:, self.done]   # freeze finished episodes at their end state
        self._obs = self._observe(self.Y, self.axial_load, self.mdot)
        finished = np.flatnonzero(self.done)
        self._obs[finished] = self.terminal_obs[finished]

        landed_now = newly & (self.reason == Reason.LANDED)
        reward = np.zeros(n)
        if newly.any():
            nidx = np.flatnonzero(newly)
            reward[nidx] = terminal_reward(self.terminal_obs[nidx], landed_now[nidx], c)
        info = {"reason": self.reason.copy(), "applied_action": self.applied.copy(),
                "newly_done": newly | truncated}
        return self.observation(), reward, newly, truncated, info

    def true_observation(self) -> np.ndarray:
        """The (N, 13) observed quantities without sensor noise (for analysis, e.g. binning by start)."""
        return self._obs.copy()

    def observation(self) -> np.ndarray:
        """The (N, 13) observation, with sensor noise when enabled (end states are reported clean)."""
        obs = self._obs.copy()
        d = self.config.dispersion
        if self._bias:
            obs += np.where(self.done[:, None], 0.0, self.p.sensor_bias)
        if d.sensor_noise:
            sig = np.array([d.position_noise_m] * 3 + [d.velocity_noise_mps] * 3 + [d.angle_noise_deg] * 3
                           + [d.rate_noise_dps] * 3 + [0.0])
            noise = np.stack([seeding.normal(self.seeds, self.episode_ids, _STREAMS["noise"] + k, self.steps)
                              for k in range(OBS_DIM)], axis=1)
            obs += np.where(self.done[:, None], 0.0, noise * sig)
        return obs

    # ------------------------------------------------------------------------- snapshot / restore
    def _state(self):
        """The per-environment arrays this core has (without the built-in baseline's when it has none)."""
        return _ENV_STATE if self.baseline is not None else tuple(e for e in _ENV_STATE if e[0] != "baseline")

    def _holder(self, name: str):
        return {"core": self, "p": self.p, "baseline": self.baseline}[name]

    def snapshot(self, env_indices: np.ndarray) -> dict[str, np.ndarray]:
        """Copies of the whole state of environments env_indices (plant, dispersions, wind, built-in
        baseline), with the environment as the first axis of every array."""
        idx = np.asarray(env_indices, dtype=np.int64)
        out = {}
        for holder, attr, axis in self._state():
            arr = getattr(self._holder(holder), attr)
            out[f"{holder}.{attr}"] = np.moveaxis(arr, axis, 0)[idx].copy()
        return out

    def restore(self, env_indices: np.ndarray, snap: dict[str, np.ndarray]) -> None:
        """Put snapshot rows (one per index, in order) into environments env_indices: they continue exactly
        as the environments the snapshot was taken from (same core configuration required)."""
        idx = np.asarray(env_indices, dtype=np.int64)
        for holder, attr, axis in self._state():
            key = f"{holder}.{attr}"
            arr = getattr(self._holder(holder), attr)
            view = np.moveaxis(arr, axis, 0)
            if key not in snap:
                if holder == "p" and attr in LATER_PARAMETERS:
                    # a snapshot from before this dispersion existed: its environments had it off
                    view[idx] = nominal_parameter(attr, 1)[0]
                    continue
                raise ValueError(f"snapshot: missing {key!r}")
            rows = snap[key]
            if rows.shape != (idx.size, *view.shape[1:]):
                raise ValueError(f"snapshot: {key} has shape {rows.shape}, expected {(idx.size, *view.shape[1:])}")
            view[idx] = rows

    # ------------------------------------------------------------------------------ episode results
    def episode_results(self, env_indices: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """End-of-episode quantities of finished environments (reason, success, errors, F2)."""
        idx = np.flatnonzero(self.done) if env_indices is None else np.asarray(env_indices)
        obs = self.terminal_obs[idx]
        landed = self.reason[idx] == Reason.LANDED
        term = self.config.terminal
        safe = np.nan_to_num(obs)
        return {
            "reason": self.reason[idx].copy(),
            "landed": landed,
            "success": success(safe, landed, term),
            "normalized_error": normalized_errors(safe, term),
            "physical_error": physical_errors(safe),
            "f2": self.f2_sum[idx] / np.maximum(self.steps[idx] - 2, 1),
            "terminal_obs": obs,
            "terminal_mass_kg": self.terminal_mass_kg[idx].copy(),
            "time_s": self.time_s[idx].copy(),
        }

    def flight_quantities(self) -> dict[str, np.ndarray]:
        """(N,) quantities a GNC engineer plots against time, for analysis only: throttle of the centre
        engine (its actual thrust over the maximum), thrust tilt (the thrust vector's angle from the
        vertical, deg), angle of attack (between the reversed air-relative velocity and the body axis,
        deg: 0 in a clean tail-first descent), dynamic pressure (Pa) and q·α (Pa·deg)."""
        Y = self.Y
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_dcm(Y[6:10])
        d0, d1 = self._thrust_angles(self.delta)
        # thrust direction in body axes (as in _substep_context), then its world-up component
        bx, by, bz = np.cos(d0) * np.cos(d1), -np.sin(d0), np.cos(d0) * np.sin(d1)
        up = r10 * bx + r11 * by + r12 * bz
        wx, wy, wz = self._wind_at(Y[1])
        vrx, vry, vrz = Y[3] - wx, Y[4] - wy, Y[5] - wz
        u = r00 * vrx + r10 * vry + r20 * vrz
        speed = np.sqrt(vrx * vrx + vry * vry + vrz * vrz) + 1e-9
        alpha = np.degrees(np.arccos(np.clip(-u / speed, -1.0, 1.0)))
        rho, _ = isa(Y[1])
        q = 0.5 * rho * speed * speed
        return {"throttle": self.thrust_centre.copy(), "thrust_tilt_deg": np.degrees(np.arccos(np.clip(up, -1.0, 1.0))),
                "alpha_deg": alpha, "q_pa": q, "q_alpha_pa_deg": q * alpha}

    @property
    def wind_mps(self) -> np.ndarray:
        """(N, 2) true mean wind (x, z), for analysis and the feed-forward baseline (baseline-ff) only."""
        return np.stack([self.p.wind_x_mps, self.p.wind_z_mps], axis=1)

    def set_wind_speed(self, env_indices: np.ndarray, speed_mps: np.ndarray) -> None:
        """Rescale the mean wind of environments env_indices, just reset, to speed_mps, keeping each one's
        heading (a training curriculum's re-draw of the wind; the plant's own draw is U(min, max))."""
        idx = np.asarray(env_indices, dtype=np.int64)
        h = np.arctan2(self.p.wind_z_mps[idx], self.p.wind_x_mps[idx])
        self.p.wind_x_mps[idx] = speed_mps * np.cos(h)
        self.p.wind_z_mps[idx] = speed_mps * np.sin(h)

    def set_horizontal_offset(self, env_indices: np.ndarray, x_m: np.ndarray, z_m: np.ndarray) -> None:
        """Move environments env_indices, just reset, horizontally so that their base is at (x, z) metres
        from the pad, everything else of their state kept (a training curriculum's re-draw of the initial
        offset; the plant's own draw is Table I's)."""
        idx = np.asarray(env_indices, dtype=np.int64)
        x_m, z_m = np.asarray(x_m, dtype=np.float64), np.asarray(z_m, dtype=np.float64)
        if x_m.shape != idx.shape or z_m.shape != idx.shape:
            raise ValueError(f"set_horizontal_offset: x_m {x_m.shape} and z_m {z_m.shape} must match env_indices {idx.shape}")
        if (self.steps[idx] != 0).any():
            raise ValueError("set_horizontal_offset: env_indices: only environments just reset may be moved")
        self.Y[0, idx] += x_m - self._obs[idx, 0]
        self.Y[2, idx] += z_m - self._obs[idx, 2]
        self._obs[idx] = self._observe(self.Y[:, idx], self.axial_load[idx], self.mdot[idx], idx)

    # ----------------------------------------------------------------------------------- internals
    def _cg_height(self, mass: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """CoM height above the base (m) of environments `rows` (index or mask; None: all), its
        dispersion included."""
        x = self.config.vehicle.cg_height_m(mass)
        if self._disp["cg_offset_m"]:
            x = x + (self.p.cg_offset_m if rows is None else self.p.cg_offset_m[rows])
        return x

    def _lag_factors(self):
        """(servo, engine, engine-mean) lag factors over a substep: scalars, or per environment when the
        lags are dispersed."""
        c, p = self.config, self.p
        servo, engine, mean = self._servo_alpha, self._engine_alpha, self._engine_mean
        if self._disp["servo_lag_rel"]:
            servo = -np.expm1(-self.dt / (c.actuator.lag_s * p.servo_lag_scale))
        if self._disp["engine_lag_rel"]:
            tau = c.engine.thrust_lag_s * p.engine_lag_scale
            engine = -np.expm1(-self.dt / tau)
            mean = engine * tau / self.dt
        return servo, engine, mean

    def _substep_context(self, delta: np.ndarray, thrust_centre: np.ndarray, thrust_outer: np.ndarray) -> dict:
        """Thrust forces (body axes, N), roll torque (N·m) and mass flow (kg/s) held over a substep."""
        c = self.config
        tmax = c.engine.max_thrust_per_engine_n * self.p.thrust_scale
        t_centre = thrust_centre * tmax
        t_outer = thrust_outer * tmax
        t_total = t_centre + 2.0 * t_outer
        d0, d1 = self._thrust_angles(delta)
        sp, cp = np.sin(d0), np.cos(d0)
        sy, cy = np.sin(d1), np.cos(d1)
        return {
            "fx": t_total * cp * cy, "fy": -t_total * sp, "fz": t_total * cp * sy,
            "roll_torque": 2.0 * c.engine.outer_offset_m * t_outer * np.sin(delta[2]),
            "mdot": t_total / (c.engine.isp_s * self.p.isp_scale * G0_MPS2),
        }

    def _axial_thrust(self, delta: np.ndarray, thrust_centre: np.ndarray, thrust_outer: np.ndarray) -> np.ndarray:
        """Thrust component along the body axis (N)."""
        tmax = self.config.engine.max_thrust_per_engine_n * self.p.thrust_scale
        d0, d1 = self._thrust_angles(delta)
        return (thrust_centre + 2.0 * thrust_outer) * tmax * np.cos(d0) * np.cos(d1)

    def _thrust_angles(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pitch and yaw of the thrust vector: the gimbal's deflections plus any misalignment."""
        if self._disp["misalignment_deg"]:
            return delta[0] + self.p.misalignment_rad[:, 0], delta[1] + self.p.misalignment_rad[:, 1]
        return delta[0], delta[1]

    def _wind_at(self, altitude_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = self.config.wind
        wx, wz = self.p.wind_x_mps, self.p.wind_z_mps
        if w.shear or w.shear_share > 0:
            h = np.clip(altitude_m, w.shear_roughness_m * 1.01, 304.8)   # log law valid to 1000 ft
            f = np.log(h / w.shear_roughness_m) / math.log(w.shear_ref_height_m / w.shear_roughness_m)
            if not w.shear:                   # only the episodes drawn to fly it (wind.shear_share)
                f = np.where(self.p.shear_on > 0, f, 1.0)
            wx, wz = wx * f, wz * f
        if w.turbulence:
            return wx + self.turb[0], self.turb[1], wz + self.turb[2]
        return wx, np.zeros_like(wx), wz

    def _derivatives(self, Y: np.ndarray, ctx: dict) -> tuple[np.ndarray, np.ndarray]:
        """dY/dt and the axial aerodynamic force (N) for the (14, N) state."""
        c = self.config
        v = c.vehicle
        m = Y[13]
        x_cg, i_roll, i_perp = self._cg_height(m), v.inertia_roll_kgm2(m), v.inertia_perp_kgm2(m)
        if self._disp["inertia_rel"]:
            i_roll, i_perp = i_roll * self.p.inertia_scale, i_perp * self.p.inertia_scale
        q = Y[6:10]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_dcm(q)
        fx, fy, fz = ctx["fx"], ctx["fy"], ctx["fz"]
        tq_y = x_cg * fz
        tq_z = -x_cg * fy
        if c.aero.enabled:
            wx, wy, wz = self._wind_at(Y[1])
            vrx, vry, vrz = Y[3] - wx, Y[4] - wy, Y[5] - wz
            u = r00 * vrx + r10 * vry + r20 * vrz          # air-relative velocity in body axes
            vb = r01 * vrx + r11 * vry + r21 * vrz
            wb = r02 * vrx + r12 * vry + r22 * vrz
            speed = np.sqrt(u * u + vb * vb + wb * wb) + 1e-9
            rho, sound = isa(Y[1])
            mach = speed / sound
            qs = (0.5 * self._ref_area) * rho * speed * speed * self.p.drag_scale
            ca = np.interp(mach, self._mach, self._ca)
            cna = np.interp(mach, self._mach, self._cna)
            inv_v = 1.0 / speed
            # Axial force opposes the axial airflow; normal force C_N = C_Nα sinα cosα + C_cross sin²α
            # (Jorgensen), along the crossflow, so F_lat = −qS (v_lat/V)(C_Nα cosα + C_cross sinα).
            lat = np.sqrt(vb * vb + wb * wb)
            k_lat = -qs * inv_v * (cna * np.abs(u) * inv_v + self._crossflow * lat * inv_v)
            if self._disp["normal_rel"]:
                k_lat = k_lat * self.p.normal_scale
            fax = -qs * ca * u * inv_v
            fay, faz = k_lat * vb, k_lat * wb
            arm = c.aero.cp_above_base_m + self.p.cp_offset_m - x_cg
            fx = fx + fax
            fy = fy + fay
            fz = fz + faz
            tq_y = tq_y - arm * faz
            tq_z = tq_z + arm * fay
        inv_m = 1.0 / m
        ax = (r00 * fx + r01 * fy + r02 * fz) * inv_m
        ay = (r10 * fx + r11 * fy + r12 * fz) * inv_m - G0_MPS2
        az = (r20 * fx + r21 * fy + r22 * fz) * inv_m
        w, qx, qy, qz = q
        p, qq, rr = Y[10], Y[11], Y[12]
        d = np.empty_like(Y)
        d[0:3] = Y[3:6]
        d[3], d[4], d[5] = ax, ay, az
        d[6] = -0.5 * (qx * p + qy * qq + qz * rr)
        d[7] = 0.5 * (w * p + qy * rr - qz * qq)
        d[8] = 0.5 * (w * qq + qz * p - qx * rr)
        d[9] = 0.5 * (w * rr + qx * qq - qy * p)
        # Euler's equations for an axisymmetric body: I ω̇ = τ − ω × Iω.
        d[10] = ctx["roll_torque"] / i_roll
        d[11] = (tq_y - (i_roll - i_perp) * rr * p) / i_perp
        d[12] = (tq_z - (i_perp - i_roll) * p * qq) / i_perp
        d[13] = -ctx["mdot"]
        return d, fx - ctx["fx"]      # the axial aerodynamic force (N), for the axial-load sensor

    def _cg_rate(self, mass: np.ndarray, mdot: np.ndarray) -> np.ndarray:
        """dx_cg/dt (m/s): the CoM climbs in the body as the low-lying propellant burns."""
        v = self.config.vehicle      # a CoM offset is constant: the nominal law gives its rate
        return (v.cg_propellant_m - v.cg_height_m(mass)) / mass * -mdot

    def _base_vertical(self, Y: np.ndarray, mdot: np.ndarray,
                       rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Altitude (m) and vertical velocity (m/s) of the base (Y: the columns of environments rows)."""
        w, x, y, z = Y[6:10]
        x_cg = self._cg_height(Y[13], rows)
        r10 = 2 * (x * y + w * z)
        r11 = 1 - 2 * (x * x + z * z)
        r12 = 2 * (y * z - w * x)
        base_y = Y[1] - x_cg * r10
        base_vy = Y[4] + x_cg * (r12 * Y[11] - r11 * Y[12]) - self._cg_rate(Y[13], mdot) * r10
        return base_y, base_vy

    def _observe(self, Y: np.ndarray, axial_load: np.ndarray, mdot: np.ndarray,
                 rows: np.ndarray | None = None) -> np.ndarray:
        """(n, 13) observations of base kinematics, Euler angles (deg), Euler rates (deg/s), axial load
        (Y: the columns of environments rows; None: all)."""
        r = quat_to_dcm(Y[6:10])
        x_cg = self._cg_height(Y[13], rows)
        cg_rate = self._cg_rate(Y[13], mdot)
        p, q, rr = Y[10], Y[11], Y[12]
        rel1, rel2 = -x_cg * rr, x_cg * q                # ω_b × (−x_cg e_x) = (0, rel1, rel2)
        out = np.empty((Y.shape[1], OBS_DIM))
        out[:, 0] = Y[0] - x_cg * r[0]
        out[:, 1] = Y[1] - x_cg * r[3]
        out[:, 2] = Y[2] - x_cg * r[6]
        # v_base = v_cm + ω × (−x_cg e_x) − ẋ_cg e_x, in world axes
        out[:, 3] = Y[3] + r[1] * rel1 + r[2] * rel2 - cg_rate * r[0]
        out[:, 4] = Y[4] + r[4] * rel1 + r[5] * rel2 - cg_rate * r[3]
        out[:, 5] = Y[5] + r[7] * rel1 + r[8] * rel2 - cg_rate * r[6]
        pitch, yaw, roll = dcm_to_euler(r)
        rates = body_rates_to_euler_rates(p, q, rr, yaw, roll)
        out[:, 6], out[:, 7], out[:, 8] = pitch / _DEG, yaw / _DEG, roll / _DEG
        out[:, 9], out[:, 10], out[:, 11] = (x / _DEG for x in rates)
        out[:, 12] = axial_load
        return out

    def _axial_load_now(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axial load (m/s²) and propellant flow (kg/s) of the current state, for environments idx."""
        ctx = self._substep_context(self.delta, self.thrust_centre, self.thrust_outer)
        _, f_aero = self._derivatives(self.Y, ctx)
        return ((ctx["fx"] + f_aero) / self.Y[13])[idx], ctx["mdot"][idx]

    def _record_ends(self, y_prev: np.ndarray, nx_prev: np.ndarray, mdot_prev: np.ndarray, landed: np.ndarray,
                     fuel: np.ndarray, rev: np.ndarray, early: np.ndarray | None) -> None:
        """Store the end state, interpolated inside the substep to the ground crossing (landing) or to
        the mass floor (fuel exhaustion), not the overshoot."""
        ended = landed | fuel | rev | (early if early is not None else False)
        idx = np.flatnonzero(ended)
        y0, y1 = y_prev[:, idx], self.Y[:, idx]
        frac = np.ones(idx.size)
        li, fi = landed[idx], fuel[idx]
        if li.any():
            h0, _ = self._base_vertical(y0[:, li], mdot_prev[idx][li], idx[li])
            h1, _ = self._base_vertical(y1[:, li], self.mdot[idx][li], idx[li])
            frac[li] = np.clip(h0 / np.maximum(h0 - h1, 1e-12), 0.0, 1.0)
        if fi.any():
            m0, m1 = y0[13, fi], y1[13, fi]
            frac[fi] = np.clip((m0 - self.config.terminal.mass_floor_kg) / np.maximum(m0 - m1, 1e-12), 0.0, 1.0)
        yt = y0 + frac * (y1 - y0)
        yt[6:10] /= np.sqrt((yt[6:10] ** 2).sum(axis=0))
        nxt = nx_prev[idx] + frac * (self.axial_load[idx] - nx_prev[idx])
        obs = self._observe(yt, nxt, self.mdot[idx], idx)
        obs[li, 1] = 0.0     # the interpolated crossing is the ground by construction
        self._Y_term[:, idx] = yt
        self.terminal_obs[idx] = obs
        self.terminal_mass_kg[idx] = yt[13]
        reason = np.where(landed[idx], Reason.LANDED, np.where(fuel[idx], Reason.FUEL_EXHAUSTION,
                          np.where(rev[idx], Reason.SPEED_REVERSAL, Reason.EARLY_TERMINATION)))
        self.reason[idx] = reason

    def _advance_turbulence(self) -> None:
        """Dryden low-altitude turbulence (MIL-F-8785C) as first-order Gauss-Markov per axis, updated
        once per control period; airspeed clamped at 10 m/s where frozen turbulence breaks down."""
        c = self.config
        h_ft = np.clip(self._obs[:, 1], 3.0, 1000.0) / 0.3048
        w20 = np.hypot(self.p.wind_x_mps, self.p.wind_z_mps)
        sig_w = c.wind.turbulence_sigma_ratio * w20
        sig_uv = sig_w / (0.177 + 0.000823 * h_ft) ** 0.4
        l_w = h_ft * 0.3048
        l_uv = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048
        speed = np.maximum(np.linalg.norm(self.Y[3:6], axis=0), 10.0)
        t = c.timing.control_period_s
        for k, (sig, ell) in enumerate(((sig_uv, l_uv), (sig_w, l_w), (sig_uv, l_uv))):
            phi = np.exp(-speed * t / ell)
            noise = seeding.normal(self.seeds, self.episode_ids, _STREAMS["turb"] + k, self.steps)
            self.turb[k] = phi * self.turb[k] + sig * np.sqrt(1.0 - phi * phi) * noise
