"""Batched evaluation in the shape of the paper's Table III."""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from .baseline import BaselineController
from .guide import guide_factory, guide_gate2_factory, guide_wind_factory
from .config import PlantConfig
from .core import RocketCore
from .stats import EvalStats, bin_label


class Policy(Protocol):
    """Maps (N, 13) observations to (N, 4) commands; reset(idx) starts new episodes.

    A controller keeps its own command state (its last command, its integrators): what the plant applied
    is never fed back to it, as on the flight computer, where the C step function sees only the
    observation. `privileged = True` marks a policy that may be told the true wind (analysis only).
    """

    privileged: bool

    def reset(self, env_indices: np.ndarray | None = None) -> None: ...
    def act(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray: ...


PolicyFactory = Callable[[PlantConfig, int], "Policy | None"]  # None: fly the plant's built-in baseline


def baseline_factory(config: PlantConfig, n: int) -> None:
    return None


def privileged_baseline_factory(config: PlantConfig, n: int) -> BaselineController:
    """rajs-eval's baseline-ff: the baseline with nominal-aerodynamics feed-forward, told the true wind."""
    return BaselineController(config, n, wind_feedforward=True)


def fly(core: RocketCore, policy: "Policy | None", on_step: Callable[[np.ndarray], None] | None = None,
        until: Callable[[], bool] | None = None) -> None:
    """Step `core` until every episode has ended (or until() is true), with `policy` (None: the plant's
    built-in baseline). on_step(applied) sees the command each step applied (for recording)."""
    n = core.num_envs
    obs = core.observation()
    builtin = np.ones(n, dtype=bool) if policy is None else None
    zeros = np.zeros((n, 4))
    while not core.done.all() and (until is None or not until()):
        if policy is None:
            obs, *_ = core.step(zeros, use_baseline=builtin)
        else:
            # The wind is unobserved: only a policy that declares itself privileged is told it.
            wind = core.wind_mps if getattr(policy, "privileged", False) else None
            running = getattr(policy, "set_running", None)
            if running is not None:      # a C controller counts its return codes over running episodes only
                running(~core.done)
            obs, *_ = core.step(policy.act(obs, wind=wind))
        if on_step is not None:
            on_step(core.applied)


# A chunk whose running episodes fall below this fraction of its environments continues in a smaller
# core (RocketCore.snapshot/restore, exact), so that finished episodes stop costing plant and policy
# work. Every computation is per environment, so the results do not change (tests/test_eval_scale.py).
COMPACT_BELOW = 0.6
COMPACT_MIN_ENVS = 64


def _fly_compacting(config: PlantConfig, core: RocketCore, policy) -> dict[str, np.ndarray]:
    """Fly a chunk to the end, compacting it when most episodes have ended (if the controller can follow:
    the built-in baseline, or a controller with compact(keep)); returns the episode results in row order."""
    n = core.num_envs
    rows = np.arange(n)                          # original row of each environment of `core`
    parts: list[tuple[np.ndarray, dict]] = []
    can = policy is None or hasattr(policy, "compact")
    while True:
        if can and core.num_envs > COMPACT_MIN_ENVS:
            limit = COMPACT_BELOW * core.num_envs
            fly(core, policy, until=lambda: (~core.done).sum() < limit)
        else:
            fly(core, policy)
        if core.done.all():
            parts.append((rows, core.episode_results(np.arange(core.num_envs))))
            break
        done, keep = np.flatnonzero(core.done), np.flatnonzero(~core.done)
        parts.append((rows[done], core.episode_results(done)))
        small = RocketCore(config, keep.size, builtin_baseline=core.baseline is not None)
        small.restore(np.arange(keep.size), core.snapshot(keep))
        if policy is not None:
            policy.compact(keep)
        core, rows = small, rows[keep]
    out = {}
    for k in parts[0][1]:
        first = parts[0][1][k]
        arr = np.empty((n, *first.shape[1:]), dtype=first.dtype)
        for r, res in parts:
            arr[r] = res[k]
        out[k] = arr
    return out


# The controllers sim/ itself provides, by name: (factory, description). rajs-eval's table and the
# workers' resolution (evaluation.resolve) both read this one.
BUILTIN_POLICIES: dict[str, tuple[PolicyFactory, str]] = {
    "baseline": (baseline_factory, "PID baseline (reference trajectories + PID), wind unobserved"),
    "baseline-ff": (privileged_baseline_factory, "baseline with nominal-aerodynamics feed-forward, told the true wind"),
    "guide": (guide_factory, "braking-aware guide (sim.guide), wind unobserved"),
    "guide-gate2": (guide_gate2_factory, "braking-aware guide with the terminal gate at 2 m and -1 m/s (sim.guide variant braking-gate2)"),
    "guide-wind": (guide_wind_factory, "braking-aware guide told the true wind (its part of the aerodynamics fed forward)"),
}


def fly_closing(core: RocketCore, policy: "Policy | None", on_step: Callable[[np.ndarray], None] | None = None) -> None:
    """fly() to the end, then close() a controller that has one (a PIL process), also on an error."""
    try:
        fly(core, policy, on_step)
    finally:
        _close(policy)


def _close(policy: object) -> None:
    close = getattr(policy, "close", None)
    if close is not None:
        close()


def run_episodes(config: PlantConfig, factory: PolicyFactory, episodes: int, seed: int,
                 batch_size: int = 4096, progress: Callable[[int], None] | None = None,
                 first_episode: int = 0, on_policy: Callable[[object], None] | None = None) -> dict[str, np.ndarray]:
    """Fly episodes (seed, first_episode .. first_episode+episodes−1) in chunks; returns per-episode
    results concatenated, with each episode's initial observation (noise-free) as `initial_obs` and its true mean wind (x, z) as
    `wind_mps` (never shown to the controller). A controller with a
    close() (a PIL process) is closed after its chunk, also on an error; on_policy(controller) sees
    each chunk's controller after its flight (for its timing)."""
    if episodes < 1:
        raise ValueError(f"episodes: must be >= 1, got {episodes}")
    if batch_size < 1:
        raise ValueError(f"batch_size: must be >= 1, got {batch_size}")
    parts: list[dict[str, np.ndarray]] = []
    for start in range(first_episode, first_episode + episodes, batch_size):
        n = min(batch_size, first_episode + episodes - start)
        policy = factory(config, n)
        try:
            # the plant's built-in baseline runs only when it is the controller
            core = RocketCore(config, n, builtin_baseline=policy is None)
            core.reset(seed, np.arange(start, start + n))
            initial = core.true_observation()     # the start itself, not a noisy reading of it
            wind = core.wind_mps.copy()           # (x, z) mean wind, for the statistics only
            res = _fly_compacting(config, core, policy)
        finally:
            _close(policy)
        if on_policy is not None:
            on_policy(policy)
        res["initial_obs"] = initial
        res["wind_mps"] = wind
        parts.append(res)
        if progress is not None:
            progress(n)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def table_iii(results: dict[str, np.ndarray]) -> dict:
    """Statistics shaped like Table III (sim.stats.EvalStats): rates over all episodes with 95 % Wilson
    intervals, constraints within landings."""
    return EvalStats.from_results(results).to_dict()


def _ci(ci) -> str:
    return f"[{ci[0]:.4f}, {ci[1]:.4f}]" if ci else ""


def format_table(stats: dict, title: str) -> str:
    units = {"x": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "pitch": "deg", "yaw": "deg",
             "pitch_rate": "deg/s", "yaw_rate": "deg/s"}
    lines = [title, f"  episodes       {stats['episodes']}          95 % Wilson interval",
             f"  success rate   {stats['success_rate']:.4f}   {_ci(stats['success_rate_ci95'])}   "
             "(touchdown with every Table I tolerance met)",
             f"  landing rate   {stats['landing_rate']:.4f}   {_ci(stats['landing_rate_ci95'])}   "
             "(touchdown at any speed)",
             "  termination (fraction of all episodes)"]
    lines += [f"    {k:<18} {v:.4f}   {_ci(stats['termination_ci95'][k])}" for k, v in stats["termination"].items()]
    lines.append("  within landings        satisfaction   95 % interval      p99 error   (satisfaction: fraction "
                 "within the Table I tolerance; p99: 99th percentile of |error|, ±0.5 %)")
    for name, c in stats["constraints"].items():
        if c["satisfaction_rate"] is None:
            lines.append(f"    {name:<12} {'-':>12}   {'-':>16}   {'-':>9}")
        else:
            lines.append(f"    {name:<12} {c['satisfaction_rate']:>12.4f}   {_ci(c['satisfaction_rate_ci95']):>16}"
                         f"   {c['p99_error']:>9.4f} {units[name]}")
    lines.append(f"  F2 (mean second-order fluctuation)  {stats['f2']:.5f}")
    for key, lim, unit, what in (("radius", "r0_m", "m", "initial horizontal distance |r0|"),
                                 ("wind", "wind_mps", "m/s", "mean wind speed (unobserved)")):
        rows = [r for r in stats["by_start"].get(key, []) if r["episodes"]]
        if rows:
            lines.append(f"  success by {what}: " + ", ".join(
                f"{bin_label(r, lim)} {unit} {r['success_rate']:.3f}" for r in rows))
    return "\n".join(lines)
