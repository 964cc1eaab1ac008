"""Latency and gain margins: each controller's success against the computation latency and the gimbal gain.

    python bench/margins.py --policy baseline --policy guide --policy policies/ppo-rajs-s.pt \
        --c policies/ppo-rajs-s.pt [--episodes 1000] [--seed 90417] --out docs/runs/margins

Flies every controller (as `rajs-eval` names it; `--c FILE` adds the generated C of a policy file, exported
into a temporary folder, flown through cffi) on the same episodes with the previous command held for the
first D ms of each control period, D = 0, 10, ..., 100 ms (`rajs-eval --latency-ms D`), and with the gimbal
deflection per unit command scaled by G = 0.5, 0.6, ..., 1.5 (`--gimbal-gain G`). The margin is the largest
change from nominal (0 ms; G = 1) up to which success has lost at most one point (`sim.stats.margin`).
Writes margins.json (every curve and margin), latency.png, gain.png and prints a markdown table; files are
written atomically, and the output folder is checked before any episode flies.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

LATENCY_MS = tuple(range(0, 101, 10))
GAINS = tuple(round(0.5 + 0.1 * k, 1) for k in range(11))


def success(policy: str, flags: list[str], episodes: int, seed: int, workers: int) -> float:
    from evaluation.cli import main as eval_main
    with tempfile.TemporaryDirectory() as td:
        out = Path(td) / "s.json"
        argv = ["--policy", policy, "--episodes", str(episodes), "--seed", str(seed), "--workers", str(workers),
                "--no-progress", "--json", str(out), *flags]
        import contextlib
        with contextlib.redirect_stdout(io.StringIO()):
            if eval_main(argv) != 0:
                raise RuntimeError(f"rajs-eval {' '.join(argv)} failed")
        return float(json.loads(out.read_text())["success_rate"])


def _figure(path: Path, x, curves: dict, xlabel: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sim.atomic import atomic_write
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, ys in curves.items():
        ax.plot(x, ys, marker="o", label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(str(path), lambda f: fig.savefig(f, format="png", dpi=120), suffix=".png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", action="append", default=[],
                    help="controller as rajs-eval names it (baseline, guide, a policy file, ...); repeatable")
    ap.add_argument("--c", action="append", default=[], metavar="FILE",
                    help="a policy file whose generated C is flown too; repeatable")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per point (default 1000)")
    ap.add_argument("--seed", type=int, default=90417, help="episode seed (default 90417)")
    ap.add_argument("--workers", type=int, default=2, help="rajs-eval --workers (default 2)")
    ap.add_argument("--latency-ms", type=float, nargs="+", default=list(LATENCY_MS),
                    help="latencies to fly, ms (default 0 10 ... 100)")
    ap.add_argument("--gains", type=float, nargs="+", default=list(GAINS),
                    help="gimbal gains to fly (default 0.5 0.6 ... 1.5)")
    ap.add_argument("--out", type=Path, required=True, help="folder for margins.json and the figures (required)")
    a = ap.parse_args(argv)
    from sim.atomic import OutputPathError, atomic_write, check_output_dir
    from sim.stats import margin
    try:
        if not a.policy and not a.c:
            raise ValueError("--policy or --c: at least one controller")
        if 0.0 not in a.latency_ms or 1.0 not in a.gains:
            raise ValueError("--latency-ms must include 0 and --gains 1 (the nominal points)")
        check_output_dir(a.out)
    except (ValueError, OutputPathError) as e:
        print(f"margins: error: {e}", file=sys.stderr)
        return 2
    controllers = {p: p for p in a.policy}
    tmp = tempfile.TemporaryDirectory(prefix="rajs-margins-")
    from export.cli import main as export_main
    import contextlib
    for k, f in enumerate(a.c):
        d = Path(tmp.name) / f"c{k}"
        with contextlib.redirect_stdout(io.StringIO()):
            if export_main(["c", "--policy", f, "-o", str(d), "--vectors", "10"]) != 0:
                print(f"margins: error: --c {f}: the export failed", file=sys.stderr)
                return 1
        controllers[f"C of {f}"] = f"c:{d}"
    result: dict = {"episodes": a.episodes, "seed": a.seed, "latency_ms": a.latency_ms, "gains": a.gains,
                    "loss": 0.01, "controllers": {}}
    for name, pol in controllers.items():
        lat = [success(pol, ["--latency-ms", f"{d:g}"] if d else [], a.episodes, a.seed, a.workers)
               for d in a.latency_ms]
        gain = [success(pol, ["--gimbal-gain", f"{g:g}"] if g != 1.0 else [], a.episodes, a.seed, a.workers)
                for g in a.gains]
        _, lat_margin = margin(a.latency_ms, lat, nominal=0.0)
        g_lo, g_hi = margin(a.gains, gain, nominal=1.0)
        result["controllers"][name] = {"policy": pol if not pol.startswith("c:") else "generated C",
                                       "latency": lat, "gain": gain, "latency_margin_ms": lat_margin,
                                       "gain_margin": [g_lo, g_hi]}
        print(f"{name}: latency margin {lat_margin} ms, gain margin {g_lo} / +{g_hi}", file=sys.stderr, flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write(str(a.out / "margins.json"), lambda f: f.write((json.dumps(result, indent=2) + "\n").encode()),
                 suffix=".json")
    curves = result["controllers"]
    _figure(a.out / "latency.png", a.latency_ms, {k: v["latency"] for k, v in curves.items()}, "latency, ms")
    _figure(a.out / "gain.png", a.gains, {k: v["gain"] for k, v in curves.items()}, "gimbal gain")
    print(f"| {a.episodes:,} episodes, seed {a.seed} | nominal | latency margin (≤ 1 point lost) | "
          f"gain margin (≤ 1 point lost) | success at 50 ms | at gain 0.7 / 1.3 |")
    print("|---|---|---|---|---|---|")

    def at(xs, ys, v):
        hit = [y for x, y in zip(xs, ys) if abs(x - v) < 1e-9]
        return f"{hit[0]:.3f}" if hit else "—"

    def signed(m):
        return "none" if m is None else f"{m:+.1f}"

    for name, v in curves.items():
        lo, hi = v["gain_margin"]
        lm = "none" if v["latency_margin_ms"] is None else f"{v['latency_margin_ms']:g} ms"
        print(f"| {name} | {at(a.latency_ms, v['latency'], 0)} | {lm} | {signed(lo)} / {signed(hi)} | "
              f"{at(a.latency_ms, v['latency'], 50)} | {at(a.gains, v['gain'], 0.7)} / {at(a.gains, v['gain'], 1.3)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
