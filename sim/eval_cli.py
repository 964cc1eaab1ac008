"""rajs-eval: fly N episodes with a controller and print Table III statistics."""

from __future__ import annotations

import argparse
import json
import sys
import time

from tqdm import tqdm

from .atomic import OutputPathError, atomic_write, check_output_file
from .config import ConfigError, PlantConfig
from .evaluate import baseline_factory, format_table, privileged_baseline_factory, run_episodes, table_iii

POLICIES = {
    "baseline": (baseline_factory, "PID baseline (reference trajectories + PID), wind unobserved"),
    "baseline-ff": (privileged_baseline_factory,
                    "baseline with nominal-aerodynamics feed-forward, told the true wind"),
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rajs-eval", description=__doc__,
        epilog="Exit status: 0 on success, 2 on a usage or input error (nothing is run or written). "
               "The plant options default to the paper's nominal plant: wind U(0, 15) m/s, no shear, no "
               "turbulence, no sensor noise, no delay, no dispersions, no early termination, 0.1 s control period.")
    p.add_argument("--policy", default="baseline", metavar="NAME|FILE",
                   help="controller to fly: 'baseline' (PID baseline, wind unobserved), 'baseline-ff' (baseline "
                        "with nominal-aerodynamics feed-forward, told the true wind) or a policy file "
                        "(default: baseline)")
    p.add_argument("--episodes", type=int, default=1000, metavar="N",
                   help="episodes to fly, ids 0..N-1 (default: 1000)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the episode initial states, wind and dispersions; same seed, same episodes "
                        "(default: 0)")
    p.add_argument("--json", metavar="FILE",
                   help="also write the statistics as JSON to FILE, atomically; its directory must exist "
                        "(default: none)")
    p.add_argument("--batch-size", type=int, default=4096, metavar="N",
                   help="environments stepped at once; changes speed and memory, not results (default: 4096)")
    p.add_argument("--no-wind", action="store_true",
                   help="disable the mean wind; conflicts with --wind-max, --shear, --turbulence (default: wind on)")
    p.add_argument("--wind-max", type=float, metavar="MPS",
                   help="upper bound of the uniformly drawn mean wind speed, m/s (default: 15)")
    p.add_argument("--shear", action="store_true",
                   help="MIL-F-8785C log-law wind shear below 1000 ft (default: off)")
    p.add_argument("--turbulence", action="store_true", help="Dryden turbulence (default: off)")
    p.add_argument("--sensor-noise", action="store_true", help="Gaussian sensor noise (default: off)")
    p.add_argument("--delay", action="store_true",
                   help="one-control-period computation delay between command and actuator (default: off)")
    p.add_argument("--dispersions", action="store_true",
                   help="thrust 2%%, Isp 1%%, drag 10%%, CP 0.5 m, initial mass 200 kg (1 sigma) dispersions "
                        "(default: off)")
    p.add_argument("--early-termination", action="store_true",
                   help="end an episode once y <= y_min(vy), when success is no longer reachable (default: off)")
    p.add_argument("--control-period", type=float, metavar="S", help="control period, s (default: 0.1)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar on stderr (default: a progress bar is shown)")
    return p


def check_conflicts(args: argparse.Namespace) -> None:
    """Flags that would be silently ignored together are refused (ValueError)."""
    if args.no_wind:
        given = [f for f, on in (("--wind-max", args.wind_max is not None), ("--shear", args.shear),
                                 ("--turbulence", args.turbulence)) if on]
        if given:
            raise ValueError(f"--no-wind conflicts with {', '.join(given)} (without a mean wind "
                             f"{'it has' if len(given) == 1 else 'they have'} no effect)")


def plant_options(cfg: PlantConfig) -> str:
    """The plant options in use, for the table's title."""
    w, d = cfg.wind, cfg.dispersion
    parts = [f"wind U({w.speed_min_mps:g}, {w.speed_max_mps:g}) m/s" if w.enabled else "no wind"]
    if w.enabled:
        parts.append("shear" if w.shear else "no shear")
        parts.append("turbulence" if w.turbulence else "no turbulence")
    parts.append("sensor noise" if d.sensor_noise else "no sensor noise")
    parts.append("delay" if d.computation_delay else "no delay")
    disp = any(getattr(d, k) for k in ("thrust_rel", "isp_rel", "drag_rel", "cp_offset_m", "initial_mass_kg"))
    parts.append("dispersions" if disp else "no dispersions")
    parts.append("early termination" if cfg.termination.early_termination else "no early termination")
    parts.append(f"control period {cfg.timing.control_period_s:g} s")
    return ", ".join(parts)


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
        check_conflicts(args)
        if args.json:
            try:
                check_output_file(args.json)
            except OutputPathError as e:
                raise ValueError(f"--json: {e}") from None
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
    stats["plant"] = plant_options(cfg)
    print(format_table(stats, f"{args.policy}: {description}\n  plant: {stats['plant']}\n"
                              f"  seed {args.seed}, {time.perf_counter() - t0:.1f} s"))
    if args.json:
        try:
            write_json_atomic(args.json, stats)
        except OSError as e:
            print(f"rajs-eval: error: --json: {args.json}: cannot write: {e.strerror or e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
