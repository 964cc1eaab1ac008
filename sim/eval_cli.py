"""rajs-eval: fly N episodes with a controller and print Table III statistics."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from tqdm import tqdm

from .atomic import atomic_write
from .config import ConfigError, PlantConfig
from .evaluate import baseline_factory, format_table, privileged_baseline_factory, run_episodes, table_iii

POLICIES = {
    "baseline": (baseline_factory, "PID baseline (reference trajectories + PID), wind unobserved"),
    "baseline-ff": (privileged_baseline_factory, "privileged baseline told the true wind (feed-forward)"),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rajs-eval", description=__doc__)
    p.add_argument("--policy", default="baseline",
                   help=f"controller to fly: one of {sorted(POLICIES)} or a policy file (rajs-eval only; default baseline)")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", metavar="FILE", help="also write the statistics as JSON (atomically)")
    p.add_argument("--batch-size", type=int, default=4096, help="environments stepped at once")
    p.add_argument("--no-wind", action="store_true", help="disable the mean wind")
    p.add_argument("--wind-max", type=float, help="upper bound of the wind speed, m/s")
    p.add_argument("--shear", action="store_true", help="MIL-F-8785C log-law wind shear")
    p.add_argument("--turbulence", action="store_true", help="Dryden turbulence")
    p.add_argument("--sensor-noise", action="store_true", help="Gaussian sensor noise")
    p.add_argument("--delay", action="store_true", help="one-control-period computation delay")
    p.add_argument("--dispersions", action="store_true",
                   help="thrust 2%%, Isp 1%%, drag 10%%, CP 0.5 m, initial mass 200 kg (1 sigma) dispersions")
    p.add_argument("--early-termination", action="store_true", help="kinematic early termination y <= y_min(vy)")
    p.add_argument("--control-period", type=float, help="control period, s (default 0.1)")
    p.add_argument("--no-progress", action="store_true")
    return p


def config_from_args(args: argparse.Namespace) -> PlantConfig:
    cfg = PlantConfig()
    wind: dict = {}
    if args.no_wind:
        wind["enabled"] = False
    if args.wind_max is not None:
        wind["speed_max_mps"] = args.wind_max
    if args.shear:
        wind["shear"] = True
    if args.turbulence:
        wind["turbulence"] = True
    disp: dict = {}
    if args.sensor_noise:
        disp["sensor_noise"] = True
    if args.delay:
        disp["computation_delay"] = True
    if args.dispersions:
        disp.update(thrust_rel=0.02, isp_rel=0.01, drag_rel=0.1, cp_offset_m=0.5, initial_mass_kg=200.0)
    changes: dict = {}
    if wind:
        changes["wind"] = wind
    if disp:
        changes["dispersion"] = disp
    if args.early_termination:
        changes["termination"] = {"early_termination": True}
    if args.control_period is not None:
        changes["timing"] = {"control_period_s": args.control_period}
    return cfg.replace(**changes) if changes else cfg


def write_json_atomic(path: str, data: dict) -> None:
    atomic_write(path, lambda f: f.write((json.dumps(data, indent=2) + "\n").encode()), suffix=".json")


def main(argv: list[str] | None = None, resolve=None) -> int:
    """resolve(name, config) -> (factory, description) or None: how a caller above sim/ (train/, which
    owns the policy file) adds controllers named by a path; sim/ itself knows only the baselines."""
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
        resolved = resolve(args.policy, cfg) if resolve is not None and args.policy not in POLICIES else None
        if args.policy not in POLICIES and resolved is None:
            raise ValueError(f"--policy: unknown policy {args.policy!r}; choose from {sorted(POLICIES)}"
                             + (" or a policy file" if resolve is not None else ""))
        if args.episodes < 1:
            raise ValueError(f"--episodes: must be >= 1, got {args.episodes}")
        if args.seed < 0:
            raise ValueError(f"--seed: must be >= 0, got {args.seed}")
        if args.batch_size < 1:
            raise ValueError(f"--batch-size: must be >= 1, got {args.batch_size}")
        if args.json and not os.path.isdir(os.path.dirname(os.path.abspath(args.json))):
            raise ValueError(f"--json: directory of {args.json!r} does not exist")
    except (ValueError, ConfigError) as exc:
        print(f"rajs-eval: error: {exc}", file=sys.stderr)
        return 2
    factory, description = resolved if resolved is not None else POLICIES[args.policy]
    t0 = time.perf_counter()
    with tqdm(total=args.episodes, unit="ep", disable=args.no_progress, file=sys.stderr) as bar:
        results = run_episodes(cfg, factory, args.episodes, args.seed, args.batch_size, progress=bar.update)
    stats = table_iii(results)
    stats["policy"] = args.policy
    stats["seed"] = args.seed
    stats["wind"] = cfg.wind.enabled
    print(format_table(stats, f"{args.policy}: {description} (seed {args.seed}, "
                              f"{time.perf_counter() - t0:.1f} s)"))
    if args.json:
        write_json_atomic(args.json, stats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
