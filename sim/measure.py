"""Open-loop measurements of the plant, as the paper did for a_max1 and a_max2."""

from __future__ import annotations

import dataclasses

import numpy as np

from .config import PlantConfig
from .core import RocketCore


def nominal_initial(config: PlantConfig) -> PlantConfig:
    """The same plant with every Table I range collapsed onto its centre value."""
    ini = config.initial
    centred = {f.name: (getattr(ini, f.name)[0], 0.0) for f in dataclasses.fields(ini)}
    return config.replace(initial=centred)


def measure_a_max(config: PlantConfig | None = None) -> tuple[float, float]:
    """Peak vertical deceleration (m/s²) of the base in stage 1 and in stage 2 under full thrust.

    Open loop from the nominal initial state, no wind, gimbals centred, throttle at +1 every step;
    the deceleration is measured over each control period. Peaks (not means) make the kinematic
    bound y_min(vy) a true impossibility bound for this plant.
    """
    cfg = nominal_initial(config if config is not None else PlantConfig())
    cfg = cfg.replace(wind={"enabled": False}, termination={"early_termination": False})
    core = RocketCore(cfg, 1)
    obs = core.reset(seed=0)
    full = np.array([[0.0, 0.0, 0.0, 1.0]])
    decel = {False: [], True: []}
    dt = cfg.timing.control_period_s
    settle_s = 5.0 * cfg.engine.shutdown_decay_s     # outer-engine thrust tail after the switch
    switch_time = None
    while not core.done[0]:
        vy0, stage = obs[0, 4], bool(core.stage2[0])
        obs, *_ = core.step(full)
        if core.stage2[0] and switch_time is None:
            switch_time = core.time_s[0]
        # Periods that contain the switch, its thrust tail or the end mix two regimes: skip them.
        settled = switch_time is None or core.time_s[0] - switch_time >= settle_s
        if not core.done[0] and bool(core.stage2[0]) == stage and (not stage or settled):
            decel[stage].append((obs[0, 4] - vy0) / dt)
    if not decel[False] or not decel[True]:
        raise RuntimeError("open-loop full-thrust run did not reach both stages")
    return float(max(decel[False])), float(max(decel[True]))


def with_measured_a_max(config: PlantConfig) -> PlantConfig:
    """The config with its early-termination bound set from this plant's measured a_max values."""
    a1, a2 = measure_a_max(config)
    return config.replace(termination={"a_max1_mps2": a1, "a_max2_mps2": a2})
