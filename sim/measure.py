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


def _start(config: PlantConfig, initial: dict[str, float]) -> PlantConfig:
    cfg = nominal_initial(config)
    if initial:
        cfg = cfg.replace(initial={k: (v, 0.0) for k, v in initial.items()})
    return cfg.replace(wind={"enabled": False}, termination={"early_termination": False})


def measure_a_max(config: PlantConfig | None = None, **initial: float) -> tuple[float, float]:
    """Peak vertical deceleration (m/s²) of the base in stage 1 and in stage 2 under full thrust.

    Open loop from the nominal initial state (or `initial` overrides of its centre values), no
    wind, gimbals centred, throttle at +1 every step; measured over each control period. The
    outer engines' decay tail after the switch is left out of a_max2 (the plant's y_min accounts
    for it separately, see sim.terminal.y_min_m).
    """
    cfg = _start(config if config is not None else PlantConfig(), initial)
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


def table_one_corners(config: PlantConfig) -> list[dict[str, float]]:
    """Starts at the extremes of Table I that matter for braking: speed, altitude and mass."""
    ini = config.initial
    corners = []
    for s_vy in (-1, 1):
        for s_y in (-1, 1):
            for s_m in (-1, 1):
                corners.append({"vy_mps": ini.vy_mps[0] + s_vy * ini.vy_mps[1],
                                "y_m": ini.y_m[0] + s_y * ini.y_m[1],
                                "mass_kg": ini.mass_kg[0] + s_m * ini.mass_kg[1]})
    return corners


def measure_a_max_envelope(config: PlantConfig | None = None) -> tuple[float, float]:
    """The largest a_max1 and a_max2 over the nominal start and the Table I corners."""
    cfg = config if config is not None else PlantConfig()
    peaks = [measure_a_max(cfg)] + [measure_a_max(cfg, **c) for c in table_one_corners(cfg)]
    return max(p[0] for p in peaks), max(p[1] for p in peaks)


def minimum_burn(config: PlantConfig | None = None, **initial: float) -> dict[str, float]:
    """Propellant (kg) and burn time (s) of the least-propellant vertical landing, open loop.

    Bang-bang: the engines idle at the throttle floor (they are lit at reset), then go to full
    thrust at the latest ignition time from which the base still stops at the ground; search on
    that time (refined on batched grids), flown with a 10 ms control period. `initial` overrides Table I centre values
    (e.g. vy_mps=-350.0) for worst cases.
    """
    cfg = _start(config if config is not None else PlantConfig(), initial).replace(timing={"control_period_s": 0.01})
    from .terminal import Reason

    def fly(t_ignite: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched: one environment per ignition time -> (reason, propellant kg, burn s)."""
        n = t_ignite.size
        core = RocketCore(cfg, n)
        core.reset(seed=0, episode_ids=np.zeros(n, dtype=np.int64))
        m0 = core.Y[13].copy()
        act = np.zeros((n, 4))
        while not core.done.all():
            act[:, 3] = np.where(core.time_s >= t_ignite - 1e-9, 1.0, -1.0)
            core.step(act)
        burn = np.maximum(core.time_s - np.ceil(t_ignite / 0.01 - 1e-9) * 0.01, 0.0)
        return core.reason.copy(), m0 - core.terminal_mass_kg, burn

    # Refine on grids: the latest ignition time that still ends in a stop above the ground.
    lo, hi = 0.0, 30.0
    for _ in range(4):
        grid = np.linspace(lo, hi, 33)
        reasons, _, _ = fly(grid)
        stops = np.flatnonzero(reasons == Reason.SPEED_REVERSAL)
        if stops.size == 0:
            raise RuntimeError("even an immediate full-thrust burn does not stop the vehicle")
        k = stops.max()
        lo, hi = grid[k], grid[min(k + 1, grid.size - 1)]
    reasons, used, burns = fly(np.array([lo]))
    propellant, burn = float(used[0]), float(burns[0])
    carried = cfg.initial.mass_kg[0] - cfg.terminal.mass_floor_kg
    return {"ignition_s": float(lo), "propellant_kg": propellant, "burn_s": burn, "carried_kg": carried,
            "margin_kg": carried - propellant}
