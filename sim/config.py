"""Plant configuration: every physical parameter is a field, validated at construction.

Units are in the field names (`_m`, `_mps`, `_deg`, `_s`, `_kg`, `_n`). Sources and reasoning for
each default are in docs/plant.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

G0_MPS2 = 9.80665


class ConfigError(ValueError):
    """A configuration field holds a nonsense value; the message names the field."""


def _require(cond: bool, name: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"{name}: {msg}")


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _finite(obj: Any, prefix: str) -> None:
    """Type-check every field against its annotation, then require finite numbers."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        kind = str(f.type)
        if kind == "bool":
            if not isinstance(v, bool):
                raise ConfigError(f"{name}: expected true/false, got {v!r}")
            continue
        if kind.startswith("tuple"):
            if not isinstance(v, tuple) or not all(_is_number(x) for x in v):
                raise ConfigError(f"{name}: expected a tuple of numbers, got {v!r}")
            if kind == "tuple[float, float]" and len(v) != 2:
                raise ConfigError(f"{name}: expected (centre, half range), got {v!r}")
            vals = v
        else:
            if not _is_number(v):
                raise ConfigError(f"{name}: expected a number, got {v!r}")
            vals = (v,)
        for x in vals:
            if not math.isfinite(x):
                raise ConfigError(f"{name}: must be finite, got {x!r}")


@dataclass(frozen=True)
class InitialStateConfig:
    """Paper Table I, initial value ± range. Position/velocity are of the vehicle base."""

    x_m: tuple[float, float] = (50.0, 500.0)
    y_m: tuple[float, float] = (2000.0, 10.0)
    z_m: tuple[float, float] = (0.0, 500.0)
    vx_mps: tuple[float, float] = (-10.0, 50.0)
    vy_mps: tuple[float, float] = (-300.0, 50.0)
    vz_mps: tuple[float, float] = (0.0, 50.0)
    pitch_deg: tuple[float, float] = (90.0, 0.5)
    yaw_deg: tuple[float, float] = (0.0, 0.5)
    roll_deg: tuple[float, float] = (0.0, 0.5)
    pitch_rate_dps: tuple[float, float] = (0.0, 0.1)
    yaw_rate_dps: tuple[float, float] = (0.0, 0.1)
    roll_rate_dps: tuple[float, float] = (0.0, 0.1)
    mass_kg: tuple[float, float] = (50000.0, 500.0)

    def farthest_offset_m(self) -> float:
        """The largest horizontal distance from the pad of a start in the box (its farthest corner), m."""
        (xc, xh), (zc, zh) = self.x_m, self.z_m
        return math.hypot(abs(xc) + xh, abs(zc) + zh)

    def __post_init__(self) -> None:
        _finite(self, "initial.")
        for f in dataclasses.fields(self):
            c, hw = getattr(self, f.name)
            _require(hw >= 0, f"initial.{f.name}", f"half range must be >= 0, got {hw}")
        _require(self.y_m[0] - self.y_m[1] > 0, "initial.y_m", "initial altitude must be above ground")
        _require(self.vy_mps[0] + self.vy_mps[1] < 0, "initial.vy_mps", "must be descending (vy < 0)")
        _require(abs(self.yaw_deg[0]) + self.yaw_deg[1] < 89.0, "initial.yaw_deg", "must stay away from ±90°")
        _require(self.mass_kg[0] - self.mass_kg[1] > 0, "initial.mass_kg", "mass must be positive")


@dataclass(frozen=True)
class TerminalConfig:
    """Paper Table I terminal constraints. Two-sided: |s - target| <= range."""

    x_m: float = 5.0
    z_m: float = 5.0
    vx_mps: float = 1.0
    vz_mps: float = 1.0
    vy_min_mps: float = -1.0
    vy_max_mps: float = 0.0
    pitch_deg: float = 3.0
    yaw_deg: float = 3.0
    pitch_rate_dps: float = 1.5
    yaw_rate_dps: float = 1.5
    mass_floor_kg: float = 40000.0

    def __post_init__(self) -> None:
        _finite(self, "terminal.")
        for name in ("x_m", "z_m", "vx_mps", "vz_mps", "pitch_deg", "yaw_deg", "pitch_rate_dps", "yaw_rate_dps"):
            _require(getattr(self, name) > 0, f"terminal.{name}", "tolerance must be > 0")
        _require(self.vy_min_mps < self.vy_max_mps <= 0.0, "terminal.vy_min_mps",
                 "need vy_min_mps < vy_max_mps <= 0")
        _require(self.mass_floor_kg > 0, "terminal.mass_floor_kg", "must be > 0")


@dataclass(frozen=True)
class VehicleConfig:
    """Rigid body and mass properties. Body x is the long axis, origin of lengths at the base."""

    dry_mass_kg: float = 40000.0          # mass at which propellant is exhausted (Table I floor)
    length_m: float = 40.0
    diameter_m: float = 3.35
    cg_dry_m: float = 16.0                # CoM of the dry stage above the base
    cg_propellant_m: float = 8.0          # CoM of remaining propellant above the base
    inertia_roll_dry_kgm2: float = 1.0e5
    inertia_roll_per_kg_prop: float = 2.0  # kg·m² added per kg of propellant (≈ r²/2 of the tanks)
    inertia_perp_dry_kgm2: float = 5.6e6
    inertia_perp_per_kg_prop: float = 90.0  # kg·m² per kg of propellant, about the moving CoM

    def __post_init__(self) -> None:
        _finite(self, "vehicle.")
        for f in dataclasses.fields(self):
            _require(getattr(self, f.name) > 0, f"vehicle.{f.name}", f"must be > 0, got {getattr(self, f.name)}")
        _require(self.cg_dry_m < self.length_m, "vehicle.cg_dry_m", "must lie inside the vehicle")
        _require(self.cg_propellant_m < self.length_m, "vehicle.cg_propellant_m", "must lie inside the vehicle")

    # Mass properties move linearly with the propellant left (works on numpy arrays of mass, kg).
    def cg_height_m(self, mass_kg):
        """CoM height above the base (m)."""
        return (self.cg_dry_m * self.dry_mass_kg + self.cg_propellant_m * (mass_kg - self.dry_mass_kg)) / mass_kg

    def inertia_roll_kgm2(self, mass_kg):
        return self.inertia_roll_dry_kgm2 + self.inertia_roll_per_kg_prop * (mass_kg - self.dry_mass_kg)

    def inertia_perp_kgm2(self, mass_kg):
        """Moment of inertia about a lateral axis through the CoM."""
        return self.inertia_perp_dry_kgm2 + self.inertia_perp_per_kg_prop * (mass_kg - self.dry_mass_kg)


@dataclass(frozen=True)
class EngineConfig:
    """Three gimballed engines: a centre engine on the axis, two outer engines at ±outer_offset_m on body y."""

    max_thrust_per_engine_n: float = 800e3
    throttle_floor: float = 0.4
    isp_s: float = 285.0
    thrust_lag_s: float = 0.15            # first-order lag of each engine's thrust on its command
    shutdown_decay_s: float = 0.25        # thrust decay time constant of the outer engines at the switch
    switch_vy_mps: float = -60.0          # v_sw: outer engines shut down when vy rises to this
    outer_offset_m: float = 1.2

    def __post_init__(self) -> None:
        _finite(self, "engine.")
        _require(self.max_thrust_per_engine_n > 0, "engine.max_thrust_per_engine_n", "must be > 0")
        _require(0.0 <= self.throttle_floor <= 1.0, "engine.throttle_floor",
                 f"must lie in [0, 1], got {self.throttle_floor}")
        _require(self.isp_s > 0, "engine.isp_s", "must be > 0")
        _require(self.thrust_lag_s > 0, "engine.thrust_lag_s", "must be > 0")
        _require(self.shutdown_decay_s > 0, "engine.shutdown_decay_s", "must be > 0")
        _require(self.switch_vy_mps < 0, "engine.switch_vy_mps", "must be < 0")
        _require(self.outer_offset_m > 0, "engine.outer_offset_m", "must be > 0")


@dataclass(frozen=True)
class ActuatorConfig:
    """Equivalent gimbal channels (pitch, yaw, roll): first-order servo with rate and position limits."""

    max_deflection_deg: float = 8.0
    max_rate_dps: float = 40.0
    lag_s: float = 0.05
    gimbal_gain: float = 1.0              # deflection per unit command, relative (a gain-margin test); 1: nominal
    travel_rel: float = 1.0               # the servo's position limit, relative to max_deflection_deg (the
                                          # command's full scale): below 1 an authority test at nominal gain

    def __post_init__(self) -> None:
        _finite(self, "actuator.")
        _require(self.gimbal_gain > 0, "actuator.gimbal_gain", f"must be > 0, got {self.gimbal_gain}")
        _require(0 < self.max_deflection_deg < 30, "actuator.max_deflection_deg", "must lie in (0, 30)")
        _require(self.max_rate_dps > 0, "actuator.max_rate_dps", "must be > 0")
        _require(self.lag_s > 0, "actuator.lag_s", "must be > 0")
        _require(0 < self.travel_rel <= 1, "actuator.travel_rel", f"must lie in (0, 1], got {self.travel_rel}")


@dataclass(frozen=True)
class AeroConfig:
    """Axial/normal coefficients against Mach on the air-relative velocity (tail-first flight)."""

    mach_table: tuple[float, ...] = (0.0, 0.4, 0.6, 0.8, 0.9, 1.0, 1.1, 1.3)
    axial_coeff_table: tuple[float, ...] = (0.70, 0.72, 0.76, 0.84, 0.95, 1.10, 1.12, 1.05)
    normal_slope_table: tuple[float, ...] = (2.0, 2.0, 2.05, 2.15, 2.3, 2.5, 2.45, 2.3)  # C_N_alpha, 1/rad
    crossflow_drag_coeff: float = 0.35    # η·C_dc of Jorgensen's sin²α term on the planform area (supercritical crossflow)
    cp_above_base_m: float = 22.0         # centre of pressure above the base (above the CoM: stable tail-first)
    enabled: bool = True

    def __post_init__(self) -> None:
        _finite(self, "aero.")
        n = len(self.mach_table)
        _require(n >= 2, "aero.mach_table", "needs at least two points")
        _require(all(b > a for a, b in zip(self.mach_table, self.mach_table[1:])), "aero.mach_table",
                 "must be strictly increasing")
        _require(self.mach_table[0] >= 0, "aero.mach_table", "Mach numbers must be >= 0")
        _require(len(self.axial_coeff_table) == n, "aero.axial_coeff_table", "length must match mach_table")
        _require(len(self.normal_slope_table) == n, "aero.normal_slope_table", "length must match mach_table")
        _require(all(c >= 0 for c in self.axial_coeff_table), "aero.axial_coeff_table", "must be >= 0")
        _require(all(c >= 0 for c in self.normal_slope_table), "aero.normal_slope_table", "must be >= 0")
        _require(self.crossflow_drag_coeff >= 0, "aero.crossflow_drag_coeff", "must be >= 0")
        _require(self.cp_above_base_m > 0, "aero.cp_above_base_m", "must be > 0")


@dataclass(frozen=True)
class WindConfig:
    """Mean wind U(speed_min, speed_max), heading uniform; unobserved by the controller."""

    speed_min_mps: float = 0.0
    speed_max_mps: float = 15.0
    enabled: bool = True
    shear: bool = False                   # MIL-F-8785C log law (optional, off by default)
    shear_share: float = 0.0              # with shear off: the share of episodes (drawn per episode) that fly it
    shear_ref_height_m: float = 6.096     # 20 ft
    shear_roughness_m: float = 0.04572    # 0.15 ft
    turbulence: bool = False              # Dryden, low altitude (optional, off by default)
    turbulence_sigma_ratio: float = 0.1   # sigma_w = 0.1 * W20

    def __post_init__(self) -> None:
        _finite(self, "wind.")
        _require(self.speed_min_mps >= 0, "wind.speed_min_mps", "must be >= 0")
        _require(self.speed_max_mps >= self.speed_min_mps, "wind.speed_max_mps",
                 f"range reversed: speed_max_mps={self.speed_max_mps} < speed_min_mps={self.speed_min_mps}")
        _require(self.shear_ref_height_m > self.shear_roughness_m > 0, "wind.shear_roughness_m",
                 "need 0 < roughness < reference height")
        _require(self.turbulence_sigma_ratio >= 0, "wind.turbulence_sigma_ratio", "must be >= 0")
        _require(0.0 <= self.shear_share <= 1.0, "wind.shear_share", f"must lie in [0, 1], got {self.shear_share}")
        _require(not (self.shear and self.shear_share > 0), "wind.shear_share",
                 "must be 0 when wind.shear is on (every episode already flies the shear)")


@dataclass(frozen=True)
class DispersionConfig:
    """Optional per-episode parameter dispersions: 1-sigma values (*_rel relative to nominal), each drawn
    Gaussian and clipped at 3 sigma, constant over the episode; 0 switches a dispersion off.

    With `fixed_draw` every dispersion whose sigma is non-zero takes exactly `at_sigma` sigmas instead of
    a random draw (on every axis of the vector ones): the ±3-sigma rows of a per-parameter Monte Carlo."""

    thrust_rel: float = 0.0               # maximum thrust of every engine
    isp_rel: float = 0.0
    drag_rel: float = 0.0                 # dynamic pressure of every aerodynamic force (axial and normal)
    cp_offset_m: float = 0.0              # centre of pressure along the body axis
    initial_mass_kg: float = 0.0          # 1-sigma offset added to Table I's uniform initial mass
    inertia_rel: float = 0.0              # both moments of inertia
    cg_offset_m: float = 0.0              # centre of mass along the body axis (the vehicle's whole mass moves)
    normal_rel: float = 0.0               # normal-force coefficients (C_N_alpha table and crossflow term)
    engine_lag_rel: float = 0.0           # the engines' thrust time constant
    servo_lag_rel: float = 0.0            # the gimbal servos' time constant
    misalignment_deg: float = 0.0         # thrust-vector misalignment, pitch and yaw each
    position_bias_m: float = 0.0          # constant sensor biases, every axis of each (added to the readings)
    velocity_bias_mps: float = 0.0
    angle_bias_deg: float = 0.0
    rate_bias_dps: float = 0.0
    gimbal_gain_rel: float = 0.0          # deflection per unit command (a command-gain dispersion)
    gimbal_gain_spread_rel: float = 0.0   # a factor on actuator.gimbal_gain drawn U(1 − x, 1 + x) per episode
                                          # (uniform, not Gaussian: every gain of a margin interval equally
                                          # often; fixed_draw ignores it; not with gimbal_gain_rel)
    latency_max_s: float = 0.0            # each episode's latency drawn U(0, max), in whole substeps, added
                                          # to timing.latency_s (uniform, not Gaussian: fixed_draw ignores it)
    sensor_noise: bool = False
    position_noise_m: float = 0.1
    velocity_noise_mps: float = 0.02
    angle_noise_deg: float = 0.02
    rate_noise_dps: float = 0.01
    computation_delay: bool = False       # one-control-period delay between action and actuator
    fixed_draw: bool = False              # every non-zero dispersion at exactly at_sigma sigmas (no draw)
    at_sigma: float = 3.0                 # the sigmas of a fixed draw, signed (-3..3)

    def __post_init__(self) -> None:
        _finite(self, "dispersion.")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, bool) and f.name != "at_sigma":
                _require(v >= 0, f"dispersion.{f.name}", f"must be >= 0, got {v}")
        _require(abs(self.at_sigma) <= 3.0, "dispersion.at_sigma",
                 f"must lie in [-3, 3] (random draws are clipped there too), got {self.at_sigma}")
        # Draws are clipped at 3 sigma: a relative sigma of 1/3 or more could zero or flip the value.
        for name in RELATIVE_DISPERSIONS:
            _require(getattr(self, name) < 1 / 3, f"dispersion.{name}", "must be < 1/3 (3-sigma draws stay positive)")
        _require(self.gimbal_gain_spread_rel < 1, "dispersion.gimbal_gain_spread_rel",
                 f"must be < 1 (the drawn gain stays positive), got {self.gimbal_gain_spread_rel}")
        _require(not (self.gimbal_gain_spread_rel and self.gimbal_gain_rel), "dispersion.gimbal_gain_spread_rel",
                 "draws the same gain as dispersion.gimbal_gain_rel: set one of them")

    def any_parameter(self) -> bool:
        """Whether any parameter dispersion (not noise or delay) is switched on."""
        return (any(getattr(self, k) for k in PARAMETER_DISPERSIONS) or self.latency_max_s > 0
                or self.gimbal_gain_spread_rel > 0)


RELATIVE_DISPERSIONS = ("thrust_rel", "isp_rel", "drag_rel", "inertia_rel", "normal_rel", "engine_lag_rel",
                        "servo_lag_rel", "gimbal_gain_rel")
PARAMETER_DISPERSIONS = ("thrust_rel", "isp_rel", "drag_rel", "cp_offset_m", "initial_mass_kg", "inertia_rel",
                         "cg_offset_m", "normal_rel", "engine_lag_rel", "servo_lag_rel", "misalignment_deg",
                         "position_bias_m", "velocity_bias_mps", "angle_bias_deg", "rate_bias_dps",
                         "gimbal_gain_rel")
"""The DispersionConfig fields that disperse a parameter of the plant, Gaussian (one row each in a Monte Carlo)."""


@dataclass(frozen=True)
class TimingConfig:
    control_period_s: float = 0.1
    max_substep_s: float = 0.01
    time_limit_s: float = 60.0
    latency_s: float = 0.0                # the previous command acts for the first latency_s of each period

    def __post_init__(self) -> None:
        _finite(self, "timing.")
        _require(self.control_period_s > 0, "timing.control_period_s", "must be > 0")
        _require(0 < self.max_substep_s <= 0.01, "timing.max_substep_s", "must lie in (0, 0.01] s")
        _require(self.time_limit_s > self.control_period_s, "timing.time_limit_s", "must exceed one control period")
        _require(0 <= self.latency_s <= self.control_period_s + 1e-12, "timing.latency_s",
                 f"must lie in [0, control_period_s = {self.control_period_s}], got {self.latency_s}")
        k = self.latency_s / self.substep_s
        _require(abs(k - round(k)) < 1e-9, "timing.latency_s",
                 f"must be a multiple of the integration substep {self.substep_s:g} s, got {self.latency_s}")

    @property
    def latency_substeps(self) -> int:
        """Substeps at the start of each period during which the previous command still acts."""
        return int(round(self.latency_s / self.substep_s))

    @property
    def substeps(self) -> int:
        return max(1, math.ceil(self.control_period_s / self.max_substep_s - 1e-9))

    @property
    def substep_s(self) -> float:
        return self.control_period_s / self.substeps


@dataclass(frozen=True)
class TerminationConfig:
    """Kinematic early termination y <= y_min(vy) (paper eq. for y_min); a training-time option."""

    early_termination: bool = False
    # Peaks measured over the nominal start and Table I's corners (sim.measure.measure_a_max_envelope:
    # 48.8 and 8.86; nominal start alone 44.3 and 8.44), rounded up so y_min stays a true bound.
    a_max1_mps2: float = 49.0
    a_max2_mps2: float = 9.0

    def __post_init__(self) -> None:
        _finite(self, "termination.")
        _require(self.a_max1_mps2 > 0, "termination.a_max1_mps2", "must be > 0")
        _require(self.a_max2_mps2 > 0, "termination.a_max2_mps2", "must be > 0")


@dataclass(frozen=True)
class RewardConfig:
    """Terminal reward max(b - log(1 + p * max e), 0) on landings; zero elsewhere."""

    p: float = 0.1
    b: float = 3.5

    def __post_init__(self) -> None:
        _finite(self, "reward.")
        _require(self.p > 0, "reward.p", "must be > 0")
        _require(self.b > 0, "reward.b", "must be > 0")


_SECTIONS = {
    "initial": InitialStateConfig,
    "terminal": TerminalConfig,
    "vehicle": VehicleConfig,
    "engine": EngineConfig,
    "actuator": ActuatorConfig,
    "aero": AeroConfig,
    "wind": WindConfig,
    "dispersion": DispersionConfig,
    "timing": TimingConfig,
    "termination": TerminationConfig,
    "reward": RewardConfig,
}


@dataclass(frozen=True)
class PlantConfig:
    initial: InitialStateConfig = field(default_factory=InitialStateConfig)
    terminal: TerminalConfig = field(default_factory=TerminalConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    engine: EngineConfig = field(default_factory=EngineConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    aero: AeroConfig = field(default_factory=AeroConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    dispersion: DispersionConfig = field(default_factory=DispersionConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name}: expected {cls.__name__}, got {type(getattr(self, name)).__name__}")
        _require(self.terminal.mass_floor_kg < self.initial.mass_kg[0] - self.initial.mass_kg[1],
                 "terminal.mass_floor_kg", "must be below the lightest initial mass")
        _require(self.vehicle.dry_mass_kg == self.terminal.mass_floor_kg, "vehicle.dry_mass_kg",
                 "must equal terminal.mass_floor_kg (fuel exhaustion is the mass floor)")
        _require(self.timing.latency_s + self.dispersion.latency_max_s <= self.timing.control_period_s + 1e-12,
                 "dispersion.latency_max_s", f"timing.latency_s + latency_max_s must not exceed the control period "
                 f"{self.timing.control_period_s:g} s, got {self.timing.latency_s:g} + {self.dispersion.latency_max_s:g}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PlantConfig":
        if not isinstance(data, dict):
            raise ConfigError(f"plant config: expected a mapping, got {type(data).__name__}")
        unknown = set(data) - set(_SECTIONS)
        if unknown:
            raise ConfigError(f"plant config: unknown section(s) {sorted(unknown)}")
        kwargs = {}
        for name, sub in _SECTIONS.items():
            if name not in data:
                continue
            section = data[name]
            if not isinstance(section, dict):
                raise ConfigError(f"{name}: expected a mapping")
            names = {f.name for f in dataclasses.fields(sub)}
            bad = set(section) - names
            if bad:
                raise ConfigError(f"{name}: unknown field(s) {sorted(bad)}")
            kwargs[name] = sub(**{k: tuple(v) if isinstance(v, list) else v for k, v in section.items()})
        return cls(**kwargs)

    def replace(self, **sections: Any) -> "PlantConfig":
        """Return a copy with sub-fields replaced, e.g. replace(wind={"enabled": False})."""
        kwargs = {}
        for name, changes in sections.items():
            if name not in _SECTIONS:
                raise ConfigError(f"plant config: unknown section {name!r}")
            if not isinstance(changes, dict):
                raise ConfigError(f"{name}: must be a table of that section's fields, got {changes!r}")
            bad = sorted(set(changes) - {f.name for f in dataclasses.fields(_SECTIONS[name])})
            if bad:
                raise ConfigError(f"{name}: unknown field(s) {bad}")
            kwargs[name] = dataclasses.replace(getattr(self, name), **changes)
        return dataclasses.replace(self, **kwargs)
