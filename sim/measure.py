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


def minimum_burn(config: PlantConfig | None = None, **initial: float) -> dict[str, float]:
    """Propellant (kg) and burn time (s) of the least-propellant vertical landing, open loop.

    Bang-bang: the engines idle at the throttle floor (they are lit at reset), then go to full
    thrust at the latest ignition time from which the base still stops at the ground; bisection on
    that time, flown with a 10 ms control period. `initial` overrides Table I centre values
    (e.g. vy_mps=-350.0) for worst cases.
    """
    cfg = nominal_initial(config if config is not None else PlantConfig())
    centred = {k: (v, 0.0) for k, v in initial.items()}
    cfg = cfg.replace(wind={"enabled": False}, termination={"early_termination": False},
                      timing={"control_period_s": 0.01}, **({"initial": centred} if centred else {}))
    from .terminal import Reason

    def fly(t_ignite: float) -> tuple[int, float, float, float]:
        core = RocketCore(cfg, 1)
        obs = core.reset(seed=0)
        m0 = core.Y[13, 0]
        idle, full = np.array([[0.0, 0.0, 0.0, -1.0]]), np.array([[0.0, 0.0, 0.0, 1.0]])
        t_on = None
        while not core.done[0]:
            on = core.time_s[0] >= t_ignite
            if on and t_on is None:
                t_on = core.time_s[0]
            obs, *_ = core.step(full if on else idle)
        burn = core.time_s[0] - (t_on if t_on is not None else core.time_s[0])
        return int(core.reason[0]), float(m0 - core.terminal_mass_kg[0]), burn, float(core.terminal_obs[0, 4])

    lo, hi = 0.0, 30.0             # lo: stops above the ground (reversal); hi: too late
    if fly(lo)[0] != Reason.SPEED_REVERSAL:
        raise RuntimeError("even an immediate full-thrust burn does not stop the vehicle")
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if fly(mid)[0] == Reason.SPEED_REVERSAL:
            lo = mid
        else:
            hi = mid
    reason, propellant, burn, vy = fly(lo)
    carried = cfg.initial.mass_kg[0] - cfg.terminal.mass_floor_kg
    return {"ignition_s": lo, "propellant_kg": propellant, "burn_s": burn, "carried_kg": carried,
            "margin_kg": carried - propellant}
