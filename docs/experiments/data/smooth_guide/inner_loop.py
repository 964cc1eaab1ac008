"""Experiment 37 (d, e): the braking guide (sim/guide.py) with its tilt command and attitude cascade open for
replacement. InnerLoopGuide.act is BrakingGuide.act's vertical loop, mass estimate, lateral velocity law, gimbal
mapping, roll loop and throttle; what turns the lateral state into each axis's angular acceleration is the
subclass's `angular_accelerations` (snap_guide.py, linear_guide.py)."""
import math

import numpy as np

from sim.atmosphere import isa
from sim.config import G0_MPS2
from sim.guide import BrakingGuide

_DEG = math.pi / 180.0


class InnerLoopGuide(BrakingGuide):
    authority = None          # share of the gimbal's authority the law may use (None: the guide's authority_use)
    throttle_gain = 1.0       # multiplies the guide's k_axial

    def angular_accelerations(self, axes, k_eff, tilt_max, acc_max, stage2, y):
        """Per axis (x with pitch, z with yaw), from (position, velocity, tilt, tilt rate, the guide's tilt
        command) of the centre of mass: the angular acceleration (rad/s²) to command."""
        raise NotImplementedError

    def act(self, obs, wind=None):
        g, c = self.gains, self.config
        v, e, act_cfg = c.vehicle, c.engine, c.actuator
        dt = self.dt
        prev = self.last_action
        y, vy = obs[:, 1], obs[:, 4]
        vx_g, vz_g = obs[:, 3], obs[:, 5]
        pitch, yaw, roll = obs[:, 6] * _DEG, obs[:, 7] * _DEG, obs[:, 8] * _DEG
        pitch_rate, yaw_rate, roll_rate = obs[:, 9] * _DEG, obs[:, 10] * _DEG, obs[:, 11] * _DEG
        n_axial = np.maximum(obs[:, 12], 1.0)
        self.stage2 |= vy >= self._v_sw
        stage2 = self.stage2
        n_engines = np.where(stage2, 1.0, 3.0)
        floor = e.throttle_floor
        thr_prev = floor + (1 - floor) * 0.5 * (prev[:, 3] + 1.0)
        thrust_prev = n_engines * thr_prev * e.max_thrust_per_engine_n
        self.mass_kg = np.maximum(self.mass_kg - thrust_prev / (e.isp_s * G0_MPS2) * dt, v.dry_mass_kg)
        m_hat = self.mass_kg
        vy_ref, a_plan = self.vy_reference(y)
        err_vy = vy_ref - vy
        self.int_vy = np.clip(self.int_vy + err_vy * dt, -20.0, 20.0)
        a_ff = a_plan * np.clip(vy / np.minimum(vy_ref, -0.1), 0.0, 2.0)
        a_y = a_ff + g.kv_vertical * err_vy + g.ki_vertical * self.int_vy
        cos_tilt = np.maximum(np.sin(pitch) * np.cos(yaw), 0.5)
        n_cmd = (a_y + G0_MPS2) / cos_tilt
        lat = self.lateral_state(obs, m_hat)
        vx_ref, vz_ref = self.lateral_velocity_reference(lat, n_axial, stage2)
        ex, ez = vx_ref - lat[:, 3], vz_ref - lat[:, 5]
        self.int_vx = np.clip(self.int_vx + ex * dt, -20.0, 20.0)
        self.int_vz = np.clip(self.int_vz + ez * dt, -20.0, 20.0)
        kv = np.where(stage2, g.kv_lateral_stage2, g.kv_lateral)
        ax = kv * ex + g.ki_lateral * self.int_vx
        az = kv * ez + g.ki_lateral * self.int_vz
        rho, sound = isa(y)
        speed = np.sqrt(vx_g * vx_g + vy * vy + vz_g * vz_g) + 1e-9
        qs = 0.5 * rho * speed * speed * self._ref_area
        cna = np.interp(speed / sound, c.aero.mach_table, c.aero.normal_slope_table)
        qsm = qs / m_hat if c.aero.enabled else np.zeros_like(qs)
        k_eff = np.maximum(n_axial - cna * qsm, 2.0)
        tilt_aero = k_eff / (2.0 * self._crossflow * qsm + 1e-9)
        tilt_max = (g.tilt_min_deg + (g.tilt_max_deg - g.tilt_min_deg) * np.clip(y / g.tilt_narrow_m, 0.0, 1.0)) * _DEG
        tilt_max = np.minimum(tilt_max, np.maximum(tilt_aero, g.tilt_min_deg * _DEG))
        self.tilt_x = np.clip(ax / k_eff, -tilt_max, tilt_max)
        self.tilt_z = np.clip(az / k_eff, -tilt_max, tilt_max)
        i_perp, x_cg = v.inertia_perp_kgm2(m_hat), v.cg_height_m(m_hat)
        thrust = np.maximum(m_hat * n_axial, 1.0)
        dmax = act_cfg.max_deflection_deg * _DEG
        share = g.authority_use if self.authority is None else self.authority
        acc_max = share * x_cg * thrust * math.sin(dmax) / i_perp
        axes = ((lat[:, 0], lat[:, 3], 0.5 * math.pi - pitch, -pitch_rate, self.tilt_x),
                (lat[:, 2], lat[:, 5], -yaw, -yaw_rate, self.tilt_z))
        alpha_x, alpha_z = self.angular_accelerations(axes, k_eff, tilt_max, acc_max, stage2, y)
        acc_pitch, acc_yaw = -alpha_x, -alpha_z
        sg, cg_ = np.sin(roll), np.cos(roll)
        cy = np.cos(yaw)
        r_dot = acc_pitch * cy * cg_ - acc_yaw * sg
        q_dot = acc_pitch * cy * sg + acc_yaw * cg_
        k_gimbal = i_perp / (x_cg * thrust)
        d_pitch, d_yaw = k_gimbal * r_dot, k_gimbal * q_dot
        rwn, rz = g.roll_wn_radps, g.roll_zeta
        acc_roll = -rwn * rwn * roll - 2 * rz * rwn * roll_rate
        i_roll = v.inertia_roll_kgm2(m_hat)
        t_outer = np.maximum(thrust / 3.0, 1.0)
        d_roll = np.where(stage2, 0.0, i_roll * acc_roll / (2 * e.outer_offset_m * t_outer))
        n_full = n_engines * e.max_thrust_per_engine_n / m_hat
        thr = np.clip(thr_prev + self.throttle_gain * g.k_axial * (n_cmd - obs[:, 12]) / n_full, floor, 1.0)
        u_thr = 2.0 * (thr - floor) / max(1.0 - floor, 1e-9) - 1.0
        out = np.clip(np.stack([d_pitch / dmax, d_yaw / dmax, d_roll / dmax, u_thr], axis=1), -1.0, 1.0)
        self.last_action = out
        return out
