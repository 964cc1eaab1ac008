"""Policy input features: fixed-size state the step function keeps, so the policy can cancel what it cannot see.

The wind is unobserved and pushes steadily: a memoryless policy lands with an offset proportional to it.
A feature is computed in float32 from the observation and its own few floats of state, once per control
period, inside the policy's step function; its values are appended to the network input after the
observation and the applied command. This module is the one specification: the trainer's environments,
rajs-eval's torch controller and the exporter's golden reference call `FeatureState`, and the generated C
(export/templates/policy.c.j2) implements the same float32 operations in the same order, checked bit for
bit against it. State is reset at the start of an episode and at a guide-to-policy handover.

- `position_integral` (2 values, 2 floats of state): the integrals of the horizontal position,
  I ← clip(I + dt·p, −I_max, I_max) for p = x, z (m·s): integral action against a steady offset.
- `disturbance_estimate` (2 values, 5 floats of state): a low-pass estimate of the horizontal specific force
  that the thrust does not explain, d ← d + α·((v − v_prev)/dt − n·b − d) with n the measured axial load
  and b the small-angle lateral components of the body axis, ((90° − pitch)·π/180, −yaw·π/180) (m/s²); held
  at 0 until a previous velocity exists. The wind's push (and any other unmodelled force) shows here.
- `near_field` (6 values, no state): the position and velocity at the scale of the last seconds of the
  flight, clip(o·(1/s), −1, 1) for x, y, z (s = 25, 100, 25 m) and vx, vy, vz (s = 5, 20, 5 m/s). An input
  normalizer fitted on whole flights (altitude std about 500 m) squeezes the last metres into a few
  hundredths of a unit; these channels resolve them while the observation keeps the whole flight in range.
- `guide_state` (7 values, 7 floats of state): the braking-aware guide's own state (sim/guide.py with the
  gains the policy file records, GuideGains' defaults in a file that records none, and the policy's nominal
  plant), stepped on the observation and the applied command as if
  the guide flew: its vertical and lateral velocity-error integrals /20 (m), its slew-limited tilt commands
  /0.5 (rad), its mass estimate as the share of the propellant left, and its latched engine-switch flag.
  What the guide remembers and the observation does not show; a DAgger copy of the guide needs it
  (docs/experiments/28-guide-state-oracle.md). `guide_state_step` is the guide's update written out in
  float32 (the ISA density tabulated every 100 m, the C_Nα table interpolated by hand, square roots only):
  within float32 rounding of the guide's own float64 state. A handover resets it like every feature: the
  mass estimate restarts at the nominal initial mass, so it is meant for policies that fly whole flights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

F32 = np.float32
DEG_TO_RAD = F32(np.pi / 180.0)
POSITION_INTEGRAL_MAX = F32(5000.0)      # m·s: a bound on the integral state (no windup beyond it)
DISTURBANCE_ALPHA = F32(0.1)             # per control period: a 1 s time constant at 0.1 s
NEAR_FIELD_SCALE = ((0, 25.0), (1, 100.0), (2, 25.0), (3, 5.0), (4, 20.0), (5, 5.0))
"""near_field: (observation column, scale in m or m/s); the value is clip(o·F32(1/scale), −1, 1)."""
NEAR_FIELD_GAIN = tuple((col, F32(1.0 / scale)) for col, scale in NEAR_FIELD_SCALE)


@dataclass(frozen=True)
class Feature:
    name: str
    outputs: tuple[str, ...]      # names of the values appended to the input
    state: tuple[str, ...]        # names of the floats of state
    doc: str
    scale: float                  # a typical magnitude of its values (an untrained policy's normalizer)
    exportable: bool = True       # the generated C implements it (export/templates/policy.c.j2)


FEATURES: dict[str, Feature] = {
    "position_integral": Feature("position_integral", ("int_x_ms", "int_z_ms"), ("int_x", "int_z"),
                                 "integrals of the horizontal position (m·s)", 2000.0),
    "disturbance_estimate": Feature("disturbance_estimate", ("dist_x_mps2", "dist_z_mps2"),
                                    ("prev_vx", "prev_vz", "have_prev", "dist_x", "dist_z"),
                                    "low-pass horizontal specific force the thrust does not explain (m/s²)", 1.0),
    "near_field": Feature("near_field", ("near_x", "near_y", "near_z", "near_vx", "near_vy", "near_vz"), (),
                          "position and velocity at the last seconds' scale, clip(o/s, -1, 1)", 0.5),
    "guide_state": Feature("guide_state", ("guide_int_vy", "guide_int_vx", "guide_int_vz", "guide_tilt_x",
                                           "guide_tilt_z", "guide_propellant_share", "guide_stage2"),
                           ("int_vy", "int_vx", "int_vz", "tilt_x", "tilt_z", "mass_kg", "stage2"),
                           "the braking guide's integrators, tilt commands, propellant share and engine switch",
                           0.5),
}
GUIDE_STATE_SCALE = (20.0, 20.0, 20.0, 0.5, 0.5)
"""guide_state: the divisors of its first five values (integrals in m, tilt commands in rad)."""


class FeatureError(ValueError):
    """An unknown feature name; the message names it."""


def not_exportable(features: tuple[str, ...]) -> tuple[str, ...]:
    """The features among these that the generated C does not implement."""
    return tuple(f for f in features if not FEATURES[f].exportable)


def check(features: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Validated feature names (each known, none twice), in the given order."""
    out = tuple(features)
    for f in out:
        if f not in FEATURES:
            raise FeatureError(f"unknown feature {f!r} (this reader knows {sorted(FEATURES)})")
    if len(set(out)) != len(out):
        raise FeatureError(f"a feature is named twice in {list(out)}")
    return out


def output_names(features: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(o for f in features for o in FEATURES[f].outputs)


def n_outputs(features: tuple[str, ...]) -> int:
    return len(output_names(features))


class FeatureState:
    """Batched float32 state of a tuple of features over n environments."""

    def __init__(self, features: tuple[str, ...], n: int, dt_s: float, plant=None, guide_gains=None) -> None:
        """plant: the nominal PlantConfig a model-based feature (guide_state) uses; None: the default plant.
        guide_gains: the braking guide's `sim.guide.GuideGains` guide_state models; None: the defaults."""
        self.features = check(features)
        self.dt = F32(dt_s)
        self.inv_dt = F32(1.0) / self.dt
        self.state = {f: np.zeros((n, len(FEATURES[f].state)), dtype=F32) for f in self.features}
        self._reset_rows = {f: np.zeros(len(FEATURES[f].state), dtype=F32) for f in self.features}
        self.guide_model = None
        if "guide_state" in self.features:
            self.guide_model = guide_state_model(plant, dt_s, guide_gains)
            self._reset_rows["guide_state"][GUIDE_STATE_NAMES.index("mass_kg")] = self.guide_model.m0_kg
            self.reset()

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        idx = slice(None) if env_indices is None else env_indices
        for f, s in self.state.items():
            s[idx] = self._reset_rows[f]

    def compact(self, keep: np.ndarray) -> None:
        self.state = {f: s[keep] for f, s in self.state.items()}

    def arrays(self) -> dict[str, np.ndarray]:
        """The state arrays by feature name (for checkpoints)."""
        return self.state

    def step(self, obs: np.ndarray, commit: bool = True, applied: np.ndarray | None = None) -> np.ndarray:
        """(N, n_outputs) float32 values for (N, 13) observations;
        commit=False leaves the state as it was; applied: the (N, 4) command in effect (guide_state needs it)."""
        o = np.asarray(obs).astype(F32)
        out = []
        for f in self.features:
            s = self.state[f] if commit else self.state[f].copy()
            if f == "guide_state":
                if applied is None:
                    raise ValueError("guide_state: the feature needs the applied command "
                                     "(FeatureState.step(..., applied=))")
                out.append(guide_state_step(self.guide_model, s, o, np.asarray(applied).astype(F32)))
            elif f == "position_integral":
                for k, col in ((0, 0), (1, 2)):
                    v = s[:, k] + self.dt * o[:, col]
                    s[:, k] = np.minimum(np.maximum(v, -POSITION_INTEGRAL_MAX), POSITION_INTEGRAL_MAX)
                out.append(s[:, 0:2].copy())
            elif f == "near_field":
                v = np.stack([o[:, col] * gain for col, gain in NEAR_FIELD_GAIN], axis=1)
                out.append(np.minimum(np.maximum(v, F32(-1.0)), F32(1.0)))
            else:  # disturbance_estimate
                have = s[:, 2] > F32(0.5)
                n_ax = o[:, 12]
                b = ((F32(90.0) - o[:, 6]) * DEG_TO_RAD, -(o[:, 7] * DEG_TO_RAD))
                for k, (vcol, prev, dist) in enumerate(((3, 0, 3), (5, 1, 4))):
                    a_meas = (o[:, vcol] - s[:, prev]) * self.inv_dt
                    resid = a_meas - n_ax * b[k]
                    new = s[:, dist] + DISTURBANCE_ALPHA * (resid - s[:, dist])
                    s[:, dist] = np.where(have, new, F32(0.0))
                    s[:, prev] = o[:, vcol]
                s[:, 2] = F32(1.0)
                out.append(s[:, 3:5].copy())
        if not out:
            return np.zeros((o.shape[0], 0), dtype=F32)
        return np.concatenate(out, axis=1)



# --- guide_state: the braking guide's state update in float32 -------------------------------------------
ISA_STEP_M = 100.0
"""guide_state's density table: the ISA density every ISA_STEP_M metres from the ground to 11 km, linearly
interpolated (relative error below 2e-5), in place of the power law a C library computes differently."""
GUIDE_STATE_NAMES = ("int_vy", "int_vx", "int_vz", "tilt_x", "tilt_z", "mass_kg", "stage2")


@dataclass(frozen=True)
class GuideStateModel:
    """The float32 constants of guide_state's update, from a plant (the policy's nominal plant) and the
    braking guide's gains (sim/guide.py GuideGains: those the policy file records), folded in float64 and rounded once. The C
    (export/templates/policy.c.j2) is generated from these values."""

    dt: np.float32
    v_sw: np.float32             # engine switch speed (m/s, negative)
    floor: np.float32            # throttle floor
    half_span: np.float32        # (1 − floor)/2
    thrust_max_n: np.float32
    mdot_dt: np.float32          # dt/(Isp·g0): kg per N of thrust per control period
    dry_kg: np.float32
    m0_kg: np.float32
    inv_propellant: np.float32   # 1/(m0 − dry)
    v_td: np.float32             # |touchdown vy| (m/s)
    v_gate: np.float32
    k_gate: np.float32           # (v_gate − v_td)/gate altitude (1/s)
    h_gate: np.float32
    y_sw: np.float32             # altitude of the planned engine switch (m)
    v_gate2: np.float32
    v_sw2: np.float32
    two_a1: np.float32
    two_a2: np.float32
    inv_a1: np.float32
    inv_a2: np.float32
    t_final_gate: np.float32     # planned time from the gate to touchdown (s)
    y_low_span: np.float32       # y_sw − h_gate
    tau_fraction: np.float32
    tau_min: np.float32
    cg_dry_mass: np.float32      # cg_dry·dry mass (kg·m)
    cg_propellant: np.float32
    half_area: np.float32        # S/2 (m²)
    aero: bool
    mach: np.ndarray             # C_Nα table's Mach points
    mach_step: np.ndarray        # their differences
    cna: np.ndarray              # C_Nα (1/rad)
    cna_step: np.ndarray
    isa_inv_step: np.float32
    density: np.ndarray          # ISA density at 0, ISA_STEP_M, … 11 km (kg/m³)
    density_step: np.ndarray
    sound_k: np.float32          # γ·R·T0: sound speed² at the ground (m²/s²)
    lapse_k: np.float32          # L/T0 (1/m)
    tan_tilt_max: np.float32
    braking_share: np.float32
    braking_min: np.float32
    kv1: np.float32
    kv2: np.float32
    ki: np.float32
    two_crossflow: np.float32    # 2·C_cross (with the planform/reference area ratio)
    tilt_min: np.float32         # rad
    tilt_span: np.float32        # rad
    narrow_m: np.float32
    slew: np.float32             # rad per control period
    int_max: np.float32          # the guide's integrator bound (m)


def guide_state_model(plant=None, dt_s: float | None = None, gains=None) -> GuideStateModel:
    """guide_state's constants for a PlantConfig (None: the default plant), control period and the braking
    guide's GuideGains (None: the defaults)."""
    import math as _m
    from sim import atmosphere as A
    from sim.config import G0_MPS2, PlantConfig
    from sim.guide import GuideGains
    p = plant if plant is not None else PlantConfig()
    g, e, v, aero = gains if gains is not None else GuideGains(), p.engine, p.vehicle, p.aero
    dt = float(dt_s if dt_s is not None else p.timing.control_period_s)
    v_gate, v_td = abs(g.gate_vy_mps), abs(g.touchdown_vy_mps)
    k_gate = (v_gate - v_td) / g.gate_altitude_m
    y_sw = g.gate_altitude_m + (e.switch_vy_mps ** 2 - g.gate_vy_mps ** 2) / (2 * g.a2_ref_mps2)
    # Below the gate the guide's τ is τ_min whatever its time to go (τ_f·t_final ≤ τ_min): the spec then
    # leaves out the gate segment's logarithm.
    t_final_gate = _m.log(v_gate / v_td) / k_gate
    if g.tau_fraction * t_final_gate > g.tau_min_s:
        raise FeatureError("guide_state: the guide's τ below the gate would need its time to go there")
    ref_area = _m.pi * v.diameter_m ** 2 / 4
    crossflow = aero.crossflow_drag_coeff * v.length_m * v.diameter_m / ref_area
    mach = np.asarray(aero.mach_table, F32)
    cna = np.asarray(aero.normal_slope_table, F32)
    heights = np.arange(0.0, 11000.0 + ISA_STEP_M / 2, ISA_STEP_M)
    density = A.isa(heights)[0].astype(F32)
    deg = _m.pi / 180.0
    f = F32
    return GuideStateModel(
        dt=f(dt), v_sw=f(e.switch_vy_mps), floor=f(e.throttle_floor), half_span=f((1 - e.throttle_floor) * 0.5),
        thrust_max_n=f(e.max_thrust_per_engine_n), mdot_dt=f(dt / (e.isp_s * G0_MPS2)), dry_kg=f(v.dry_mass_kg),
        m0_kg=f(p.initial.mass_kg[0]), inv_propellant=f(1.0 / (p.initial.mass_kg[0] - v.dry_mass_kg)),
        v_td=f(v_td), v_gate=f(v_gate), k_gate=f(k_gate), h_gate=f(g.gate_altitude_m), y_sw=f(y_sw),
        v_gate2=f(v_gate ** 2), v_sw2=f(e.switch_vy_mps ** 2), two_a1=f(2 * g.a1_ref_mps2), two_a2=f(2 * g.a2_ref_mps2),
        inv_a1=f(1 / g.a1_ref_mps2), inv_a2=f(1 / g.a2_ref_mps2), t_final_gate=f(t_final_gate),
        y_low_span=f(y_sw - g.gate_altitude_m), tau_fraction=f(g.tau_fraction), tau_min=f(g.tau_min_s),
        cg_dry_mass=f(v.cg_dry_m * v.dry_mass_kg), cg_propellant=f(v.cg_propellant_m), half_area=f(0.5 * ref_area),
        aero=bool(aero.enabled), mach=mach, mach_step=mach[1:] - mach[:-1], cna=cna, cna_step=cna[1:] - cna[:-1],
        isa_inv_step=f(1.0 / ISA_STEP_M), density=density, density_step=density[1:] - density[:-1],
        sound_k=f(A.GAMMA_AIR * A.GAS_CONSTANT_JPKGK * A.SEA_LEVEL_TEMPERATURE_K),
        lapse_k=f(A.LAPSE_RATE_KPM / A.SEA_LEVEL_TEMPERATURE_K), tan_tilt_max=f(_m.tan(g.tilt_max_deg * deg)),
        braking_share=f(g.braking_share), braking_min=f(g.braking_min_mps2), kv1=f(g.kv_lateral),
        kv2=f(g.kv_lateral_stage2), ki=f(g.ki_lateral), two_crossflow=f(2 * crossflow),
        tilt_min=f(g.tilt_min_deg * deg), tilt_span=f((g.tilt_max_deg - g.tilt_min_deg) * deg),
        narrow_m=f(g.tilt_narrow_m), slew=f(g.tilt_rate_dps * deg * dt), int_max=f(20.0))


def _clip(v, lo, hi):
    return np.minimum(np.maximum(v, lo), hi)


def _mach_interp(m: GuideStateModel, mach: np.ndarray) -> np.ndarray:
    """C_Nα at Mach numbers: clamped to the table, segment j = the count of inner points ≤ Mach, linear."""
    x = _clip(mach, m.mach[0], m.mach[-1])
    j = (x[:, None] >= m.mach[None, 1:-1]).sum(axis=1)
    t = (x - m.mach[j]) / m.mach_step[j]
    return m.cna[j] + t * m.cna_step[j]


def _air(m: GuideStateModel, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(density, speed of sound) at altitude y: the table's linear interpolation, and sqrt(γRT0·θ)."""
    h = _clip(y, F32(0.0), F32(11000.0))
    u = h * m.isa_inv_step
    i = np.minimum(u.astype(np.int32), len(m.density) - 2)
    t = u - i.astype(F32)
    rho = m.density[i] + t * m.density_step[i]
    sound = np.sqrt(m.sound_k * (F32(1.0) - m.lapse_k * h))
    return rho, sound


def _load_per_mass(m: GuideStateModel, rho, sound, vx, vy, vz, mass):
    """(C_Nα, q·S/m) at a ground speed (the wind is unobserved): the normal force's loss per radian of tilt."""
    speed = np.sqrt(vx * vx + vy * vy + vz * vz) + F32(1e-9)
    cna = _mach_interp(m, speed / sound)
    if not m.aero:
        return cna, np.zeros_like(speed)
    return cna, m.half_area * rho * speed * speed / mass


def guide_state_step(m: GuideStateModel, s: np.ndarray, o: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Step guide_state's float32 state s (N, 7) in place on float32 observations o (N, 13) and the applied
    command a (N, 4), as sim/guide.py's BrakingGuide.act steps its own (the same laws, in float32, the
    density tabulated); returns its values (N, 7)."""
    x, y, z, vx, vy, vz = (o[:, k] for k in range(6))
    zero, one = F32(0.0), F32(1.0)
    stage2 = (s[:, 6] > F32(0.5)) | (vy >= m.v_sw)
    s[:, 6] = np.where(stage2, one, zero)
    n_eng = np.where(stage2, one, F32(3.0))
    # mass estimate from the applied throttle: ṁ = −T/(Isp·g0)
    thr = m.floor + m.half_span * (a[:, 3] + one)
    mass = np.maximum(s[:, 5] - n_eng * thr * m.thrust_max_n * m.mdot_dt, m.dry_kg)
    s[:, 5] = mass
    # vertical: the descent profile's speed at this altitude, the integral of its error
    h = np.maximum(y, zero)
    high = np.sqrt(m.v_sw2 + m.two_a1 * np.maximum(h - m.y_sw, zero))
    low = np.sqrt(m.v_gate2 + m.two_a2 * np.maximum(h - m.h_gate, zero))
    final = m.v_td + m.k_gate * h
    vy_ref = -np.where(h > m.y_sw, high, np.where(h > m.h_gate, low, final))
    s[:, 0] = _clip(s[:, 0] + (vy_ref - vy) * m.dt, -m.int_max, m.int_max)
    # lateral: the centre of mass's state, the braking-aware velocity reference, the PI loop's integrals
    x_cg = (m.cg_dry_mass + m.cg_propellant * (mass - m.dry_kg)) / mass
    xc = x + x_cg * (F32(0.5 * np.pi) - o[:, 6] * DEG_TO_RAD)
    zc = z - x_cg * (o[:, 7] * DEG_TO_RAD)
    vxc = vx - x_cg * (o[:, 9] * DEG_TO_RAD)
    vzc = vz - x_cg * (o[:, 10] * DEG_TO_RAD)
    v_low = np.sqrt(m.v_gate2 + m.two_a2 * _clip(h - m.h_gate, zero, m.y_low_span))
    ttg = m.t_final_gate + (v_low - m.v_gate) * m.inv_a2 + (high + m.v_sw) * m.inv_a1
    ttg = np.where(h > m.h_gate, ttg, zero)
    tau = np.maximum(m.tau_fraction * ttg, m.tau_min)
    n_axial = np.maximum(o[:, 12], one)
    rho, sound = _air(m, y)
    cna1, qsm1 = _load_per_mass(m, rho, sound, vxc, vy, vzc, mass)
    a_b = np.maximum(m.braking_share * (np.maximum(n_axial - cna1 * qsm1, zero) * m.tan_tilt_max), m.braking_min)
    r = np.sqrt(xc * xc + zc * zc)
    speed_ref = np.minimum(r / tau, np.sqrt(F32(2.0) * a_b * r))
    scale = speed_ref / np.maximum(r, F32(1e-9))
    ex = -xc * scale - vxc
    ez = -zc * scale - vzc
    s[:, 1] = _clip(s[:, 1] + ex * m.dt, -m.int_max, m.int_max)
    s[:, 2] = _clip(s[:, 2] + ez * m.dt, -m.int_max, m.int_max)
    kv = np.where(stage2, m.kv2, m.kv1)
    ax = kv * ex + m.ki * s[:, 1]
    az = kv * ez + m.ki * s[:, 2]
    # the tilt commands: the demanded acceleration over the lateral acceleration per radian, limited and slewed
    cna0, qsm0 = _load_per_mass(m, rho, sound, vx, vy, vz, mass)
    k_eff = np.maximum(n_axial - cna0 * qsm0, F32(2.0))
    tilt_aero = k_eff / (m.two_crossflow * qsm0 + F32(1e-9))
    tilt_max = m.tilt_min + m.tilt_span * _clip(y / m.narrow_m, zero, one)
    tilt_max = np.minimum(tilt_max, np.maximum(tilt_aero, m.tilt_min))
    for col, acc in ((3, ax), (4, az)):
        s[:, col] = _clip(_clip(acc / k_eff, -tilt_max, tilt_max), s[:, col] - m.slew, s[:, col] + m.slew)
    scale = [F32(v) for v in GUIDE_STATE_SCALE]
    return np.stack([s[:, k] / scale[k] for k in range(5)] + [(mass - m.dry_kg) * m.inv_propellant, s[:, 6]], axis=1)


def policy_input(obs: np.ndarray, applied: np.ndarray, features: FeatureState, incremental: bool,
                 commit: bool = True) -> np.ndarray:
    """[observation, applied command (incremental), feature values]; commit=False leaves the feature state
    as it is (the value bootstraps look ahead without stepping it)."""
    x = np.concatenate([obs, applied], axis=1) if incremental else obs
    if features.features:
        x = np.concatenate([x, features.step(obs, commit, applied).astype(np.float64)], axis=1)
    return x
