"""rajs-train: train a landing policy with PPO (+ RAJS) and write a run folder anyone can inspect.

    rajs-train --preset ppo-rajs --seed 0 --steps 50000000 --out RUN
    rajs-train --resume RUN [--steps N]
    rajs-train --fork RUN --out NEW --set learning_rate=1e-4 [--steps N]
    rajs-train --preset ppo-rajs-s --guide RUN/policy.pt --init RUN --seed 0 --steps N --out NEW
    rajs-train --recipe recipes/ppo-rajs-s.toml --seed 0 --out DIR [--until STAGE] [--from STAGE --init RUN]
    rajs-train --resume DIR          (a run folder or a recipe folder)

The run folder holds config.json (training and plant configuration, the command, provenance),
metrics.csv (one row per iteration, CleanRL's charts/ and losses/ names), checkpoint.pt (every
checkpoint_steps plant steps, at the end, every checkpoint_minutes as a safety copy and on
SIGINT/SIGTERM), policy.pt (the deterministic policy, written with each checkpoint), guide.pt (a copy of
the guide policy, for guide = "policy") and policies/policy-<global step>.pt (the policy of each
step-cadence checkpoint). A recipe folder holds recipe.toml (the recipe run), recipe.json (seed and
partial-run options) and one run folder per stage (train/recipe.py).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from sim.atomic import atomic_write

from . import checkpoint as ckpt
from . import policy as pf
from .config import FORK_FIELDS, PRESETS, RUNTIME_FIELDS, TrainConfig, TrainConfigError, flat_name, preset

CONFIG, METRICS, CHECKPOINT, POLICY, GUIDE = "config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "guide.pt"
HISTORY = "policies"          # policy-<global step>.pt of every checkpoint
METRIC_KEYS = ("iteration", "global_step", "charts/success_rate", "charts/beta", "charts/guide_horizon_s",
               "charts/episode_success", "charts/episodic_return", "charts/episodic_length_s", "charts/guided_s",
               "charts/landed", "charts/early_termination", "charts/f2", "charts/episodes",
               "charts/guide_only_episodes", "charts/action_std", "charts/learning_rate", "samples",
               "losses/policy_loss", "losses/value_loss", "losses/entropy", "losses/smoothness",
               "losses/temporal_smoothness", "losses/imitation", "losses/approx_kl", "losses/kl", "losses/kl_coef",
               "losses/clipfrac",
               "losses/explained_variance",
               "losses/grad_steps", "losses/early_stop", "time/rollout_s", "time/update_s", "charts/SPS",
               "time/wall_s")



class UsageError(ValueError):
    pass


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rajs-train", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--preset", choices=PRESETS, help="training method (required unless --resume)")
    p.add_argument("--seed", type=int, default=0, help="seed of networks, noise, horizons and training episodes")
    p.add_argument("--steps", type=int, help="total plant control steps to train for, guide steps included "
                                             "(required unless --resume, which keeps the run's total)")
    p.add_argument("--out", metavar="DIR", help="run folder to create (must not exist or be empty)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    p.add_argument("--fork", metavar="DIR", help="start a new run (--out) from the checkpoint of the run in DIR, "
                                                "with --set changes to its update, anneal or reward fields")
    p.add_argument("--init", metavar="DIR", help="new run only: start the actor, critic, their Adam moments "
                                                "and the observation normalizer from the checkpoint of the run "
                                                "in DIR (e.g. the run that trained the --guide of a ppo-rajs-s run)")
    p.add_argument("--guide", metavar="POLICY", help="guide policy file (cascading jump start: ppo-rajs-s)")
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="torch device for the networks")
    p.add_argument("--set", metavar="FIELD=VALUE", action="append", default=[],
                   help="override a TrainConfig field by its flat or dotted name (JSON value), e.g. --set num_envs=2048 or --set ppo.gamma=0.999; repeatable (default: none)")
    p.add_argument("--recipe", metavar="FILE", help="run a recipe (recipes/*.toml): every stage in order, each in "
                                                  "OUT/<stage>/ (with --seed and --out)")
    p.add_argument("--until", metavar="STAGE", help="recipe: stop after this stage")
    p.add_argument("--from", dest="from_stage", metavar="STAGE",
                   help="recipe: start at this stage; --init RUN (a run folder or checkpoint file) stands for "
                        "the earlier stage it forks or warm-starts from, and skipped stages' outputs are their "
                        "published files")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (log a line per checkpoint)")
    return p


def _parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise UsageError(f"--set: expected FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
        if k == "hidden" and isinstance(out[k], list):
            out[k] = tuple(out[k])
        if flat_name(k) != k:             # a dotted ("ppo.gamma") or older name: its flat name
            out[flat_name(k)] = out.pop(k)
    return out


def _check_out_dir(path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out: {path} exists and is not a directory")
    if path.is_dir() and any(path.iterdir()):
        raise UsageError(f"--out: {path} is not empty (use --resume {path} to continue a run)")
    parent = path.parent if path.parent != Path("") else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"--out: {probe} is not a directory")
    if not os.access(probe, os.W_OK):
        raise UsageError(f"--out: {probe} is not writable")


def _write_text(path: Path, text: str) -> None:
    atomic_write(str(path), lambda f: f.write(text.encode()), suffix=path.suffix)


def _write_bytes(path: Path, data: bytes) -> None:
    atomic_write(str(path), lambda f: f.write(data), suffix=path.suffix)


def _saved_config(run: Path, steps: int | None) -> tuple[dict, int]:
    """A run folder's config.json (empty if it has none) and the total steps: --steps if given, else the run's."""
    saved = json.loads((run / CONFIG).read_text()) if (run / CONFIG).is_file() else {}
    return saved, steps if steps is not None else int(saved.get("steps", 0))


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _truncate_metrics(path: Path, iterations: int) -> None:
    """Keep the rows up to the checkpoint's iteration (later rows are recomputed), under today's header:
    a column an older run's file lacks is left empty in its rows, so the rows appended next line up."""
    if not path.exists():
        return
    rows = list(csv.reader(path.read_text().splitlines()))
    header = rows[0] if rows else list(METRIC_KEYS)
    col = {k: j for j, k in enumerate(header)}
    kept = [list(METRIC_KEYS)] + [[r[col[k]] if k in col and col[k] < len(r) else "" for k in METRIC_KEYS]
                                  for r in rows[1:] if r and int(r[0]) <= iterations]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(kept)
    _write_text(path, buf.getvalue())


def _tensorboard(run: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter   # only if tensorboard is installed
    except Exception:
        return None
    return SummaryWriter(str(run / "tb"))


def _copy_guide(src: Path, run: Path) -> str:
    """Copy a guide policy into the run folder (guide.pt) and return its sha256: the run folder then
    holds everything it needs, by a path relative to itself."""
    data = src.read_bytes()
    _write_bytes(run / GUIDE, data)
    import hashlib
    return hashlib.sha256(data).hexdigest()


def train_loop(trainer, run: Path, total: int, progress: bool = True) -> int:
    """Iterate `trainer` to `total` plant steps, writing metrics rows and checkpoints into `run`.

    Checkpoints land at fixed plant steps (the first iteration at or past each multiple of
    checkpoint_steps, and the end), each with its policy kept in policies/; safety checkpoints every
    checkpoint_minutes and on SIGINT/SIGTERM write checkpoint.pt only. Returns the exit status
    (0 done, 128 + signal when stopped by one, 1 on a non-finite loss)."""
    cfg = trainer.cfg
    trainer.total_steps = total
    stop = {"signal": None}

    def on_signal(signum, frame):
        stop["signal"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    tb = _tensorboard(run)

    def checkpoint(keep_policy: bool) -> None:
        pf.save(trainer.policy(name=f"{cfg.preset} seed {cfg.seed}"), run / POLICY)
        if keep_policy:
            # the policy of every step-cadence checkpoint is kept (a few hundred kB each): a run that later
            # degrades still has its best policy, and averaging/selection sees the same files on any machine
            (run / HISTORY).mkdir(exist_ok=True)
            _write_bytes(run / HISTORY / f"policy-{trainer.global_step:012d}.pt", (run / POLICY).read_bytes())
        ckpt.save(trainer, run / CHECKPOINT)     # last: a kill before it resumes from the previous one

    every = cfg.runtime.checkpoint_steps
    next_ckpt = (trainer.global_step // every + 1) * every
    t_start, t_ckpt = time.perf_counter(), time.perf_counter()
    bar = tqdm(total=total, initial=min(trainer.global_step, total), unit="step", unit_scale=True,
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    rc = 0
    try:
        with open(run / METRICS, "a", newline="") as mf:
            while trainer.global_step < total and stop["signal"] is None:
                m = trainer.iterate()
                m["time/wall_s"] = time.perf_counter() - t_start
                mf.write(",".join(_fmt(m.get(k, float("nan"))) for k in METRIC_KEYS) + "\n")
                mf.flush()
                if tb is not None:
                    for k, v in m.items():
                        if "/" in k and isinstance(v, (int, float)):
                            tb.add_scalar(k, v, m["global_step"])
                bar.update(min(m["global_step"], total) - bar.n)
                sr = m["charts/success_rate"]
                bar.set_postfix_str(f"SPS {m['charts/SPS']:,.0f} P {sr:.3f} β {m['charts/beta']:.3f} "
                                    f"H̄β {m['charts/guide_horizon_s']:.1f}s R {m['charts/episodic_return']:.2f} "
                                    f"kl {m.get('losses/approx_kl', float('nan')):.4f}", refresh=False)
                due = trainer.global_step >= next_ckpt
                safety = cfg.runtime.checkpoint_minutes > 0 and time.perf_counter() - t_ckpt >= 60 * cfg.runtime.checkpoint_minutes
                if (due or safety) and trainer.global_step < total:
                    checkpoint(keep_policy=due)
                    t_ckpt = time.perf_counter()
                    next_ckpt = (trainer.global_step // every + 1) * every
                    if not progress:
                        print(f"iteration {m['iteration']} step {m['global_step']:,} P {sr:.3f} "
                              f"beta {m['charts/beta']:.3f} return {m['charts/episodic_return']:.3f}", flush=True)
        checkpoint(keep_policy=trainer.global_step >= total)
    except FloatingPointError as e:
        print(f"rajs-train: error: {e}; the last good checkpoint in {run} is kept", file=sys.stderr)
        rc = 1
    finally:
        bar.close()
        if tb is not None:
            tb.close()
        for s, h in old.items():
            signal.signal(s, h)
    if rc == 0:
        how = f"stopped by signal {stop['signal']}" if stop["signal"] else "done"
        print(f"rajs-train: {how}: {trainer.global_step:,} steps, {trainer.iteration} iterations, "
              f"success rate {(sum(trainer.window) / len(trainer.window)) if trainer.window else 0.0:.3f}, beta {trainer.beta:.3f}; "
              f"policy {run / POLICY}, checkpoint {run / CHECKPOINT}")
        if stop["signal"]:
            rc = 128 + stop["signal"]
    return rc


def portable_command(argv: list[str], base: Path) -> list[str]:
    """The command as typed, each absolute path in it made relative to `base` (the run folder): a run
    folder's records hold no absolute paths."""
    def rel(value: str) -> str:
        return os.path.relpath(value, base.resolve()) if os.path.isabs(value) else value

    out = []
    for tok in argv:
        flag, eq, value = tok.partition("=")
        out.append(f"{flag}={rel(value)}" if tok.startswith("--") and eq else rel(tok))
    return out


def write_config(run: Path, trainer, total: int, command: list[str], extra: dict) -> None:
    """config.json: the training and plant configuration, the total steps, the command and the record of
    where the run came from (paths relative to the run, or hashes)."""
    _write_text(run / CONFIG, json.dumps({"train_config": trainer.cfg.to_dict(), "plant_config": trainer.plant.to_dict(),
                                          "steps": total, "command": command, "provenance": trainer.provenance,
                                          **extra}, indent=2) + "\n")


@dataclass
class _Start:
    """A run about to start or continue: what its folder and trainer are made from (checked, nothing written)."""

    run: Path
    total: int
    cfg: TrainConfig
    trainer: object | None = None          # resume and fork: loaded from the checkpoint
    extra: dict = field(default_factory=dict)    # config.json's record of where the run came from
    guide_src: Path | None = None          # the guide policy to copy into the run folder
    src: Path | None = None                # fork: the source run


def _resume_start(args) -> _Start:
    if args.out or args.guide:
        raise UsageError("--resume: continues the run as configured; --out and --guide are refused")
    runtime = _parse_sets(args.set)
    bad = sorted(set(runtime) - RUNTIME_FIELDS)
    if bad:
        raise UsageError(f"--set {bad[0]}: a resumed run keeps its configuration; only "
                         f"{sorted(RUNTIME_FIELDS)} may change")
    run = Path(args.resume)
    if not (run / CHECKPOINT).is_file():
        raise UsageError(f"--resume: {run / CHECKPOINT} does not exist")
    meta, _ = ckpt.read_metadata(run / CHECKPOINT)
    saved, total = _saved_config(run, args.steps)
    if args.preset and args.preset != meta["train_config"]["preset"]:
        raise UsageError(f"--preset: the run in {run} is {meta['train_config']['preset']!r}, not {args.preset!r}")
    trainer = ckpt.load(run / CHECKPOINT, device=args.device, runtime=runtime)
    return _Start(run, total, trainer.cfg, trainer,
                  extra={k: saved[k] for k in ("forked_from", "initialized_from") if k in saved})


def _fork_start(args) -> _Start:
    if args.preset:
        raise UsageError("--fork: keeps the source run's preset; --preset is refused")
    if args.out is None:
        raise UsageError("--fork: needs --out NEW (the source run is left as it is)")
    src, run = Path(args.fork), Path(args.out)
    if not (src / CHECKPOINT).is_file():
        raise UsageError(f"--fork: {src / CHECKPOINT} does not exist")
    if run.resolve() == src.resolve():
        raise UsageError("--out: must differ from the --fork source run")
    _check_out_dir(run)
    changes = _parse_sets(args.set)
    bad = sorted(set(changes) - FORK_FIELDS)
    if bad:
        raise UsageError(f"--set {bad[0]}: a fork keeps what shapes the run's state; only "
                         f"{sorted(FORK_FIELDS)} may change")
    if args.guide and not Path(args.guide).is_file():
        raise UsageError(f"--guide: {args.guide} is not a file")
    src_saved, total = _saved_config(src, args.steps)
    extra = {}
    if "initialized_from" in src_saved:      # a fork of a warm-started run came from there too
        extra["initialized_from"] = src_saved["initialized_from"]
    trainer = ckpt.load(src / CHECKPOINT, device=args.device, runtime=changes,
                        guide=Path(args.guide).resolve() if args.guide else None)
    ckpt.begin_from_source(trainer)                   # the lr (and start_std) are this run's, not the source's
    extra["forked_from"] = {"run": os.path.relpath(src.resolve(), run.resolve()), "iteration": trainer.iteration,
                            "global_step": trainer.global_step, "changes": changes,
                            "checkpoint_sha256": ckpt.sha256(src / CHECKPOINT)}
    return _Start(run, total, trainer.cfg, trainer, extra, guide_src=trainer.guide_file, src=src)


def _new_start(args) -> _Start:
    if not args.preset:
        raise UsageError("--preset: required (or --resume DIR, or --recipe FILE)")
    if args.steps is None or args.out is None:
        raise UsageError("--steps and --out: required for a new run")
    run = Path(args.out)
    _check_out_dir(run)
    overrides = _parse_sets(args.set)
    guide_src = None
    if args.guide:
        if not Path(args.guide).is_file():
            raise UsageError(f"--guide: {args.guide} is not a file")
        pf.load(args.guide)          # refuse a bad guide before any work starts
        guide_src = Path(args.guide)
        overrides.update(guide="policy", guide_policy=GUIDE)
    elif args.preset == "ppo-rajs-s":
        raise UsageError("--guide: ppo-rajs-s needs a trained guide policy (e.g. policies/ppo-rajs.pt)")
    cfg = preset(args.preset, seed=args.seed, **overrides)
    if args.init and not (Path(args.init) / CHECKPOINT).is_file():
        raise UsageError(f"--init: {Path(args.init) / CHECKPOINT} does not exist")
    if args.init:
        ckpt.check_warm_start(cfg, Path(args.init) / CHECKPOINT)
    return _Start(run, args.steps, cfg, guide_src=guide_src)


def _open_run_folder(args, s: _Start):
    """Make (fork, new run) or take up (resume) the run folder and return the trainer that runs in it."""
    from .ppo import Trainer
    run, trainer = s.run, s.trainer
    if args.resume:
        _truncate_metrics(run / METRICS, trainer.iteration)
        return trainer
    run.mkdir(parents=True, exist_ok=True)
    if args.fork:
        if s.guide_src is not None:
            trainer.provenance["guide_sha256"] = _copy_guide(s.guide_src, run)
            trainer.cfg = trainer.cfg.replace(guide_policy=GUIDE)
        if (s.src / METRICS).is_file():          # the curve goes on from the source's rows
            _write_text(run / METRICS, (s.src / METRICS).read_text())
            _truncate_metrics(run / METRICS, trainer.iteration)
        else:
            (run / METRICS).write_text(",".join(METRIC_KEYS) + "\n")
        return trainer
    provenance = {"seed": s.cfg.seed}
    if s.guide_src is not None:
        provenance["guide_sha256"] = _copy_guide(s.guide_src, run)
    trainer = Trainer(s.cfg, device=args.device, base_dir=run)
    trainer.provenance = provenance
    if args.init:
        init = Path(args.init) / CHECKPOINT
        info = s.extra["initialized_from"] = ckpt.warm_start(trainer, init)
        info["checkpoint"] = os.path.relpath(init.resolve(), run.resolve())
        trainer.provenance["init_sha256"] = info["checkpoint_sha256"]
        # plant steps behind the source's first row too (a cascade of --init runs), for train.plot
        from .plot import step_offset
        info["plant_steps_before"] = info["global_step"] + step_offset(args.init)
    (run / METRICS).write_text(",".join(METRIC_KEYS) + "\n")
    return trainer


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.recipe or (args.resume and (Path(args.resume) / "recipe.toml").is_file()) or args.until or args.from_stage:
        from . import recipe
        return recipe.main_from_args(args, argv)
    try:
        if args.resume and args.fork:
            raise UsageError("--resume and --fork: choose one")
        if args.init and (args.resume or args.fork):
            raise UsageError("--init: starts a new run's networks; with --resume or --fork they come from the run")
        start = (_resume_start if args.resume else _fork_start if args.fork else _new_start)(args)
        if start.total < 1:
            raise UsageError(f"--steps: must be >= 1, got {start.total}")
        if args.device == "cuda":
            import torch
            if not torch.cuda.is_available():
                raise UsageError("--device cuda: no CUDA device is available to torch here")
    except (UsageError, TrainConfigError, ckpt.CheckpointError, pf.PolicyFileError) as e:
        print(f"rajs-train: error: {e}", file=sys.stderr)
        return 2
    except TypeError as e:        # an unknown --set field reaches the dataclass as a keyword
        print(f"rajs-train: error: --set: {e}", file=sys.stderr)
        return 2
    trainer = _open_run_folder(args, start)
    write_config(start.run, trainer, start.total,
                 ["rajs-train", *portable_command(list(argv if argv is not None else sys.argv[1:]), start.run)],
                 start.extra)
    return train_loop(trainer, start.run, start.total, progress=not args.no_progress)


if __name__ == "__main__":
    sys.exit(main())
