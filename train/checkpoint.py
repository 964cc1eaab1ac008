"""Training checkpoints: everything a killed run needs to continue the same curve, and nothing to unpickle.

A checkpoint is `torch.save` of a dict of tensors, numbers and one JSON string (loaded back with
`weights_only=True`): the agent and optimizer state, the observation normalizer, β, the KL coefficient, the
moving success window, the random generators (torch and numpy), the step counters, and the mid-episode state
of every environment of the batched plant (plant, built-in baseline, guide), and the imitation loss's buffer
of guide steps. A resumed run on CPU therefore
reproduces the uninterrupted run's metrics for the same seed (tests/test_train.py).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch

from sim.atomic import atomic_write

from .config import NETWORK_FIELDS, TrainConfig, TrainConfigError
from .policy import read_blob
from .ppo import RunningMeanStd, Trainer

FORMAT = "rajs-train-checkpoint"
IMITATION_KEYS = ("fleet.imitation.", "imitation.features.")   # the imitation buffer's arrays
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, truncated or belongs to another run; the message names the file."""


def _array_holders(tr: Trainer) -> dict[str, object]:
    holders = {"core": tr.core, "core.p": tr.core.p, "core.baseline": tr.core.baseline}
    if tr.guide is not None:
        holders["guide"] = tr.guide
    if tr.res_guide is not None:                 # a residual policy's inner guide
        holders["res_guide"] = tr.res_guide
    if tr.res_corr is not None:                  # its correction state (residual_incremental)
        holders["res_corr"] = tr.res_corr
    if tr.fleet is not None:
        holders.update({"fleet": tr.fleet, "fleet.core": tr.fleet.core, "fleet.core.p": tr.fleet.core.p,
                        "fleet.core.baseline": tr.fleet.core.baseline})
        if tr.fleet.guide is not None:
            holders["fleet.guide"] = tr.fleet.guide
        if tr.fleet.imitation is not None:       # the imitation loss's buffer of guide steps
            holders["fleet.imitation"] = tr.fleet.imitation
    return holders


def _arrays(tr: Trainer) -> dict[str, torch.Tensor]:
    out = {}
    for prefix, obj in _array_holders(tr).items():
        for name, v in vars(obj).items():
            if isinstance(v, np.ndarray):
                out[f"{prefix}.{name}"] = torch.from_numpy(np.ascontiguousarray(v).copy())
    out["trainer.guide_steps"] = torch.from_numpy(tr.guide_steps.copy())
    for name, arr in tr.features.arrays().items():          # the policy's input-feature state
        out[f"features.{name}"] = torch.from_numpy(arr.copy())
    out["trainer.features_started"] = torch.from_numpy(tr.features_started.copy())   # the policy has taken over
    if tr.fleet is not None and tr.fleet.imitation is not None:
        for name, arr in tr.fleet.imitation.features.arrays().items():
            out[f"imitation.features.{name}"] = torch.from_numpy(arr.copy())
    out["trainer.handover_tau"] = torch.from_numpy(tr.handover_tau.copy())
    out["trainer.pending.mean"] = torch.from_numpy(np.asarray(tr.pending[0], dtype=np.float64).copy())
    out["trainer.pending.var"] = torch.from_numpy(np.asarray(tr.pending[1], dtype=np.float64).copy())
    out["trainer.obs_rms.mean"] = torch.from_numpy(tr.obs_rms.mean.copy())
    out["trainer.obs_rms.var"] = torch.from_numpy(tr.obs_rms.var.copy())
    out["trainer.window"] = torch.tensor(tr.window, dtype=torch.float64)
    out["trainer.window_ttg"] = torch.tensor(tr.window_ttg, dtype=torch.float64)
    out["trainer.takeover_ttg"] = torch.from_numpy(tr.takeover_ttg.copy())
    out["trainer.segment"] = torch.from_numpy(tr.segment.copy())
    if tr.fleet is not None:
        for k, v in tr.fleet.queue.items():
            out[f"queue.{k}"] = torch.from_numpy(np.ascontiguousarray(v).copy())
    return out


def save(tr: Trainer, path: str | Path) -> None:
    """Write the trainer's whole state atomically (temp file, fsync, rename; the usual file mode)."""
    meta = {
        "format": FORMAT, "version": VERSION, "train_config": tr.cfg.to_dict(),
        "plant_config": tr.plant.to_dict(), "iteration": tr.iteration, "global_step": tr.global_step,
        "beta": tr.beta, "kl_coef": tr.kl_coef, "next_episode": tr.next_episode,
        "obs_rms_count": tr.obs_rms.count, "pending_count": tr.pending[2], "numpy_rng": tr.rng.bit_generator.state,
        "fleet_next_episode": tr.fleet.next_episode if tr.fleet is not None else None,
        "fleet_counters": [tr.fleet.guide_only, tr.fleet.steps_flown] if tr.fleet is not None else None,
        "provenance": tr.provenance,
    }
    blob = {"format": FORMAT, "metadata": json.dumps(meta, sort_keys=True), "agent": tr.agent.state_dict(),
            "optimizer": tr.optimizer.state_dict(), "torch_generator": tr.gen.get_state(), "arrays": _arrays(tr)}
    atomic_write(str(path), lambda f: torch.save(blob, f), suffix=".pt")


def use_configured_lr(tr: Trainer) -> None:
    """Set Adam's learning rate to the run's configuration (a loaded optimizer state carries its source's)."""
    for group in tr.optimizer.param_groups:
        group["lr"] = tr.cfg.ppo.learning_rate


def begin_from_source(tr: Trainer) -> None:
    """What a run started from another run's checkpoint (a fork or a warm start) takes from its own
    configuration rather than the source's: Adam's learning rate, and the exploration std where ppo.start_std
    is set (every channel's log-std becomes log(start_std); the std stays a learnt parameter from there)."""
    use_configured_lr(tr)
    if tr.cfg.ppo.start_std > 0:
        with torch.no_grad():
            tr.agent.actor_logstd.fill_(math.log(tr.cfg.ppo.start_std))


def _same_plant(plant, meta: dict) -> bool:
    """The checkpoint's plant is this one (a record made before a field existed reads as its default)."""
    from sim.config import ConfigError, PlantConfig
    try:
        return PlantConfig.from_dict(meta.get("plant_config")) == plant
    except (ConfigError, TypeError, ValueError):
        return False


def _with_later_parameters(arrays: dict, fresh: dict) -> dict:
    """A checkpoint written before the plant had some per-environment parameters (sim.core.LATER_PARAMETERS)
    holds none of them, for its environments nor its queued snapshots: those were flown with the parameter
    nominal, so that is what they get back."""
    from sim.core import LATER_PARAMETERS, nominal_parameter
    queued = [v for k, v in arrays.items() if k.startswith("queue.")]
    for key in fresh:
        if key in arrays:
            continue
        prefix, _, attr = key.rpartition(".")
        if attr not in LATER_PARAMETERS or not prefix.endswith("p"):
            continue
        if key.startswith("queue."):
            if queued:
                arrays[key] = torch.from_numpy(nominal_parameter(attr, queued[0].shape[0]))
        else:
            arrays[key] = torch.from_numpy(nominal_parameter(attr, fresh[key].shape[0]))
    return arrays


def _normalizer(arrays: dict, meta: dict) -> RunningMeanStd:
    return RunningMeanStd(arrays["trainer.obs_rms.mean"].numpy().copy(), arrays["trainer.obs_rms.var"].numpy().copy(),
                          float(meta["obs_rms_count"]))


def read_metadata(path: str | Path) -> tuple[dict, dict]:
    """(metadata, blob) of a checkpoint file, refusing anything that is not one."""
    path = Path(path)
    blob = read_blob(path, "checkpoint file", FORMAT, CheckpointError)
    try:
        meta = json.loads(blob["metadata"])
    except (KeyError, TypeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: unreadable metadata: {e}") from None
    if meta.get("version") != VERSION:
        raise CheckpointError(f"{path}: unsupported checkpoint version {meta.get('version')!r} (this reader knows {VERSION})")
    return meta, blob


def sha256(path: str | Path) -> str:
    """The sha256 of a file's bytes, hex."""
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load(path: str | Path, expect_preset: str | None = None, device: str = "cpu",
         runtime: dict | None = None, guide: str | Path | None = None) -> Trainer:
    """A Trainer restored from a checkpoint. Refuses (CheckpointError naming the file) a corrupt or truncated
    file, another preset than `expect_preset`, a plant configuration other than this code's, and any tensor
    whose name, shape or dtype does not match a freshly built trainer of the stored configuration.
    runtime: overrides of fields that do not change the computation (torch threads, checkpoint interval).
    guide: the guide policy file to use instead of the recorded one (a relative recorded path is read from
    the checkpoint's folder); a guide whose sha256 differs from the recorded one is refused."""

    path = Path(path)
    meta, blob = read_metadata(path)
    try:
        changes = dict(runtime or {})
        if guide is not None:
            changes["guide_policy"] = str(guide)
        saved = TrainConfig.from_dict(meta["train_config"])
        cfg = saved.replace(**changes)
    except (KeyError, TypeError, TrainConfigError) as e:
        raise CheckpointError(f"{path}: invalid training configuration: {e}") from None
    if expect_preset is not None and cfg.preset != expect_preset:
        raise CheckpointError(f"{path}: checkpoint of preset {cfg.preset!r}, not {expect_preset!r}")
    if not _same_plant(saved.training_plant(), meta):
        raise CheckpointError(f"{path}: made with a different plant configuration than this code's")
    plant = cfg.training_plant()          # a fork may change the training plant (curriculum.plant)
    from .ppo import guide_path
    gfile = guide_path(cfg, path.parent)
    want = meta.get("provenance", {}).get("guide_sha256")
    if gfile is not None:
        if not gfile.is_file():
            raise CheckpointError(f"{path}: its guide policy {gfile} does not exist (give the guide file)")
        if want and sha256(gfile) != want:
            raise CheckpointError(f"{path}: guide {gfile} has sha256 {sha256(gfile)[:12]}..., the run's guide "
                                  f"had {want[:12]}...")
    try:
        tr = Trainer(cfg, plant, device=device, base_dir=path.parent, fit_normalizer=False)
        tr.provenance = dict(meta.get("provenance", {}))
        tr.agent.load_state_dict(blob["agent"])
        tr.optimizer.load_state_dict(blob["optimizer"])
        tr.gen.set_state(blob["torch_generator"])
        fresh = _arrays(tr)
        arrays = _with_later_parameters(dict(blob["arrays"]), fresh)
        stored_queue = {k for k in arrays if k.startswith("queue.")}
        fresh_queue = {k for k in fresh if k.startswith("queue.")}
        if tr.fleet is not None and stored_queue and fresh_queue and stored_queue != fresh_queue:
            raise ValueError("snapshot queue arrays do not match this plant's state")
        # a fork may switch the imitation loss on (its buffer starts empty) or off (the buffer is dropped)
        for k in [k for k in arrays if k.startswith(IMITATION_KEYS) and k not in fresh]:
            del arrays[k]
        arrays.update({k: torch.zeros_like(v) for k, v in fresh.items() if k.startswith(IMITATION_KEYS) and k not in arrays})
        # a checkpoint from before the frontier gate: its episodes' takeover times to go are unknown (0: they
        # count in P only while gate_frontier_share is 0)
        if "trainer.window_ttg" not in arrays and "trainer.window" in arrays:
            arrays["trainer.window_ttg"] = torch.zeros_like(arrays["trainer.window"])
        if "trainer.takeover_ttg" not in arrays:
            arrays["trainer.takeover_ttg"] = torch.zeros_like(fresh["trainer.takeover_ttg"])
        if "trainer.segment" not in arrays:               # a checkpoint from before the upper-flight segments
            arrays["trainer.segment"] = torch.zeros_like(fresh["trainer.segment"])
        if "trainer.features_started" not in arrays:     # written only for policies with features before
            steps, guided = arrays.get("core.steps"), arrays.get("trainer.guide_steps")
            started = (steps >= guided) if steps is not None and guided is not None else torch.zeros_like(fresh["trainer.features_started"])
            arrays["trainer.features_started"] = started.to(fresh["trainer.features_started"].dtype)
        fresh.update({k: arrays[k] for k in stored_queue})      # the queue's length varies
        for k in fresh_queue - stored_queue:
            del fresh[k]
        if set(arrays) != set(fresh):
            missing = sorted(set(fresh) - set(arrays)) or sorted(set(arrays) - set(fresh))
            raise ValueError(f"state arrays do not match this trainer (e.g. {missing[0]!r})")
        for name, t in arrays.items():
            want = fresh[name]
            resizable = name in ("trainer.window", "trainer.window_ttg") or name.startswith("queue.")
            if t.dtype != want.dtype or (not resizable and t.shape != want.shape):
                raise ValueError(f"{name}: shape {tuple(t.shape)} {t.dtype}, expected {tuple(want.shape)} {want.dtype}")
        holders = _array_holders(tr)
        for name, t in arrays.items():
            prefix, attr = name.rsplit(".", 1)
            if prefix in holders and not name.startswith("queue."):
                setattr(holders[prefix], attr, t.numpy().copy())
        if tr.fleet is not None:
            tr.fleet.queue = {k[len("queue."):]: arrays[k].numpy().copy() for k in stored_queue}
            tr.fleet.next_episode = int(meta["fleet_next_episode"])
            tr.fleet.guide_only, tr.fleet.steps_flown = (int(v) for v in meta["fleet_counters"])
        tr.guide_steps = arrays["trainer.guide_steps"].numpy().copy()
        for name in tr.features.features:
            tr.features.state[name] = arrays[f"features.{name}"].numpy().copy()
        tr.features_started = arrays["trainer.features_started"].numpy().copy()
        if tr.fleet is not None and tr.fleet.imitation is not None:
            for name in tr.features.features:
                tr.fleet.imitation.features.state[name] = arrays[f"imitation.features.{name}"].numpy().copy()
        tr.handover_tau = arrays["trainer.handover_tau"].numpy().copy()
        tr.pending = (arrays["trainer.pending.mean"].numpy().copy(), arrays["trainer.pending.var"].numpy().copy(),
                      int(meta["pending_count"]))
        tr.obs_rms = _normalizer(arrays, meta)
        tr.window = [float(v) for v in arrays["trainer.window"].tolist()]
        tr.window_ttg = [float(v) for v in arrays["trainer.window_ttg"].tolist()]
        tr.takeover_ttg = arrays["trainer.takeover_ttg"].numpy().copy()
        tr.segment = arrays["trainer.segment"].numpy().copy()
        if len(tr.window_ttg) != len(tr.window):
            raise ValueError(f"trainer.window_ttg: {len(tr.window_ttg)} entries for {len(tr.window)} in trainer.window")
        tr.iteration, tr.global_step = int(meta["iteration"]), int(meta["global_step"])
        tr.beta, tr.kl_coef, tr.next_episode = float(meta["beta"]), float(meta["kl_coef"]), int(meta["next_episode"])
        tr.rng.bit_generator.state = meta["numpy_rng"]
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{path}: does not fit its configuration: {type(e).__name__}: {e}") from None
    return tr



def check_warm_start(cfg: TrainConfig, path: str | Path) -> dict:
    """Refuse (CheckpointError naming the file and the field) a warm-start source whose networks or plant
    differ from what a run of `cfg` needs, before any run folder exists; returns its metadata."""
    return _checked_source(cfg, Path(path))[0]


def _checked_source(cfg: TrainConfig, path: Path) -> tuple[dict, dict]:
    """check_warm_start's checks; returns the checkpoint's (metadata, blob), read once."""
    meta, blob = read_metadata(path)
    try:
        src_flat = TrainConfig.from_dict(meta.get("train_config", {})).flat()
    except (TypeError, TrainConfigError) as e:
        raise CheckpointError(f"{path}: invalid training configuration: {e}") from None
    for name in sorted(NETWORK_FIELDS):
        have, want = src_flat.get(name), cfg.flat().get(name)
        if json.dumps(have) != json.dumps(want):
            raise CheckpointError(f"{path}: networks of {name} = {have!r}; this run needs {want!r}")
    src_cfg = TrainConfig.from_dict(meta["train_config"])
    if not _same_plant(src_cfg.training_plant(), meta):
        raise CheckpointError(f"{path}: made with a different plant configuration than this run's")
    if "guide_state" in cfg.network.features and src_cfg.guide_gains != cfg.guide_gains:
        raise CheckpointError(f"{path}: its guide_state input models the guide of curriculum.guide = "
                              f"{src_cfg.curriculum.guide!r}; this run's ({cfg.curriculum.guide!r}) has other gains")
    return meta, blob


def warm_start(tr: Trainer, path: str | Path) -> dict:
    """Start a new run's networks from another run's checkpoint (the cascading jump start's learner).

    Copies the actor, its log-std, the critic, their Adam moments (the new run's learning rate kept) and the
    observation normalizer into `tr`; everything else of the new run (β, guide, environments, generators,
    step counters) stays fresh. (A fresh Adam moves every weight by about the learning rate in its first
    steps, whatever its gradient.) Refuses (CheckpointError naming the file) a checkpoint of another network
    shape, action mode or plant configuration. Returns where the networks came from, for the run's
    config.json (with the checkpoint's sha256)."""
    path = Path(path)
    meta, blob = _checked_source(tr.cfg, path)         # the checkpoint is read once
    src = meta.get("train_config", {})
    if not _same_plant(tr.plant, meta):
        raise CheckpointError(f"{path}: made with a different plant configuration than this run's")
    try:
        tr.agent.load_state_dict(blob["agent"])
        tr.optimizer.load_state_dict(blob["optimizer"])
        begin_from_source(tr)
        rms = _normalizer(blob["arrays"], meta)
        if rms.mean.shape != tr.obs_rms.mean.shape or rms.var.shape != tr.obs_rms.var.shape:
            raise ValueError(f"observation normalizer of shape {rms.mean.shape}, expected {tr.obs_rms.mean.shape}")
        tr.obs_rms = rms
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{path}: does not fit this run's networks: {type(e).__name__}: {e}") from None
    return {"checkpoint": str(path), "preset": src.get("preset"), "iteration": int(meta["iteration"]),
            "global_step": int(meta["global_step"]), "checkpoint_sha256": sha256(path)}
