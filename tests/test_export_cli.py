"""rajs-export commands: byte-for-byte re-export of the committed code, budget check, bad input, CMake/ctest."""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np

import onnx
import pytest

from export import budget, cli
from tests.export_helpers import DEFAULT_POLICY, GENERATED, REPO, mlp_model, require_tools


def _in_dim() -> int:
    from train import policy as P
    return P.load(DEFAULT_POLICY).spec.layer_sizes[0]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("export") / "gen"
    rc = cli.main(["c", "--policy", str(DEFAULT_POLICY), "-o", str(out)])
    return out, rc


def test_reexport_reproduces_committed_code_byte_for_byte(exported: tuple[Path, int]) -> None:
    out, rc = exported
    assert rc == 0
    for name in ("rajs_policy.h", "rajs_policy.c", "rajs_policy_testvec.h"):
        assert (out / name).read_bytes() == (GENERATED / name).read_bytes(), (
            f"{name} differs from embedded_c/generated: re-run `rajs-export c --policy policies/shipped.pt "
            f"-o embedded_c/generated` and commit")


def test_reexport_reproduces_committed_manifest_byte_for_byte(exported: tuple[Path, int]) -> None:
    """The manifest too: its graph hash is of the parsed network (not of the exporter's bytes), and its
    A53 estimate and footprint come from the cross tools, so those must be the ones CI installs."""
    require_tools("aarch64-linux-gnu-gcc", "aarch64-linux-gnu-size", "llvm-mca", "qemu-aarch64")
    out, rc = exported
    assert rc == 0
    name = "rajs_policy_manifest.json"
    got, want = json.loads((out / name).read_text()), json.loads((GENERATED / name).read_text())
    assert got == want, {k: (got.get(k), want.get(k)) for k in set(got) | set(want) if got.get(k) != want.get(k)}
    assert (out / name).read_bytes() == (GENERATED / name).read_bytes()


def test_manifest_graph_hash_is_the_networks_not_the_exporters(tmp_path: Path) -> None:
    """The same network written by the dynamo and the legacy exporter (different ONNX bytes and op
    names) has one graph hash; a changed weight changes it."""
    from export import graph as G, onnx_export
    from train import policy as P
    pol = P.load(DEFAULT_POLICY)
    dyn, leg = onnx_export.to_onnx(pol, dynamo=True), onnx_export.to_onnx(pol, dynamo=False)
    gd, gl = G.read_model(dyn), G.read_model(leg)
    assert gd.sha256 != gl.sha256                                # the bytes differ ...
    assert G.canonical_sha256(gd) == G.canonical_sha256(gl)      # ... the network does not
    w = pol.weights[1].clone()
    w[3, 7] = float(np.nextafter(np.float32(w[3, 7]), np.float32(np.inf)))
    other = P.Policy(pol.spec, (pol.weights[0], w, pol.weights[2]), pol.biases, pol.obs_mean, pol.obs_std)
    assert G.canonical_sha256(G.read_model(onnx_export.to_onnx(other, dynamo=False))) != G.canonical_sha256(gl)
    m = json.loads((GENERATED / "rajs_policy_manifest.json").read_text())
    assert m["source"]["graph"]["sha256"] == G.canonical_sha256(gd)


def test_header_documents_interface_without_paths(exported: tuple[Path, int]) -> None:
    h = (exported[0] / "rajs_policy.h").read_text()
    for needle in (f"RAJS_POLICY_IN_DIM {_in_dim()}", "RAJS_POLICY_OUT_DIM 4", "Call period: 0.1 s", "y, up (altitude), m",
                   "rajs-export 0.1.0", "policy file sha256", "rajs_policy_step", "RAJS_POLICY_ERR_NONFINITE_INPUT"):
        assert needle in h, needle
    assert str(REPO) not in h and "/tmp" not in h


def test_manifest(exported: tuple[Path, int], capsys: pytest.CaptureFixture[str]) -> None:
    m = json.loads((exported[0] / "rajs_policy_manifest.json").read_text())
    assert m["sizes"]["macs"] == _in_dim() * 256 + 256 * 256 + 256 * 4 and m["test_vectors"] == 1000
    assert m["source"]["graph"]["opset"] >= 17 and len(m["source"]["policy"]["sha256"]) == 64


def test_manifest_estimate_and_footprint(exported: tuple[Path, int]) -> None:
    require_tools("aarch64-linux-gnu-gcc", "aarch64-linux-gnu-size", "llvm-mca", "qemu-aarch64")
    m = json.loads((exported[0] / "rajs_policy_manifest.json").read_text())
    e = m["estimate_a53"]
    assert 0 < e["ms_low"] <= e["ms_high"] <= 10.0 and e["skipped"] == []
    assert m["footprint_a53"]["rodata"] >= 4 * 70_000 and m["footprint_a53"]["bss"] == 0


def test_onnx_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "p.onnx"
    assert cli.main(["onnx", "--policy", str(DEFAULT_POLICY), "-o", str(f)]) == 0
    assert "max abs difference" in capsys.readouterr().out
    onnx.checker.check_model(onnx.load(f))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.onnx"]
    assert cli.main(["c", "--onnx", str(f), "-o", str(tmp_path / "c"), "--prefix", "lander", "--vectors", "20"]) == 0
    assert (tmp_path / "c" / "lander.h").is_file() and f"LANDER_IN_DIM {_in_dim()}" in (tmp_path / "c" / "lander.h").read_text()
    out = capsys.readouterr().out
    require_tools("aarch64-linux-gnu-gcc", "aarch64-linux-gnu-size", "llvm-mca", "qemu-aarch64")
    # --onnx has no step function: its stack is printed without a "None B (step)"; cycles are whole numbers.
    assert "None" not in out, out
    assert re.search(r"stack \d+ B \(forward\)\n", out) and "(step)" not in out, out
    m = re.search(r"lower bound: llvm-mca over the whole forward, ([0-9.]+) cycles", out)
    assert m and m.group(1).isdigit(), out


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def _usual_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def test_every_output_has_the_usual_file_mode(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    from export import onnx_export
    f = tmp_path / "m.onnx"
    onnx_export.save(mlp_model([5, 8, 2]), f)
    assert _mode(f) == _usual_mode() and [p.name for p in tmp_path.iterdir()] == ["m.onnx"]
    monkeypatch.setattr(budget.shutil, "which", lambda name: None)      # no cross tools: fast
    out = tmp_path / "new" / "c"
    assert cli.main(["c", "--onnx", str(f), "-o", str(out), "--vectors", "10"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["rajs_policy.c", "rajs_policy.h", "rajs_policy_manifest.json", "rajs_policy_testvec.h"]
    assert {n: _mode(out / n) for n in names} == {n: _usual_mode() for n in names}


def test_exporter_prints_no_torchvision_warnings(capfd: pytest.CaptureFixture[str],
                                                 caplog: pytest.LogCaptureFixture) -> None:
    from export import onnx_export
    from train import policy as P
    onnx_export.to_onnx(P.load(DEFAULT_POLICY), dynamo=True)
    captured = capfd.readouterr()
    assert "torchvision" not in captured.err + captured.out + caplog.text


def _nothing_written(d: Path) -> bool:
    """Not even an empty output directory is left behind."""
    return not d.exists()


def test_unsupported_op_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = mlp_model([4, 8, 2])
    m.graph.node[1].op_type = "Softsign"
    f = tmp_path / "bad.onnx"
    onnx.save(m, f)
    assert cli.main(["c", "--onnx", str(f), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.onnx" in err and "'act0' (Softsign)" in err
    assert _nothing_written(tmp_path / "out")


@pytest.mark.parametrize("content", [None, b"\x00corrupt", "truncated"])
def test_bad_policy_file(content: object, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "pol.pt"
    if content == "truncated":
        f.write_bytes(DEFAULT_POLICY.read_bytes()[:5000])
    elif content is not None:
        f.write_bytes(content)  # type: ignore[arg-type]
    assert cli.main(["c", "--policy", str(f), "-o", str(tmp_path / "out")]) == 2
    assert "pol.pt" in capsys.readouterr().err
    assert _nothing_written(tmp_path / "out")


def test_build_error_is_a_clean_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from export import cbuild

    def broken(*a: object, **k: object) -> None:
        raise cbuild.BuildError("command failed (1): cc x.c\nx.c:3: error: use of undeclared identifier 'inff'")
    monkeypatch.setattr(budget, "estimate", broken)
    f = tmp_path / "m.onnx"
    onnx.save(mlp_model([5, 8, 2]), f)
    assert cli.main(["c", "--onnx", str(f), "-o", str(tmp_path / "out"), "--vectors", "10"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("rajs-export: error: the generated C failed to build") and "Traceback" not in err
    assert _nothing_written(tmp_path / "out")


@pytest.mark.parametrize("period", ["0.1", -1.0, True])
def test_bad_control_period_named(period: object, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from train import policy as P
    pol = P.load(DEFAULT_POLICY)
    spec = P.PolicySpec(**{**pol.spec.__dict__, "hidden": pol.spec.hidden,
                           "plant_config": {**pol.spec.plant_config, "timing": {"control_period_s": period}}})
    f = tmp_path / "period.pt"
    P.save(P.Policy(spec, pol.weights, pol.biases, pol.obs_mean, pol.obs_std), f)
    assert cli.main(["c", "--policy", str(f), "-o", str(tmp_path / "out"), "--vectors", "10"]) == 2
    err = capsys.readouterr().err
    assert "period.pt" in err and "control_period_s" in err and "Traceback" not in err
    assert _nothing_written(tmp_path / "out")


def test_budget_refusal_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    require_tools("aarch64-linux-gnu-gcc", "llvm-mca", "qemu-aarch64")
    f = tmp_path / "m.onnx"
    onnx.save(mlp_model([17, 64, 4]), f)
    assert cli.main(["c", "--onnx", str(f), "-o", str(tmp_path / "out" / "deeper"), "--budget-ms", "0.0001"]) == 1
    assert "exceeds --budget-ms" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [f]


def test_budget_skipped_plainly_without_tools(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(budget.shutil, "which", lambda name: None)
    f = tmp_path / "m.onnx"
    onnx.save(mlp_model([5, 8, 2]), f)
    assert cli.main(["c", "--onnx", str(f), "-o", str(tmp_path / "out"), "--vectors", "10"]) == 0
    assert "budget check SKIPPED" in capsys.readouterr().out
    assert (tmp_path / "out" / "rajs_policy.c").is_file()


def test_cmake_cross_build_and_ctest_under_qemu(tmp_path: Path) -> None:
    require_tools("cmake", "ctest", "aarch64-linux-gnu-gcc", "qemu-aarch64")
    src = REPO / "embedded_c"
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(src), "-B", str(b), f"-DCMAKE_TOOLCHAIN_FILE={src}/cmake/aarch64-linux-gnu.cmake"],
                   check=True, capture_output=True)
    p = subprocess.run(["cmake", "--build", str(b), "-j", "2"], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "warning" not in (p.stdout + p.stderr).lower()
    p = subprocess.run(["ctest", "-V", "--output-on-failure"], cwd=b, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "rajs selftest: 1000 vectors, 0 mismatching outputs" in p.stdout, p.stdout
    assert "100% tests passed, 0 tests failed out of 2" in p.stdout, p.stdout
    # The self-test must be able to fail: corrupt one expected word and it must exit non-zero.
    gen = tmp_path / "gen"
    shutil.copytree(src / "generated", gen)
    tv = gen / "rajs_policy_testvec.h"
    text = tv.read_text()
    i = text.index("rajs_policy_tv_out")
    j = text.index("0x", i)
    tv.write_text(text[:j] + ("0x00000001u" if text[j:j + 11] != "0x00000001u" else "0x00000002u") + text[j + 11:])
    b2 = tmp_path / "build2"
    subprocess.run(["cmake", "-S", str(src), "-B", str(b2), f"-DCMAKE_TOOLCHAIN_FILE={src}/cmake/aarch64-linux-gnu.cmake",
                    f"-DRAJS_GENERATED_DIR={gen}"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(b2), "-j", "2", "--target", "rajs_selftest"], check=True, capture_output=True)
    p = subprocess.run(["ctest", "-R", "selftest"], cwd=b2, capture_output=True, text=True)
    assert p.returncode != 0


@pytest.mark.parametrize("target", ["host", "aarch64"])
def test_selftest_fails_on_a_flush_to_zero_fpu(target: str, tmp_path: Path) -> None:
    """The board self-test checks the FPU mode first: with flush-to-zero / denormals-are-zero switched on
    (RAJS_SELFTEST_SET_FTZ) it must fail, naming the mode; without, it passes the same vectors."""
    gen = REPO / "embedded_c" / "generated"
    cc = ["gcc"] if target == "host" else ["aarch64-linux-gnu-gcc", "-static", "-mcpu=cortex-a53"]
    if target == "aarch64":
        require_tools("aarch64-linux-gnu-gcc", "qemu-aarch64")
    run = [] if target == "host" else ["qemu-aarch64", "-cpu", "cortex-a53"]
    for ftz in (False, True):
        exe = tmp_path / f"selftest_{ftz}"
        subprocess.run([*cc, "-O2", "-std=c99", *(["-DRAJS_SELFTEST_SET_FTZ"] if ftz else []), "-I", str(gen),
                        '-DRAJS_PREFIX_H="rajs_policy.h"', '-DRAJS_TESTVEC_H="rajs_policy_testvec.h"',
                        str(REPO / "embedded_c" / "selftest.c"), str(gen / "rajs_policy.c"), "-o", str(exe)],
                       check=True, capture_output=True)
        p = subprocess.run([*run, str(exe)], capture_output=True, text=True)
        if ftz:
            assert p.returncode == 1 and "FPU is not in IEEE-754 mode" in p.stdout, p.stdout
            assert "subnormal result" in p.stdout
        else:
            assert p.returncode == 0 and "0 mismatching outputs" in p.stdout, p.stdout
