"""Learning curves from run folders (paper Fig. 3 / Fig. 4 style): success rate and F2 against plant steps.

    python -m train.plot RUN [RUN ...] --label NAME [--label NAME ...] -o docs/figures/learning_curves.png

Each RUN is a rajs-train run folder (its metrics.csv) or a metrics CSV. The success rate is the moving
success of episodes the exploration policy flew (`charts/success_rate`, the P that gates β); β is drawn
dashed on a second axis where a run has a guide. A run started with `rajs-train --init SRC` (the cascading
jump start) is drawn from the step its networks came from (config.json's initialized_from), so the x axis
counts every plant step of the cascade. Runs given the same --label are seeds of one method: drawn as
their mean success rate on a common step grid with the min-max band shaded, "(n seeds)" in the legend.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path


def read_metrics(path: str | Path) -> dict[str, list[float]]:
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.csv"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no metrics.csv")
    cols: dict[str, list[float]] = {}
    with open(p, newline="") as f:
        for row in csv.DictReader(f):
            for k, v in row.items():
                cols.setdefault(k, []).append(float(v) if v not in ("", None) else math.nan)
    if not cols.get("global_step"):
        raise ValueError(f"{p}: no rows")
    return cols


def step_offset(path: str | Path) -> int:
    """Plant steps before a run's first row: for a run started with --init, the source's global step plus
    the source's own offset (recorded as plant_steps_before; older runs record the global step only), else 0."""
    cfg = Path(path) / "config.json"
    if not cfg.is_file():
        return 0
    init = json.loads(cfg.read_text()).get("initialized_from") or {}
    return int(init.get("plant_steps_before", init.get("global_step", 0)))


def seed_band(curves: list[tuple[list[float], list[float]]], points: int = 200):
    """Seeds of one method on one step grid: (x, mean, min, max) of the runs' y interpolated at x, over
    the steps every run covers (from the latest first step to the earliest last step). NaN rows (a moving
    success rate not yet defined) are dropped before interpolating."""
    import numpy as np

    clean = []
    for xs, ys in curves:
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        ok = np.isfinite(ys)
        if ok.sum() < 2:
            raise ValueError("a seed has fewer than two defined success rates")
        clean.append((xs[ok], ys[ok]))
    lo, hi = max(c[0][0] for c in clean), min(c[0][-1] for c in clean)
    if not hi > lo:
        raise ValueError("the seeds of one label cover no common range of steps")
    grid = np.linspace(lo, hi, points)
    ys = np.array([np.interp(grid, xs, y) for xs, y in clean])
    return grid, ys.mean(0), ys.min(0), ys.max(0)


def plot(runs: list[str], labels: list[str], out: str, f2: bool = False, max_steps: float | None = None,
         min_steps: float | None = None, ymax: float = 1.0, offsets: list[float] | None = None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.atomic import atomic_write

    n_ax = 2 if f2 else 1
    fig, axes = plt.subplots(1, n_ax, figsize=(6.4 * n_ax, 4.2), squeeze=False)
    ax = axes[0, 0]
    groups: dict[str, list] = {}
    for k, (run, label) in enumerate(zip(runs, labels)):
        m = read_metrics(run)
        offset = int(offsets[k]) if offsets else step_offset(run)
        m["global_step"] = [s + offset for s in m["global_step"]]
        if max_steps is not None:
            keep = sum(1 for s in m["global_step"] if s <= max_steps)
            m = {k: v[:keep] for k, v in m.items()}
        if min_steps is not None:
            skip = sum(1 for s in m["global_step"] if s < min_steps)
            m = {k: v[skip:] for k, v in m.items()}
        x = [s / 1e6 for s in m["global_step"]]
        groups.setdefault(label, []).append((x, m))
    for label, members in groups.items():
        x, m = members[0]
        if len(members) > 1:                                # seeds of one method: mean and min-max band
            gx, mean, lo, hi = seed_band([(xs, ms["charts/success_rate"]) for xs, ms in members])
            line, = ax.plot(gx, mean, label=f"{label} ({len(members)} seeds)")
            ax.fill_between(gx, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
            if f2:
                fx, fm, flo, fhi = seed_band([(xs, ms["charts/f2"]) for xs, ms in members])
                axes[0, 1].plot(fx, fm, label=f"{label} ({len(members)} seeds)", color=line.get_color())
                axes[0, 1].fill_between(fx, flo, fhi, color=line.get_color(), alpha=0.2, lw=0)
            continue
        line, = ax.plot(x, m["charts/success_rate"], label=label)
        if any(b > 0 for b in m.get("charts/beta", [])):
            ax2 = getattr(ax, "_beta_axis", None) or ax.twinx()
            ax._beta_axis = ax2
            ax2.plot(x, m["charts/beta"], ls="--", lw=0.8, color=line.get_color())
            ax2.set_ylabel("β (dashed)")
            ax2.set_ylim(0, 1.05)
        if f2:
            axes[0, 1].plot(x, m["charts/f2"], label=label)
    ax.set_xlabel("plant steps (millions, guide steps included)")
    ax.set_ylabel("success rate of policy-flown episodes (moving, 1000)")
    ax.set_ylim(0, ymax)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    if f2:
        axes[0, 1].set_xlabel("plant steps (millions)")
        axes[0, 1].set_ylabel("F2 (mean second-order fluctuation)")
        axes[0, 1].grid(alpha=0.3)
        axes[0, 1].legend()
    fig.tight_layout()

    def write(fh):
        fig.savefig(fh, format="png", dpi=110)

    atomic_write(out, write, suffix=".png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.plot", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run folders or metrics CSV files")
    p.add_argument("--label", action="append", default=[],
                   help="legend label per run (default: folder name); runs sharing a label are drawn as seeds")
    p.add_argument("--f2", action="store_true", help="add an F2 panel (paper Fig. 4)")
    p.add_argument("--max-steps", type=float, help="draw each run up to this many plant steps (default: all)")
    p.add_argument("--min-steps", type=float, help="draw each run from this many plant steps on (default: all)")
    p.add_argument("--ymax", type=float, default=1.0, help="top of the success-rate axis (default: 1)")
    p.add_argument("--offset", type=float, action="append", default=[],
                   help="plant steps before each run's first row, one per run (default: from config.json's "
                        "initialized_from; give it for a run whose source was itself warm-started before "
                        "plant_steps_before was recorded)")
    p.add_argument("-o", "--output", required=True, help="PNG file to write")
    a = p.parse_args(argv)
    labels = a.label or [Path(r).name for r in a.runs]
    if len(labels) != len(a.runs):
        print("python -m train.plot: error: --label: give one per run or none", file=sys.stderr)
        return 2
    if a.offset and len(a.offset) != len(a.runs):
        print("python -m train.plot: error: --offset: give one per run or none", file=sys.stderr)
        return 2
    out = Path(a.output)
    if out.is_dir() or not out.parent.is_dir():
        print(f"python -m train.plot: error: -o: {out} is a directory or its folder does not exist", file=sys.stderr)
        return 2
    try:
        plot(a.runs, labels, str(out), f2=a.f2, max_steps=a.max_steps, min_steps=a.min_steps, ymax=a.ymax,
             offsets=a.offset or None)
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"python -m train.plot: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
