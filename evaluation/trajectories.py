"""Trajectory figure in the style of the paper's Fig. "100 trajectories", for a controller.

    python -m evaluation.trajectories --policy baseline --episodes 100 --seed 0 -o docs/figures/baseline_trajectories.png
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from sim.atomic import atomic_write
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import BUILTIN_POLICIES as POLICIES
from sim.evaluate import PolicyFactory, fly_closing


def record(config: PlantConfig, policy: "str | PolicyFactory", episodes: int, seed: int,
           actions: list | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, N, 13) observations (frozen after the end), (N,) success, (N,) steps flown; the applied
    commands of every step are appended to `actions` if given."""
    factory = POLICIES[policy][0] if isinstance(policy, str) else policy
    core = RocketCore(config, episodes)
    frames = [core.reset(seed).copy()]

    def on_step(applied: np.ndarray) -> None:
        frames.append(core.observation().copy())
        if actions is not None:
            actions.append(applied.copy())

    fly_closing(core, factory(config, episodes), on_step)
    res = core.episode_results(np.arange(episodes))
    return np.array(frames), res["success"], core.steps.copy()


def plot(frames: np.ndarray, ok: np.ndarray, steps: np.ndarray, title: str, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
    for ax, k, name in ((axes[0], 2, "z (east) [m]"), (axes[1], 0, "x (north) [m]")):
        for i in range(frames.shape[1]):
            t = steps[i] + 1
            ax.plot(frames[:t, i, k], frames[:t, i, 1], lw=0.7, alpha=0.8,
                    color="tab:green" if ok[i] else "tab:red")
        ax.axvspan(-5, 5, color="k", alpha=0.08)
        ax.set_xlabel(name)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (up) [m]")
    fig.suptitle(f"{title}: {ok.sum()} of {ok.size} successful (green); shaded: ±5 m")
    fig.tight_layout()
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), suffix=".png")
    finally:
        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m evaluation.trajectories", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="baseline", choices=sorted(POLICIES))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True)
    args = p.parse_args(argv)
    if args.episodes < 1 or args.seed < 0:
        print("python -m evaluation.trajectories: error: --episodes must be >= 1 and --seed >= 0", file=sys.stderr)
        return 2
    if not os.path.isdir(os.path.dirname(os.path.abspath(args.output))):
        print(f"python -m evaluation.trajectories: error: -o: directory of {args.output!r} does not exist", file=sys.stderr)
        return 2
    frames, ok, steps = record(PlantConfig(), args.policy, args.episodes, args.seed)
    plot(frames, ok, steps, f"{args.policy}, seed {args.seed}", args.output)
    print(f"wrote {args.output}: {ok.sum()}/{ok.size} successful")
    return 0


if __name__ == "__main__":
    sys.exit(main())
