"""Experiment 37 (e), throwaway prototype: the braking guide with a smooth inner loop, to see whether the guide's
F2 (0.027; the shipped policy's 0.016, issue 21's target 0.0018) can fall without losing its landings.

Three changes to sim/guide.py's BrakingGuide, everything else (its vertical profile, lateral velocity law and
gains, roll loop) kept:
- the tilt command passes a critically damped second-order filter (natural frequency wf1 with three engines, wf2
  with one) instead of the slew limit alone, so the attitude reference is smooth to its second derivative;
- the attitude loop is linear: α = θ̈_ref + 2ζω_a(θ̇_ref − θ̇) + ω_a²(θ_ref − θ), with ω_a per phase (wa1, wa2),
  clipped to the gimbal's authority (the guide's: a rate command capped at sqrt(a_max·|error|), bang-bang);
- the throttle's integral gain on the axial-load error is k_axial·ka (ka ≤ 1 smooths the throttle channel).

    python docs/experiments/data/smooth_guide/linear_guide.py EPISODES SEED '{"wf2": 1.5, "wa2": 1.2}' ...
"""
import json
import math
import sys

import numpy as np

from sim.atmosphere import isa
from sim.config import G0_MPS2, PlantConfig
from sim.evaluate import run_episodes
from sim.guide import BrakingGuide

_DEG = math.pi / 180.0


class LinearGuide(BrakingGuide):
    def __init__(self, config, n, wf1=3.0, wf2=1.5, wa1=3.0, wa2=1.5, zeta=0.8, ka=1.0):
        super().__init__(config, n)
        self.wf = (wf1, wf2); self.wa = (wa1, wa2); self.zeta, self.ka = zeta, ka
        self.ref = np.zeros((2, n)); self.ref_rate = np.zeros((2, n))

    def reset(self, env_indices=None):
        super().reset(env_indices)
        if hasattr(self, "ref"):
            idx = slice(None) if env_indices is None else env_indices
            self.ref[:, idx] = 0.0; self.ref_rate[:, idx] = 0.0

    def compact(self, keep):
        super().compact(keep); self.ref = self.ref[:, keep]; self.ref_rate = self.ref_rate[:, keep]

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
        slew = g.tilt_rate_dps * _DEG
        self.tilt_x = np.clip(ax / k_eff, -tilt_max, tilt_max)
        self.tilt_z = np.clip(az / k_eff, -tilt_max, tilt_max)
        wf = np.where(stage2, self.wf[1], self.wf[0]); wa = np.where(stage2, self.wa[1], self.wa[0])
        i_perp, x_cg = v.inertia_perp_kgm2(m_hat), v.cg_height_m(m_hat)
        thrust = np.maximum(m_hat * n_axial, 1.0)
        dmax = act_cfg.max_deflection_deg * _DEG
        acc_max = g.authority_use * x_cg * thrust * math.sin(dmax) / i_perp
        alphas = []
        for k, (raw, th, om) in enumerate(((self.tilt_x, 0.5 * math.pi - pitch, -pitch_rate),
                                           (self.tilt_z, -yaw, -yaw_rate))):
            # the reference: a critically damped second-order filter of the raw tilt command, rate-limited
            acc_ref = wf * wf * (raw - self.ref[k]) - 2.0 * wf * self.ref_rate[k]
            self.ref_rate[k] = np.clip(self.ref_rate[k] + acc_ref * dt, -slew, slew)
            self.ref[k] = self.ref[k] + self.ref_rate[k] * dt
            al = acc_ref + 2 * self.zeta * wa * (self.ref_rate[k] - om) + wa * wa * (self.ref[k] - th)
            alphas.append(np.clip(al, -acc_max, acc_max))
        acc_pitch, acc_yaw = -alphas[0], -alphas[1]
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
        thr = np.clip(thr_prev + self.ka * g.k_axial * (n_cmd - obs[:, 12]) / n_full, floor, 1.0)
        u_thr = 2.0 * (thr - floor) / max(1.0 - floor, 1e-9) - 1.0
        out = np.clip(np.stack([d_pitch / dmax, d_yaw / dmax, d_roll / dmax, u_thr], axis=1), -1.0, 1.0)
        self.last_action = out
        return out


def evaluate(kw, n=2000, seed=1):
    res = run_episodes(PlantConfig(), lambda c, k: LinearGuide(c, k, **kw), n, seed)
    r0 = np.hypot(res["initial_obs"][:, 0], res["initial_obs"][:, 2])
    ok = res["success"]
    bins = [float(ok[(r0 >= lo) & (r0 < hi)].mean()) for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    return float(ok.mean()), bins, float(res["f2"].mean()), res


if __name__ == "__main__":
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        s, b, f2, res = evaluate(json.loads(spec), n, seed)
        u, cnt = np.unique(res["reason"], return_counts=True)
        print(f"{spec:55s} {s:.4f} bins " + " ".join(f"{x:.3f}" for x in b) + f" F2 {f2:.4f} "
              f"{dict(zip(u.tolist(), cnt.tolist()))}", flush=True)
