"""Small plant set-ups shared by the sim tests."""

from __future__ import annotations

import dataclasses

import numpy as np

from sim.config import PlantConfig


def fixed_initial(config: PlantConfig, **centres: float) -> PlantConfig:
    """Collapse every Table I range to a point; `centres` overrides the chosen fields' values."""
    ini = config.initial
    fields = {f.name: (centres.get(f.name, getattr(ini, f.name)[0]), 0.0) for f in dataclasses.fields(ini)}
    return config.replace(initial=fields)


def vacuum(config: PlantConfig | None = None) -> PlantConfig:
    """No aerodynamics and no wind: the closed forms of rigid-body mechanics apply."""
    cfg = config if config is not None else PlantConfig()
    return cfg.replace(aero={"enabled": False}, wind={"enabled": False})


def engines_off(config: PlantConfig) -> PlantConfig:
    """Throttle floor 0 so that a −1 thrust command means no thrust (and no mass flow)."""
    return config.replace(engine={"throttle_floor": 0.0})


def hold(action: list[float], n: int = 1) -> np.ndarray:
    return np.tile(np.asarray(action, dtype=np.float64), (n, 1))
