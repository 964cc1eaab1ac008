"""Batched evaluation in the shape of the paper's Table III."""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

from .baseline import BaselineController
from .config import PlantConfig
from .core import RocketCore
from .terminal import CONSTRAINED_NAMES, Reason


class Policy(Protocol):
    """Maps (N, 13) observations to (N, 4) commands; reset(idx) starts new episodes.

    `privileged = True` marks a policy that may be told the true wind (analysis only).
    """

    privileged: bool

    def reset(self, env_indices: np.ndarray | None = None) -> None: ...
    def act(self, obs: np.ndarray, applied: np.ndarray | None = None, wind: np.ndarray | None = None) -> np.ndarray: ...


PolicyFactory = Callable[[PlantConfig, int], "Policy | None"]  # None: fly the plant's built-in baseline


def baseline_factory(config: PlantConfig, n: int) -> None:
    return None


def privileged_baseline_factory(config: PlantConfig, n: int) -> BaselineController:
    """rajs-eval's baseline-ff: the baseline with nominal-aerodynamics feed-forward, told the true wind."""
    return BaselineController(config, n, wind_feedforward=True)


def run_episodes(config: PlantConfig, factory: PolicyFactory, episodes: int, seed: int,
                 batch_size: int = 4096, progress: Callable[[int], None] | None = None) -> dict[str, np.ndarray]:
    """Fly episodes (seed, 0..episodes−1) in chunks; returns per-episode results concatenated."""
    if episodes < 1:
        raise ValueError(f"episodes: must be >= 1, got {episodes}")
    if batch_size < 1:
        raise ValueError(f"batch_size: must be >= 1, got {batch_size}")
    parts: list[dict[str, np.ndarray]] = []
    for start in range(0, episodes, batch_size):
        n = min(batch_size, episodes - start)
        core = RocketCore(config, n)
        obs = core.reset(seed, np.arange(start, start + n))
        policy = factory(config, n)
        builtin = np.ones(n, dtype=bool) if policy is None else None
        zeros = np.zeros((n, 4))
        while not core.done.all():
            if policy is None:
                obs, *_ = core.step(zeros, use_baseline=builtin)
            else:
                # The wind is unobserved: only a policy that declares itself privileged is told it.
                wind = core.wind_mps if getattr(policy, "privileged", False) else None
                obs, *_ = core.step(policy.act(obs, applied=core.applied, wind=wind))
        parts.append(core.episode_results(np.arange(n)))
        if progress is not None:
            progress(n)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def table_iii(results: dict[str, np.ndarray]) -> dict:
    """Statistics shaped like Table III: rates over all episodes, constraints within landings."""
    n = results["reason"].size
    landed = results["landed"]
    termination = {r.name.lower(): float((results["reason"] == r).mean()) for r in Reason if r != Reason.RUNNING}
    constraints = {}
    for k, name in enumerate(CONSTRAINED_NAMES):
        if landed.any():
            e = results["normalized_error"][landed, k]
            p = results["physical_error"][landed, k]
            constraints[name] = {"satisfaction_rate": float((e <= 1.0).mean()),
                                 "p99_error": float(np.percentile(p, 99))}
        else:
            constraints[name] = {"satisfaction_rate": None, "p99_error": None}
    return {
        "episodes": int(n),
        "success_rate": float(results["success"].mean()),
        "landing_rate": float(landed.mean()),
        "termination": termination,
        "constraints": constraints,
        "f2": float(results["f2"].mean()),
    }


def format_table(stats: dict, title: str) -> str:
    units = {"x": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "pitch": "deg", "yaw": "deg",
             "pitch_rate": "deg/s", "yaw_rate": "deg/s"}
    lines = [title, f"  episodes       {stats['episodes']}",
             f"  success rate   {stats['success_rate']:.4f}   (touchdown with every Table I tolerance met)",
             f"  landing rate   {stats['landing_rate']:.4f}   (touchdown at any speed)",
             "  termination (fraction of all episodes)"]
    lines += [f"    {k:<18} {v:.4f}" for k, v in stats["termination"].items()]
    lines.append("  within landings        satisfaction   p99 error   (satisfaction: fraction within the Table I "
                 "tolerance; p99: 99th percentile of |error|)")
    for name, c in stats["constraints"].items():
        if c["satisfaction_rate"] is None:
            lines.append(f"    {name:<12} {'-':>12}   {'-':>9}")
        else:
            lines.append(f"    {name:<12} {c['satisfaction_rate']:>12.4f}   {c['p99_error']:>9.4f} {units[name]}")
    lines.append(f"  F2 (mean second-order fluctuation)  {stats['f2']:.5f}")
    return "\n".join(lines)
