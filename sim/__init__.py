"""rajs plant: 6-DOF rocket landing, PID baseline, batched and Gymnasium interfaces."""

import gymnasium as _gym

from .config import ConfigError, PlantConfig
from .core import RocketCore

ENV_ID = "RocketLanding-v0"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="sim.env:RocketLandingEnv",
                  vector_entry_point="sim.env:RocketLandingVectorEnv")

__all__ = ["ConfigError", "PlantConfig", "RocketCore", "ENV_ID"]
