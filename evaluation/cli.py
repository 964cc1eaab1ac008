"""rajs-eval: fly N episodes with a controller and print Table III statistics.

Any controller evaluation.resolve knows (the classical ones, policy files, their golden, the C on this
host or under qemu) on the plant the flags describe, in this process, K local processes or on Ray.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from tqdm import tqdm

from sim.atomic import OutputPathError, atomic_write, check_output_dir, check_output_file
from sim.config import ConfigError, PlantConfig
from sim.evaluate import BUILTIN_POLICIES, format_table

from . import shard
from .resolve import policy_sha256, resolve_once

POLICIES = BUILTIN_POLICIES
MAX_FIGURE_EPISODES = 20_000


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rajs-eval", description=__doc__,
        epilog="Exit status: 0 on success, 2 on a usage or input error (nothing is run or written). "
               "The plant options default to the paper's nominal plant: wind U(0, 15) m/s, no shear, no "
               "turbulence, no sensor noise, no delay, no dispersions, no early termination, 0.1 s control period.")
    p.add_argument("--policy", default="baseline", metavar="NAME|FILE",
                   help="controller to fly: 'baseline' (PID baseline, wind unobserved), 'guide' (the braking-aware "
                        "guide, wind unobserved), 'guide-gate2' (its variant with the 2 m / -1 m/s terminal gate), 'guide-wind' (the "
                        "braking guide told the true wind), 'baseline-ff' (baseline "
                        "with nominal-aerodynamics feed-forward, told the true wind), a policy file, 'c:DIR' "
                        "(the C that rajs-export c wrote to DIR, on this host), 'pil:DIR' (its aarch64 build "
                        "under qemu, over a pipe each control period) or 'golden:FILE' (the torch golden "
                        "reference of a policy file's C) (default: baseline)")
    p.add_argument("--episodes", type=int, default=1000, metavar="N",
                   help="episodes to fly, ids 0..N-1 (default: 1000)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the episode initial states, wind and dispersions; same seed, same episodes "
                        "(default: 0)")
    p.add_argument("--json", metavar="FILE",
                   help="also write the statistics as JSON to FILE, atomically; its directory must exist "
                        "(default: none)")
    p.add_argument("--batch-size", type=int, default=4096, metavar="N",
                   help="environments stepped at once (episode ids are flown in chunks of N); changes speed and "
                        "memory, not results (default: 4096)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="fly the chunks in K local processes; same results as 1 (default: 1)")
    p.add_argument("--ray", metavar="ADDRESS",
                   help="fly the chunks as Ray tasks: 'local' starts a cluster on this machine, 'auto' or "
                        "'ray://host:port' joins one (needs pip install 'rajs[ray]'); same results as "
                        "--workers 1; conflicts with --workers (default: no Ray)")
    p.add_argument("--plots", metavar="DIR",
                   help="write the figures (trajectories, terminal errors, success by initial state, touchdown "
                        "dispersion with 3-sigma ellipses per wind band, propellant, time histories of throttle, "
                        "thrust tilt, angle of attack and q*alpha, success against wind 0-25 m/s; with --compare "
                        "also the actions) as PNG into DIR, created if missing (default: none)")
    p.add_argument("--figure-episodes", type=int, default=1000, metavar="N",
                   help="with --plots: episodes flown and recorded step by step for the touchdown dispersion, "
                        "propellant, time-history and success-against-wind figures (default: 1000)")
    p.add_argument("--compare", metavar="NAME|FILE",
                   help="with --plots: a second controller whose commands are drawn beside the first's from "
                        "episode 0's initial state (paper Fig. 6) (default: none)")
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
    p.add_argument("--latency-ms", type=float, metavar="D",
                   help="latency: the previous command still acts for the first D ms of each control period, "
                        "the new one after (0 <= D <= the period, a multiple of the 10 ms integration step); "
                        "conflicts with --delay (default: 0)")
    p.add_argument("--gimbal-gain", type=float, metavar="G",
                   help="gimbal deflection per unit command relative to nominal, for gain margins (default: 1)")
    p.add_argument("--gimbal-travel", type=float, metavar="F",
                   help="the gimbal's position limit relative to the command's full scale (8 deg), 0 < F <= 1: "
                        "an authority test at nominal gain; --gimbal-gain G scales both (default: 1)")
    p.add_argument("--actuator-lag-scale", type=float, metavar="F",
                   help="the gimbal servo's time constant times F (default: 1)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar on stderr (default: a progress bar is shown)")
    return p


def check_conflicts(args: argparse.Namespace) -> None:
    """Flags that would be silently ignored together are refused (ValueError)."""
    if args.ray is not None and args.workers is not None:
        raise ValueError("--ray conflicts with --workers (Ray schedules the chunks on the cluster's CPUs)")
    if args.delay and args.latency_ms is not None:
        raise ValueError("--delay conflicts with --latency-ms (--delay is a whole period of latency)")
    if args.compare is not None and args.plots is None:
        raise ValueError("--compare needs --plots DIR (it only draws a figure)")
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
    parts.append("dispersions" if d.any_parameter() else "no dispersions")
    parts.append("early termination" if cfg.termination.early_termination else "no early termination")
    parts.append(f"control period {cfg.timing.control_period_s:g} s")
    if cfg.timing.latency_s:
        parts.append(f"latency {cfg.timing.latency_s * 1000:g} ms")
    nominal = PlantConfig().actuator
    if cfg.actuator.gimbal_gain != nominal.gimbal_gain:
        parts.append(f"gimbal gain {cfg.actuator.gimbal_gain:g}")
    if cfg.actuator.travel_rel != nominal.travel_rel:
        parts.append(f"gimbal travel {cfg.actuator.travel_rel:g}")
    if cfg.actuator.lag_s != nominal.lag_s:
        parts.append(f"servo lag {cfg.actuator.lag_s * 1000:g} ms")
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
    timing: dict = {}
    if args.control_period is not None:
        timing["control_period_s"] = args.control_period
    if args.latency_ms is not None:
        timing["latency_s"] = args.latency_ms / 1000.0
    if timing:
        changes["timing"] = timing
    actuator: dict = {}
    if args.gimbal_gain is not None:
        actuator["gimbal_gain"] = args.gimbal_gain
    if args.gimbal_travel is not None:
        actuator["travel_rel"] = args.gimbal_travel
    if args.actuator_lag_scale is not None:
        if not args.actuator_lag_scale > 0:
            raise ValueError(f"--actuator-lag-scale: must be > 0, got {args.actuator_lag_scale}")
        actuator["lag_s"] = PlantConfig().actuator.lag_s * args.actuator_lag_scale
    if actuator:
        changes["actuator"] = actuator
    return cfg.replace(**changes) if changes else cfg


def write_json_atomic(path: str, data: dict) -> None:
    atomic_write(path, lambda f: f.write((json.dumps(data, indent=2) + "\n").encode()), suffix=".json")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_conflicts(args)
        if args.episodes < 1:
            raise ValueError(f"--episodes: must be >= 1, got {args.episodes}")
        if args.seed < 0:
            raise ValueError(f"--seed: must be >= 0, got {args.seed}")
        if not 1 <= args.figure_episodes <= MAX_FIGURE_EPISODES:
            raise ValueError(f"--figure-episodes: must lie in [1, {MAX_FIGURE_EPISODES}] (they are recorded "
                             f"step by step, about 25 kB each), got {args.figure_episodes}")
        if args.batch_size < 1:
            raise ValueError(f"--batch-size: must be >= 1, got {args.batch_size}")
        workers = 1 if args.workers is None else args.workers
        if workers < 1:
            raise ValueError(f"--workers: must be >= 1, got {workers}")
        if args.json:
            try:
                check_output_file(args.json)
            except OutputPathError as e:
                raise ValueError(f"--json: {e}") from None
        if args.plots:
            try:
                check_output_dir(args.plots)
            except OutputPathError as e:
                raise ValueError(f"--plots: {e}") from None
        cfg = config_from_args(args)
        factory, description = resolve_once(args.policy, cfg, "--policy")
        compare = resolve_once(args.compare, cfg, "--compare") if args.compare else None
        if args.ray is not None:
            shard.ray_connect(args.ray)
    except (ValueError, ConfigError, shard.RayUnavailable) as exc:
        print(f"rajs-eval: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    work = shard.chunks(cfg, args.policy, args.seed, args.episodes, args.batch_size)
    where = f"Ray cluster {args.ray}" if args.ray is not None else f"{workers} local process" + "es" * (workers > 1)
    try:
        with tqdm(total=args.episodes, unit="ep", disable=args.no_progress, file=sys.stderr,
                  desc=f"{args.policy} on {where}") as bar:
            if args.ray is not None:
                acc = shard.run_ray(work, progress=bar.update)
            else:
                acc = shard.run_local(work, workers, progress=bar.update)
    except RuntimeError as exc:          # e.g. a crashed or hung PIL process: not a policy failure
        print(f"rajs-eval: error: {args.policy}: {exc}", file=sys.stderr)
        return 1
    finally:
        if args.ray is not None:
            shard.ray_disconnect()
    elapsed = time.perf_counter() - t0
    stats = acc.to_dict()
    stats["policy"] = args.policy
    digest = policy_sha256(args.policy)
    if digest is not None:
        stats["policy_sha256"] = digest
    stats["seed"] = args.seed
    stats["wind"] = cfg.wind.enabled
    stats["plant"] = plant_options(cfg)
    if "c_return_codes" in stats:
        rc = stats["c_return_codes"]
        description += (f"\n  C step return codes: {rc['nonzero']:,} non-zero of {rc['steps']:,} steps"
                        + ("" if not rc["nonzero"] else f" (by code: {rc['by_code']})"))
    if "loop_round_trip" in stats:
        lp = stats["loop_round_trip"]
        description += (f"\n  round trip per exchange ({lp['rows_per_exchange']} controllers): mean "
                        f"{lp['mean_ms']:.3f} ms, max {lp['max_ms']:.3f} ms over {lp['exchanges']} exchanges"
                        + ("" if lp.get("deadline_ms") is None else
                           f", {lp['over_deadline']} over the {lp['deadline_ms']:g} ms deadline"))
    print(format_table(stats, f"{args.policy}: {description}\n  plant: {stats['plant']}\n"
                              f"  seed {args.seed}, {elapsed:.1f} s on {where} "
                              f"({args.episodes / elapsed:,.0f} episodes/s)"))
    if args.json:
        try:
            write_json_atomic(args.json, stats)
        except OSError as e:
            print(f"rajs-eval: error: --json: {args.json}: cannot write: {e.strerror or e}", file=sys.stderr)
            return 1
    if args.plots:
        from .plots import write_all
        try:
            paths = write_all(args.plots, cfg, acc, args.policy, factory, args.seed,
                              (args.compare, compare[0]) if compare else None,
                              figure_episodes=args.figure_episodes)
        except OSError as e:
            print(f"rajs-eval: error: --plots: {args.plots}: cannot write: {e.strerror or e}", file=sys.stderr)
            return 1
        except RuntimeError as exc:          # a PIL process failing while the figures' episodes fly
            print(f"rajs-eval: error: --plots: {exc}", file=sys.stderr)
            return 1
        print("wrote " + ", ".join(paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
