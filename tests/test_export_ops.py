"""Each supported ONNX op: the graph reader, the generated C (bit-exact with the golden reference)
and onnxruntime (accuracy); exporter front ends (dynamo, legacy, hand-built, ONNX functions); bad graphs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from export import graph as G, onnx_export, tanh_approx
from tests.export_helpers import check_c_matches_golden, mlp_model


def _ort(model: onnx.ModelProto, x: np.ndarray) -> np.ndarray:
    return onnx_export.ort_run(model, x)


def _single(op: str, attrs: dict | None = None, consts: list[tuple[str, np.ndarray]] = (), n: int = 8,
            order: list[str] | None = None, opset: int = 17, in_shape: list[int] | None = None) -> onnx.ModelProto:
    inits = [numpy_helper.from_array(v, k) for k, v in consts]
    node = helper.make_node(op, order or ["x"] + [k for k, _ in consts], ["y"], name=f"the_{op.lower()}", **(attrs or {}))
    shape = in_shape or [1, n]
    g = helper.make_graph([node], "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, shape)], inits)
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)])


def _x(n: int, rows: int = 3000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(rows, n)) * 4
    x[:200] = rng.choice([0.0, -0.0, 1e-45, -1e-40, 30.0, -30.0, 1e-5, 7.9, -7.91], size=(200, n))
    return x.astype(np.float32)


def _check(model: onnx.ModelProto, tmp: Path, what: str, tol: float = 1e-6) -> None:
    g = G.read_model(model)
    x = _x(g.in_dim)
    y = check_c_matches_golden(g, x, tmp, what)
    ref = _ort(model, x)
    fin = np.isfinite(ref).all(axis=1)      # where onnxruntime overflows, the C reports an error instead
    assert fin.mean() > 0.9
    assert (y[~fin] == 0).all()
    err = np.max(np.abs(y[fin] - ref[fin]))
    print(f"{what}: max abs vs onnxruntime {err:.2e}")
    scale = max(1.0, float(np.max(np.abs(ref[fin]))))   # tolerance relative to the output magnitude
    assert err <= tol * scale, f"{what}: {err} vs onnxruntime (scale {scale})"


V = np.linspace(-1.5, 2.5, 8).astype(np.float32) + 3.0
S = np.array([0.37], np.float32)


@pytest.mark.parametrize("op", ["Add", "Sub", "Mul", "Div"])
@pytest.mark.parametrize("first", [False, True])
@pytest.mark.parametrize("const", ["vec", "scalar"])
def test_binary_with_constant(op: str, first: bool, const: str, tmp_path: Path) -> None:
    c = V if const == "vec" else S
    order = ["c", "x"] if first else ["x", "c"]
    _check(_single(op, consts=[("c", c)], order=order), tmp_path, f"{op} {const} first={first}", tol=0)


@pytest.mark.parametrize("op,attrs,tol", [("Tanh", {}, 1e-6), ("Relu", {}, 0), ("LeakyRelu", {"alpha": 0.2}, 0),
                                          ("LeakyRelu", {}, 0), ("Sigmoid", {}, 1e-6), ("Identity", {}, 0)])
def test_unary(op: str, attrs: dict, tol: float, tmp_path: Path) -> None:
    _check(_single(op, attrs), tmp_path, op, tol)


def test_clip_inputs_and_attributes(tmp_path: Path) -> None:
    lo, hi = np.array(-0.5, np.float32), np.array(1.25, np.float32)
    _check(_single("Clip", consts=[("lo", lo), ("hi", hi)]), tmp_path / "a", "Clip(min, max)", 0)
    _check(_single("Clip", order=["x", "", "hi"], consts=[("hi", hi)]), tmp_path / "b", "Clip(max only)", 0)
    _check(_single("Clip", {"min": -2.0, "max": 0.5}, opset=6), tmp_path / "c", "Clip opset 6 attrs", 0)


def test_clip_infinite_bounds_and_nonfinite_attributes(tmp_path: Path) -> None:
    inf = float("inf")
    g = G.read_model(_single("Clip", {"min": -inf, "max": inf}, opset=6))
    assert (g.ops[0].lo, g.ops[0].hi) == (None, None)
    _check(_single("Clip", {"min": -inf, "max": 0.5}, opset=6), tmp_path / "a", "Clip opset 6 (-inf, 0.5]", 0)
    lo, hi = np.array(-np.inf, np.float32), np.array(np.inf, np.float32)
    g = G.read_model(_single("Clip", consts=[("lo", lo), ("hi", hi)]))
    assert (g.ops[0].lo, g.ops[0].hi) == (None, None)
    _check(_single("Clip", consts=[("lo", np.array(-1.0, np.float32)), ("hi", hi)]), tmp_path / "b", "Clip [-1, inf)", 0)
    for attrs in ({"min": float("nan")}, {"min": inf}, {"max": -inf}):
        with pytest.raises(G.GraphError, match="'the_clip' \\(Clip\\)"):
            G.read_model(_single("Clip", attrs, opset=6))
    with pytest.raises(G.GraphError, match="'the_leakyrelu' \\(LeakyRelu\\): attribute alpha=nan"):
        G.read_model(_single("LeakyRelu", {"alpha": float("nan")}))


@pytest.mark.parametrize("gemm,trans_b", [(True, 1), (True, 0), (False, 0)])
@pytest.mark.parametrize("act", ["Tanh", "Relu"])
def test_mlp_layers_any_size(gemm: bool, trans_b: int, act: str, tmp_path: Path) -> None:
    # Sizes that exercise full tiles, remainder tiles and a tile narrower than one vector.
    _check(mlp_model([7, 37, 16, 3], act=act, gemm=gemm, trans_b=trans_b), tmp_path, f"mlp gemm={gemm} tB={trans_b}", 2e-6)


def test_gemm_beta_and_matmul_without_bias(tmp_path: Path) -> None:
    w = np.random.default_rng(1).normal(size=(5, 6)).astype(np.float32)
    b = np.arange(6, dtype=np.float32)
    m = _single("Gemm", {"beta": 0.5}, consts=[("W", w), ("B", b)], in_shape=[1, 5])
    m.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 6
    _check(m, tmp_path / "a", "Gemm beta", 1e-5)
    m = _single("MatMul", consts=[("W", w)], in_shape=[1, 5])
    m.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 6
    _check(m, tmp_path / "b", "MatMul without Add", 1e-5)


def test_constant_flatten_reshape_and_rank1(tmp_path: Path) -> None:
    nodes = [helper.make_node("Constant", [], ["k"], value=numpy_helper.from_array(V)),
             helper.make_node("Constant", [], ["shp"], value=numpy_helper.from_array(np.array([1, -1], np.int64))),
             helper.make_node("Reshape", ["x", "shp"], ["r"], name="reshape"),
             helper.make_node("Flatten", ["r"], ["f"], name="flatten"),
             helper.make_node("Mul", ["f", "k"], ["y"], name="mul")]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [8])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 8])])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    gr = G.read_model(m)
    x = _x(8)
    y = check_c_matches_golden(gr, x, tmp_path, "Constant/Reshape/Flatten")
    np.testing.assert_array_equal(y[:50], np.stack([r * V for r in x[:50]]).astype(np.float32))


def test_onnx_functions_are_inlined(tmp_path: Path) -> None:
    fn = helper.make_function("local", "Layer", ["a", "w", "b"], ["o"],
                              [helper.make_node("Gemm", ["a", "w", "b"], ["g"], transB=1),
                               helper.make_node("Tanh", ["g"], ["o"])], [helper.make_opsetid("", 17)])
    rng = np.random.default_rng(2)
    inits = [numpy_helper.from_array(rng.normal(size=(4, 8)).astype(np.float32), "W"),
             numpy_helper.from_array(rng.normal(size=4).astype(np.float32), "B")]
    g = helper.make_graph([helper.make_node("Layer", ["x", "W", "B"], ["y"], domain="local", name="layer0")], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 8])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4])], inits)
    m = helper.make_model(g, functions=[fn], opset_imports=[helper.make_opsetid("", 17), helper.make_opsetid("local", 1)])
    _check(m, tmp_path, "ONNX function", 5e-6)


@pytest.mark.parametrize("dynamo", [True, False])
def test_torch_exporters(dynamo: bool, tmp_path: Path) -> None:
    from train import policy as P
    pol = P.untrained(P.PolicySpec(hidden=(24, 20), activation="tanh"), seed=4)
    model = onnx_export.to_onnx(pol, dynamo=dynamo)
    assert onnx_export.compare(pol, model) < 1e-5
    f = tmp_path / "p.onnx"
    onnx_export.save(model, f)
    assert [p.name for p in tmp_path.iterdir()] == ["p.onnx"]          # no external-data sidecar
    _check(onnx.load(f), tmp_path / "c", f"torch export dynamo={dynamo}", 1e-5)


def test_tanh_accuracy_documented() -> None:
    acc = tanh_approx.accuracy()
    assert acc["max_abs"] <= tanh_approx.MAX_ABS_ERROR and acc["max_ulp"] <= tanh_approx.MAX_ULP_ERROR
    assert acc["max_abs"] > 0.5 * tanh_approx.MAX_ABS_ERROR     # the documented figure is not stale


# ---------------------------------------------------------------------------------------------- bad graphs
def test_unsupported_op_named() -> None:
    with pytest.raises(G.GraphError, match=r"node 'the_softmax' \(Softmax\): op is not supported"):
        G.read_model(_single("Softmax"))


def test_gemm_attributes_rejected_by_name() -> None:
    w = np.ones((8, 8), np.float32)
    with pytest.raises(G.GraphError, match="the_gemm.*alpha"):
        G.read_model(_single("Gemm", {"alpha": 2.0}, consts=[("W", w)]))
    with pytest.raises(G.GraphError, match="the_gemm.*transA"):
        G.read_model(_single("Gemm", {"transA": 1}, consts=[("W", w)]))


def test_gemm_bias_must_broadcast_to_one_row(tmp_path: Path) -> None:
    w = np.random.default_rng(3).normal(size=(3, 8)).astype(np.float32)
    for shape in [(3, 1), (3, 3), (2,), (1, 1, 3)]:
        with pytest.raises(G.GraphError, match="the_gemm.*C of shape"):
            G.read_model(_single("Gemm", {"transB": 1}, consts=[("W", w), ("C", np.ones(shape, np.float32))]))
    for shape in [(), (1,), (1, 1), (3,), (1, 3)]:
        m = _single("Gemm", {"transB": 1}, consts=[("W", w), ("C", np.full(shape, 0.25, np.float32))])
        m.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 3
        _check(m, tmp_path / str(len(shape)) / str(shape[-1] if shape else 0), f"Gemm C {shape}", 1e-5)


def test_dynamic_shape_rejected() -> None:
    m = _single("Tanh")
    m.graph.input[0].type.tensor_type.shape.dim[0].dim_param = "batch"
    with pytest.raises(G.GraphError, match="dimension 0 is dynamic"):
        G.read_model(m)


def test_mismatched_shapes_rejected() -> None:
    m = _single("Tanh")
    m.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 9
    with pytest.raises(G.GraphError, match="declared shape"):
        G.read_model(m)
    with pytest.raises(G.GraphError, match="the_gemm.*does not match input width"):
        G.read_model(_single("Gemm", consts=[("W", np.ones((5, 8), np.float32))]))
    with pytest.raises(G.GraphError, match="the_add.*does not broadcast"):
        G.read_model(_single("Add", consts=[("c", np.ones(1 * 8, np.float32)[:4].copy())]))
    shp = np.array([2, 4], np.int64)
    with pytest.raises(G.GraphError, match="reshape|Reshape"):
        G.read_model(_single("Reshape", consts=[("s", shp)]))


def test_branching_graph_rejected() -> None:
    nodes = [helper.make_node("Tanh", ["x"], ["a"], name="t"), helper.make_node("Add", ["a", "x"], ["y"], name="skip")]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 4])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4])])
    with pytest.raises(G.GraphError, match="'skip' \\(Add\\): graph is not a single chain"):
        G.read_model(helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)]))


def test_truncated_and_corrupt_onnx_files(tmp_path: Path) -> None:
    data = mlp_model([4, 8, 2]).SerializeToString()
    (tmp_path / "t.onnx").write_bytes(data[: len(data) - 40])
    with pytest.raises(G.GraphError, match="t.onnx"):
        G.read_file(tmp_path / "t.onnx")
    (tmp_path / "c.onnx").write_bytes(b"\xff\xfe not onnx" * 10)
    with pytest.raises(G.GraphError, match="c.onnx"):
        G.read_file(tmp_path / "c.onnx")
    with pytest.raises(G.GraphError, match="no such ONNX file"):
        G.read_file(tmp_path / "missing.onnx")


def test_node_names_cannot_escape_c_comments(tmp_path: Path) -> None:
    import subprocess
    from export import cgen
    m = mlp_model([4, 8, 2])
    m.graph.node[0].name = "g0 */ int rajs_injected = 1; /*"
    m.graph.node[1].name = "act\n#error injected"
    m.producer_name = "evil */ int rajs_injected2; /*"
    g = G.read_model(m)
    files = cgen.render(g)
    for text in files.values():
        assert "*/ int" not in text and "\n#error injected" not in text
    assert cgen.comment_safe(m.graph.node[0].name) == "g0 _/ int rajs_injected = 1_ /_"
    assert "(g0 _/ int rajs_injected = 1_ /_)" in files["rajs_policy.c"]
    check_c_matches_golden(g, _x(4, rows=300), tmp_path, "injection-named nodes")
    so = next((tmp_path / "build").glob("*.so"))
    syms = subprocess.run(["nm", str(so)], capture_output=True, text=True, check=True).stdout
    assert "rajs_injected" not in syms
