"""The figures of `rajs-eval --plots DIR` (PNG, matplotlib, each written atomically).

- trajectories.png: 100 trajectories in the z–y and x–y planes, green if successful (paper Fig. 5);
- actions.png (with --compare): the commands of two controllers from one common initial state (Fig. 6);
- terminal_errors.png: per constrained state, the histogram of the terminal error within landings
  (from the streamed statistics' log-bucketed counts) with the Table I tolerance marked;
- success_by_start.png: success rate with 95 % Wilson intervals over bins of Table I's initial states
  (horizontal distance |r0| from the pad, and the direction of the horizontal velocity against the
  bearing to the pad) and of the unobserved wind's speed, so a user sees where a controller fails.
"""

from __future__ import annotations

import os

import numpy as np

from sim.atomic import atomic_write
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import PolicyFactory, fly_closing
from .trajectories import plot as plot_trajectories
from .trajectories import record
from sim.stats import EvalStats, bin_label
from sim.terminal import ACTION_NAMES, CONSTRAINED_NAMES, targets_and_ranges

UNITS = {"x": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "pitch": "deg", "yaw": "deg",
         "pitch_rate": "deg/s", "yaw_rate": "deg/s"}
FILES = ("trajectories.png", "terminal_errors.png", "success_by_start.png")


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: str) -> None:
    plt = _pyplot()
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), suffix=".png")
    finally:
        plt.close(fig)


def terminal_errors(stats: EvalStats, config: PlantConfig, title: str, path: str) -> None:
    plt = _pyplot()
    _, ranges = targets_and_ranges(config.terminal)
    tol = dict(zip(CONSTRAINED_NAMES, ranges))
    tol["vy"] = -config.terminal.vy_min_mps             # touchdown speed |vy| against its 1 m/s tolerance
    fig, axes = plt.subplots(3, 3, figsize=(12, 9))
    for ax, name in zip(axes.ravel(), CONSTRAINED_NAMES):
        values, counts = stats.errors[name].edges_and_counts()
        if counts.size:
            v = np.maximum(values, 1e-6)
            bins = np.logspace(-4, max(np.log10(v.max()) + 0.1, np.log10(tol[name]) + 1), 50)
            ax.hist(np.clip(v, bins[0], bins[-1]), bins=bins, weights=counts, color="tab:blue", alpha=0.8)
            ax.set_xscale("log")
        ax.axvline(tol[name], color="tab:red", lw=1.5, label=f"tolerance {tol[name]:g} {UNITS[name]}")
        sat = stats.satisfied[name] / stats.landings if stats.landings else float("nan")
        ax.set_title(f"{name}: {sat:.1%} within tolerance", fontsize=10)
        ax.set_xlabel(f"|error| at touchdown [{UNITS[name]}]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}: terminal errors of {stats.landings} landings")
    fig.tight_layout()
    _save(fig, path)


def success_by_start(stats: EvalStats, title: str, path: str) -> None:
    plt = _pyplot()
    d = stats.to_dict()["by_start"]
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.5))
    for ax, key, label in ((axes[0], "radius", "initial horizontal distance |r0| [m]"),
                           (axes[1], "direction", "initial horizontal velocity vs bearing to the pad [deg]"),
                           (axes[2], "wind", "mean wind speed (unobserved) [m/s]")):
        rows = [r for r in d[key] if r["episodes"]]
        if key in ("radius", "wind"):
            lim = "r0_m" if key == "radius" else "wind_mps"
            names = [bin_label(r, lim) for r in rows]
        else:
            names = [f"{0.5 * sum(r['angle_deg']):.0f}" for r in rows]
        p = np.array([r["success_rate"] for r in rows])
        lo = np.array([r["success_rate_ci95"][0] for r in rows])
        hi = np.array([r["success_rate_ci95"][1] for r in rows])
        ax.bar(range(len(rows)), p, yerr=[p - lo, hi - p], color="tab:green", alpha=0.8, capsize=3)
        for i, r in enumerate(rows):
            ax.text(i, min(1.0, hi[i]) + 0.01, str(r["episodes"]), ha="center", fontsize=7)
        ax.set_xticks(range(len(rows)), names, fontsize=8)
        ax.set_ylim(0, 1.08)
        ax.set_xlabel(label)
        ax.set_ylabel("success rate (95 % Wilson interval; episodes above)")
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"{title}: success over Table I's initial states and the wind")
    fig.tight_layout()
    _save(fig, path)


def compare_actions(config: PlantConfig, policies: list[tuple[str, PolicyFactory]], seed: int, episode: int,
                    path: str) -> None:
    """The applied commands of each controller flying episode (seed, episode) (paper Fig. 6)."""
    plt = _pyplot()
    dt = config.timing.control_period_s
    fig, axes = plt.subplots(len(ACTION_NAMES), 1, figsize=(9, 9), sharex=True)
    for label, factory in policies:
        core = RocketCore(config, 1)
        core.reset(seed, np.array([episode]))
        acts: list[np.ndarray] = []
        fly_closing(core, factory(config, 1), lambda a: acts.append(a[0].copy()))
        a = np.array(acts)
        ok = bool(core.episode_results(np.arange(1))["success"][0])
        t = dt * np.arange(1, len(a) + 1)
        for k, ax in enumerate(axes):
            ax.plot(t, a[:, k], lw=1.0, label=f"{label} ({'success' if ok else 'failure'})")
    for ax, name in zip(axes, ACTION_NAMES):
        ax.set_ylabel(name)
        ax.set_ylim(-1.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"applied commands from one initial state (seed {seed}, episode {episode})")
    fig.tight_layout()
    _save(fig, path)


def write_all(out_dir: str, config: PlantConfig, stats: EvalStats, label: str, factory: PolicyFactory,
              seed: int, compare: tuple[str, PolicyFactory] | None = None, trajectories: int = 100) -> list[str]:
    """Every figure into out_dir (created); returns the paths written."""
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, f) for f in FILES]
    frames, ok, steps = record(config, factory, min(trajectories, stats.n), seed)
    plot_trajectories(frames, ok, steps, f"{label}, seed {seed}", paths[0])
    terminal_errors(stats, config, label, paths[1])
    success_by_start(stats, label, paths[2])
    if compare is not None:
        paths.append(os.path.join(out_dir, "actions.png"))
        compare_actions(config, [(label, factory), compare], seed, 0, paths[-1])
    return paths
