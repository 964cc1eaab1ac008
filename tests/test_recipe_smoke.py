"""A smoke run of the from-scratch guide-copy recipes themselves (recipes/ppo-rajs-braking-copy*.toml: the copy,
its randomized-plant twin, the copy + PPO at 30 M and 60 M steps (the shipped policy's), on the randomized
plant, with gimbal gain and latency drawn, with more far starts, and continued with the F2 loss) with every size shrunk (plant steps, DAgger rounds and starts, episodes, environments,
network width) and everything else as committed (stages, features, normalizer, guide, curriculum, training
plant, PPO and reward settings), run end to end; the policy exports to C and the C flies as its golden. So the
recipe a user runs cannot break without the suite seeing it."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

import pytest

from evaluation.cli import main as eval_main
from export.cli import main as export_main
from train import policy as pf
from train.cli import main as train_main

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ("ppo-rajs-braking-copy.toml", "ppo-rajs-braking-copy-robust.toml", "ppo-rajs-braking-copy-ppo.toml",
           "ppo-rajs-braking-copy-ppo-60m.toml", "ppo-rajs-braking-copy-ppo-robust.toml",
           "ppo-rajs-braking-copy-ppo-60m-margins.toml", "ppo-rajs-braking-copy-ppo-60m-far.toml",
           "ppo-rajs-braking-copy-ppo-60m-smooth.toml", "ppo-rajs-braking-copy-ppo-60m-gain07.toml",
           "ppo-rajs-braking-copy-ppo-60m-fuel.toml", "ppo-rajs-braking-copy-ppo-60m-more.toml",
           "ppo-rajs-braking-copy-ppo-60m-gains.toml", "ppo-rajs-braking-copy-ppo-60m-gain07-long.toml",
           "ppo-rajs-braking-copy-ppo-60m-gain-spread.toml", "ppo-rajs-braking-copy-ppo-60m-disp.toml",
           "ppo-rajs-braking-copy-ppo-60m-shear.toml", "ppo-rajs-braking-copy-ppo-60m-bonus.toml",
           "ppo-rajs-braking-copy-ppo-60m-gate2.toml", "ppo-rajs-braking-copy-ppo-60m-bias.toml",
           "ppo-rajs-braking-copy-ppo-60m-margin.toml", "ppo-rajs-braking-copy-ppo-60m-std.toml",
           "ppo-rajs-braking-copy-ppo-60m-std-up.toml", "ppo-rajs-braking-copy-ppo-60m-std-wide.toml",
           "ppo-rajs-braking-copy-ppo-60m-std-up-gains.toml", "ppo-rajs-braking-copy-ppo-60m-std-up-gains-long.toml",
           "ppo-rajs-braking-copy-ppo-60m-std-up-gains-longer.toml",
           "ppo-rajs-braking-copy-ppo-60m-std-up-gains-anneal.toml")

# (section, key) -> the value a smoke run uses; a key the recipe leaves out keeps the preset's value unless
# the section is listed in ADD (sizes that must shrink even where the recipe does not set them).
SHRINK = {
    (None, "steps"): 600, (None, "checkpoint_steps"): 300, (None, "episodes"): 4, (None, "last"): 2,
    ("ppo", "critic_warmup_steps"): 128, ("imitate", "rounds"): 2, ("imitate", "starts_per_round"): 4,
    ("imitate", "first_epochs"): 2, ("imitate", "epochs"): 1, ("imitate", "minibatch_size"): 256,
    ("imitate", "late_from_round"): 1,
}
ADD = {
    "ppo": {"num_envs": 16, "rollout_steps": 8, "minibatch_size": 32, "update_epochs": 1},
    "network": {"hidden": [16, 16]},
    "curriculum": {"fleet_envs": 8},
    "runtime": {"torch_threads": 1},
}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):                     # an inline table (a select stage's plants)
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {v!r}")


def flat(recipe: Path) -> dict:
    """The recipe's TOML as a table, with the stages of a recipe it extends written out in front of its own."""
    raw = tomllib.loads(recipe.read_text())
    ext = raw.pop("extends", None)
    if ext is not None:
        base = flat(recipe.resolve().parent.parent / ext["file"])
        raw["stage"] = base["stage"] + raw.get("stage", [])
        raw.setdefault("evaluation_seeds", base.get("evaluation_seeds", [0]))
    return raw


def _shrunk_stages(stages: list[dict], steps: dict[str, int]) -> list[str]:
    """The stages' TOML lines with every size shrunk; `steps` collects each train stage's shrunk plant steps."""
    lines: list[str] = []
    for stage in stages:
        lines += ["", "[[stage]]"]
        tables = {k: dict(v) for k, v in stage.items() if isinstance(v, dict)}
        for k, v in stage.items():
            if not isinstance(v, dict):
                # a fork continues its source's run (its steps count from the run's start): a smoke stage more
                small = (steps[stage["fork"]] + SHRINK[(None, k)] if k == "steps" and "fork" in stage
                         else SHRINK.get((None, k), v))
                if k == "steps":
                    steps[stage["name"]] = small
                lines.append(f"{k} = {_toml_value(small)}")
        if stage["kind"] in ("train", "imitate") and "fork" not in stage:    # a fork keeps its source's sizes
            for section, values in ADD.items():
                if section == "ppo" and stage["kind"] == "imitate" and "ppo" not in tables:
                    tables["ppo"] = {"num_envs": 16}
                    continue
                tables.setdefault(section, {}).update(values)
        for section, values in tables.items():
            lines += _table(f"stage.{section}", section, values)
    return lines


def shrunk(recipe: Path, base: tuple[str, str] | None = None) -> str:
    """The recipe's TOML with every size shrunk to a smoke run's (SHRINK, ADD); all else unchanged. A recipe
    that extends another: its own stages, extending `base` (file, sha256: the shrunk base), if given; else
    the base's stages written out in front of its own."""
    raw = tomllib.loads(recipe.read_text())
    steps: dict[str, int] = {}                  # each train stage's shrunk total plant steps
    if base is not None and "extends" in raw:
        _shrunk_stages(flat(recipe.resolve().parent.parent / raw["extends"]["file"])["stage"], steps)
        raw["extends"] = {"file": base[0], "sha256": base[1]}
        stages = raw.pop("stage", [])
    else:
        raw = flat(recipe)
        stages = raw.pop("stage")
    lines = [f"{k} = {_toml_value(v)}" for k, v in raw.items()]
    return "\n".join(lines + _shrunk_stages(stages, steps)) + "\n"


def _table(name: str, section: str, values: dict) -> list[str]:
    """A TOML table's lines, its scalar keys first (shrunk where SHRINK names them), then its sub-tables."""
    out = [f"[{name}]"] + [f"{k} = {_toml_value(SHRINK.get((section, k), v))}"
                           for k, v in values.items() if not isinstance(v, dict)]
    for k, v in values.items():
        if isinstance(v, dict):
            out += _table(f"{name}.{k}", section, v)
    return out


@pytest.fixture(scope="module")
def base_runs(tmp_path_factory):
    """Smoke runs of the recipes others extend, each made once: name -> (shrunk file, its sha256, run folder)."""
    made: dict[str, tuple[Path, str, Path]] = {}

    def run(name: str) -> tuple[Path, str, Path]:
        if name not in made:
            where = tmp_path_factory.mktemp("base")
            (where / "recipes").mkdir()
            small = where / "recipes" / name
            small.write_text(shrunk(ROOT / "recipes" / name))
            assert train_main(["--recipe", str(small), "--seed", "0", "--out", str(where / "run"),
                               "--no-progress"]) == 0
            made[name] = (small, hashlib.sha256(small.read_bytes()).hexdigest(), where / "run")
        return made[name]
    return run


@pytest.mark.parametrize("name", RECIPES)
def test_the_recipe_itself_runs_end_to_end_at_smoke_size_and_its_policy_flies_in_c(name, tmp_path, base_runs) -> None:
    committed = flat(ROOT / "recipes" / name)
    (tmp_path / "recipes").mkdir()
    small = tmp_path / "recipes" / name
    own = tomllib.loads((ROOT / "recipes" / name).read_text())
    resume: list[str] = []
    if "extends" in own:
        # the base's stages are smoke-run once for every recipe that extends it; this one runs its own
        # stages from there (--from its first stage, --init the base stage that one continues)
        bfile, bsha, brun = base_runs(Path(own["extends"]["file"]).name)
        (tmp_path / "recipes" / bfile.name).write_bytes(bfile.read_bytes())
        small.write_text(shrunk(ROOT / "recipes" / name, (f"recipes/{bfile.name}", bsha)))
        first = own["stage"][0]
        src = first.get("fork") or first.get("init")
        resume = ["--from", first["name"], "--init", str(brun / src)]
    else:
        small.write_text(shrunk(ROOT / "recipes" / name))
    # the shrunk recipe is the committed one but for sizes: the same stages, kinds, features and guide
    again = flat(small)
    assert [(s["name"], s["kind"]) for s in again["stage"]] == [(s["name"], s["kind"]) for s in committed["stage"]]
    for a, b in zip(again["stage"], committed["stage"]):
        for section in ("network", "curriculum", "reward"):
            for k, v in b.get(section, {}).items():
                assert a[section][k] == SHRINK.get((section, k), v), (a["name"], section, k)
    out = tmp_path / "run"
    assert train_main(["--recipe", str(small), "--seed", "0", "--out", str(out), "--no-progress", *resume]) == 0
    for stage in own["stage"]:
        assert (out / stage["name"] / "policy.pt").is_file(), stage["name"]
    final = pf.load(out / committed["stage"][-1]["name"] / "policy.pt")
    features = committed["stage"][-1].get("network", {}).get("features") or next(
        s["network"]["features"] for s in reversed(committed["stage"]) if "network" in s)
    assert list(final.spec.features) == list(features)
    if "guide_state" in features:       # the guide_state input models the recipe's guide variant
        from sim.guide import variant_gains
        guide = next(s["curriculum"]["guide"] for s in reversed(committed["stage"])
                     if "guide" in s.get("curriculum", {}))
        assert final.spec.guide_state_guide() == variant_gains(guide)
    assert final.spec.provenance["recipe_sha256"] and final.spec.provenance["stage"] == committed["stage"][-1]["name"]

    # the recipe's policy exports to C, and the C flies the golden's flights (statistics equal field for field)
    cdir = tmp_path / "c"
    assert export_main(["c", "--policy", str(out / committed["stage"][-1]["name"] / "policy.pt"), "-o", str(cdir)]) == 0
    stats = {}
    for kind in ("c", "golden"):
        js = tmp_path / f"{kind}.json"
        target = f"c:{cdir}" if kind == "c" else f"golden:{out / committed['stage'][-1]['name'] / 'policy.pt'}"
        assert eval_main(["--policy", target, "--episodes", "4", "--seed", "3", "--no-progress", "--json", str(js)]) == 0
        stats[kind] = {k: v for k, v in json.loads(js.read_text()).items() if k not in ("policy", "c_return_codes")}
    assert stats["c"] == stats["golden"]
