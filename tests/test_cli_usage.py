"""What a new user hits on the command line: --help texts, exit codes, conflicting flags, and output-path
mistakes (refused before any work, one line naming the path, exit 2, nothing written) in rajs-eval,
rajs-export onnx / c, python -m train.policy and python -m train.average."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import pytest

from export import cli as export_cli
from sim import atomic
from evaluation import cli as eval_cli
from train import average as AV
from train import policy as P
from tests.export_helpers import DEFAULT_POLICY


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions
            if a.option_strings and not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


PARSERS = {"rajs-eval": eval_cli.build_parser(), "python -m train.policy": P.build_parser(),
           "python -m train.average": AV.build_parser(),
           **{f"rajs-export {k}": v for k, v in _subparsers(export_cli.build_parser()).items()}}


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_every_option_says_what_it_does_and_its_default(name: str) -> None:
    opts = _options(PARSERS[name])
    assert opts
    for a in opts:
        text = a.help or ""
        assert len(text) > 20, f"{name} {a.option_strings}: no help text"
        assert "default" in text or "required" in text, f"{name} {a.option_strings}: help names no default: {text!r}"
        if a.default not in (None, False, argparse.SUPPRESS) and "default" in text:
            shown = " ".join(map(str, a.default)) if isinstance(a.default, list) else f"{a.default:g}" \
                if isinstance(a.default, float) else str(a.default)
            assert shown in text, f"{name} {a.option_strings}: help does not show the default {shown!r}: {text!r}"


def _one_line_error(err: str, prog: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: ") and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, err)


# ---------------------------------------------------------------------------------------- exit codes
@pytest.mark.parametrize("argv", [["c", "--policy", str(DEFAULT_POLICY), "--onnx", "m.onnx", "-o", "d"],
                                  ["c", "-o", "d"], ["onnx", "--policy", str(DEFAULT_POLICY)], ["nonsense"],
                                  ["c", "--onnx", "m.onnx", "-o", "d", "--vectors", "many"]])
def test_export_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        export_cli.main(argv)
    assert e.value.code == 2


@pytest.mark.parametrize("argv,needle", [
    (["c", "--onnx", "m.onnx", "--legacy-onnx", "-o", "d"], "--legacy-onnx"),
    (["c", "--onnx", "m.onnx", "-o", "d", "--vectors", "0"], "--vectors"),
    (["c", "--onnx", "m.onnx", "-o", "d", "--budget-ms", "-1"], "--budget-ms"),
    (["c", "--onnx", "m.onnx", "-o", "d", "--budget-ms", "nan"], "--budget-ms"),
    (["c", "--onnx", "m.onnx", "-o", "d", "--prefix", "9lives"], "--prefix"),
])
def test_export_validation_errors_exit_2(argv: list[str], needle: str, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert export_cli.main(argv) == 2
    _one_line_error(capsys.readouterr().err, "rajs-export", needle)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra,needle", [(["--wind-max", "5"], "--wind-max"), (["--shear"], "--shear"),
                                          (["--turbulence", "--wind-max", "3"], "--turbulence")])
def test_eval_refuses_flags_that_no_wind_would_ignore(extra: list[str], needle: str,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert eval_cli.main(["--no-wind", *extra, "--episodes", "2", "--no-progress"]) == 2
    _one_line_error(capsys.readouterr().err, "rajs-eval", "--no-wind", needle)


def test_usage_errors_exit_2_in_eval_and_policy_commands() -> None:
    for main, argv in ((eval_cli.main, ["--episodes", "x"]), (P.main, ["--hidden", "8"]), (P.main, ["--bogus"])):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2


def test_eval_title_lists_the_plant_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert eval_cli.main(["--episodes", "2", "--no-progress", "--shear", "--wind-max", "7"]) == 0
    out = capsys.readouterr().out
    assert "plant: wind U(0, 7) m/s, shear, no turbulence, no sensor noise, no delay, no dispersions, " \
           "no early termination, control period 0.1 s" in out
    assert "landing rate" in out and "touchdown at any speed" in out


def test_baseline_ff_is_named_for_what_it_does() -> None:
    desc = eval_cli.POLICIES["baseline-ff"][1]
    assert "nominal-aerodynamics feed-forward" in desc and "told the true wind" in desc
    assert "privileged baseline told" not in desc


# ------------------------------------------------------------------------------------- output paths
def _must_not_run(*a: object, **k: object) -> None:
    raise AssertionError("the work started before the output path was checked")


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any evaluation, policy load or export fails the test: the path check must come first."""
    from export import onnx_export
    from train import policy
    from evaluation import shard
    monkeypatch.setattr(shard, "run_local", _must_not_run)
    monkeypatch.setattr(shard, "run_ray", _must_not_run)
    monkeypatch.setattr(onnx_export, "to_onnx", _must_not_run)
    monkeypatch.setattr(policy, "load", _must_not_run)
    monkeypatch.setattr(policy, "untrained", _must_not_run)


def _snapshot(d: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() else None) for p in sorted(d.rglob("*"))}


def _commands(out: str) -> dict[str, tuple[object, list[str], str, str]]:
    """name -> (main, argv, program name, option) with `out` as the output path."""
    return {
        "rajs-eval --json": (eval_cli.main, ["--episodes", "2", "--no-progress", "--json", out], "rajs-eval", "--json"),
        "train.policy -o": (P.main, ["--hidden", "8", "-o", out], "python -m train.policy", "-o"),
        "train.average -o": (AV.main, [str(DEFAULT_POLICY), "-o", out], "python -m train.average", "-o"),
        "rajs-export onnx -o": (export_cli.main, ["onnx", "--policy", str(DEFAULT_POLICY), "-o", out],
                                "rajs-export", "-o"),
        "rajs-export c -o": (export_cli.main, ["c", "--policy", str(DEFAULT_POLICY), "-o", out],
                             "rajs-export", "-o"),
    }


FILE_OUTPUTS = ["rajs-eval --json", "train.policy -o", "train.average -o", "rajs-export onnx -o"]


@pytest.mark.parametrize("cmd", sorted(_commands("x")))
@pytest.mark.parametrize("case", ["through_a_file", "through_a_file_deeper"])
def test_output_path_through_a_file(cmd: str, case: str, tmp_path: Path, no_work: None,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "afile").write_text("keep")
    out = tmp_path / "afile" / ("out" if case == "through_a_file" else "sub/out")
    main, argv, prog, opt = _commands(str(out))[cmd]
    before = _snapshot(tmp_path)
    assert main(argv) == 2
    _one_line_error(capsys.readouterr().err, prog, opt, str(out), "is not a directory")
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("cmd", FILE_OUTPUTS)
def test_directory_given_as_output_file(cmd: str, tmp_path: Path, no_work: None,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "adir"
    d.mkdir()
    main, argv, prog, opt = _commands(str(d))[cmd]
    assert main(argv) == 2
    _one_line_error(capsys.readouterr().err, prog, opt, str(d), "is a directory")
    assert list(d.iterdir()) == [] and [p.name for p in tmp_path.iterdir()] == ["adir"]


def test_existing_file_given_as_output_directory(tmp_path: Path, no_work: None,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "afile"
    f.write_text("keep")
    main, argv, prog, opt = _commands(str(f))["rajs-export c -o"]
    assert main(argv) == 2
    _one_line_error(capsys.readouterr().err, prog, opt, str(f), "is not a directory")
    assert f.read_text() == "keep" and [p.name for p in tmp_path.iterdir()] == ["afile"]


def test_eval_json_in_a_missing_directory(tmp_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "nope" / "s.json"
    assert eval_cli.main(["--episodes", "2", "--no-progress", "--json", str(out)]) == 2
    _one_line_error(capsys.readouterr().err, "rajs-eval", "--json", "does not exist")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("cmd", sorted(_commands("x")))
def test_read_only_location_refused(cmd: str, tmp_path: Path, no_work: None, monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The check is os.access on the nearest existing directory; as root every access is granted, so
    the permission is taken away by monkeypatching os.access for this directory."""
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(atomic.os, "access", lambda p, m, **k: False if Path(p) == ro else real(p, m, **k))
    out = ro / ("out" if cmd == "rajs-export c -o" else "sub/out.x" if cmd != "rajs-eval --json" else "s.json")
    main, argv, prog, opt = _commands(str(out))[cmd]
    assert main(argv) == 2
    _one_line_error(capsys.readouterr().err, prog, opt, str(out), "permission denied")
    assert list(ro.iterdir()) == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="running as root: a chmod'ed directory stays writable for root, so a real read-only "
                           "directory cannot be tested here (test_read_only_location_refused covers the check)")
@pytest.mark.parametrize("cmd", sorted(_commands("x")))
def test_real_read_only_directory(cmd: str, tmp_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        out = ro / ("out" if cmd == "rajs-export c -o" else "s.json")
        main, argv, prog, opt = _commands(str(out))[cmd]
        assert main(argv) == 2
        _one_line_error(capsys.readouterr().err, prog, opt, str(out), "permission denied")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("argv", [["onnx", "-o", "x.onnx"], ["c", "-o", "outdir"]])
def test_directory_as_policy_says_so(argv: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pdir").mkdir()
    assert export_cli.main([argv[0], "--policy", "pdir", *argv[1:]]) == 2
    _one_line_error(capsys.readouterr().err, "rajs-export", "pdir: is a directory, not a policy file")
    assert [p.name for p in tmp_path.iterdir()] == ["pdir"]


def test_policy_load_names_a_directory(tmp_path: Path) -> None:
    with pytest.raises(P.PolicyFileError, match="is a directory, not a policy file"):
        P.load(tmp_path)


def test_eval_checks_json_before_loading_a_policy_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    from train import controller
    monkeypatch.setattr(controller, "policy_factory", _must_not_run)
    from evaluation import shard
    monkeypatch.setattr(shard, "run_local", _must_not_run)
    monkeypatch.setattr(shard, "run_ray", _must_not_run)
    assert eval_cli.main(["--policy", str(DEFAULT_POLICY), "--episodes", "2", "--json", str(tmp_path)]) == 2
    _one_line_error(capsys.readouterr().err, "rajs-eval", "--json", str(tmp_path), "is a directory")
    assert list(tmp_path.iterdir()) == []
