"""Experiment 37 (d), throwaway prototype: the braking guide with its lateral velocity loop, tilt command and
attitude cascade replaced by one receding-horizon law per horizontal axis that plans for the attitude dynamics.

Per axis the centre of mass's lateral position r, velocity v, acceleration a = k_eff·θ (θ the body tilt, k_eff
the lateral acceleration per radian of tilt, as the guide computes it) and jerk j = k_eff·ω form a chain of four
integrators driven by the snap u = k_eff·α (α the angular acceleration the gimbal gives). Each control period the
law takes the minimum-∫u² control that brings (r, v, a, j) to zero in T = max(frac·time to go − t_end, t_min) (the
time to go from the guide's descent profile) and applies its first value:

    u = −(k1·r/T⁴ + k2·v/T³ + k3·a/T² + k4·j/T),      α = u / k_eff, clipped to the gimbal's authority,

with k = (840, 480, 120, 16) computed below from the controllability Gramian (n = 2 gives ZEM/ZEV's 6 and 4).
The tilt is kept inside the guide's tilt limit by a guard on α. The vertical loop, the throttle and the roll loop
are the guide's. Long times to go make small, smooth commands; the plan re-made every step absorbs the wind.

    python docs/experiments/data/smooth_guide/snap_guide.py EPISODES SEED '{"t_end": 2.0}' ...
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


def min_energy_gains(n: int) -> np.ndarray:
    """k of u = −Σ k_i x_i / T^(n−i) (x = position … (n−1)th derivative) for the chain of n integrators, T = 1."""
    p = np.arange(n - 1, -1, -1)                       # powers of s in e^{As}B = [s^(n-1)/(n-1)!, ..., 1]
    f = np.array([math.factorial(int(q)) for q in p], dtype=float)
    W = 1.0 / (f[:, None] * f[None, :] * (p[:, None] + p[None, :] + 1))
    Phi = np.array([[1.0 / math.factorial(j - i) if j >= i else 0.0 for j in range(n)] for i in range(n)])
    g = 1.0 / f                                        # B' e^{A'T} at T = 1
    return g @ np.linalg.solve(W, Phi)


class SnapGuide(BrakingGuide):
    def __init__(self, config, n, t_end=2.0, t_min=3.0, guard_kp=1.0, guard_kd=2.0, auth=1.0, frac=1.0):
        super().__init__(config, n)
        self.k = min_energy_gains(4)
        self.t_end, self.t_min, self.kp, self.kd, self.auth, self.frac = t_end, t_min, guard_kp, guard_kd, auth, frac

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
        # vertical: the guide's
        vy_ref, a_plan = self.vy_reference(y)
        err_vy = vy_ref - vy
        self.int_vy = np.clip(self.int_vy + err_vy * dt, -20.0, 20.0)
        a_ff = a_plan * np.clip(vy / np.minimum(vy_ref, -0.1), 0.0, 2.0)
        a_y = a_ff + g.kv_vertical * err_vy + g.ki_vertical * self.int_vy
        cos_tilt = np.maximum(np.sin(pitch) * np.cos(yaw), 0.5)
        n_cmd = (a_y + G0_MPS2) / cos_tilt
        # lateral + attitude: the receding-horizon minimum-snap law per axis
        lat = self.lateral_state(obs, m_hat)
        rho, sound = isa(y)
        speed = np.sqrt(vx_g * vx_g + vy * vy + vz_g * vz_g) + 1e-9
        qs = 0.5 * rho * speed * speed * self._ref_area
        cna = np.interp(speed / sound, c.aero.mach_table, c.aero.normal_slope_table)
        qsm = qs / m_hat if c.aero.enabled else np.zeros_like(qs)
        k_eff = np.maximum(n_axial - cna * qsm, 2.0)
        tilt_aero = k_eff / (2.0 * self._crossflow * qsm + 1e-9)
        tilt_max = (g.tilt_min_deg + (g.tilt_max_deg - g.tilt_min_deg) * np.clip(y / g.tilt_narrow_m, 0.0, 1.0)) * _DEG
        tilt_max = np.minimum(tilt_max, np.maximum(tilt_aero, g.tilt_min_deg * _DEG))
        T = np.maximum(self.frac * self.time_to_go(y) - self.t_end, self.t_min)
        i_perp, x_cg = v.inertia_perp_kgm2(m_hat), v.cg_height_m(m_hat)
        thrust = np.maximum(m_hat * n_axial, 1.0)
        dmax = act_cfg.max_deflection_deg * _DEG
        acc_max = self.auth * x_cg * thrust * math.sin(dmax) / i_perp
        k1, k2, k3, k4 = self.k
        alphas = []
        for r, vv, th, om in ((lat[:, 0], lat[:, 3], 0.5 * math.pi - pitch, -pitch_rate),
                              (lat[:, 2], lat[:, 5], -yaw, -yaw_rate)):
            a, j = k_eff * th, k_eff * om
            u = -(k1 * r / T**4 + k2 * vv / T**3 + k3 * a / T**2 + k4 * j / T)
            al = u / k_eff
            hi = self.kp * (tilt_max - th) - self.kd * om
            lo = self.kp * (-tilt_max - th) - self.kd * om
            alphas.append(np.clip(np.clip(al, lo, hi), -acc_max, acc_max))
        self.tilt_x, self.tilt_z = 0.5 * math.pi - pitch, -yaw       # recorded only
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
        thr = np.clip(thr_prev + g.k_axial * (n_cmd - obs[:, 12]) / n_full, floor, 1.0)
        u_thr = 2.0 * (thr - floor) / max(1.0 - floor, 1e-9) - 1.0
        out = np.clip(np.stack([d_pitch / dmax, d_yaw / dmax, d_roll / dmax, u_thr], axis=1), -1.0, 1.0)
        self.last_action = out
        return out


def evaluate(kw, n=2000, seed=1):
    res = run_episodes(PlantConfig(), lambda c, k: SnapGuide(c, k, **kw), n, seed)
    r0 = np.hypot(res["initial_obs"][:, 0], res["initial_obs"][:, 2])
    ok = res["success"]
    bins = [float(ok[(r0 >= lo) & (r0 < hi)].mean()) for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    return float(ok.mean()), bins, float(res["f2"].mean()), res


if __name__ == "__main__":
    print("min-energy gains n=2:", min_energy_gains(2), " n=4:", min_energy_gains(4))
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        s, b, f2, res = evaluate(json.loads(spec), n, seed)
        u, cnt = np.unique(res["reason"], return_counts=True)
        print(f"{spec:40s} {s:.4f} bins " + " ".join(f"{x:.3f}" for x in b) + f" F2 {f2:.4f} "
              f"{dict(zip(u.tolist(), cnt.tolist()))} err>1 " + str(np.round((res['normalized_error'] > 1).mean(0), 3)), flush=True)
