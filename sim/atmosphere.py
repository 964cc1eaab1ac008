"""International Standard Atmosphere, troposphere (0-11 km), as used by the aerodynamics."""

from __future__ import annotations

import numpy as np

from .config import G0_MPS2

SEA_LEVEL_TEMPERATURE_K = 288.15
SEA_LEVEL_DENSITY_KGPM3 = 1.225
LAPSE_RATE_KPM = 0.0065
GAS_CONSTANT_JPKGK = 287.05287
GAMMA_AIR = 1.4
_DENSITY_EXPONENT = G0_MPS2 / (GAS_CONSTANT_JPKGK * LAPSE_RATE_KPM) - 1.0  # ≈ 4.2559


def isa(altitude_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(density kg/m³, speed of sound m/s) at geometric altitude; clamped at the ground and 11 km."""
    h = np.clip(altitude_m, 0.0, 11000.0)
    theta = 1.0 - (LAPSE_RATE_KPM / SEA_LEVEL_TEMPERATURE_K) * h
    density = SEA_LEVEL_DENSITY_KGPM3 * theta**_DENSITY_EXPONENT
    sound_speed = np.sqrt(GAMMA_AIR * GAS_CONSTANT_JPKGK * SEA_LEVEL_TEMPERATURE_K * theta)
    return density, sound_speed
