"""The bit-exact contract on the default policy: host builds through cffi, aarch64 builds under
qemu-aarch64 -cpu cortex-a53, GNU dialects (FMA contraction allowed by default) at -O0..-O3, gcc and clang;
warning-free strict builds, freestanding, no FMA instructions, -ffast-math refused; NaN/Inf at run time;
accuracy against the plain torch module and onnxruntime."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from export import cbuild, cgen, golden, graph as G, onnx_export, vectors
from train import policy as P
from tests.export_helpers import REPO, DEFAULT_POLICY, assert_bits_equal, baseline_observations, host_lib, require_tools

PREFIX = "rajs_policy"


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("bitexact")
    pol = P.load(DEFAULT_POLICY)
    model = onnx_export.to_onnx(pol, dynamo=True)
    g = G.read_model(model)
    step = cgen.StepInfo.from_spec(pol.spec)
    src = tmp / "src"
    src.mkdir()
    for k, v in cgen.render(g, PREFIX, step=step).items():
        (src / k).write_text(v)
    mean, std = pol.obs_mean.numpy(), pol.obs_std.numpy()
    x = vectors.inputs(g.in_dim, 100_000, seed=99, mean=mean, std=std, nonfinite=600)
    edge = vectors.clip_edges(mean, std, pol.spec.obs_clip, 2_000, seed=7)
    # Observations from baseline-controller flights, each with a random applied command appended (and
    # input-feature values drawn from the normalizer's statistics, for a policy with features).
    obs = baseline_observations()
    rng = np.random.default_rng(5)
    n_feat = g.in_dim - obs.shape[1] - 4
    feat = (mean[-n_feat:] + std[-n_feat:] * rng.normal(size=(len(obs), n_feat))).astype(np.float32) if n_feat else \
        np.zeros((len(obs), 0), np.float32)
    flights = np.concatenate([obs, rng.uniform(-1, 1, (len(obs), 4)).astype(np.float32), feat], axis=1)
    x = np.concatenate([flights[:20_000], x, edge])
    gy, grc = golden.forward(g, x)
    return {"tmp": tmp, "policy": pol, "model": model, "graph": g, "src": src, "x": x, "gy": gy, "grc": grc,
            "n_flight": min(20_000, len(flights))}


def test_host_cffi_100k_bit_exact(setup: dict) -> None:
    lib = cbuild.HostLib(cbuild.build_shared(setup["src"], PREFIX, setup["tmp"] / "h" / "lib.so",
                                             cbuild.host_gcc("-O2", *cbuild.STRICT)), PREFIX, setup["graph"].in_dim, 4)
    y, rc = lib.forward_batch(setup["x"])
    assert len(y) >= 100_000 and setup["n_flight"] > 1000
    assert (rc == setup["grc"]).all()
    assert_bits_equal(y, setup["gy"], "host gcc -O2 -std=c99 via cffi")
    # Rows with subnormal or zero raw inputs are present, but (obs - mean)/std maps them to ordinary
    # normal values, so this set does not exercise subnormal arithmetic inside the network;
    # tests/test_export_ops.py feeds subnormals straight into each op for that.
    sub = np.flatnonzero(np.abs(setup["x"]).min(axis=1) < 1e-37)
    assert sub.size > 100


HOST_BUILDS = [cbuild.host_gcc("-std=gnu11", "-O0"), cbuild.host_gcc("-std=gnu11", "-O3"),
               cbuild.host_gcc("-std=gnu11", "-O3", "-march=x86-64-v3"),   # FMA available: must not be used
               cbuild.host_clang("-std=gnu11", "-O2"), cbuild.host_clang("-std=gnu11", "-O3", "-march=x86-64-v3"),
               # AArch64's dense kernels (two 16-output passes per 32-tile, 8 inputs per iteration) on x86
               cbuild.host_gcc("-std=c99", "-O2", "-DRAJS_POLICY_DENSE_TILE=16", "-DRAJS_POLICY_DENSE_UNROLL=8")]


def _assert_host_build_bit_exact(cc: cbuild.Compiler, setup: dict, rows: int | None = None) -> None:
    """Build the generated C with `cc` as a shared library and compare the outputs bit for bit (every row
    of the input set unless `rows`)."""
    rows = rows or len(setup["x"])
    require_tools(cc.cmd[0])
    so = cbuild.build_shared(setup["src"], PREFIX, setup["tmp"] / cc.name.replace(" ", "_") / "lib.so", cc)
    y, rc = cbuild.HostLib(so, PREFIX, setup["graph"].in_dim, 4).forward_batch(setup["x"][:rows])
    assert (rc == setup["grc"][:rows]).all()
    assert_bits_equal(y, setup["gy"][:rows], cc.name)


@pytest.mark.parametrize("cc", HOST_BUILDS, ids=lambda c: c.name)
def test_host_gnu_dialect_builds(cc: cbuild.Compiler, setup: dict) -> None:
    _assert_host_build_bit_exact(cc, setup)


A53_BUILDS = [cbuild.a53_gcc("-std=c99", "-O0"), cbuild.a53_gcc("-std=c99", "-O2"),
              cbuild.a53_gcc("-std=gnu11", "-O3"), cbuild.a53_clang("-std=gnu11", "-O3"),
              # x86's dense kernels (one 32-output pass per tile, 1 input per iteration) on AArch64
              cbuild.a53_gcc("-std=c99", "-O2", "-DRAJS_POLICY_DENSE_TILE=32", "-DRAJS_POLICY_DENSE_UNROLL=1")]


def qemu_rows(x: np.ndarray, every: int = 8, edge_rows: int = 2_000) -> np.ndarray:
    """The rows a non-default aarch64 build runs under qemu, to keep the suite's time (the whole set is a
    minute per build): every `every`-th row (flights, plausible and log-uniform magnitudes alike), every row
    with a NaN or an infinity, and the whole observation-clip block at the end."""
    special = ~np.isfinite(x).all(axis=1)
    return np.union1d(np.union1d(np.arange(0, len(x), every), np.flatnonzero(special)),
                      np.arange(len(x) - edge_rows, len(x)))


@pytest.mark.parametrize("cc", A53_BUILDS, ids=lambda c: c.name)
def test_aarch64_qemu_bit_exact(cc: cbuild.Compiler, setup: dict) -> None:
    require_tools(cc.cmd[0], "qemu-aarch64")
    exe = cbuild.build_vecrun(setup["src"], PREFIX, setup["tmp"] / cc.name.replace(" ", "_") / "vecrun", cc)
    # the whole input set on the default build (-O2), an eighth of it plus every special row on the others
    idx = np.arange(len(setup["x"])) if cc.name == A53_BUILDS[1].name else qemu_rows(setup["x"])
    y, rc = cbuild.run_vecrun(exe, setup["x"][idx], 4, aarch64=True)
    assert (rc == setup["grc"][idx]).all()
    assert_bits_equal(y, setup["gy"][idx], f"{cc.name} under qemu -cpu cortex-a53")


@pytest.mark.parametrize("cc,std", [(cbuild.a53_gcc("-std=gnu11", "-O3"), "201112L gnu"),
                                    (cbuild.a53_clang("-std=gnu11", "-O3"), "201112L gnu"),
                                    (cbuild.a53_gcc("-O2"), "199901L strict")], ids=lambda c: getattr(c, "name", c))
def test_vecrun_builds_in_the_dialect_asked_for(cc: cbuild.Compiler, std: str, tmp_path: Path) -> None:
    """build_vecrun compiles the policy with STRICT + cc.flags: the GNU-dialect qemu runs must really be gnu11."""
    require_tools(cc.cmd[0])
    probe = tmp_path / "probe.c"
    probe.write_text("#ifdef __STRICT_ANSI__\nconst char *probe_std = \"strict\";\n#else\n"
                     "const char *probe_std = \"gnu\";\n#endif\nlong probe_version = __STDC_VERSION__;\n")
    cbuild.compile_object(cc, probe, tmp_path / "probe.o", cbuild.STRICT + ("-save-temps=obj",))
    pre = (tmp_path / "probe.i").read_text()
    version, dialect = std.split()
    assert f"probe_version = {version}" in pre and f'probe_std = "{dialect}"' in pre, pre[-300:]


@pytest.mark.parametrize("cc", [cbuild.a53_gcc("-std=gnu11", "-O3"), cbuild.a53_clang("-std=gnu11", "-O3"),
                                cbuild.host_gcc("-std=gnu11", "-O3", "-march=x86-64-v3")], ids=lambda c: c.name)
def test_no_fma_instructions(cc: cbuild.Compiler, setup: dict) -> None:
    require_tools(cc.cmd[0])
    asm = setup["tmp"] / (cc.name.replace(" ", "_") + ".s")
    cbuild.run([*cc.cmd, *cc.flags, "-S", str(setup["src"] / f"{PREFIX}.c"), "-o", str(asm)])
    text = asm.read_text()
    for ins in ("fmadd", "fmsub", "fnmadd", "fnmsub", "fmla", "fmls", "vfmadd", "vfnmadd", "vfmsub"):
        assert f"\t{ins}" not in text, f"{cc.name}: found {ins} in the generated assembly"
    assert ("fmul" in text or "mulps" in text or "mulss" in text)


STRICT_BUILDS = [cbuild.host_gcc("-O2"), cbuild.host_clang("-O2"), cbuild.a53_gcc("-O2"), cbuild.a53_clang("-O2"),
                 cbuild.host_gcc("-O2", "-ffreestanding"), cbuild.a53_gcc("-O2", "-ffreestanding"),
                 cbuild.host_clang("-O2", "-ffreestanding")]


@pytest.mark.parametrize("cc", STRICT_BUILDS, ids=lambda c: c.name)
def test_strict_warning_free_and_no_undefined_symbols(cc: cbuild.Compiler, setup: dict) -> None:
    require_tools(cc.cmd[0], "nm")
    obj = setup["tmp"] / (cc.name.replace(" ", "_") + ".o")
    p = cbuild.compile_object(cc, setup["src"] / f"{PREFIX}.c", obj, cbuild.STRICT)
    assert p.stderr == "", p.stderr
    undefined = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True).stdout
    assert undefined.strip() == "", f"{cc.name}: undefined symbols {undefined}"
    defined = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
    assert not any(ln.split()[1] in "BbDdCc" for ln in defined.splitlines() if len(ln.split()) == 3), \
        f"{cc.name}: writable globals present:\n{defined}"


ASSOC = ("-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math")
REFUSED = [(cbuild.host_gcc("-O2", "-ffast-math"), "fast-math"), (cbuild.host_clang("-O2", "-ffast-math"), "fast-math"),
           (cbuild.host_gcc("-O2", "-ffinite-math-only"), "finite-math-only"),
           (cbuild.host_clang("-O2", "-ffinite-math-only"), "finite-math-only"),
           (cbuild.a53_gcc("-O2", "-ffinite-math-only"), "finite-math-only"),
           (cbuild.host_gcc("-O2", *ASSOC), "associative-math"),
           (cbuild.host_gcc("-O2", "-funsafe-math-optimizations"), "unsafe-math-optimizations"),
           (cbuild.host_gcc("-O2", "-freciprocal-math"), "reciprocal-math")]


@pytest.mark.parametrize("cc,needle", REFUSED, ids=lambda c: c.name if isinstance(c, cbuild.Compiler) else "")
def test_value_changing_flags_refused(cc: cbuild.Compiler, needle: str, setup: dict) -> None:
    require_tools(cc.cmd[0])
    p = subprocess.run([*cc.cmd, *cc.flags, "-c", str(setup["src"] / f"{PREFIX}.c"), "-o", "/dev/null"],
                       capture_output=True, text=True)
    assert p.returncode != 0 and "#error" in p.stderr and needle in p.stderr, p.stderr


# clang defines no macro for these: the float_control / fp reassociate pragmas keep the code as written.
@pytest.mark.parametrize("cc", [cbuild.host_clang("-O3", "-march=x86-64-v3", *ASSOC),
                                cbuild.host_clang("-O3", "-march=x86-64-v3", "-freciprocal-math"),
                                cbuild.host_clang("-O3", "-march=x86-64-v3", "-funsafe-math-optimizations")],
                         ids=lambda c: c.name)
def test_clang_reassociation_flags_neutralised(cc: cbuild.Compiler, setup: dict) -> None:
    _assert_host_build_bit_exact(cc, setup)


@pytest.mark.parametrize("cc", [cbuild.host_gcc("-std=gnu11", "-O2", "-march=sapphirerapids"),   # avx512fp16
                                cbuild.a53_gcc("-std=gnu11", "-O2", "-mcpu=cortex-a55")],       # FP16 arithmetic
                         ids=lambda c: c.name)
def test_fp16_targets_accepted(cc: cbuild.Compiler, setup: dict, tmp_path: Path) -> None:
    """FLT_EVAL_METHOD is 16 there (it only concerns _Float16): the source must still build."""
    require_tools(cc.cmd[0])
    probe = tmp_path / "probe.c"
    probe.write_text("#include <float.h>\nint probe = FLT_EVAL_METHOD;\n")
    assert "probe = 16" in cbuild.run([*cc.cmd, *cc.flags, "-E", str(probe)]).stdout
    p = cbuild.run([*cc.cmd, *cc.flags, *cbuild.STRICT[1:], "-c", str(setup["src"] / f"{PREFIX}.c"), "-o", "/dev/null"])
    assert p.stderr == ""


def test_clang_fp_contract_fast_is_a_documented_limit(setup: dict) -> None:
    """clang -ffp-contract=fast overrides the in-source pragmas (no macro to refuse it): documented as
    unsupported, and the CMake library target pins -ffp-contract=off. If this starts failing, clang began
    honouring the pragmas: update the docs."""
    require_tools("clang")
    cc = cbuild.host_clang("-O3", "-march=x86-64-v3", "-ffp-contract=fast")
    asm = cbuild.run([*cc.cmd, *cc.flags, "-S", str(setup["src"] / f"{PREFIX}.c"), "-o", "-"]).stdout
    assert "vfmadd" in asm
    for f in (setup["src"] / f"{PREFIX}.h", setup["src"] / f"{PREFIX}.c", REPO / "docs" / "export.md",
              REPO / "embedded_c" / "README.md"):
        assert "-ffp-contract=fast" in f.read_text(), f
    cm = (REPO / "embedded_c" / "CMakeLists.txt").read_text()
    assert re.search(r"target_compile_options\(rajs_policy PRIVATE[^)]*-ffp-contract=off", cm)


@pytest.mark.parametrize("cc", [None, cbuild.host_gcc("-std=gnu11", "-O3", "-march=x86-64-v3"),
                                cbuild.host_clang("-std=gnu11", "-O3", "-march=x86-64-v3")],
                         ids=lambda c: c.name if c else "gcc -O2 strict")
def test_nan_inf_at_run_time(cc: cbuild.Compiler | None, setup: dict, tmp_path: Path) -> None:
    g = setup["graph"]
    pol = setup["policy"]
    if cc is not None:
        require_tools(cc.cmd[0])
    lib = host_lib(g, tmp_path, cc=cc, step=cgen.StepInfo.from_spec(pol.spec))
    base = pol.obs_mean.numpy().copy()
    for bad in (np.nan, np.inf, -np.inf):
        for j in (0, g.in_dim - 1):
            x = base.copy()
            x[j] = bad
            y, rc = lib.forward(x)
            assert rc == 1 and (y == 0).all()          # documented safe value: zeros
    s = lib.new_states(1)
    lib.reset(s, np.ones(1, bool))
    obs = base[None, :13].copy()
    cmd0, rc0 = lib.step(s, obs, np.ones(1, bool))
    assert rc0[0] == 0
    obs[0, 4] = np.nan
    cmd1, rc1 = lib.step(s, obs, np.ones(1, bool))
    assert rc1[0] == 1 and np.array_equal(cmd1, cmd0)   # holds the last applied command (delta a = 0)


def test_accuracy_against_torch_and_onnxruntime(setup: dict) -> None:
    pol, x = setup["policy"], setup["x"]
    ok = setup["grc"] == 0
    with torch.no_grad():
        ref = pol.module().eval()(torch.from_numpy(x)).numpy()
    y = setup["gy"]
    err = np.abs(y[ok] - ref[ok])
    ulp = onnx_export.ulp_error(y[ok], ref[ok])
    print("vs torch: max abs per output", err.max(axis=0), "max ULP per output", ulp.max(axis=0))
    assert err.max() <= 1e-5
    xs = x[ok][:3000]
    ort = onnx_export.ort_run(setup["model"], xs)
    e2 = np.abs(y[ok][:3000] - ort)
    print("vs onnxruntime: max abs per output", e2.max(axis=0), "max ULP", onnx_export.ulp_error(y[ok][:3000], ort).max(axis=0))
    assert e2.max() <= 1e-5


def test_the_qemu_subset_keeps_every_special_row(setup: dict) -> None:
    x = setup["x"]
    idx = qemu_rows(x)
    special = np.flatnonzero(~np.isfinite(x).all(axis=1))
    huge = np.flatnonzero((np.abs(np.nan_to_num(x)) > 1e6).any(axis=1))
    assert special.size >= 600 and np.isin(special, idx).all() and np.isin(huge, idx).sum() > huge.size / 10
    assert np.isin(np.arange(len(x) - 2_000, len(x)), idx).all() and len(x) / 10 < idx.size < len(x) / 4
