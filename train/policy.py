"""The policy file: the seam between train/ (which writes it) and export/ (which reads it).

A policy file is `torch.save` of a plain dict holding only a JSON string and float32 tensors, so
`torch.load(weights_only=True)` reads it without unpickling code. The format is documented in
docs/policy-format.md. Create a seeded untrained policy with

    python -m train.policy --hidden 256 256 --seed 0 -o policies/untrained.pt
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

FORMAT = "rajs-policy"
VERSION = 3          # written for a residual policy; 2 when the policy has input features (train/features.py); 1 otherwise
VERSIONS = (1, 2, 3)
RESIDUAL_GUIDES = ("braking",)
MODES = ("absolute", "incremental", "residual", "residual_incremental")   # the classical controllers a residual policy may add its correction to
PLANT_OBS_DIM = 13
ACT_DIM = 4
ACTIVATIONS = ("tanh", "relu", "leaky_relu", "sigmoid")
LEAKY_RELU_ALPHA = 0.01
OBS_NAMES = (
    "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "pitch_deg", "yaw_deg", "roll_deg",
    "pitch_rate_dps", "yaw_rate_dps", "roll_rate_dps", "axial_load_mps2",
)
ACT_NAMES = ("pitch_gimbal", "yaw_gimbal", "roll_gimbal", "throttle")
_NAME_RE = re.compile(r"^[A-Za-z0-9_ .:/+=-]{0,64}$")   # the name goes into generated C comments


class PolicyFileError(ValueError):
    """A policy file is missing, corrupt, truncated or inconsistent; the message names file and problem."""


def guide_gains_of(pairs: tuple[tuple[str, float], ...], where: str, whose: str = ""):
    """`sim.guide.GuideGains` from recorded (name, value) pairs over the defaults; ValueError naming `where`
    and the gain when a name is unknown or a value invalid."""
    from dataclasses import fields
    from sim.config import ConfigError
    from sim.guide import GuideGains
    known = {f.name for f in fields(GuideGains)}
    for name, value in pairs:
        if name not in known:
            raise ValueError(f"{where}: unknown gain {name!r}{whose}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where}.{name}: must be a finite number, got {value!r}")
    try:
        return GuideGains(**{n: float(v) for n, v in pairs})
    except ConfigError as e:
        raise ValueError(f"{where}: {e}") from None


@dataclass(frozen=True)
class ActionMode:
    """absolute: the network outputs the command. incremental: it outputs Δa, a' = clip(a + k·Δa, −1, 1).
    residual: a classical controller (`guide`, sim/guide.py's braking-aware guide, wind unobserved) flies
    inside the step function and the network adds a correction, a = clip(g + k·y, −1, 1), seeing g.
    residual_incremental: the correction is a state the network increments, c' = clip(c + k·Δc, −1, 1),
    a = clip(g + c', −1, 1), seeing g and c (its exploration is then a slow drift, not white noise)."""

    mode: str = "incremental"
    k: float = 0.4
    reset_action: tuple[float, ...] = (0.0, 0.0, 0.0, 0.5)   # applied action at reset
    handover: str = "guide_command"   # at a guide-to-policy handover: "guide_command" or "reset_action"
    guide: str = ""                   # residual: the classical controller the correction is added to
    guide_gains: tuple[tuple[str, float], ...] = ()
    """residual: the guide's gains as (name, value) pairs (`sim.guide.GuideGains` fields); a field left out
    keeps GuideGains' default. Stored complete and sorted by name (a file records every gain, so it flies the
    same guide whatever the defaults)."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"action_mode.mode: must be one of {MODES}, got {self.mode!r}")
        if self.residual and self.guide not in RESIDUAL_GUIDES:
            raise ValueError(f"action_mode.guide: a residual policy needs one of {RESIDUAL_GUIDES}, got {self.guide!r}")
        if not self.residual and self.guide:
            raise ValueError(f"action_mode.guide: only a residual policy has a guide (mode is {self.mode!r})")
        if self.guide_gains and not self.residual:
            raise ValueError(f"action_mode.guide_gains: only a residual policy has a guide (mode is {self.mode!r})")
        if self.residual:     # unknown names and invalid values are refused here, naming the gain; then every
            from dataclasses import asdict   # gain, by name: equal gains compare equal however they were written
            object.__setattr__(self, "guide_gains", tuple(sorted(asdict(self.gains()).items())))
        if not (math.isfinite(self.k) and 0.0 < self.k <= 2.0):
            raise ValueError(f"action_mode.k: must lie in (0, 2], got {self.k!r}")
        if len(self.reset_action) != ACT_DIM or not all(
                math.isfinite(v) and -1.0 <= v <= 1.0 for v in self.reset_action):
            raise ValueError(f"action_mode.reset_action: need {ACT_DIM} values in [-1, 1], got {self.reset_action!r}")
        if self.handover not in ("guide_command", "reset_action"):
            raise ValueError(f"action_mode.handover: must be 'guide_command' or 'reset_action', got {self.handover!r}")

    def gains(self):
        """The residual guide's `sim.guide.GuideGains`: the recorded values over the defaults."""
        return guide_gains_of(self.guide_gains, "action_mode.guide_gains", f" for guide {self.guide!r}")

    @property
    def incremental(self) -> bool:
        return self.mode == "incremental"

    @property
    def residual(self) -> bool:
        return self.mode in ("residual", "residual_incremental")

    @property
    def correction_state(self) -> bool:
        """The correction is a state the network increments (residual_incremental)."""
        return self.mode == "residual_incremental"

    @property
    def command_input(self) -> bool:
        """The network sees a command: the applied one (incremental) or the guide's (residual)."""
        return self.mode != "absolute"


@dataclass(frozen=True)
class PolicySpec:
    """Network shape and everything needed to run it, except the tensors."""

    hidden: tuple[int, ...] = (256, 256)
    activation: str = "tanh"
    obs_clip: float = 10.0
    action_clip: float = 1.0
    action_mode: ActionMode = field(default_factory=ActionMode)
    plant_config: dict[str, Any] = field(default_factory=dict)
    name: str = "untrained"
    seed: int | None = None
    features: tuple[str, ...] = ()
    """Input features the step function computes and appends after the observation and the applied
    command (train/features.py); none in a version-1 file."""
    guide_state_gains: tuple[tuple[str, float], ...] = ()
    """With the `guide_state` feature: the braking guide's gains (`sim.guide.GuideGains` fields, name and value)
    the feature models; a field left out keeps GuideGains' default, and a file that records none (written
    before the gains were recorded) models the defaults. Stored complete and sorted by name. Empty without
    guide_state."""
    provenance: dict[str, Any] = field(default_factory=dict)
    """Where the network came from (recipe, stage, seed, plant steps, the sha256 of its guide and init);
    recorded, never used in computing an action."""

    def __post_init__(self) -> None:
        if not self.hidden or not all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= 4096
                                      for h in self.hidden):
            raise ValueError(f"hidden: need one or more layer sizes in [1, 4096], got {self.hidden!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation: must be one of {ACTIVATIONS}, got {self.activation!r}")
        if not (math.isfinite(self.obs_clip) and self.obs_clip > 0):
            raise ValueError(f"obs_clip: must be finite and > 0, got {self.obs_clip!r}")
        if not (math.isfinite(self.action_clip) and self.action_clip > 0):
            raise ValueError(f"action_clip: must be finite and > 0, got {self.action_clip!r}")
        if not (isinstance(self.name, str) and _NAME_RE.match(self.name)):
            raise ValueError(f"name: need at most 64 characters from [A-Za-z0-9_ .:/+=-], got {self.name!r}")
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int)):
            raise ValueError(f"seed: must be an integer or null, got {self.seed!r}")
        from .features import FeatureError, check
        try:
            object.__setattr__(self, "features", check(self.features))
        except FeatureError as e:
            raise ValueError(f"features: {e}") from None
        if "guide_state" in self.features:
            from dataclasses import asdict
            from .features import guide_state_model
            gains = guide_gains_of(self.guide_state_gains, "guide_state_gains")
            try:                       # an invalid plant is named where the plant is used, as before
                plant, dt = nominal_plant(self.plant_config), float(control_period_s(self.plant_config))
            except (ValueError, TypeError):
                plant = None
            if plant is not None and dt > 0:    # gains the feature's model cannot be built from are refused here
                try:
                    guide_state_model(plant, dt, gains)
                except (FeatureError, ArithmeticError) as e:
                    raise ValueError(f"guide_state_gains: {e}") from None
            object.__setattr__(self, "guide_state_gains", tuple(sorted(asdict(gains).items())))
        elif self.guide_state_gains:
            raise ValueError("guide_state_gains: only a policy with the guide_state feature models a guide")
        if not isinstance(self.provenance, dict):
            raise ValueError("provenance: must be a mapping")
        if not isinstance(self.plant_config, dict):
            raise ValueError("plant_config: must be a mapping (PlantConfig.to_dict())")

    def guide_state_guide(self):
        """The `sim.guide.GuideGains` the guide_state feature models (None without the feature)."""
        return guide_gains_of(self.guide_state_gains, "guide_state_gains") if "guide_state" in self.features else None

    @property
    def obs_dim(self) -> int:
        """The network's input size: observation, applied command (incremental) or the guide's (residual),
        feature values."""
        from .features import n_outputs
        am = self.action_mode
        return (PLANT_OBS_DIM + (ACT_DIM if am.command_input else 0) + (ACT_DIM if am.correction_state else 0)
                + n_outputs(self.features))

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        return (self.obs_dim, *self.hidden, ACT_DIM)

    def to_json(self) -> dict[str, Any]:
        am = self.action_mode
        from .features import output_names
        return {
            "format": FORMAT, "version": 3 if am.residual else 2 if self.features else 1, "name": self.name,
            "seed": self.seed,
            "obs_dim": self.obs_dim, "act_dim": ACT_DIM, "hidden": list(self.hidden),
            "activation": self.activation, "obs_clip": self.obs_clip, "action_clip": self.action_clip,
            "action_mode": {"mode": am.mode, "k": am.k, "reset_action": list(am.reset_action),
                            "handover": am.handover,
                            **({"guide": am.guide, "guide_gains": dict(am.guide_gains)} if am.residual else {})},
            "obs_names": list(OBS_NAMES) + ([f"applied_{n}" for n in ACT_NAMES] if am.incremental else [])
            + ([f"guide_{n}" for n in ACT_NAMES] if am.residual else [])
            + ([f"correction_{n}" for n in ACT_NAMES] if am.correction_state else [])
            + list(output_names(self.features)),
            **({"features": list(self.features)} if self.features else {}),
            **({"guide_state_gains": dict(self.guide_state_gains)} if self.guide_state_gains else {}),
            "act_names": list(ACT_NAMES),
            "plant_config": self.plant_config,
            **({"provenance": self.provenance} if self.provenance else {}),
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "PolicySpec":
        am = d["action_mode"]
        spec = cls(hidden=tuple(d["hidden"]), activation=d["activation"],
                   obs_clip=float(d["obs_clip"]), action_clip=float(d["action_clip"]),
                   action_mode=ActionMode(mode=am["mode"], k=float(am["k"]),
                                          reset_action=tuple(float(v) for v in am["reset_action"]),
                                          handover=am["handover"], guide=am.get("guide", ""),
                                          guide_gains=_gain_pairs(am.get("guide_gains", {}))),
                   plant_config=d["plant_config"], name=d.get("name", ""), seed=d.get("seed"),
                   features=tuple(d.get("features", ())) if d.get("version") in (2, 3) else (),
                   guide_state_gains=_gain_pairs(d.get("guide_state_gains", {}), "guide_state_gains"),
                   provenance=d.get("provenance", {}))
        if d["obs_dim"] != spec.obs_dim or d["act_dim"] != ACT_DIM:
            raise ValueError(f"obs_dim/act_dim {d['obs_dim']}/{d['act_dim']} disagree with the action mode "
                             f"(expected {spec.obs_dim}/{ACT_DIM})")
        return spec


def _gain_pairs(d: Any, where: str = "action_mode.guide_gains") -> tuple[tuple[str, float], ...]:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: must be a mapping of gain names to numbers, got {d!r}")
    return tuple(d.items())


@dataclass(frozen=True)
class Policy:
    spec: PolicySpec
    weights: tuple[torch.Tensor, ...]   # (out, in) per layer, float32
    biases: tuple[torch.Tensor, ...]    # (out,) per layer
    obs_mean: torch.Tensor              # (obs_dim,)
    obs_std: torch.Tensor               # (obs_dim,), > 0

    def __post_init__(self) -> None:
        sizes = self.spec.layer_sizes
        if len(self.weights) != len(sizes) - 1 or len(self.biases) != len(sizes) - 1:
            raise ValueError(f"expected {len(sizes) - 1} layers for sizes {sizes}, got {len(self.weights)}")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            _check_tensor(f"layers.{i}.weight", w, (sizes[i + 1], sizes[i]))
            _check_tensor(f"layers.{i}.bias", b, (sizes[i + 1],))
        _check_tensor("obs_mean", self.obs_mean, (self.spec.obs_dim,))
        _check_tensor("obs_std", self.obs_std, (self.spec.obs_dim,))
        if not bool((self.obs_std > 0).all()):
            raise ValueError("obs_std: every entry must be > 0")

    def module(self) -> "PolicyModule":
        return PolicyModule(self)


def _check_tensor(name: str, t: Any, shape: tuple[int, ...]) -> None:
    if not isinstance(t, torch.Tensor):
        raise ValueError(f"{name}: expected a tensor, got {type(t).__name__}")
    if t.dtype != torch.float32:
        raise ValueError(f"{name}: expected float32, got {t.dtype}")
    if tuple(t.shape) != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name}: holds NaN or Inf")


class PolicyModule(nn.Module):
    """obs -> (obs − mean)/std -> clip -> MLP -> action mean -> clip. Deterministic (the mean action)."""

    def __init__(self, policy: Policy) -> None:
        super().__init__()
        spec = policy.spec
        self.register_buffer("obs_mean", policy.obs_mean.clone())
        self.register_buffer("obs_std", policy.obs_std.clone())
        self.obs_clip = float(spec.obs_clip)
        self.action_clip = float(spec.action_clip)
        self.activation = spec.activation
        self.layers = nn.ModuleList()
        for w, b in zip(policy.weights, policy.biases):
            lin = nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                lin.weight.copy_(w)
                lin.bias.copy_(b)
            self.layers.append(lin)

    def activate(self, x: torch.Tensor) -> torch.Tensor:
        if self.activation == "tanh":
            return torch.tanh(x)
        if self.activation == "relu":
            return torch.relu(x)
        if self.activation == "sigmoid":
            return torch.sigmoid(x)
        return nn.functional.leaky_relu(x, LEAKY_RELU_ALPHA)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = (obs - self.obs_mean) / self.obs_std
        x = torch.clamp(x, -self.obs_clip, self.obs_clip)
        for i, lin in enumerate(self.layers):
            x = lin(x)
            if i < len(self.layers) - 1:
                x = self.activate(x)
        return torch.clamp(x, -self.action_clip, self.action_clip)


def _default_normalizer(spec: "PolicySpec") -> tuple[torch.Tensor, torch.Tensor]:
    """A plausible, non-trivial normalizer (rough scales of a 2 km landing) until the trainer fits one."""
    from .features import FEATURES
    mean = [50.0, 1000.0, 0.0, 10.0, -150.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0, 0.0, 15.0]
    std = [300.0, 600.0, 300.0, 30.0, 100.0, 30.0, 1.5, 1.5, 1.5, 0.5, 0.5, 0.5, 10.0]
    if spec.action_mode.command_input:
        mean += [0.0, 0.0, 0.0, 0.5]
        std += [0.5, 0.5, 0.5, 0.3]
    if spec.action_mode.correction_state:
        mean += [0.0] * ACT_DIM
        std += [0.1] * ACT_DIM
    for f in spec.features:
        mean += [0.0] * len(FEATURES[f].outputs)
        std += [FEATURES[f].scale] * len(FEATURES[f].outputs)
    return torch.tensor(mean, dtype=torch.float32), torch.tensor(std, dtype=torch.float32)


def untrained(spec: PolicySpec, seed: int) -> Policy:
    """Seeded PyTorch-default-style init (uniform ±1/sqrt(fan_in)); same seed, same bits."""
    gen = torch.Generator().manual_seed(seed)
    sizes = spec.layer_sizes
    ws, bs = [], []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / math.sqrt(n_in)
        ws.append((torch.rand((n_out, n_in), generator=gen, dtype=torch.float64) * 2 - 1).mul(bound).float())
        bs.append((torch.rand((n_out,), generator=gen, dtype=torch.float64) * 2 - 1).mul(bound).float())
    mean, std = _default_normalizer(spec)
    return Policy(spec=spec, weights=tuple(ws), biases=tuple(bs), obs_mean=mean, obs_std=std)


def save(policy: Policy, path: str | os.PathLike[str]) -> None:
    """Write atomically (temp file + os.replace) so a crash never leaves a half-written policy."""
    path = Path(path)
    tensors = {"obs_mean": policy.obs_mean, "obs_std": policy.obs_std}
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        tensors[f"layers.{i}.weight"] = w.contiguous()
        tensors[f"layers.{i}.bias"] = b.contiguous()
    blob = {"format": FORMAT, "metadata": json.dumps(policy.spec.to_json(), sort_keys=True), "tensors": tensors}
    path.parent.mkdir(parents=True, exist_ok=True)
    from sim.atomic import atomic_write     # temp file, fsync, rename; the usual file mode (not mkstemp's 0600)
    atomic_write(str(path), lambda f: torch.save(blob, f), suffix=".pt")


def read_blob(path: Path, what: str, fmt: str, error: type[Exception]) -> dict:
    """torch.load(weights_only=True) of a rajs file carrying the format marker `fmt`, or `error` naming
    the file and the problem (a directory, missing, truncated or corrupt, refused pickle, no marker)."""
    if path.is_dir():
        raise error(f"{path}: is a directory, not a {what}")
    if not path.is_file():
        raise error(f"{path}: no such {what}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for truncated/corrupt zips and refused pickles
        raise error(f"{path}: not a readable {what} (corrupt or truncated?): "
                    f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise error(f"{path}: not a {fmt} file (missing format marker)")
    return blob


def same_plant_config(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Two PlantConfig.to_dict() records of one plant (a record made before a field existed reads as its
    default)."""
    from sim.config import ConfigError, PlantConfig
    try:
        return PlantConfig.from_dict(a) == PlantConfig.from_dict(b)
    except (ConfigError, TypeError, ValueError):
        return False


def nominal_plant(plant_config: dict[str, Any] | None):
    """The PlantConfig a policy file records (the step function's model of its plant: guide_state's
    constants, a residual guide's plant), or the default plant when it records none."""
    from sim.config import PlantConfig
    return PlantConfig.from_dict(plant_config) if plant_config else PlantConfig()


def control_period_s(plant_config: dict[str, Any] | None) -> float:
    """The control period a policy file was made for (its plant configuration; 0.1 s if it records none)."""
    return float((plant_config or {}).get("timing", {}).get("control_period_s", 0.1))


def load(path: str | os.PathLike[str], plant_config: dict[str, Any] | None = None) -> Policy:
    """Load and validate; refuse anything wrong with a PolicyFileError naming the file and the problem.

    plant_config: if given (PlantConfig.to_dict()), the policy must have been made for exactly that plant.
    """
    path = Path(path)
    blob = read_blob(path, "policy file", FORMAT, PolicyFileError)
    try:
        meta = json.loads(blob["metadata"])
        if meta.get("version") not in VERSIONS:
            raise ValueError(f"unsupported version {meta.get('version')!r} (this reader knows {list(VERSIONS)})")
        if meta.get("version") == 2 and not isinstance(meta.get("features"), list):
            raise ValueError("a version-2 file needs its list of features")
        mode = meta.get("action_mode", {}).get("mode") if isinstance(meta.get("action_mode"), dict) else None
        if (mode in ("residual", "residual_incremental")) != (meta.get("version") == 3):
            raise ValueError(f"action mode {mode!r} in a version-{meta.get('version')} file "
                             "(a residual policy is version 3, and version 3 is a residual policy)")
        spec = PolicySpec.from_json(meta)
        t = blob["tensors"]
        n = len(spec.layer_sizes) - 1
        expected = {"obs_mean", "obs_std"} | {f"layers.{i}.{p}" for i in range(n) for p in ("weight", "bias")}
        if set(t) != expected:
            raise ValueError(f"tensor names {sorted(t)} do not match the metadata's {n} layers")
        policy = Policy(spec=spec, weights=tuple(t[f"layers.{i}.weight"] for i in range(n)),
                        biases=tuple(t[f"layers.{i}.bias"] for i in range(n)),
                        obs_mean=t["obs_mean"], obs_std=t["obs_std"])
    except PolicyFileError:
        raise
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise PolicyFileError(f"{path}: invalid policy: {type(e).__name__}: {e}") from None
    if plant_config is not None and not same_plant_config(policy.spec.plant_config, plant_config):
        raise PolicyFileError(f"{path}: made for a different plant configuration than the one given")
    return policy


PROG = "python -m train.policy"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Create a seeded untrained policy file.",
                                epilog="Exit status: 0 on success, 2 on a usage or input error (nothing written).")
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256], metavar="N",
                   help="hidden layer sizes, each in [1, 4096] (default: 256 256)")
    p.add_argument("--activation", choices=ACTIVATIONS, default="tanh",
                   help="activation between the hidden layers (default: tanh)")
    p.add_argument("--action-mode", choices=("incremental", "absolute"), default="incremental",
                   help="incremental: the network outputs da and a' = clip(a + k*da, -1, 1), seeing a; "
                        "absolute: it outputs the command (default: incremental)")
    p.add_argument("--k", type=float, default=0.4,
                   help="incremental step gain k, in (0, 2] (default: 0.4)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the weight initialisation; same seed, same bits (default: 0)")
    p.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="policy file to write, atomically; missing directories are created (required)")
    return p


def check_output_option(path: str, option: str = "-o") -> None:
    """A policy file to be written at `path`: refused before any work (ValueError naming the option and
    the path) when it cannot be (a directory, under a file, not writable); missing directories are fine."""
    from sim.atomic import OutputPathError, check_output_file
    try:
        check_output_file(path, create_parents=True)
    except OutputPathError as e:
        raise ValueError(f"{option}: {e}") from None


def main(argv: Sequence[str] | None = None) -> int:
    prog = PROG
    a = build_parser().parse_args(argv)
    try:
        check_output_option(a.output)
        from sim.config import PlantConfig
        spec = PolicySpec(hidden=tuple(a.hidden), activation=a.activation,
                          action_mode=ActionMode(mode=a.action_mode, k=a.k),
                          plant_config=PlantConfig().to_dict(), seed=a.seed)
    except ValueError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    try:
        save(untrained(spec, a.seed), a.output)
    except OSError as e:
        print(f"{prog}: error: -o: {a.output}: cannot write: {e.strerror or e}", file=sys.stderr)
        return 1
    print(f"wrote {a.output}: sizes {spec.layer_sizes}, {spec.activation}, {spec.action_mode.mode}, seed {a.seed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
