"""Helpers for the export tests (not a conftest: the tests import these explicitly)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from export import cbuild, cgen, golden
from export.graph import Graph

REPO = Path(__file__).resolve().parents[1]
DEFAULT_POLICY = REPO / "policies" / "shipped.pt"     # the shipped policy (an alias, policies/releases.json): the exporter's default
V1_POLICY = REPO / "policies" / "ppo-rajs-s.pt"       # a version-1 file (no input features): PPO-RAJS-S
GENERATED = REPO / "embedded_c" / "generated"


def require_tools(*tools: str) -> None:
    """Skip loudly when a toolchain piece is truly absent here; .ci/run installs all of them."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(f"TOOL MISSING: {', '.join(missing)} not installed (CI installs it; this test is NOT optional)")


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def assert_bits_equal(got: np.ndarray, want: np.ndarray, what: str) -> None:
    g, w = bits(got), bits(want)
    bad = np.flatnonzero((g != w).any(axis=-1) if g.ndim > 1 else (g != w))
    assert bad.size == 0, (f"{what}: {bad.size} of {len(g)} rows differ; first row {bad[0]}: "
                           f"{got[bad[0]]!r} vs golden {want[bad[0]]!r}")


def mlp_model(sizes: list[int], seed: int = 0, act: str = "Tanh", opset: int = 17, gemm: bool = True,
              trans_b: int = 1) -> onnx.ModelProto:
    """A hand-built MLP via onnx.helper: Gemm (or MatMul+Add) layers with an activation between them."""
    rng = np.random.default_rng(seed)
    nodes, inits = [], []
    cur = "x"
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        w = (rng.standard_normal((b, a)) / np.sqrt(a)).astype(np.float32)
        bias = (rng.standard_normal(b) * 0.1).astype(np.float32)
        if gemm:
            inits += [numpy_helper.from_array(w if trans_b else w.T.copy(), f"W{i}"),
                      numpy_helper.from_array(bias, f"B{i}")]
            nodes.append(helper.make_node("Gemm", [cur, f"W{i}", f"B{i}"], [f"h{i}"], name=f"gemm{i}", transB=trans_b))
        else:
            inits += [numpy_helper.from_array(w.T.copy(), f"W{i}"), numpy_helper.from_array(bias, f"B{i}")]
            nodes.append(helper.make_node("MatMul", [cur, f"W{i}"], [f"m{i}"], name=f"matmul{i}"))
            nodes.append(helper.make_node("Add", [f"m{i}", f"B{i}"], [f"h{i}"], name=f"add{i}"))
        cur = f"h{i}"
        if i < len(sizes) - 2:
            nodes.append(helper.make_node(act, [cur], [f"a{i}"], name=f"act{i}"))
            cur = f"a{i}"
    nodes.append(helper.make_node("Identity", [cur], ["y"], name="out"))
    g = helper.make_graph(nodes, "mlp", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, sizes[0]])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, sizes[-1]])], inits)
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)])


def host_lib(graph: Graph, tmp: Path, prefix: str = "rajs_policy", cc: cbuild.Compiler | None = None,
             step: cgen.StepInfo | None = None) -> cbuild.HostLib:
    files = cgen.render(graph, prefix, step=step)
    src = tmp / "src"
    src.mkdir(parents=True, exist_ok=True)
    for k, v in files.items():
        (src / k).write_text(v)
    so = cbuild.build_shared(src, prefix, tmp / "build" / f"lib{prefix}.so", cc or cbuild.host_gcc("-O2", *cbuild.STRICT),
                             step=step is not None)
    return cbuild.HostLib(so, prefix, graph.in_dim, graph.out_dim, step=step is not None,
                          feat_dim=cbuild.feature_state_dim(src, prefix) if step is not None else 0)


def check_c_matches_golden(graph: Graph, x: np.ndarray, tmp: Path, what: str) -> np.ndarray:
    """The host build (cffi) and the aarch64 gcc -O2 build under qemu -cpu cortex-a53 against the golden."""
    lib = host_lib(graph, tmp)
    y, rc = lib.forward_batch(x)
    gy, grc = golden.forward(graph, x)
    assert (rc == grc).all(), f"{what}: return codes differ"
    assert_bits_equal(y, gy, what)
    require_tools("aarch64-linux-gnu-gcc", "qemu-aarch64")
    from export import cbuild, cgen
    src = tmp / "a53src"
    src.mkdir(exist_ok=True)
    for k, v in cgen.render(graph, "rajs_policy").items():
        (src / k).write_text(v)
    exe = cbuild.build_vecrun(src, "rajs_policy", tmp / "a53" / "vecrun", cbuild.a53_gcc("-O2"))
    ya, rca = cbuild.run_vecrun(exe, x, graph.out_dim, aarch64=True)
    assert (rca == grc).all(), f"{what} (aarch64 under qemu): return codes differ"
    assert_bits_equal(ya, gy, f"{what} (aarch64 gcc -O2 under qemu)")
    return y


def baseline_observations(n_envs: int = 16, seed: int = 7, max_steps: int = 800) -> np.ndarray:
    """Observations recorded from baseline-controller flights in the plant (float64 -> float32)."""
    from sim.config import PlantConfig
    from sim.core import RocketCore
    core = RocketCore(PlantConfig(), num_envs=n_envs)
    obs = core.reset(seed=seed, episode_ids=np.arange(n_envs))
    rec = []
    mask = np.ones(n_envs, bool)
    for _ in range(max_steps):
        live = ~core.done
        rec.append(obs[live].copy())
        obs, _, _, _, info = core.step(np.zeros((n_envs, 4)), use_baseline=mask)
        if core.done.all():
            break
    return np.concatenate(rec).astype(np.float32)
