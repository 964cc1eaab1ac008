"""Which of the plant's initial states can be landed at all, with a given gimbal authority?

    python bench/landability.py [--episodes 200] [--seed 0] [--gimbal-deg 8 5.6] [--workers 2]
                                [--policy P ...] [--json FILE]
    python bench/landability.py --failures-of POLICY [--min-offset-m 0] [--episodes 200] [--gimbal-deg 8] [--json FILE]

A trajectory-optimization study, not a controller: for each episode's initial state and its mean wind (drawn by
the plant exactly as `rajs-eval --seed S` draws them) it asks an optimizer (CasADi + IPOPT, direct multiple
shooting) for the flight that meets every Table I tolerance at touchdown, and reports the share for which one
exists. The model is the plant's translational physics with a rigid-body attitude driven by the gimbal:

- three engines (800 kN each, throttle 0.4-1) until the vertical speed rises to −60 m/s, then the centre engine
  alone (the plant's switch; the outer engines' 0.25 s decay ignored), Isp 285 s, the 40 t floor;
- the thrust along the body axis b plus the gimbal's lateral part T·g, |g| per channel ≤ sin(δ_max) (the
  plant's per-channel position limit: δ_max = 8° nominal, F × 8° under `--gimbal-travel F`);
- the plant's aerodynamics on the air-relative velocity: the axial coefficient and C_Nα against Mach, the
  crossflow drag, the centre of pressure 22 m above the base, the moving centre of mass and lateral inertia;
- the attitude: I·dω/dt = the gimbal's moment (arm: the centre of mass above the gimbal) + the aerodynamic
  moment, db/dt = ω × b (roll, the servo and engine lags and the servo's rate limit ignored: optimistic).

The terminal constraints are Table I's (base within 5 m, lateral speeds ≤ 1 m/s, vertical −1..0 m/s, tilt
≤ 3°, rates ≤ 1.5 °/s). Each is relaxed by a common slack s (in units of its tolerance) that the optimizer
minimizes (s alone: the flight found is a feasible one from its initial guess, not the cheapest); an episode is
landable when s ≤ 1e-3. A local optimizer can miss a
feasible flight: the check is `--policy`, every episode the named policy lands on the plant with that authority
should be landable (the share that is not is printed: the study's false "not landable" rate, or its model's
optimism gap). `--failures-of POLICY` solves only the starts that controller fails (at least `--min-offset-m`
from the pad) and prints its flight beside the solved one: the switch altitude, the flight time and the
propellant left. Optional dependency: casadi (`pip install -e '.[study]'`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from sim.atmosphere import (GAMMA_AIR, GAS_CONSTANT_JPKGK, LAPSE_RATE_KPM, SEA_LEVEL_DENSITY_KGPM3,
                            SEA_LEVEL_TEMPERATURE_K, _DENSITY_EXPONENT)
from sim.atomic import atomic_write
from sim.config import G0_MPS2, PlantConfig
from sim.core import RocketCore
from sim.terminal import Reason

N1, N2 = 24, 36                 # shooting intervals of the three-engine and the one-engine phase
RADIUS_BINS_M = (0.0, 200.0, 400.0, 600.0, 800.0)


def initial_states(cfg: PlantConfig, episodes: int, seed: int) -> list[dict]:
    """Each episode's initial centre-of-mass state, body axis, mass and mean wind, as the plant draws them."""
    core = RocketCore(cfg, episodes)
    core.reset(seed)
    out = []
    for k in range(episodes):
        y = core.Y[:, k]
        w, qx, qy, qz = y[6:10]
        # body x axis (the vehicle's axis) in world axes: first column of the quaternion's rotation matrix
        b = np.array([1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + w * qz), 2 * (qx * qz - w * qy)])
        out.append({"r": y[0:3].tolist(), "v": y[3:6].tolist(), "m": float(y[13]), "b": b.tolist(),
                    "wind": [float(core.p.wind_x_mps[k]), float(core.p.wind_z_mps[k])]})
    return out


def _piecewise_linear(xs, ys):
    """np.interp(x, xs, ys) (held constant outside the table) as an expression CasADi can expand and derive."""
    import casadi as ca
    slopes = [(ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]) for i in range(len(xs) - 1)]

    def f(x):
        xc = ca.fmin(ca.fmax(x, xs[0]), xs[-1])
        out = ys[0] + slopes[0] * (xc - xs[0])
        for i in range(1, len(slopes)):
            out = out + (slopes[i] - slopes[i - 1]) * ca.fmax(xc - xs[i], 0.0)
        return out
    return f


def _model(cfg: PlantConfig):
    import casadi as ca
    v, e, a, t = cfg.vehicle, cfg.engine, cfg.aero, cfg.terminal
    area = math.pi * v.diameter_m ** 2 / 4.0
    crossflow = a.crossflow_drag_coeff * v.length_m * v.diameter_m / area
    ca_of = _piecewise_linear(a.mach_table, a.axial_coeff_table)
    cna_of = _piecewise_linear(a.mach_table, a.normal_slope_table)
    X = ca.SX.sym("x", 13)              # r(3) CoM, v(3), m, b(3) body axis, w(3) angular velocity
    U = ca.SX.sym("u", 3)               # throttle, gimbal channels g1, g2 (sin of the deflection)
    W = ca.SX.sym("w", 2)               # mean wind x, z
    engines = ca.SX.sym("n")
    r, vel, m, b, om = X[0:3], X[3:6], X[6], X[7:10], X[10:13]
    thrust = U[0] * engines * e.max_thrust_per_engine_n
    # the gimbal channels act along two axes normal to b (pitch ~ towards x, yaw ~ towards z)
    ex = ca.vertcat(1, 0, 0) - b[0] * b
    ex = ex / ca.sqrt(ca.dot(ex, ex) + 1e-12)
    ez = ca.cross(ex, b)
    g = U[1] * ex + U[2] * ez
    x_cg = (v.cg_dry_m * v.dry_mass_kg + v.cg_propellant_m * (m - v.dry_mass_kg)) / m
    inertia = v.inertia_perp_dry_kgm2 + v.inertia_perp_per_kg_prop * (m - v.dry_mass_kg)
    h = ca.fmin(ca.fmax(r[1], 0.0), 11000.0)
    theta = 1.0 - (LAPSE_RATE_KPM / SEA_LEVEL_TEMPERATURE_K) * h
    rho = SEA_LEVEL_DENSITY_KGPM3 * theta ** _DENSITY_EXPONENT
    sound = ca.sqrt(GAMMA_AIR * GAS_CONSTANT_JPKGK * SEA_LEVEL_TEMPERATURE_K * theta)
    vr = vel - ca.vertcat(W[0], 0, W[1])
    speed = ca.sqrt(ca.dot(vr, vr) + 1e-6)
    u_ax = ca.dot(vr, b)
    vlat = vr - u_ax * b
    lat = ca.sqrt(ca.dot(vlat, vlat) + 1e-6)
    qs = 0.5 * area * rho * speed * speed
    mach = speed / sound
    f_ax = -qs * ca_of(mach) * u_ax / speed * b
    k_lat = -qs / speed * (cna_of(mach) * ca.sqrt(u_ax * u_ax + 1e-6) / speed + crossflow * lat / speed)
    f_lat = k_lat * vlat
    arm = a.cp_above_base_m - x_cg
    torque = ca.cross(-x_cg * b, thrust * g) + ca.cross(arm * b, f_lat)
    torque = torque - ca.dot(torque, b) * b          # no roll
    acc = (thrust * (b + g) + f_ax + f_lat) / m - ca.vertcat(0, G0_MPS2, 0)
    dX = ca.vertcat(vel, acc, -thrust / (e.isp_s * G0_MPS2), ca.cross(om, b), torque / inertia)
    f = ca.Function("f", [X, U, W, engines], [dX])
    dt = ca.SX.sym("dt")

    def rk4(x, u, w, n, h):
        k1 = f(x, u, w, n)
        k2 = f(x + h / 2 * k1, u, w, n)
        k3 = f(x + h / 2 * k2, u, w, n)
        k4 = f(x + h * k3, u, w, n)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("step", [X, U, W, engines, dt], [rk4(X, U, W, engines, dt)])


class Problem:
    """The optimization problem for one gimbal authority, built once (the start and the wind are parameters);
    `solve` flies it from one start."""

    def __init__(self, cfg: PlantConfig, gimbal_deg: float, max_iter: int = 1000):
        import casadi as ca
        step = _model(cfg)
        self.cfg, self.gmax = cfg, math.sin(math.radians(gimbal_deg))
        t, e, v = cfg.terminal, cfg.engine, cfg.vehicle
        opti = self.opti = ca.Opti()
        X1, X2 = opti.variable(13, N1 + 1), opti.variable(13, N2 + 1)
        U1, U2 = opti.variable(3, N1), opti.variable(3, N2)
        T1, T2, s = opti.variable(), opti.variable(), opti.variable()
        self.x0, self.w = opti.parameter(13), opti.parameter(2)
        opti.subject_to(X1[:, 0] == self.x0)
        for X, U, n, N, T in ((X1, U1, 3.0, N1, T1), (X2, U2, 1.0, N2, T2)):
            for k in range(N):
                opti.subject_to(X[:, k + 1] == step(X[:, k], U[:, k], self.w, n, T / N))
            opti.subject_to(opti.bounded(e.throttle_floor, U[0, :], 1.0))
            opti.subject_to(opti.bounded(-self.gmax, U[1:3, :], self.gmax))
            opti.subject_to(X[6, :] >= v.dry_mass_kg)
            opti.subject_to(X[8, :] >= math.cos(math.radians(60.0)))      # body axis within 60° of vertical
        opti.subject_to(X2[:, 0] == X1[:, N1])
        opti.subject_to(X1[4, N1] == e.switch_vy_mps)                     # the 3 -> 1 engine switch
        opti.subject_to(X1[4, :N1] <= e.switch_vy_mps)
        opti.subject_to(opti.bounded(0.5, T1, 40.0))
        opti.subject_to(opti.bounded(1.0, T2, 60.0))
        xf = X2[:, N2]
        m_f, b_f = xf[6], xf[7:10]
        x_cg = (v.cg_dry_m * v.dry_mass_kg + v.cg_propellant_m * (m_f - v.dry_mass_kg)) / m_f
        base = xf[0:3] - x_cg * b_f
        opti.subject_to(base[1] == 0.0)                                   # touchdown of the base
        opti.subject_to(X1[1, :] >= 10.0)                                 # above the ground until then
        opti.subject_to(X2[1, :] >= 0.0)
        opti.subject_to(s >= 0)
        sin_tilt = math.sin(math.radians(t.pitch_deg))
        rate = math.radians(t.pitch_rate_dps)
        for val, tol in ((base[0], t.x_m), (base[2], t.z_m), (xf[3], t.vx_mps), (xf[5], t.vz_mps),
                         (b_f[0], sin_tilt), (b_f[2], sin_tilt), (xf[10], rate), (xf[11], rate), (xf[12], rate)):
            opti.subject_to(opti.bounded(-tol * (1 + s), val, tol * (1 + s)))
        mid, half = 0.5 * (t.vy_min_mps + t.vy_max_mps), 0.5 * (t.vy_max_mps - t.vy_min_mps)
        opti.subject_to(opti.bounded(mid - half * (1 + s), xf[4], mid + half * (1 + s)))
        opti.minimize(s)
        opti.solver("ipopt", {"print_time": False, "expand": True},
                    {"print_level": 0, "max_iter": max_iter, "tol": 1e-7, "acceptable_tol": 1e-5, "sb": "yes"})
        self.X1, self.X2, self.U1, self.U2, self.T1, self.T2, self.s, self.m_f = X1, X2, U1, U2, T1, T2, s, m_f

    def _guess(self, start: dict) -> None:
        """A straight two-phase descent: the 3-engine phase brakes to the switch speed halfway across."""
        opti, e = self.opti, self.cfg.engine
        r0, v0, m0 = np.array(start["r"]), np.array(start["v"]), start["m"]
        t1 = max(1.0, (e.switch_vy_mps - v0[1]) / 20.0)
        y1 = max(150.0, r0[1] + 0.5 * (v0[1] + e.switch_vy_mps) * t1)
        r_sw = np.array([r0[0] * 0.5, y1, r0[2] * 0.5])
        v_sw = np.array([v0[0] * 0.5, e.switch_vy_mps, v0[2] * 0.5])
        for X, U, N, ra, rb, va, vb, ma, mb in ((self.X1, self.U1, N1, r0, r_sw, v0, v_sw, m0, m0 - 4000.0),
                                                (self.X2, self.U2, N2, r_sw, np.zeros(3), v_sw, np.zeros(3),
                                                 m0 - 4000.0, m0 - 7000.0)):
            lam = np.linspace(0, 1, N + 1)
            guess = np.zeros((13, N + 1))
            guess[0:3] = ra[:, None] + (rb - ra)[:, None] * lam
            guess[3:6] = va[:, None] + (vb - va)[:, None] * lam
            guess[6] = ma + (mb - ma) * lam
            guess[8] = 1.0
            opti.set_initial(X, guess)
            opti.set_initial(U, np.vstack([np.full(N, 0.7), np.zeros(N), np.zeros(N)]))
        opti.set_initial(self.T1, t1)
        opti.set_initial(self.T2, 12.0)
        opti.set_initial(self.s, 10.0)

    def solve(self, start: dict) -> dict:
        """The least terminal slack a flight from `start` reaches, and what that flight uses."""
        opti = self.opti
        opti.set_value(self.x0, start["r"] + start["v"] + [start["m"]] + start["b"] + [0.0, 0.0, 0.0])
        opti.set_value(self.w, start["wind"])
        self._guess(start)
        t0 = time.perf_counter()
        try:
            sol = opti.solve()
            status = "solved"
            slack, m_f = float(sol.value(self.s)), float(sol.value(self.m_f))
            t1, t2 = float(sol.value(self.T1)), float(sol.value(self.T2))
            g = max(float(np.abs(sol.value(self.U1)[1:3]).max()), float(np.abs(sol.value(self.U2)[1:3]).max()))
            xs = sol.value(self.X1)[:, -1]                 # the state at the engine switch
            y_sw = float(xs[1] - self.cfg.vehicle.cg_height_m(xs[6]) * xs[8])     # of the base, as observed
        except RuntimeError:
            status = opti.debug.return_status()
            slack, m_f, t1, t2, g, y_sw = math.inf, math.nan, math.nan, math.nan, math.nan, math.nan
        ok = math.isfinite(m_f)
        return {"slack": slack, "status": status,
                "propellant_left_kg": m_f - self.cfg.vehicle.dry_mass_kg if ok else None,
                "t1_s": t1 if ok else None, "t2_s": t2 if ok else None, "switch_altitude_m": y_sw if ok else None,
                "gimbal_used_rel": g / self.gmax if ok else None, "solve_s": time.perf_counter() - t0}


def _solve_all(jobs: list, workers: int):
    """(episode, authority, result) of each job, in order: in this process with one worker, else in a pool;
    a progress line on stderr every 20 solves."""
    t0 = time.time()
    if workers == 1:
        results = map(_job, jobs)
    else:
        ex = ProcessPoolExecutor(workers)
        results = ex.map(_job, jobs, chunksize=1)
    try:
        for n, out in enumerate(results):
            if (n + 1) % 20 == 0:
                print(f"  {n + 1}/{len(jobs)} solved, {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
            yield out
    finally:
        if workers != 1:
            ex.shutdown()


def _flown_plant(cfg: PlantConfig, gimbal_deg: float) -> PlantConfig:
    """The plant a controller flies at a gimbal authority: the servo's travel limited to gimbal_deg."""
    return cfg.replace(actuator={"travel_rel": gimbal_deg / cfg.actuator.max_deflection_deg})


def _radii(starts: list[dict]) -> np.ndarray:
    """Each start's horizontal distance from the pad (m)."""
    return np.array([math.hypot(s["r"][0], s["r"][2]) for s in starts])


def _write_json(path: str, obj: dict, **kw) -> None:
    atomic_write(path, lambda f: f.write(json.dumps(obj, indent=1, **kw).encode()))


def _unresolvable(name: str, flag: str) -> str:
    """'' if rajs-eval resolves the controller `name`, else its one-line error (naming `flag`)."""
    from evaluation.resolve import resolve_once
    try:
        resolve_once(name, PlantConfig(), flag)
    except ValueError as exc:
        return str(exc)
    return ""


def controller_flights(cfg: PlantConfig, name: str, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """A named controller's flights of the same episodes (the plant's draw, `rajs-eval --seed S`): success, how
    each ended (sim.terminal.Reason), flight time, propellant left at the end and the base's altitude at the 3 -> 1
    engine switch (NaN when the flight ended before it). The altitude is read at the end of the control period in
    which the plant switched (on the base's vertical speed), up to one period's descent (~6 m) below the switch;
    the optimizer switches on the centre of mass's."""
    from evaluation.resolve import factory_for
    from sim.evaluate import fly_closing
    controller = factory_for(name, cfg)(cfg, episodes)
    core = RocketCore(cfg, episodes, builtin_baseline=controller is None)     # None: the plant's own baseline
    core.reset(seed)
    y_switch = np.full(episodes, np.nan)

    def on_step(_applied: np.ndarray) -> None:
        new = core.stage2 & np.isnan(y_switch)
        y_switch[new] = core.true_observation()[new, 1]

    fly_closing(core, controller, on_step)
    res = core.episode_results(np.arange(episodes))
    return {"success": res["success"].astype(bool), "reason": res["reason"], "time_s": res["time_s"],
            "propellant_left_kg": res["terminal_mass_kg"] - cfg.vehicle.dry_mass_kg, "switch_altitude_m": y_switch}


def _finite(v):
    """A number for JSON: None where it is not finite (a failed solve's slack, a flight that never switched)."""
    return float(v) if v is not None and math.isfinite(v) else None


def _median(values) -> float:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    return float(np.median(v)) if v.size else math.nan


_PROBLEMS: dict = {}


def _job(args):
    """One start at one authority in a worker process (each builds its problems once)."""
    k, start, deg = args
    if deg not in _PROBLEMS:
        _PROBLEMS[deg] = Problem(PlantConfig(), deg)
    return k, deg, _PROBLEMS[deg].solve(start)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--gimbal-deg", type=float, nargs="+", default=None, help="authorities to study (default 8 5.6; "
                   "8 with --failures-of)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--policy", action="append", default=[], help="a controller whose landings check the study")
    p.add_argument("--failures-of", metavar="POLICY", help="solve only the starts this controller fails (with the "
                   "one --gimbal-deg given) and compare its flights with the solved ones")
    p.add_argument("--min-offset-m", type=float, default=0.0, help="with --failures-of: only the failures that start "
                   "at least this far from the pad")
    p.add_argument("--json", help="write every episode's result here")
    a = p.parse_args(argv)
    if a.gimbal_deg is None:
        a.gimbal_deg = [8.0] if a.failures_of else [8.0, 5.6]
    try:
        import casadi  # noqa: F401
    except ImportError:
        print("landability: error: casadi is not installed (pip install -e '.[study]')", file=sys.stderr)
        return 2
    problems = [f"--episodes: must be >= 1, got {a.episodes}" if a.episodes < 1 else "",
                f"--workers: must be >= 1, got {a.workers}" if a.workers < 1 else "",
                f"--gimbal-deg: each must lie in (0, 30), got {a.gimbal_deg}" if not all(0 < d < 30 for d in a.gimbal_deg) else ""]
    if a.json:
        parent = os.path.dirname(os.path.abspath(a.json))
        if os.path.isdir(a.json):
            problems.append(f"--json: {a.json} is a folder")
        elif not os.path.isdir(parent) or not os.access(parent, os.W_OK):
            problems.append(f"--json: {parent} is not a writable folder")
    if a.min_offset_m != 0.0 and not a.failures_of:
        problems.append("--min-offset-m: only with --failures-of")
    # controllers resolved now: a bad name would end the study after its solves
    problems += [_unresolvable(name, "--policy") for name in a.policy]
    limit = PlantConfig().actuator.max_deflection_deg
    if (a.policy or a.failures_of) and any(d > limit for d in a.gimbal_deg):
        problems.append(f"--gimbal-deg: a controller flies at most the plant's {limit:g}°, got {a.gimbal_deg}")
    if a.failures_of:
        problems += [f"--gimbal-deg: with --failures-of give one, got {a.gimbal_deg}" if len(a.gimbal_deg) != 1 else "",
                     "--policy: not with --failures-of (the failures are that controller's)" if a.policy else "",
                     f"--min-offset-m: must be >= 0, got {a.min_offset_m}" if not a.min_offset_m >= 0 else "",
                     _unresolvable(a.failures_of, "--failures-of")]
    problems = [x for x in problems if x]
    if problems:                                   # before any work: the study takes minutes
        print(f"landability: error: {problems[0]}", file=sys.stderr)
        return 2
    cfg = PlantConfig()
    if a.failures_of:
        return _failures(cfg, a)
    starts = initial_states(cfg, a.episodes, a.seed)
    radius = _radii(starts)
    jobs = [(k, st, d) for d in a.gimbal_deg for k, st in enumerate(starts)]
    res: dict[float, list] = {d: [None] * len(starts) for d in a.gimbal_deg}
    for k, d, r in _solve_all(jobs, a.workers):
        res[d][k] = r
    flown: dict[str, dict[float, np.ndarray]] = {}
    if a.policy:
        from evaluation.resolve import factory_for
        from sim.evaluate import run_episodes
        for name in a.policy:
            flown[name] = {}
            for d in a.gimbal_deg:
                plant = _flown_plant(cfg, d)
                flown[name][d] = run_episodes(plant, factory_for(name, plant), a.episodes, a.seed)["success"].astype(bool)
    bins = list(zip(RADIUS_BINS_M[:-1], RADIUS_BINS_M[1:]))
    print(f"{a.episodes} initial states of seed {a.seed} (the plant's draw, wind U(0, 15) m/s); landable: a flight "
          f"meeting every Table I tolerance exists (slack <= 1e-3)")
    head = f"{'gimbal':>8} {'landable':>9} " + " ".join(f"{f'{lo:.0f}-{hi:.0f} m':>10}" for lo, hi in bins)
    print(head)
    summary = {}
    for d in a.gimbal_deg:
        ok = np.array([r["slack"] <= 1e-3 for r in res[d]])
        row = f"{d:>7.2f}° {ok.mean():>9.3f} "
        per_bin = []
        for lo, hi in bins:
            sel = (radius >= lo) & (radius < hi)
            per_bin.append(float(ok[sel].mean()) if sel.any() else None)
            row += f"{(f'{ok[sel].mean():.3f} ({sel.sum()})' if sel.any() else '-'):>10} "
        print(row)
        summary[d] = {"landable": float(ok.mean()), "by_radius": per_bin,
                      "solver_failures": int(sum(r["status"] != "solved" for r in res[d]))}
        for name, by in flown.items():
            s = by[d]
            missed = (s & ~ok).sum()
            print(f"{'':>8} {name} lands {s.mean():.3f}; of its landings the study finds {missed} "
                  f"({missed / max(s.sum(), 1):.3f}) not landable")
            summary[d].setdefault("policies", {})[name] = {"success": float(s.mean()), "landed_not_landable": int(missed)}
    if a.json:
        _write_json(a.json, {"episodes": a.episodes, "seed": a.seed, "summary": {str(k): v for k, v in summary.items()},
                             "radius_m": radius.tolist(), "episodes_detail": {str(d): res[d] for d in a.gimbal_deg}})
    return 0


def _failures(cfg: PlantConfig, a) -> int:
    """--failures-of: the controller's failed starts, each solved, its flight beside the solved one."""
    d = a.gimbal_deg[0]
    flown = controller_flights(_flown_plant(cfg, d), a.failures_of, a.episodes, a.seed)
    starts = initial_states(cfg, a.episodes, a.seed)
    radius = _radii(starts)
    picked = np.flatnonzero(~flown["success"] & (radius >= a.min_offset_m))
    solved = {k: r for k, _, r in _solve_all([(int(k), starts[k], d) for k in picked], a.workers)}
    print(f"{a.failures_of}: {int((~flown['success']).sum())} failures of {a.episodes} episodes of seed {a.seed} at "
          f"{d:g}° of gimbal; {picked.size} start >= {a.min_offset_m:g} m from the pad, each solved (landable: slack <= 1e-3)")
    print(f"{'episode':>8} {'|r0| m':>7} {'landable':>8} | {'ended':>16} {'switch alt m':>12} {'flight s':>9} {'propellant kg':>13} "
          f"| {'optimum: switch alt m':>21} {'flight s':>9} {'propellant kg':>13}")
    rows = []
    for k in picked:
        r = solved[int(k)]
        ok = r["slack"] <= 1e-3
        t_opt = r["t1_s"] + r["t2_s"] if r["t1_s"] is not None else None
        rows.append({"episode": int(k), "radius_m": float(radius[k]), "landable": bool(ok), "status": r["status"],
                     "slack": _finite(r["slack"]), "flown_end": Reason(int(flown["reason"][k])).name.lower(),
                     "flown": {f: _finite(float(flown[f][k])) for f in ("switch_altitude_m", "time_s", "propellant_left_kg")},
                     "optimum": {"switch_altitude_m": r["switch_altitude_m"], "time_s": t_opt,
                                 "propellant_left_kg": r["propellant_left_kg"]}})
        fmt = lambda v, w: f"{v:>{w}.0f}" if v is not None and np.isfinite(v) else f"{'-':>{w}}"
        print(f"{k:>8} {radius[k]:>7.0f} {str(ok):>8} | {rows[-1]['flown_end']:>16} {fmt(flown['switch_altitude_m'][k], 12)} "
              f"{flown['time_s'][k]:>9.1f} {fmt(flown['propellant_left_kg'][k], 13)} | "
              f"{fmt(r['switch_altitude_m'] if ok else None, 21)} {fmt(t_opt if ok else None, 9)} "
              f"{fmt(r['propellant_left_kg'] if ok else None, 13)}")
    land = [row for row in rows if row["landable"]]
    unsolved = sum(row["status"] != "solved" for row in rows)
    med = {side: {f: _median([row[side][f] for row in land]) for f in ("switch_altitude_m", "time_s", "propellant_left_kg")}
           for side in ("flown", "optimum")}
    print(f"landable: {len(land)} of {len(rows)} (solver failures: {unsolved}); medians over them, flown / optimum: switch altitude "
          f"{med['flown']['switch_altitude_m']:.0f} / {med['optimum']['switch_altitude_m']:.0f} m, flight "
          f"{med['flown']['time_s']:.1f} / {med['optimum']['time_s']:.1f} s, propellant left "
          f"{med['flown']['propellant_left_kg']:.0f} / {med['optimum']['propellant_left_kg']:.0f} kg")
    if a.json:
        _write_json(a.json, {"policy": a.failures_of, "episodes": a.episodes, "seed": a.seed, "gimbal_deg": d,
                             "min_offset_m": a.min_offset_m, "failures": int((~flown["success"]).sum()),
                             "success": float(flown["success"].mean()), "solver_failures": unsolved,
                             "medians_of_landable": {side: {f: _finite(v) for f, v in m.items()}
                                                     for side, m in med.items()},
                             "rows": rows}, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
