"""Recipes: a published policy as data, and the runner that makes it with one command.

    rajs-train --recipe recipes/ppo-rajs-s.toml --seed 0 --out DIR
    rajs-train --resume DIR                                  # after a kill, anywhere
    rajs-train --recipe FILE --seed 0 --out DIR --until STAGE
    rajs-train --recipe FILE --seed 0 --out DIR --from STAGE --init RUN

A recipe is a TOML file (stdlib `tomllib`, no code): an ordered list of stages, each run in DIR/<stage>/.

    name = "ppo-rajs-s"
    evaluation_seeds = [0, 2]        # held-out seeds: no select stage may validate on them
    # extends = { file = "recipes/base.toml", sha256 = "..." }   optional: that recipe's stages run first,
                                     # unchanged, then this file's (which may fork or select from them);
                                     # its evaluation_seeds hold unless this file sets them

    [[stage]]
    name = "rajs"                    # the stage's run folder, DIR/rajs/
    kind = "train"                   # "train", "imitate", "select" or "average"
    preset = "ppo-rajs"              # train: the preset the stage starts from (or `fork`, below)
    steps = 143_728_896              # train: ends at the first iteration at or past this global plant step
    checkpoint_steps = 5_000_000     # train: checkpoint (and checkpoint policy) cadence in plant steps
    guide = "earlier-stage"          # train: the guide policy: an earlier stage's output, or
    # guide = { file = "policies/x.pt", sha256 = "..." }     a repository-relative file with its sha256
    init = "earlier-stage"           # train: warm-start the networks from that stage's final checkpoint
    published = { file = "policies/y.pt", sha256 = "..." }  # this stage's output as published: what
                                     # later stages use in its place when --from skips it
    [stage.ppo]                      # overrides of the preset, by TrainConfig section
    learning_rate = 1.5e-4           # (ppo, network, curriculum, reward, smoothness, runtime)

    [[stage]]
    name = "rajs-b"
    kind = "train"
    fork = "rajs"                    # continue that stage's whole trainer state (its global step too);
    steps = 150_890_240              # only fields of change class "fork" or "runtime" may be overridden
    checkpoint_steps = 5_000_000
    [stage.curriculum]
    full_flight_beta = 0.17

    [[stage]]
    name = "copy"
    kind = "imitate"                 # DAgger copy of the stage's guide into its network (train/imitate.py):
    preset = "ppo-rajs"              # preset, guide and [stage.*] overrides as a train stage's; no steps:
    [stage.imitate]                  # the schedule is an ImitateConfig (rounds, starts_per_round, ...)
    rounds = 12                      # a later train stage may `init` from it (or `fork` it), a select or
                                     # average stage take its round policies

    [[stage]]
    name = "pick"
    kind = "select"                  # the best of the last `last` checkpoint policies of stage `from`
    from = "rajs-b"                  # on `episodes` episodes of `validation_seed`
    last = 6
    validation_seed = 1
    episodes = 2000
    # plants = [{}, {actuator = {gimbal_gain = 0.7}}]   # optional: the score is the mean success over these
                                     # plants (PlantConfig section changes; {} the nominal plant), each flying
                                     # the same episodes; default: the nominal plant only

    [[stage]]
    name = "mean"
    kind = "average"                 # the mean network of the last `last` checkpoint policies of `from`
    from = "rajs-b"
    last = 15

Every stage's output is DIR/<stage>/policy.pt (a train stage's final policy, an imitate stage's copy, the
selected or the averaged one), whose provenance records the recipe and its sha256, the stage, the seed, the plant steps and the
sha256 of its guide and init. Files a recipe names are relative to the folder above the recipe's folder
(the repository root for recipes/*.toml) and are checked against their sha256, then copied into
DIR/inputs/ (an extended recipe too), so that a recipe folder resumes on any machine and from any checkout. Everything is checked
before any work starts; a mistake is one line naming the file, the stage and the key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import checkpoint as ckpt
from . import policy as pf
from .config import FORK_FIELDS, GUIDES, SECTIONS, TrainConfig, TrainConfigError, fields_where, preset, PRESETS
from .imitate import STATE as IMITATE_STATE, ImitateConfig, ImitateConfigError

RECIPE, STATE, INPUTS = "recipe.toml", "recipe.json", "inputs"
KINDS = ("train", "imitate", "select", "average")
RUNS = ("train", "imitate")            # the kinds that make a trainer checkpoint (init, fork, select, average)
TOP_KEYS = {"name", "description", "evaluation_seeds", "extends", "stage"}
OVERRIDE_SECTIONS = tuple(s for s in SECTIONS if s != "run")
STAGE_KEYS = {
    "train": {"name", "kind", "preset", "fork", "init", "guide", "steps", "checkpoint_steps", "published",
              *OVERRIDE_SECTIONS},
    "imitate": {"name", "kind", "preset", "guide", "published", "imitate", *OVERRIDE_SECTIONS},
    "select": {"name", "kind", "from", "last", "validation_seed", "episodes", "plants", "published"},
    "average": {"name", "kind", "from", "last", "published"},
}
# Fields a recipe never sets through an override: the stage's keys and the command's --seed do.
NOT_OVERRIDABLE = {"preset", "seed", "guide_policy", "checkpoint_steps"}


class RecipeError(ValueError):
    """A recipe is invalid or cannot run as asked; the message names the file, the stage and the key."""


@dataclass(frozen=True)
class FileRef:
    """A file named by a recipe: its path relative to the recipe's root, and its sha256."""

    file: str
    sha256: str


@dataclass(frozen=True)
class Stage:
    name: str
    kind: str
    preset: str | None = None
    fork: str | None = None
    init: str | None = None
    guide: str | FileRef | None = None
    steps: int = 0
    checkpoint_steps: int = 0
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    source: str | None = None            # select / average: the train stage whose checkpoint policies
    last: int = 0
    validation_seed: int = 1
    episodes: int = 0
    published: FileRef | None = None
    imitate: ImitateConfig | None = None  # imitate: the DAgger schedule ([stage.imitate])
    plants: tuple[dict, ...] = ({},)      # select: the plants scored (PlantConfig section changes), mean success


@dataclass(frozen=True)
class Recipe:
    path: Path
    name: str
    description: str
    evaluation_seeds: tuple[int, ...]
    stages: tuple[Stage, ...]
    sha256: str
    bases: tuple[tuple[FileRef, bytes], ...] = ()   # the recipes it extends, outermost first, and their text
    text: bytes = b""                                # the file's own bytes (sha256 is theirs)

    @property
    def root(self) -> Path:
        """Where the recipe's file references are read from: the folder above the recipe's folder."""
        return self.path.resolve().parent.parent

    def stage(self, name: str) -> Stage:
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(name)

    def index(self, name: str) -> int:
        return [s.name for s in self.stages].index(name)


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# ------------------------------------------------------------------------------------------ parsing
def _int(where: str, v: Any, low: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise RecipeError(f"{where}: must be an integer >= {low}, got {v!r}")
    return v


def _ref(where: str, v: Any, stages_before: list[str]) -> str | FileRef:
    """A stage reference (an earlier stage's name) or a file reference {file, sha256}."""
    if isinstance(v, str):
        if v not in stages_before:
            raise RecipeError(f"{where}: {v!r} is not an earlier stage (stages before it: {stages_before or 'none'})")
        return v
    if isinstance(v, dict):
        extra = sorted(set(v) - {"file", "sha256"})
        if extra:
            raise RecipeError(f"{where}: unknown key {extra[0]!r} (a file reference has file and sha256)")
        f, h = v.get("file"), v.get("sha256")
        if not isinstance(f, str) or not f:
            raise RecipeError(f"{where}.file: a repository-relative path is required")
        if os.path.isabs(f):
            raise RecipeError(f"{where}.file: {f!r} is absolute; name it relative to the repository root")
        if not (isinstance(h, str) and len(h) == 64 and all(c in "0123456789abcdef" for c in h)):
            raise RecipeError(f"{where}.sha256: 64 lowercase hex digits are required, got {h!r}")
        return FileRef(f, h)
    raise RecipeError(f"{where}: an earlier stage's name or {{file = ..., sha256 = ...}}, got {v!r}")


def _plants(where: str, v: Any) -> tuple[dict, ...]:
    """A select stage's plants: a non-empty list of tables of PlantConfig section changes, each valid."""
    from sim.config import ConfigError, PlantConfig
    if not isinstance(v, list) or not v:
        raise RecipeError(f"{where}: must be a non-empty list of plant tables ({{}}: the nominal plant), got {v!r}")
    for i, t in enumerate(v):
        if not isinstance(t, dict):
            raise RecipeError(f"{where}[{i}]: must be a table of plant sections, got {t!r}")
        try:
            PlantConfig().replace(**t)
        except (ConfigError, TypeError, ValueError) as e:
            raise RecipeError(f"{where}[{i}]: {e}") from None
    return tuple(v)


def _stage(path: Path, k: int, raw: Any, before: list[str], kinds: dict[str, str], evaluation_seeds) -> Stage:
    if not isinstance(raw, dict):
        raise RecipeError(f"{path}: stage {k + 1}: must be a table ([[stage]])")
    name = raw.get("name")
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_." for c in name) or name.startswith("."):
        raise RecipeError(f"{path}: stage {k + 1}: name: a folder name of letters, digits, '-', '_' or '.' is "
                          f"required, got {name!r}")
    at = f"{path}: stage {name}"
    if name in before:
        raise RecipeError(f"{at}: name: used twice")
    if name in (INPUTS,):
        raise RecipeError(f"{at}: name: {name!r} is reserved")
    kind = raw.get("kind")
    if kind not in KINDS:
        raise RecipeError(f"{at}: kind: must be one of {KINDS}, got {kind!r}")
    unknown = sorted(set(raw) - STAGE_KEYS[kind])
    if unknown:
        raise RecipeError(f"{at}: {unknown[0]}: unknown key for a {kind} stage "
                          f"(known: {', '.join(sorted(STAGE_KEYS[kind]))})")
    published = _ref(f"{at}: published", raw["published"], before) if "published" in raw else None
    if isinstance(published, str):
        raise RecipeError(f"{at}: published: must be a file reference {{file, sha256}}")
    if kind in ("select", "average"):
        src = raw.get("from")
        if src is None:
            raise RecipeError(f"{at}: from: required (the train stage whose checkpoint policies it uses)")
        src = _ref(f"{at}: from", src, before)
        if not isinstance(src, str) or kinds[src] not in RUNS:
            raise RecipeError(f"{at}: from: must name an earlier train or imitate stage, got {raw.get('from')!r}")
        last = _int(f"{at}: last", raw.get("last"))
        if kind == "average":
            return Stage(name, kind, source=src, last=last, published=published)
        seed = raw.get("validation_seed")
        _int(f"{at}: validation_seed", seed, 0)
        if seed in evaluation_seeds:
            raise RecipeError(f"{at}: validation_seed: {seed} is one of the recipe's evaluation_seeds "
                              f"{list(evaluation_seeds)}: selection must not see the held-out starts")
        return Stage(name, kind, source=src, last=last, validation_seed=seed,
                     episodes=_int(f"{at}: episodes", raw.get("episodes")), published=published,
                     plants=_plants(f"{at}: plants", raw.get("plants", [{}])))
    imitate = None
    if kind == "imitate":
        if "preset" not in raw:
            raise RecipeError(f"{at}: preset: an imitate stage names the preset of the run it copies the guide for")
        table = raw.get("imitate", {})
        if not isinstance(table, dict):
            raise RecipeError(f"{at}: imitate: must be a table ([stage.imitate])")
        try:
            imitate = ImitateConfig.from_dict(table)
        except (ImitateConfigError, TypeError) as e:
            raise RecipeError(f"{at}: {e}") from None
    # train, imitate
    if ("preset" in raw) == ("fork" in raw):
        raise RecipeError(f"{at}: preset: a train stage names exactly one of preset (a new run) or fork "
                          f"(continuing an earlier stage)")
    if "preset" in raw and raw["preset"] not in PRESETS:
        raise RecipeError(f"{at}: preset: must be one of {PRESETS}, got {raw['preset']!r}")
    fork = init = guide = None
    if "fork" in raw:
        fork = _ref(f"{at}: fork", raw["fork"], before)
        if not isinstance(fork, str) or kinds[fork] not in RUNS:
            raise RecipeError(f"{at}: fork: must name an earlier train or imitate stage, got {raw['fork']!r}")
        for key in ("init", "guide"):
            if key in raw:
                raise RecipeError(f"{at}: {key}: a fork keeps its source's networks and guide")
    if "init" in raw:
        init = _ref(f"{at}: init", raw["init"], before)
        if not isinstance(init, str) or kinds[init] not in RUNS:
            raise RecipeError(f"{at}: init: must name an earlier train or imitate stage, got {raw['init']!r}")
    if "guide" in raw:
        guide = _ref(f"{at}: guide", raw["guide"], before)
    overrides: dict[str, Any] = {}
    allowed = FORK_FIELDS if fork else None
    for section in OVERRIDE_SECTIONS:
        table = raw.get(section, {})
        if not isinstance(table, dict):
            raise RecipeError(f"{at}: {section}: must be a table ([stage.{section}])")
        names = fields_where(section=section)
        for key, value in table.items():
            if key not in names:
                raise RecipeError(f"{at}: {section}.{key}: not a field of section {section!r} "
                                  f"(its fields: {', '.join(sorted(names - NOT_OVERRIDABLE))})")
            if key in NOT_OVERRIDABLE:
                raise RecipeError(f"{at}: {section}.{key}: set by the stage's own keys, not an override")
            if key == "guide" and (value == "policy" or "guide" in raw):
                raise RecipeError(f"{at}: {section}.guide: a guide policy is named by the stage's guide key; "
                                  f"curriculum.guide chooses a built-in guide {tuple(g for g in GUIDES if g != 'policy')}")
            if allowed is not None and key not in allowed:
                raise RecipeError(f"{at}: {section}.{key}: a fork keeps what shapes the run's state; "
                                  f"only fields of change class 'fork' or 'runtime' may change")
            overrides[key] = tuple(value) if key == "hidden" and isinstance(value, list) else value
    if kind == "imitate":
        return Stage(name, kind, preset=raw["preset"], guide=guide, overrides=overrides, published=published,
                     imitate=imitate)
    return Stage(name, kind, preset=raw.get("preset"), fork=fork, init=init, guide=guide,
                 steps=_int(f"{at}: steps", raw.get("steps")),
                 checkpoint_steps=_int(f"{at}: checkpoint_steps", raw.get("checkpoint_steps")),
                 overrides=overrides, published=published)


def _read(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    try:
        raw = tomllib.loads(data.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise RecipeError(f"{path}: not valid TOML: {e}") from None
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise RecipeError(f"{path}: {unknown[0]}: unknown top-level key (known: {', '.join(sorted(TOP_KEYS))})")
    return raw, data


def _base(path: Path, v: Any) -> tuple[FileRef, Path]:
    """The recipe an `extends` names: a file reference, found in the run folder's inputs/ (a recipe run's
    copy) or under the recipe's root, and checked against its sha256."""
    if not isinstance(v, dict):
        raise RecipeError(f"{path}: extends: must be a file reference {{file, sha256}}, got {v!r}")
    ref = _ref(f"{path}: extends", v, [])
    # a run folder's copy: beside its recipe.toml in inputs/, or beside a base that is itself such a copy
    copies = (path.parent / INPUTS / f"{ref.sha256}.toml", path.parent / f"{ref.sha256}.toml")
    return ref, _located(ref, copies, path.resolve().parent.parent, f"{path}: extends")


def load(path: str | Path) -> Recipe:
    """Parse and validate a recipe file (RecipeError naming file, stage and key).

    A recipe may extend another (`extends = {file, sha256}`): the other's stages come first, as it has them,
    then this file's; its evaluation_seeds hold unless this file sets them."""
    path = Path(path)
    if not path.is_file():
        raise RecipeError(f"{path}: no such recipe file")
    raw, data = _read(path)
    name = raw.get("name")
    if not isinstance(name, str) or not name:
        raise RecipeError(f"{path}: name: required")
    base: Recipe | None = None
    bases: tuple[tuple[FileRef, bytes], ...] = ()
    if "extends" in raw:
        ref, src = _base(path, raw["extends"])
        base = load(src)
        if base.sha256 != ref.sha256:          # the bytes parsed are the bytes checked
            raise RecipeError(f"{path}: extends: sha256: {ref.file} changed while it was read")
        bases = ((ref, base.text), *base.bases)
    seeds = raw.get("evaluation_seeds", list(base.evaluation_seeds) if base else [0])
    if not isinstance(seeds, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise RecipeError(f"{path}: evaluation_seeds: a list of integers, got {seeds!r}")
    items = raw.get("stage", [] if base else None)
    if not isinstance(items, list) or not (items or base):
        raise RecipeError(f"{path}: stage: at least one [[stage]] is required")
    stages: list[Stage] = []
    kinds: dict[str, str] = {}
    if base is not None:
        for st in base.stages:            # re-checked against this recipe's evaluation seeds
            if st.kind == "select" and st.validation_seed in seeds:
                raise RecipeError(f"{path}: evaluation_seeds: {st.validation_seed} is the validation seed of "
                                  f"stage {st.name} of {base.path}")
            stages.append(st)
            kinds[st.name] = st.kind
    for k, item in enumerate(items):
        st = _stage(path, k, item, [s.name for s in stages], kinds, tuple(seeds))
        stages.append(st)
        kinds[st.name] = st.kind
    recipe = Recipe(path, name, str(raw.get("description", "")), tuple(seeds), tuple(stages), sha256_bytes(data),
                    bases, data)
    for st in stages:        # every train and imitate stage's configuration must be valid
        if st.kind in RUNS:
            config(recipe, st.name, 0)
    return recipe


# ------------------------------------------------------------------------------------ configuration
def config(recipe: Recipe, name: str, seed: int) -> TrainConfig:
    """The TrainConfig a train or imitate stage runs with (a fork: its source's with the stage's overrides)."""
    st = recipe.stage(name)
    at = f"{recipe.path}: stage {name}"
    try:
        if st.fork:
            base = config(recipe, st.fork, seed)
            return base.replace(checkpoint_steps=st.checkpoint_steps, **st.overrides)
        extra: dict[str, Any] = dict(guide="policy", guide_policy="guide.pt") if st.guide is not None else {}
        if st.preset == "ppo-rajs-s" and st.guide is None:
            raise RecipeError(f"{at}: guide: preset 'ppo-rajs-s' needs a guide policy")
        if st.checkpoint_steps:
            extra["checkpoint_steps"] = st.checkpoint_steps
        return preset(st.preset, seed=seed, **{**st.overrides, **extra})
    except TrainConfigError as e:
        raise RecipeError(f"{at}: {e}") from None
    except TypeError as e:
        raise RecipeError(f"{at}: {e}") from None


# Fields that may differ between a checkpoint made by a stage and the recipe's configuration of it.
_IGNORED_IN_MATCH = set(fields_where(change="runtime")) | {"guide_policy"}


def _run_steps(ck: Path) -> int:
    """The --steps a checkpoint's run folder was started with (its config.json), 0 if not recorded."""
    from .cli import CONFIG
    try:
        return int(json.loads((ck.parent / CONFIG).read_text()).get("steps", 0))
    except (OSError, ValueError, TypeError):
        return 0


def _check_made_by(recipe: Recipe, name: str, seed: int, ck: Path) -> dict:
    """Refuse a checkpoint that is not stage `name` of this recipe (another configuration or seed)."""
    meta, _ = ckpt.read_metadata(ck)
    want = config(recipe, name, seed).flat()
    have = TrainConfig.from_dict(meta["train_config"]).flat()
    if have["anneal_lr_steps"] == 0 and want["anneal_lr_steps"]:
        # a schedule to the run's own --steps is the same schedule as one to that step named explicitly
        have["anneal_lr_steps"] = _run_steps(ck)
    for key in sorted(want):
        if key not in _IGNORED_IN_MATCH and want[key] != have[key]:
            raise RecipeError(f"{ck}: not a checkpoint of stage {name} of {recipe.path} with seed {seed}: "
                              f"{key} = {have[key]!r}, the recipe's {want[key]!r}")
    return meta


# --------------------------------------------------------------------------------------------- plan
@dataclass
class Plan:
    """What a recipe run does: the stages to run, and where every stage reference resolves."""

    recipe: Recipe
    seed: int
    out: Path
    run: list[str]                       # stage names, in order
    outputs: dict[str, Path]             # stage -> its output policy (a stage run here, or an input file)
    checkpoints: dict[str, Path]         # stage -> its final checkpoint (run here, or --init)

    def folder(self, name: str) -> Path:
        return self.out / name


def _located(ref: FileRef, copies, root: Path, at: str) -> Path:
    """A file reference: the first of `copies` with its sha256, else the file under `root`, hash-checked."""
    for copy in copies:
        if copy.is_file() and ckpt.sha256(copy) == ref.sha256:
            return copy
    src = root / ref.file
    if not src.is_file():
        raise RecipeError(f"{at}: file: {ref.file} does not exist (under {root})")
    got = ckpt.sha256(src)
    if got != ref.sha256:
        raise RecipeError(f"{at}: sha256: {ref.file} has sha256 {got}, the recipe says {ref.sha256}")
    return src


def _input(out: Path, recipe: Recipe, ref: FileRef, at: str) -> Path:
    """A file reference, hash-checked, as its copy in OUT/inputs/ (made if missing)."""
    return _located(ref, (out / INPUTS / f"{ref.sha256}{Path(ref.file).suffix}",), recipe.root, at)


def plan(recipe: Recipe, seed: int, out: Path, from_stage: str | None, until: str | None,
         init: Path | None) -> Plan:
    """Resolve every reference of the stages to run; RecipeError before any work if one cannot be."""
    names = [s.name for s in recipe.stages]
    for flag, v in (("--from", from_stage), ("--until", until)):
        if v is not None and v not in names:
            raise RecipeError(f"{flag}: {recipe.path} has no stage {v!r} (stages: {', '.join(names)})")
    a = recipe.index(from_stage) if from_stage else 0
    b = recipe.index(until) + 1 if until else len(names)
    if a >= b:
        raise RecipeError(f"--until: stage {until!r} comes before --from {from_stage!r}")
    run = names[a:b]
    outputs: dict[str, Path] = {}
    checkpoints: dict[str, Path] = {}
    used_init = False
    for name in run:
        outputs[name] = out / name / "policy.pt"
        st = recipe.stage(name)
        if st.kind in RUNS:
            checkpoints[name] = out / name / ckpt_name()
    # a train stage that has its own checkpoint already (a resumed recipe) continues from it: the files it
    # started from (its guide, its fork's or warm start's checkpoint) are no longer needed (an imitate
    # stage: once it has finished a round; it keeps its guide in its folder)
    begun = {n for n, ck in checkpoints.items() if ck.is_file() or (ck.parent / IMITATE_STATE).is_file()}
    pending_refs: list[tuple[str, str, str | FileRef]] = []
    for name in run:
        st = recipe.stage(name)
        if name in begun:
            used_init = used_init or (init is not None and name == from_stage)
            continue
        for key in ("guide", "fork", "init", "source"):
            v = getattr(st, key)
            if v is not None:
                pending_refs.append((name, "from" if key == "source" else key, v))
    for name, key, v in pending_refs:
        at = f"{recipe.path}: stage {name}: {key}"
        if isinstance(v, FileRef):
            outputs[f"{name}.{key}"] = _input(out, recipe, v, at)
            continue
        if v in run:
            continue
        # a reference to a stage that this run skips (--from)
        if key in ("fork", "init"):
            if init is None:
                raise RecipeError(f"{at}: stage {v!r} is not run here (--from {from_stage}); give its "
                                  f"checkpoint with --init RUN")
            if name != from_stage:
                raise RecipeError(f"{at}: stage {v!r} is not run here, and --init stands only for the "
                                  f"source of the --from stage {from_stage!r}")
            ck = init / ckpt_name() if init.is_dir() else init
            if not ck.is_file():
                raise RecipeError(f"--init: {ck} does not exist")
            try:
                _check_made_by(recipe, v, seed, ck)
            except ckpt.CheckpointError as e:
                raise RecipeError(f"--init: {e}") from None
            checkpoints[v] = ck
            used_init = True
        elif key == "guide":
            pub = recipe.stage(v).published
            if pub is None:
                raise RecipeError(f"{at}: stage {v!r} is not run here (--from {from_stage}) and has no "
                                  f"published file to stand for its output")
            outputs[v] = _input(out, recipe, pub, f"{recipe.path}: stage {v}: published")
        else:
            raise RecipeError(f"{at}: stage {v!r} is not run here (--from {from_stage}); a {recipe.stage(name).kind} "
                              f"stage needs its checkpoint policies")
    if init is not None and not used_init:
        raise RecipeError(f"--init: only for a --from stage that forks or warm-starts from a stage it skips")
    # a skipped fork source's own guide (the fork inherits it): its reference must resolve as well
    for name in run:
        st = recipe.stage(name)
        if st.fork and st.fork not in run and name not in begun:
            g, owner = _guide_of(recipe, st.fork), _chain_root(recipe, st.fork)
            if isinstance(g, FileRef):
                outputs[f"{owner}.guide"] = _input(out, recipe, g, f"{recipe.path}: stage {owner}: guide")
            elif g is not None and g not in outputs:
                pub = recipe.stage(g).published
                if pub is None:
                    raise RecipeError(f"{recipe.path}: stage {st.fork}: guide: stage {g!r} is not run here "
                                      f"and has no published file")
                outputs[g] = _input(out, recipe, pub, f"{recipe.path}: stage {g}: published")
    return Plan(recipe, seed, out, run, outputs, checkpoints)


def ckpt_name() -> str:
    from .cli import CHECKPOINT
    return CHECKPOINT


def _guide_of(recipe: Recipe, name: str) -> str | FileRef | None:
    """The guide of a train stage (a fork's: its source's)."""
    st = recipe.stage(name)
    return _guide_of(recipe, st.fork) if st.fork else st.guide


def _chain_root(recipe: Recipe, name: str) -> str:
    """The stage a chain of forks started from (the one that names the preset, guide and init)."""
    while recipe.stage(name).fork:
        name = recipe.stage(name).fork
    return name


def _guide_file(p: Plan, name: str) -> Path | None:
    g = _guide_of(p.recipe, name)
    if g is None:
        return None
    return p.outputs[f"{_chain_root(p.recipe, name)}.guide"] if isinstance(g, FileRef) else p.outputs[g]


# ---------------------------------------------------------------------------------------------- run
def _provenance(p: Plan, name: str) -> dict:
    return {"recipe": p.recipe.name, "recipe_sha256": p.recipe.sha256, "stage": name, "seed": p.seed}


def _train_done(folder: Path, steps: int) -> bool:
    ck = folder / ckpt_name()
    if not ck.is_file():
        return False
    meta, _ = ckpt.read_metadata(ck)
    return int(meta["global_step"]) >= steps


def _run_train(p: Plan, name: str, progress: bool, device: str) -> int:
    from . import cli
    from .ppo import Trainer
    st = p.recipe.stage(name)
    folder = p.folder(name)
    cfg = config(p.recipe, name, p.seed)
    extra: dict = {"recipe": {"file": os.path.relpath(p.out / RECIPE, folder), "sha256": p.recipe.sha256,
                              "stage": name, "seed": p.seed}}
    if (folder / cli.CHECKPOINT).is_file():                     # resume the stage
        trainer = ckpt.load(folder / cli.CHECKPOINT, device=device)
        cli._truncate_metrics(folder / cli.METRICS, trainer.iteration)
        saved = json.loads((folder / cli.CONFIG).read_text()) if (folder / cli.CONFIG).is_file() else {}
        extra.update({k: saved[k] for k in ("forked_from", "initialized_from") if k in saved})
    else:
        if folder.exists():            # killed before its first checkpoint: start the stage again
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        guide = _guide_file(p, name)
        prov = _provenance(p, name)
        if guide is not None:
            prov["guide_sha256"] = cli._copy_guide(guide, folder)
        if st.fork:
            src = p.checkpoints[st.fork]
            runtime = {k: v for k, v in cfg.flat().items() if k in FORK_FIELDS}
            trainer = ckpt.load(src, device=device, runtime=runtime,
                                guide=(folder / cli.GUIDE).resolve() if guide is not None else None)
            ckpt.begin_from_source(trainer)
            if guide is not None:
                trainer.cfg = trainer.cfg.replace(guide_policy=cli.GUIDE)
            prov["init_sha256"] = ckpt.sha256(src)
            extra["forked_from"] = {"stage": st.fork, "iteration": trainer.iteration,
                                    "global_step": trainer.global_step, "checkpoint_sha256": prov["init_sha256"]}
        else:
            trainer = Trainer(cfg, device=device, base_dir=folder)
            if st.init:
                src = p.checkpoints[st.init]
                info = ckpt.warm_start(trainer, src)
                prov["init_sha256"] = info["checkpoint_sha256"]
                extra["initialized_from"] = {"stage": st.init, "iteration": info["iteration"],
                                             "global_step": info["global_step"],
                                             "checkpoint_sha256": info["checkpoint_sha256"]}
        if trainer.cfg != cfg:
            diff = [k for k, v in cfg.flat().items() if trainer.cfg.flat()[k] != v]
            raise RecipeError(f"stage {name}: the trainer's configuration differs from the recipe's in {diff}")
        trainer.provenance = prov
        (folder / cli.METRICS).write_text(",".join(cli.METRIC_KEYS) + "\n")
    cli.write_config(folder, trainer, st.steps, ["rajs-train", "--resume", ".."], extra)
    return cli.train_loop(trainer, folder, st.steps, progress=progress)


def _run_imitate(p: Plan, name: str, device: str) -> int:
    from . import cli
    from . import imitate
    from .ppo import Trainer
    st = p.recipe.stage(name)
    folder = p.folder(name)
    cfg = config(p.recipe, name, p.seed)
    if folder.exists() and not (folder / IMITATE_STATE).is_file():   # killed before its first round ended
        shutil.rmtree(folder)
    prov = _provenance(p, name)
    if not folder.exists():
        folder.mkdir(parents=True)
        guide = _guide_file(p, name)
        if guide is not None:
            prov["guide_sha256"] = cli._copy_guide(guide, folder)
    elif (folder / cli.GUIDE).is_file():
        prov["guide_sha256"] = ckpt.sha256(folder / cli.GUIDE)
    trainer = Trainer(cfg, device=device, base_dir=folder)
    trainer.provenance = {**prov, "imitate": dataclasses.asdict(st.imitate)}
    try:
        imitate.check_trainer(trainer)
    except ValueError as e:
        raise RecipeError(f"{p.recipe.path}: stage {name}: {e}") from None
    extra = {"recipe": {"file": os.path.relpath(p.out / RECIPE, folder), "sha256": p.recipe.sha256,
                        "stage": name, "seed": p.seed}, "imitate": dataclasses.asdict(st.imitate)}
    cli.write_config(folder, trainer, 0, ["rajs-train", "--resume", ".."], extra)
    return imitate.run(trainer, st.imitate, folder, p.seed, name)


def _with_provenance(policy: pf.Policy, provenance: dict) -> pf.Policy:
    return dataclasses.replace(policy, spec=dataclasses.replace(policy.spec, provenance=provenance))


def _run_average(p: Plan, name: str) -> None:
    from .average import average, checkpoint_policies
    from .cli import _write_text
    st = p.recipe.stage(name)
    files = checkpoint_policies(p.folder(st.source))[-st.last:]
    if len(files) < st.last:
        raise RecipeError(f"stage {name}: last: stage {st.source} kept {len(files)} checkpoint policies, "
                          f"fewer than {st.last}")
    mean = average([pf.load(f) for f in files], name=f"swa{len(files)}:{p.recipe.name}"[:64])
    prov = {**_provenance(p, name), "from": st.source, "sources": [f.name for f in files],
            "sources_sha256": [ckpt.sha256(f) for f in files]}
    folder = p.folder(name)
    folder.mkdir(parents=True, exist_ok=True)
    _write_text(folder / "average.json", json.dumps(prov, indent=2) + "\n")
    pf.save(_with_provenance(mean, prov), folder / "policy.pt")     # last: marks the stage done


def _run_select(p: Plan, name: str) -> None:
    from sim.config import PlantConfig
    from sim.evaluate import run_episodes
    from .average import checkpoint_policies
    from .cli import _write_text
    from .controller import policy_factory
    st = p.recipe.stage(name)
    files = checkpoint_policies(p.folder(st.source))[-st.last:]
    plants = [PlantConfig().replace(**t) for t in st.plants]
    rows = []
    for f in files:
        factory = policy_factory(str(f))[0]
        per_plant = [float(run_episodes(plant, factory, st.episodes, st.validation_seed)["success"].mean())
                     for plant in plants]
        rows.append({"policy": f.name, "sha256": ckpt.sha256(f), "success_rate": sum(per_plant) / len(per_plant)})
        if len(plants) > 1:
            rows[-1]["success_rate_per_plant"] = per_plant
        on = "" if len(plants) == 1 else f" (the mean over {len(plants)} plants: " + \
            " / ".join(f"{x:.4f}" for x in per_plant) + ")"
        print(f"rajs-train: stage {name}: {f.name}: success {rows[-1]['success_rate']:.4f} on "
              f"{st.episodes} episodes of seed {st.validation_seed}{on}", flush=True)
    best = max(range(len(rows)), key=lambda i: (rows[i]["success_rate"], i))      # ties: the later one
    prov = {**_provenance(p, name), "from": st.source, "chosen": rows[best]["policy"],
            "validation_seed": st.validation_seed, "episodes": st.episodes, "plants": list(st.plants),
            "candidates": rows}
    folder = p.folder(name)
    folder.mkdir(parents=True, exist_ok=True)
    _write_text(folder / "selection.json", json.dumps(prov, indent=2) + "\n")
    chosen = pf.load(files[best])
    pf.save(_with_provenance(chosen, {**chosen.spec.provenance, **_provenance(p, name),
                                      "selected_from": rows[best]["policy"]}), folder / "policy.pt")


def execute(p: Plan, progress: bool = True, device: str = "cpu") -> int:
    """Run the plan's stages in order, skipping the ones already done (a resumed recipe)."""
    for name in p.run:
        st = p.recipe.stage(name)
        folder = p.folder(name)
        if st.kind == "train":
            if _train_done(folder, st.steps):
                continue
            print(f"rajs-train: recipe {p.recipe.name}: stage {name} (train, to {st.steps:,} plant steps)",
                  flush=True)
            rc = _run_train(p, name, progress, device)
            if rc != 0:
                return rc
        elif st.kind == "imitate":
            if (folder / "policy.pt").is_file() and (folder / ckpt_name()).is_file():
                continue
            print(f"rajs-train: recipe {p.recipe.name}: stage {name} (imitate, {st.imitate.rounds} DAgger rounds "
                  f"of {st.imitate.starts_per_round} starts)", flush=True)
            rc = _run_imitate(p, name, device)
            if rc != 0:
                return rc
        elif not (folder / "policy.pt").is_file():
            print(f"rajs-train: recipe {p.recipe.name}: stage {name} ({st.kind} of {st.source}'s last {st.last})",
                  flush=True)
            (_run_select if st.kind == "select" else _run_average)(p, name)
    print(f"rajs-train: recipe {p.recipe.name} seed {p.seed}: done; output {p.outputs[p.run[-1]]}")
    return 0


# ----------------------------------------------------------------------------------------------- CLI
def _save_inputs(p: Plan) -> dict:
    """Copy every input file into OUT/inputs/ (by sha256) and point the plan at the copies."""
    from .cli import _write_bytes
    (p.out / INPUTS).mkdir(parents=True, exist_ok=True)
    record = {}
    for key, path in list(p.outputs.items()) + [(f"{k}.checkpoint", v) for k, v in p.checkpoints.items()]:
        if path.is_relative_to(p.out):
            continue
        h = ckpt.sha256(path)
        dst = p.out / INPUTS / f"{h}{path.suffix}"
        if not dst.is_file():
            _write_bytes(dst, path.read_bytes())
        record[key] = dst.name
        if key.endswith(".checkpoint"):
            p.checkpoints[key[:-len(".checkpoint")]] = dst
        else:
            p.outputs[key] = dst
    return record


def main_from_args(args, argv) -> int:
    from .cli import UsageError, _check_out_dir, _write_text
    from .cli import portable_command as cli_portable
    try:
        for flag, v in (("--preset", args.preset), ("--fork", args.fork), ("--guide", args.guide),
                        ("--steps", args.steps), ("--set", args.set)):
            if v:
                raise UsageError(f"{flag}: a recipe's stages set it; edit the recipe instead")
        if args.resume:
            if args.recipe or args.out or args.from_stage or args.init:
                raise UsageError("--resume: continues the recipe as started; only --until may change")
            out = Path(args.resume)
            state = json.loads((out / STATE).read_text())
            recipe = load(out / RECIPE)
            if recipe.sha256 != state["recipe_sha256"]:
                raise RecipeError(f"{out / RECIPE}: changed since the recipe run started (sha256 differs)")
            seed, from_stage = int(state["seed"]), state.get("from")
            until = args.until or state.get("until")
            init = out / INPUTS / state["init"] if state.get("init") else None
        else:
            if not args.recipe:
                raise UsageError("--until and --from: need --recipe FILE (or --resume DIR)")
            if not args.out:
                raise UsageError("--out: required with --recipe (the recipe folder to create)")
            out = Path(args.out)
            _check_out_dir(out)
            if args.init and not args.from_stage:
                raise UsageError("--init: with --recipe only beside --from STAGE")
            recipe = load(args.recipe)
            seed, from_stage, until = args.seed, args.from_stage, args.until
            init = Path(args.init) if args.init else None
            if not 0 <= seed < 2**31:
                raise UsageError(f"--seed: must lie in [0, 2^31), got {seed}")
        p = plan(recipe, seed, out, from_stage, until, init)
    except (UsageError, RecipeError, ckpt.CheckpointError, pf.PolicyFileError, OSError, KeyError,
            json.JSONDecodeError) as e:
        print(f"rajs-train: error: {e}", file=sys.stderr)
        return 2
    if not args.resume:
        out.mkdir(parents=True, exist_ok=True)
        _write_text(out / RECIPE, Path(args.recipe).read_text())
        from .cli import _write_bytes
        for ref, text in recipe.bases:        # what `extends` names, where a resumed run finds it
            (out / INPUTS).mkdir(exist_ok=True)
            _write_bytes(out / INPUTS / f"{ref.sha256}.toml", text)
        record = _save_inputs(p)
        init_name = next((v for k, v in record.items() if k.endswith(".checkpoint")), None)
        _write_text(out / STATE, json.dumps({"recipe": recipe.name, "recipe_sha256": recipe.sha256, "seed": seed,
                                             "from": from_stage, "until": until, "init": init_name,
                                             "inputs": record,
                                             "command": ["rajs-train", *cli_portable(list(argv or sys.argv[1:]), out)]},
                                            indent=2) + "\n")
    else:
        _save_inputs(p)
    try:
        return execute(p, progress=not args.no_progress, device=args.device)
    except (RecipeError, ckpt.CheckpointError, pf.PolicyFileError) as e:
        print(f"rajs-train: error: {e}", file=sys.stderr)
        return 2
