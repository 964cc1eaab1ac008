"""Recipes (train/recipe.py): the smoke recipe end to end from a folder outside the checkout, resume after a
kill mid-stage (the same metrics and policy bytes as the uninterrupted run), --from/--init and --until,
bad recipes refused before any work naming file, stage and key, guides checked by sha256, checkpoint
policies at the same plant steps whatever the machine's speed, and the shipped recipe's own checks."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from train import checkpoint as ckpt
from train import policy as pf
from train import recipe as R
from train.cli import main as train_main
from train.ppo import Trainer

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "recipes" / "smoke.toml"
SHIPPED = ROOT / "recipes" / "ppo-rajs-s.toml"
STAGES = ("rajs", "rajs-fork", "pick", "cascade", "mean", "copy", "copy-rl")
TIME_COLUMNS = ("time/rollout_s", "time/update_s", "time/wall_s", "charts/SPS")


def _rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIME_COLUMNS} for r in csv.DictReader(f)]


def _outputs(out: Path) -> dict[str, bytes]:
    """Every policy file a recipe folder holds, by path relative to it."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*.pt"))
            if "inputs" not in p.parts and p.name not in ("checkpoint.pt", "imitate-state.pt")}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    """The smoke recipe run once, uninterrupted, from a folder outside the checkout."""
    here = tmp_path_factory.mktemp("elsewhere")
    cwd = os.getcwd()
    os.chdir(here)
    try:
        assert train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", "run", "--no-progress"]) == 0
    finally:
        os.chdir(cwd)
    return here / "run"


def test_the_smoke_recipe_runs_every_stage_kind_with_provenance(smoke_run: Path) -> None:
    for stage in STAGES:
        assert (smoke_run / stage / "policy.pt").is_file(), stage
    recipe_sha = hashlib.sha256(SMOKE.read_bytes()).hexdigest()
    mean = pf.load(smoke_run / "mean" / "policy.pt")
    assert mean.spec.provenance["recipe_sha256"] == recipe_sha and mean.spec.provenance["stage"] == "mean"
    assert mean.spec.provenance["sources"] == [p.name for p in sorted((smoke_run / "cascade" / "policies").glob("*.pt"))][-2:]
    cascade = pf.load(smoke_run / "cascade" / "policy.pt").spec.provenance
    # the guide is the select stage's output, the init the fork stage's final checkpoint: by sha256
    assert cascade["guide_sha256"] == hashlib.sha256((smoke_run / "pick" / "policy.pt").read_bytes()).hexdigest()
    assert cascade["init_sha256"] == hashlib.sha256((smoke_run / "rajs-fork" / "checkpoint.pt").read_bytes()).hexdigest()
    assert cascade["seed"] == 0 and cascade["plant_steps"] == ckpt.load(smoke_run / "cascade" / "checkpoint.pt").global_step
    chosen = json.loads((smoke_run / "pick" / "selection.json").read_text())["chosen"]
    assert pf.load(smoke_run / "pick" / "policy.pt").spec.provenance["selected_from"] == chosen
    # the fork continues its source's global step; no absolute path anywhere in a run folder's records
    fork = json.loads((smoke_run / "rajs-fork" / "config.json").read_text())
    assert fork["forked_from"]["stage"] == "rajs"
    assert fork["forked_from"]["global_step"] == ckpt.load(smoke_run / "rajs" / "checkpoint.pt").global_step
    for cfg in smoke_run.glob("*/config.json"):
        text = cfg.read_text()
        assert str(smoke_run) not in text and str(ROOT) not in text, cfg
    # the imitate stage: a policy per DAgger round, its schedule recorded, a checkpoint the next stage warm-starts
    # from (its global step: the plant steps the copy flew)
    copy = pf.load(smoke_run / "copy" / "policy.pt").spec.provenance
    rounds = list(csv.DictReader(open(smoke_run / "copy" / "metrics.csv")))
    assert [r["round"] for r in rounds] == ["0", "1", "2"] and [r["learning_rate"] for r in rounds] == ["0.001", "0.001", "0.0002"]
    assert [float(r["guide_share"]) for r in rounds] == [1.0, 0.5, 0.25]
    assert copy["stage"] == "copy" and copy["imitate"]["rounds"] == 3 and copy["plant_steps"] == int(rounds[-1]["plant_steps"])
    assert [p.name for p in sorted((smoke_run / "copy" / "policies").glob("*.pt"))] == [
        f"policy-{int(r['plant_steps']):012d}.pt" for r in rounds]
    rl = json.loads((smoke_run / "copy-rl" / "config.json").read_text())["initialized_from"]
    assert rl["stage"] == "copy" and rl["global_step"] == copy["plant_steps"]
    assert rl["checkpoint_sha256"] == hashlib.sha256((smoke_run / "copy" / "checkpoint.pt").read_bytes()).hexdigest()
    # each stage is a run folder rajs-train --resume accepts (the recipe's guide is inside the folder)
    assert json.loads((smoke_run / "cascade" / "config.json").read_text())["train_config"]["curriculum"]["guide_policy"] == "guide.pt"


def _run_interrupted(tmp_path: Path, monkeypatch, stage_iterations: int, how: str) -> Path:
    """Run the smoke recipe, dying at the given iteration of the fork stage (counting from its start)."""
    out = tmp_path / "b"
    real = Trainer.iterate
    calls = {"n": 0}

    def iterate(self):
        if self.cfg.ppo.rollout_steps == 12:           # the fork stage
            calls["n"] += 1
            if calls["n"] == stage_iterations:
                if how == "sigterm":
                    os.kill(os.getpid(), signal.SIGTERM)
                else:
                    raise RuntimeError("killed")    # like kill -9: no final checkpoint is written
        return real(self)

    monkeypatch.setattr(Trainer, "iterate", iterate)
    if how == "sigterm":
        assert train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", str(out), "--no-progress"]) == 128 + signal.SIGTERM
    else:
        with pytest.raises(RuntimeError, match="killed"):
            train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", str(out), "--no-progress"])
    monkeypatch.setattr(Trainer, "iterate", real)
    assert not (out / "mean").exists()
    return out


@pytest.mark.parametrize("how", ["kill", "sigterm"])
def test_resume_after_a_kill_mid_stage_gives_the_uninterrupted_results(smoke_run, tmp_path, monkeypatch, how) -> None:
    out = _run_interrupted(tmp_path, monkeypatch, 3, how)
    assert train_main(["--resume", str(out), "--no-progress"]) == 0
    for stage in ("rajs", "rajs-fork", "cascade"):
        assert _rows(out / stage) == _rows(smoke_run / stage), stage
    assert _outputs(out) == _outputs(smoke_run)


@pytest.mark.parametrize("how", ["kill", "sigterm"])
def test_an_imitate_stage_killed_mid_round_resumes_at_that_round_and_gives_the_same_copy(smoke_run, tmp_path, monkeypatch, how) -> None:
    import train.imitate as imitate
    out = tmp_path / "c"
    real = imitate.collect
    calls = {"n": 0}

    def collect(tr, n, first_id, share, rng, stop=lambda: False):
        calls["n"] += 1
        if calls["n"] == 2:                  # round 1, after round 0 was kept
            if how == "sigterm":
                os.kill(os.getpid(), signal.SIGTERM)
            else:
                raise RuntimeError("killed")
        return real(tr, n, first_id, share, rng, stop)

    monkeypatch.setattr(imitate, "collect", collect)
    args = ["--recipe", str(SMOKE), "--seed", "0", "--out", str(out), "--no-progress"]
    if how == "sigterm":
        assert train_main(args) == 128 + signal.SIGTERM
    else:
        with pytest.raises(RuntimeError, match="killed"):
            train_main(args)
    monkeypatch.setattr(imitate, "collect", real)
    assert not (out / "copy" / "policy.pt").exists()
    assert len(list((out / "copy" / "policies").glob("*.pt"))) == 1      # round 0 kept
    assert train_main(["--resume", str(out), "--no-progress"]) == 0
    assert _outputs(out) == _outputs(smoke_run)
    keep = ("round", "guide_share", "plant_steps", "samples", "losses/imitation", "learning_rate")
    rows = lambda f: [{k: r[k] for k in keep} for r in csv.DictReader(open(f))]
    assert rows(out / "copy" / "metrics.csv") == rows(smoke_run / "copy" / "metrics.csv")


def test_checkpoint_policies_land_at_the_same_plant_steps_on_a_slow_machine(smoke_run, tmp_path, monkeypatch) -> None:
    # a machine so slow that every iteration takes an hour: safety checkpoints after each one, but the
    # checkpoint policies (what select and average see) are the same files
    import train.cli as cli
    clock = {"t": 0.0}

    def slow() -> float:
        clock["t"] += 3600.0
        return clock["t"]

    monkeypatch.setattr(cli.time, "perf_counter", slow)
    out = tmp_path / "slow"
    assert train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", str(out), "--no-progress"]) == 0
    assert _outputs(out) == _outputs(smoke_run)


def test_from_with_init_and_until_run_part_of_the_recipe(smoke_run, tmp_path, capsys) -> None:
    out = tmp_path / "part"
    assert train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", str(out), "--no-progress",
                       "--from", "rajs-fork", "--init", str(smoke_run / "rajs"), "--until", "pick"]) == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["inputs", "pick", "rajs-fork"]
    assert _rows(out / "rajs-fork") == _rows(smoke_run / "rajs-fork")
    for stage in ("rajs-fork", "pick"):
        assert (out / stage / "policy.pt").read_bytes() == (smoke_run / stage / "policy.pt").read_bytes()
    # the init checkpoint was copied into the recipe folder; --resume (and a later --until) go on from there
    init_copy = out / "inputs" / json.loads((out / "recipe.json").read_text())["init"]
    assert init_copy.read_bytes() == (smoke_run / "rajs" / "checkpoint.pt").read_bytes()
    # once the --from stage has its own checkpoint the copy is no longer needed: a folder without it resumes
    init_copy.unlink()
    assert train_main(["--resume", str(out), "--until", "cascade", "--no-progress"]) == 0
    assert not init_copy.exists()
    assert (out / "cascade" / "policy.pt").read_bytes() == (smoke_run / "cascade" / "policy.pt").read_bytes()
    # an --init checkpoint that is not the stage the --from stage forks from is refused before any work
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", str(bad), "--no-progress",
                       "--from", "rajs-fork", "--init", str(smoke_run / "cascade")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a checkpoint of stage rajs" in err and not bad.exists()
    # another seed's checkpoint is refused too
    assert train_main(["--recipe", str(SMOKE), "--seed", "1", "--out", str(bad), "--no-progress",
                       "--from", "rajs-fork", "--init", str(smoke_run / "rajs")]) == 2
    assert "seed" in capsys.readouterr().err and not bad.exists()
    # --from a stage whose source is skipped, without --init
    assert train_main(["--recipe", str(SMOKE), "--seed", "0", "--out", str(bad), "--no-progress",
                       "--from", "rajs-fork"]) == 2
    assert "--init" in capsys.readouterr().err and not bad.exists()


def _mutate(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD = [
    ("unknown key", ('name = "rajs"\nkind = "train"', 'name = "rajs"\nkind = "train"\nsped = 3'), ("rajs", "sped")),
    ("unknown top-level key", ('name = "smoke"', 'name = "smoke"\nrecipie = 1'), ("recipie",)),
    ("field in the wrong section", ("[stage.ppo]\nnum_envs = 16", "[stage.reward]\nnum_envs = 16"), ("rajs", "reward.num_envs")),
    ("unknown field", ("minibatch_size = 32\nupdate_epochs = 2\n[stage.network]\nhidden = [16, 16]\n[stage.curriculum]\nfleet_envs = 8\n[stage.runtime]\ntorch_threads = 1\n\n[[stage]]\nname = \"rajs-fork\"",
                        "minibatch_size = 32\nupdate_epochs = 2\nlearnin_rate = 1\n[stage.network]\nhidden = [16, 16]\n[stage.curriculum]\nfleet_envs = 8\n[stage.runtime]\ntorch_threads = 1\n\n[[stage]]\nname = \"rajs-fork\""),
     ("rajs", "ppo.learnin_rate")),
    ("invalid value", ("learning_rate = 1e-4", "learning_rate = -1.0"), ("rajs-fork", "ppo.learning_rate")),
    ("a fork changing the state", ("learning_rate = 1e-4", "num_envs = 32"), ("rajs-fork", "ppo.num_envs")),
    ("a guide policy by override", ("[stage.curriculum]\nfleet_envs = 8", '[stage.curriculum]\nfleet_envs = 8\nguide = "policy"'),
     ("rajs", "curriculum.guide")),
    ("bad stage reference", ('guide = "pick"', 'guide = "pik"'), ("cascade", "guide", "pik")),
    ("a reference to a later stage", ('fork = "rajs"', 'fork = "cascade"'), ("rajs-fork", "fork", "cascade")),
    ("a cycle (a stage naming itself)", ('init = "rajs-fork"', 'init = "cascade"'), ("cascade", "init")),
    ("select from a select stage", ('from = "cascade"', 'from = "pick"'), ("mean", "from")),
    ("validation on an evaluation seed", ("validation_seed = 1", "validation_seed = 0"), ("pick", "validation_seed")),
    ("two names", ('name = "cascade"', 'name = "pick"'), ("pick", "name")),
    ("missing steps", ("steps = 600\n", ""), ("cascade", "steps")),
    ("missing file", ('guide = "pick"', 'guide = { file = "policies/nowhere.pt", sha256 = "' + "0" * 64 + '" }'),
     ("cascade", "guide", "policies/nowhere.pt")),
    ("hash mismatch", ('guide = "pick"', 'guide = { file = "policies/untrained.pt", sha256 = "' + "0" * 64 + '" }'),
     ("cascade", "guide", "sha256", "policies/untrained.pt")),
    ("an imitate stage without a preset", ('kind = "imitate"\npreset = "ppo-rajs"', 'kind = "imitate"'), ("copy", "preset")),
    ("an unknown imitate field", ("rounds = 3", "roundz = 3"), ("copy", "imitate.roundz")),
    ("an invalid imitate value", ("rounds = 3", "rounds = 0"), ("copy", "imitate.rounds")),
    ("steps for an imitate stage", ('kind = "imitate"\npreset = "ppo-rajs"', 'kind = "imitate"\npreset = "ppo-rajs"\nsteps = 5'),
     ("copy", "steps", "unknown key")),
    ("init from a select stage", ('init = "copy"', 'init = "pick"'), ("copy-rl", "init", "train or imitate")),
    ("a select plant's unknown field", ("validation_seed = 1", "validation_seed = 1\nplants = [{}, {actuator = {gimbal_gan = 0.7}}]"),
     ("pick", "plants[1]", "gimbal_gan")),
    ("a select plant's invalid value", ("validation_seed = 1", "validation_seed = 1\nplants = [{actuator = {gimbal_gain = -1.0}}]"),
     ("pick", "plants[0]", "gimbal_gain")),
    ("a select plant's section not a table", ("validation_seed = 1", "validation_seed = 1\nplants = [{actuator = 0.7}]"),
     ("pick", "plants[0]", "actuator", "must be a table")),
    ("no select plants", ("validation_seed = 1", "validation_seed = 1\nplants = []"), ("pick", "plants", "non-empty")),
    ("absolute file", ('guide = "pick"', 'guide = { file = "/etc/passwd", sha256 = "' + "0" * 64 + '" }'),
     ("cascade", "guide", "absolute")),
]


@pytest.mark.parametrize("what,edit,needles", BAD, ids=[b[0] for b in BAD])
def test_bad_recipes_are_refused_before_any_work_naming_file_stage_and_key(what, edit, needles, tmp_path, capsys) -> None:
    rdir = tmp_path / "recipes"
    rdir.mkdir()
    (tmp_path / "policies").mkdir()
    shutil.copy(ROOT / "policies" / "untrained.pt", tmp_path / "policies" / "untrained.pt")
    bad = rdir / "bad.toml"
    bad.write_text(_mutate(SMOKE.read_text(), *edit))
    out = tmp_path / "out"
    assert train_main(["--recipe", str(bad), "--seed", "0", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rajs-train: error: ") and "Traceback" not in err, err
    for n in (*needles,) + (("bad.toml",) if what != "unknown top-level key" else ("bad.toml",)):
        assert n in err, (n, err)
    assert not out.exists()


def test_a_select_stage_scores_the_mean_success_over_its_plants_each_flown(tmp_path, monkeypatch) -> None:
    import sim.evaluate
    flown = []
    real = sim.evaluate.run_episodes

    def recording(config, *a, **kw):
        flown.append(config.actuator.gimbal_gain)
        return real(config, *a, **kw)

    monkeypatch.setattr(sim.evaluate, "run_episodes", recording)
    rdir = tmp_path / "recipes"
    rdir.mkdir()
    recipe = rdir / "plants.toml"
    recipe.write_text(_mutate(SMOKE.read_text(), "validation_seed = 1",
                              "validation_seed = 1\nplants = [{}, {actuator = {gimbal_gain = 0.7}}]"))
    out = tmp_path / "run"
    assert train_main(["--recipe", str(recipe), "--seed", "0", "--out", str(out), "--no-progress", "--until", "pick"]) == 0
    sel = json.loads((out / "pick" / "selection.json").read_text())
    assert sel["plants"] == [{}, {"actuator": {"gimbal_gain": 0.7}}]
    assert flown == [1.0, 0.7] * len(sel["candidates"])             # every candidate on both plants, in order
    for row in sel["candidates"]:
        assert row["success_rate"] == pytest.approx(sum(row["success_rate_per_plant"]) / 2)
    assert R.load(SMOKE).stage("pick").plants == ({},)               # the default: the nominal plant only


def test_a_guide_file_is_used_only_with_its_sha256_and_a_swapped_guide_is_refused_on_resume(tmp_path, capsys) -> None:
    rdir = tmp_path / "recipes"
    rdir.mkdir()
    (tmp_path / "policies").mkdir()
    guide = tmp_path / "policies" / "g.pt"
    pf.save(pf.untrained(pf.PolicySpec(hidden=(16, 16), action_mode=pf.ActionMode("incremental", 0.4, (0, 0, 0, -1.0))), 0), guide)
    h = hashlib.sha256(guide.read_bytes()).hexdigest()
    text = SMOKE.read_text().split("[[stage]]\nname = \"mean\"")[0]
    text = _mutate(text, 'guide = "pick"', f'guide = {{ file = "policies/g.pt", sha256 = "{h}" }}')
    (rdir / "g.toml").write_text(text)
    out = tmp_path / "out"
    assert train_main(["--recipe", str(rdir / "g.toml"), "--seed", "0", "--out", str(out), "--no-progress",
                       "--from", "cascade", "--init", str(_fork_checkpoint(tmp_path, rdir / "g.toml"))]) == 0
    assert pf.load(out / "cascade" / "policy.pt").spec.provenance["guide_sha256"] == h
    # the stage's copy of its guide swapped for another network: the stage's checkpoint refuses it
    other = pf.untrained(pf.PolicySpec(hidden=(16, 16), action_mode=pf.ActionMode("incremental", 0.4, (0, 0, 0, -1.0))), 1)
    pf.save(other, out / "cascade" / "guide.pt")
    with pytest.raises(ckpt.CheckpointError, match="sha256"):
        ckpt.load(out / "cascade" / "checkpoint.pt")


def _fork_checkpoint(tmp_path: Path, recipe: Path) -> Path:
    """rajs-fork's checkpoint of a recipe (the smoke recipe's first two stages)."""
    out = tmp_path / "src"
    assert train_main(["--recipe", str(recipe), "--seed", "0", "--out", str(out), "--no-progress",
                       "--until", "rajs-fork"]) == 0
    return out / "rajs-fork" / "checkpoint.pt"


def test_usage_mistakes_of_the_recipe_options(tmp_path, capsys) -> None:
    for argv, needle in ((["--recipe", str(SMOKE), "--seed", "0"], "--out"),
                         (["--recipe", str(SMOKE), "--out", str(tmp_path / "o"), "--set", "gamma=0.9"], "--set"),
                         (["--until", "rajs", "--out", str(tmp_path / "o")], "--recipe"),
                         (["--recipe", str(SMOKE), "--out", str(tmp_path / "o"), "--until", "nope"], "nope"),
                         (["--recipe", str(SMOKE), "--out", str(tmp_path / "o"), "--from", "mean", "--until", "rajs"], "--until"),
                         (["--recipe", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")], "none.toml")):
        assert train_main([*argv, "--no-progress"]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, (argv, err)
        assert not (tmp_path / "o").exists()


def test_the_shipped_recipe_is_the_committed_cascade() -> None:
    recipe = R.load(SHIPPED)
    assert [s.kind for s in recipe.stages] == ["train"] * 5 + ["select", "train", "train", "average"]
    # the committed starting checkpoint is the recipe's gen2 stage (every non-runtime field equal), and the
    # last stage's plan resolves from it: its guide (gen2's, generation 1) is the published file
    start = ROOT / "policies" / "checkpoints" / "ppo-rajs-s-gen2-s0.pt"
    R._check_made_by(recipe, "gen2", 0, start)
    p = R.plan(recipe, 0, Path("/nonexistent-out"), "gen4", None, start)
    assert p.run == ["gen4", "ppo-rajs-s"] and p.outputs["gen1"] == ROOT / "policies" / "ppo-rajs-s-gen1.pt"
    # every published file matches its sha256
    for st in recipe.stages:
        if st.published is not None:
            assert ckpt.sha256(recipe.root / st.published.file) == st.published.sha256, st.name
    with pytest.raises(R.RecipeError, match="seed"):
        R._check_made_by(recipe, "gen2", 1, start)


def test_run_folder_records_hold_no_absolute_paths(tmp_path):
    out = (tmp_path / "abs").resolve()
    assert train_main(["--recipe", str(SMOKE.resolve()), "--seed", "0", "--out", str(out), "--no-progress",
                       "--until", "rajs"]) == 0
    for f in [out / "recipe.json", *out.glob("*/config.json")]:
        record = json.loads(f.read_text())
        assert not any(t.startswith("/") for t in record["command"]), (f, record["command"])
        assert str(tmp_path.resolve()) not in f.read_text(), f
    single = (tmp_path / "single").resolve()
    assert train_main(["--preset", "ppo", "--steps", "64", "--out", str(single), "--no-progress",
                       "--set", "num_envs=8", "--set", "rollout_steps=4", "--set", "hidden=[8,8]"]) == 0
    cfg = json.loads((single / "config.json").read_text())
    assert cfg["command"][cfg["command"].index("--out") + 1] == "."


def test_a_learning_rate_schedule_across_stages_and_a_checkpoint_from_before_it(tmp_path) -> None:
    """ppo.anneal_lr_steps: lr = lr0 * (1 - step/anneal_lr_steps) whatever the run's --steps; a checkpoint
    made with anneal_lr_steps 0 (before the field) by a run given --steps N is a checkpoint of a stage with
    anneal_lr_steps = N (the same schedule), and of no other N."""
    text = SMOKE.read_text().replace("update_epochs = 2\n", "update_epochs = 2\nlearning_rate = 2e-3\nanneal_lr = true\n"
                                     "anneal_lr_steps = 5_000\n", 1)
    (tmp_path / "recipes").mkdir()
    path = tmp_path / "recipes" / "lr.toml"
    path.write_text(text)
    recipe = R.load(path)
    cfg = R.config(recipe, "rajs", 0)
    assert cfg.ppo.anneal_lr_steps == 5_000
    tr = Trainer(cfg)
    tr.total_steps = 3_000                      # the stage's own --steps: not what the schedule follows
    tr.iterate()
    lr = tr.optimizer.param_groups[0]["lr"]
    assert lr == pytest.approx(2e-3 * (1 - tr.global_step / 5_000)) and lr != pytest.approx(2e-3 * (1 - tr.global_step / 3_000))
    # the same run made before the field existed: anneal_lr_steps 0, --steps 5,000 in its config.json
    old = Trainer(cfg.replace(anneal_lr_steps=0))
    run = tmp_path / "old" / "rajs"
    run.mkdir(parents=True)
    ckpt.save(old, run / "checkpoint.pt")
    (run / "config.json").write_text(json.dumps({"steps": 5_000}))
    R._check_made_by(recipe, "rajs", 0, run / "checkpoint.pt")
    (run / "config.json").write_text(json.dumps({"steps": 6_000}))
    with pytest.raises(R.RecipeError, match="anneal_lr_steps"):
        R._check_made_by(recipe, "rajs", 0, run / "checkpoint.pt")
    with pytest.raises(Exception, match="anneal_lr_steps"):
        cfg.replace(anneal_lr_steps=-5)


def test_a_recipe_that_extends_another_runs_its_stages_then_its_own_and_resumes_without_the_base(
        smoke_run, tmp_path, capsys) -> None:
    rdir = tmp_path / "recipes"
    rdir.mkdir()
    base = rdir / "base.toml"
    base.write_text(SMOKE.read_text().split("[[stage]]\nname = \"pick\"")[0])   # rajs, rajs-fork
    h = hashlib.sha256(base.read_bytes()).hexdigest()
    pick = "[[stage]]\nname = \"pick\"" + SMOKE.read_text().split("[[stage]]\nname = \"pick\"")[1].split("[[stage]]")[0]
    ext = rdir / "ext.toml"
    ext.write_text(f'name = "ext"\nextends = {{ file = "recipes/base.toml", sha256 = "{h}" }}\n\n{pick}')
    r, b = R.load(ext), R.load(base)
    assert [s.name for s in r.stages] == ["rajs", "rajs-fork", "pick"] and r.stages[:2] == b.stages
    assert r.evaluation_seeds == b.evaluation_seeds and r.stage("pick") == R.load(SMOKE).stage("pick")
    out = tmp_path / "out"
    assert train_main(["--recipe", str(ext), "--seed", "0", "--out", str(out), "--no-progress",
                       "--until", "rajs-fork"]) == 0
    assert (out / "inputs" / f"{h}.toml").read_bytes() == base.read_bytes()
    # the run folder resumes from its own copy of the base, even once the source tree's is gone
    base.unlink()
    assert train_main(["--resume", str(out), "--until", "pick", "--no-progress"]) == 0
    for stage in ("rajs", "rajs-fork"):
        assert _rows(out / stage) == _rows(smoke_run / stage)
    assert pf.load(out / "pick" / "policy.pt").spec.provenance["recipe_sha256"] == \
        hashlib.sha256(ext.read_bytes()).hexdigest()
    picked, alone = (json.loads((o / "pick" / "selection.json").read_text()) for o in (out, smoke_run))
    assert picked["chosen"] == alone["chosen"] and picked["recipe"] == "ext"
    assert [c["success_rate"] for c in picked["candidates"]] == [c["success_rate"] for c in alone["candidates"]]
    # mistakes, each one line naming the key: a missing or edited base, a stage name the base has, a seed
    capsys.readouterr()
    with pytest.raises(R.RecipeError, match=r"extends: file: recipes/base.toml does not exist"):
        R.load(ext)
    base.write_text(SMOKE.read_text().split("[[stage]]\nname = \"pick\"")[0] + "# edited\n")
    with pytest.raises(R.RecipeError, match=r"extends: sha256: recipes/base.toml has sha256"):
        R.load(ext)
    base.write_text(SMOKE.read_text().split("[[stage]]\nname = \"pick\"")[0] + pick)
    h2 = hashlib.sha256(base.read_bytes()).hexdigest()
    ext.write_text(f'name = "ext"\nextends = {{ file = "recipes/base.toml", sha256 = "{h2}" }}\n\n{pick}')
    with pytest.raises(R.RecipeError, match=r"stage pick: name: used twice"):
        R.load(ext)
    ext.write_text(f'name = "ext"\nevaluation_seeds = [1]\nextends = {{ file = "recipes/base.toml", sha256 = "{h2}" }}\n')
    with pytest.raises(R.RecipeError, match=r"evaluation_seeds: 1 is the validation seed of stage pick"):
        R.load(ext)
    ext.write_text('name = "ext"\nextends = "base"\n')
    with pytest.raises(R.RecipeError, match=r"extends: must be a file reference"):
        R.load(ext)


def test_an_extended_recipe_may_extend_another_and_its_run_folder_loads_from_its_copies_alone(tmp_path) -> None:
    rdir = tmp_path / "recipes"
    rdir.mkdir()
    text = SMOKE.read_text()
    a = text.split("[[stage]]\nname = \"pick\"")[0]
    pick = "[[stage]]\nname = \"pick\"" + text.split("[[stage]]\nname = \"pick\"")[1].split("[[stage]]")[0]
    (rdir / "a.toml").write_text(a)
    b = f'name = "b"\nextends = {{ file = "recipes/a.toml", sha256 = "{hashlib.sha256(a.encode()).hexdigest()}" }}\n\n{pick}'
    (rdir / "b.toml").write_text(b)
    c = f'name = "c"\nextends = {{ file = "recipes/b.toml", sha256 = "{hashlib.sha256(b.encode()).hexdigest()}" }}\n'
    (rdir / "c.toml").write_text(c)
    r = R.load(rdir / "c.toml")
    assert [s.name for s in r.stages] == ["rajs", "rajs-fork", "pick"] and len(r.bases) == 2
    out = tmp_path / "run"                     # what a recipe run writes: its recipe and the bases' copies
    (out / R.INPUTS).mkdir(parents=True)
    (out / R.RECIPE).write_text(c)
    for ref, data in r.bases:
        (out / R.INPUTS / f"{ref.sha256}.toml").write_bytes(data)
    shutil.rmtree(rdir)
    assert R.load(out / R.RECIPE).stages == r.stages
