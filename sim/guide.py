"""A braking-aware classical guide: the PID baseline with a lateral law that plans for the stop.

The baseline's lateral velocity reference −r/τ asks for a speed towards the pad proportional to the
distance, whatever it takes to stop: from 400 m out it crosses the pad at tens of m/s low down and lands
long. This guide asks for at most the speed it can still brake to zero over the remaining distance with
the lateral acceleration it has,

    v_ref = −r̂ · min(|r|/τ, sqrt(2·a_b·|r|)),      a_b = braking_share · a_lat,

where a_lat = tilt_max · (axial load − the normal-force loss per radian) is the lateral acceleration the
thrust can give at the tilt limit (the plant's own normal-force model at the measured ground speed), so
the planned braking follows the 3 → 1 engine switch and the throttle: after the switch (one engine, a
third of the thrust) it falls to about a third. The lateral loop closes on the centre of mass's position
and velocity (from the base's, the attitude and the rates), not the base's: the base swings the other
way while the vehicle rotates to accelerate, which made a stiffer one-engine velocity loop unstable.

The vertical profile, the attitude cascade and the roll loop are the baseline's; the tilt limit is wider
(the baseline's 15° starves the divert at peak dynamic pressure), narrows only over the last metres, and
slews faster; the position time constant is a smaller share of the time to go and the one-engine
velocity gain higher than the baseline's (the gains: a CMA-ES search on validation seed 1, GuideGains). `wind_feedforward=True` (`rajs-eval --policy guide-wind`) is the variant told the true wind: it
feeds forward only the wind's part of the nominal aerodynamic force and moment (the difference between
the prediction with the wind and without), not the nominal aerodynamics themselves, whose crossflow drag
helps brake the lateral speed. A guide may be told the wind: its steps never enter the PPO batch, and the
policy never sees the wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .atmosphere import isa
from .baseline import BaselineController, BaselineGains
from .config import ConfigError, PlantConfig

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class GuideGains(BaselineGains):
    """The baseline's gains with the guide's defaults, and the braking-aware lateral law's own.

    The defaults are the best of a CMA-ES search over 17 of these gains (the success rate on validation seed
    1, checked on seed 3; docs/experiments/data/guide_search/cmaes.py), rounded to three significant digits."""

    # the baseline's loops, retuned for this guide
    a1_ref_mps2: float = 28.1
    a2_ref_mps2: float = 3.57
    kv_vertical: float = 1.07
    ki_vertical: float = 0.153
    k_axial: float = 0.724
    tau_min_s: float = 4.52
    kv_lateral: float = 1.13
    ki_lateral: float = 0.0218
    att_kp: float = 1.06
    att_krate: float = 9.8
    authority_use: float = 1.0
    # the guide's own lateral law and limits
    tau_fraction: float = 0.389       # lateral position time constant as a fraction of the time to go
    kv_lateral_stage2: float = 0.507  # 1/s, lateral velocity gain with the centre engine only
    tilt_max_deg: float = 29.5
    tilt_narrow_m: float = 25.5
    tilt_rate_dps: float = 17.8
    braking_share: float = 0.964      # share of the lateral acceleration at the tilt limit planned for braking
    braking_min_mps2: float = 0.3     # floor of the planned braking deceleration (m/s²)
    com_feedback: float = 1.0         # 1: the lateral loop closes on the centre of mass's state, 0: the base's

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.braking_share <= 1:
            raise ConfigError(f"gains.braking_share: must lie in (0, 1], got {self.braking_share}")


class BrakingGuide(BaselineController):
    """Batched braking-aware guide; the `sim.evaluate.Policy` protocol, like the baseline."""

    def __init__(self, config: PlantConfig, num_envs: int, gains: GuideGains | None = None,
                 wind_feedforward: bool = False):
        super().__init__(config, num_envs, gains if gains is not None else GuideGains(), wind_feedforward)

    def lateral_state(self, obs: np.ndarray, m_hat: np.ndarray) -> np.ndarray:
        """The observation with the centre of mass's horizontal position and velocity in place of the base's:
        r_cm = r + x_cg·b, v_cm = v + x_cg·ḃ, the body axis b ≈ (π/2 − pitch, ·, −yaw) near vertical. The
        base swings the other way while the vehicle rotates to accelerate, so a loop on the base's velocity
        fights its own attitude transient."""
        if not self.gains.com_feedback:
            return obs
        x_cg = self.config.vehicle.cg_height_m(m_hat)
        out = obs.copy()
        out[:, 0] = obs[:, 0] + x_cg * (0.5 * math.pi - obs[:, 6] * _DEG)
        out[:, 2] = obs[:, 2] - x_cg * obs[:, 7] * _DEG
        out[:, 3] = obs[:, 3] - x_cg * obs[:, 9] * _DEG
        out[:, 5] = obs[:, 5] - x_cg * obs[:, 10] * _DEG
        return out

    def lateral_acceleration_available(self, obs: np.ndarray, n_axial: np.ndarray) -> np.ndarray:
        """Lateral acceleration (m/s²) at the tilt limit: tilt_max · (axial load − C_Nα·q·S/m), from the
        ground speed (the wind is unobserved) and the current mass estimate."""
        c, g = self.config, self.gains
        vx, vy, vz = obs[:, 3], obs[:, 4], obs[:, 5]
        rho, sound = isa(obs[:, 1])
        speed = np.sqrt(vx * vx + vy * vy + vz * vz) + 1e-9
        qs = 0.5 * rho * speed * speed * self._ref_area
        cna = np.interp(speed / sound, c.aero.mach_table, c.aero.normal_slope_table)
        qsm = qs / self.mass_kg if c.aero.enabled else np.zeros_like(qs)
        return np.maximum(n_axial - cna * qsm, 0.0) * math.tan(g.tilt_max_deg * _DEG)

    def lateral_velocity_reference(self, obs: np.ndarray, n_axial: np.ndarray,
                                   stage2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """−r̂·min(|r|/τ, sqrt(2·a_b·|r|)), τ = max(τ_f·time to go, τ_min)."""
        g = self.gains
        x, y, z = obs[:, 0], obs[:, 1], obs[:, 2]
        r = np.hypot(x, z)
        tau = np.maximum(g.tau_fraction * self.time_to_go(y), g.tau_min_s)
        a_b = np.maximum(g.braking_share * self.lateral_acceleration_available(obs, n_axial), g.braking_min_mps2)
        speed = np.minimum(r / tau, np.sqrt(2.0 * a_b * r))
        scale = speed / np.maximum(r, 1e-9)
        return -x * scale, -z * scale

    def aero_feedforward(self, obs: np.ndarray, wind: np.ndarray, m_hat: np.ndarray):
        """Only the wind's part of the nominal aerodynamics: the prediction with the wind minus without."""
        wx, wz, (tx, tz) = self._aero_feedforward(obs, wind, m_hat)
        cx, cz, (ux, uz) = self._aero_feedforward(obs, np.zeros_like(wind), m_hat)
        return wx - cx, wz - cz, (tx - ux, tz - uz)


def guide_variants() -> dict[str, GuideGains]:
    """The braking guide's named variants (`curriculum.guide`; the gains a `guide_state` input is built from):
    "braking", GuideGains' defaults; "braking-gate2", the terminal gate at 2 m and −1 m/s instead of 4 m and
    −2 m/s, so that the last, constant-deceleration segment of the descent profile starts lower and slower
    (an altimeter reading high then costs less: the touchdown speed follows the profile's speed at the true
    height)."""
    return {"braking": GuideGains(), "braking-gate2": GuideGains(gate_altitude_m=2.0, gate_vy_mps=-1.0)}


def variant_gains(name: str) -> GuideGains:
    """A named variant's gains (guide_variants); ConfigError naming the variant when it is unknown."""
    variants = guide_variants()
    if name not in variants:
        raise ConfigError(f"guide variant {name!r}: unknown (known: {sorted(variants)})")
    return variants[name]


def guide_factory(config: PlantConfig, n: int) -> BrakingGuide:
    """rajs-eval's `guide`: the braking-aware guide, wind unobserved."""
    return BrakingGuide(config, n)


def guide_wind_factory(config: PlantConfig, n: int) -> BrakingGuide:
    """rajs-eval's `guide-wind`: the braking-aware guide told the true wind (its part of the aerodynamics)."""
    return BrakingGuide(config, n, wind_feedforward=True)


def guide_gate2_factory(config: PlantConfig, n: int) -> BrakingGuide:
    """rajs-eval's `guide-gate2`: the braking-aware guide with the 2 m / −1 m/s terminal gate, wind unobserved."""
    return BrakingGuide(config, n, variant_gains("braking-gate2"))
