"""Read an ONNX graph into the exporter's layer list (the IR the C generator and the golden reference share).

Supported: one float32 input of static shape (n,) or (1, n), a single chain of Gemm, MatMul(+Add),
Add/Sub/Mul/Div with a constant operand, Tanh, Relu, LeakyRelu, Sigmoid, Clip, Constant, and the shape
no-ops Identity, Flatten and Reshape to the same size. ONNX functions (torch's dynamo exporter) are
inlined first. Anything else raises GraphError naming the node, its op and the reason.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Union

import numpy as np
import onnx
from onnx import numpy_helper


class GraphError(ValueError):
    """The ONNX file cannot be exported; the message names the file or node and the reason."""


@dataclass(frozen=True)
class Dense:
    """y[j] = b[j] (or +0.0) then + w[j][i]*x[i] for i = 0..in-1, in index order."""

    name: str
    weight: np.ndarray          # (out, in) float32
    bias: np.ndarray | None     # (out,) float32

    @property
    def n_in(self) -> int:
        return int(self.weight.shape[1])

    @property
    def n_out(self) -> int:
        return int(self.weight.shape[0])


@dataclass(frozen=True)
class Binary:
    """y = x OP c (or c OP x when const_first); c has one value or one per element."""

    name: str
    op: str                     # Add, Sub, Mul, Div
    const: np.ndarray           # (1,) or (n,) float32
    const_first: bool


@dataclass(frozen=True)
class Unary:
    name: str
    op: str                     # Tanh, Relu, LeakyRelu, Sigmoid
    alpha: float = 0.0          # LeakyRelu slope (a float32 value)


@dataclass(frozen=True)
class Clip:
    name: str
    lo: float | None            # float32 values
    hi: float | None


Op = Union[Dense, Binary, Unary, Clip]


@dataclass(frozen=True)
class Graph:
    ops: tuple[Op, ...]
    in_dim: int
    out_dim: int
    opset: int
    producer: str
    sha256: str                 # of the serialized model as read

    @property
    def max_width(self) -> int:
        w = [self.in_dim, self.out_dim] + [op.n_out for op in self.ops if isinstance(op, Dense)]
        return max(w)

    @property
    def macs(self) -> int:
        return sum(op.n_in * op.n_out for op in self.ops if isinstance(op, Dense))


_BINARY = ("Add", "Sub", "Mul", "Div")
_UNARY = ("Tanh", "Relu", "LeakyRelu", "Sigmoid")


def _err(node: onnx.NodeProto, reason: str) -> GraphError:
    return GraphError(f"node {node.name or '<unnamed>'!r} ({node.op_type}): {reason}")


def _attrs(node: onnx.NodeProto) -> dict[str, object]:
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def _constant_value(node: onnx.NodeProto) -> np.ndarray:
    a = node.attribute[0] if len(node.attribute) == 1 else None
    if a is None:
        raise _err(node, "Constant needs exactly one value attribute")
    if a.name == "value":
        return numpy_helper.to_array(a.t)
    if a.name == "value_float":
        return np.array(a.f, dtype=np.float32)
    if a.name == "value_floats":
        return np.array(list(a.floats), dtype=np.float32)
    if a.name == "value_int":
        return np.array(a.i, dtype=np.int64)
    if a.name == "value_ints":
        return np.array(list(a.ints), dtype=np.int64)
    raise _err(node, f"Constant attribute {a.name!r} is not supported")


def _f32(node: onnx.NodeProto, arr: np.ndarray, what: str) -> np.ndarray:
    if arr.dtype != np.float32:
        raise _err(node, f"{what} must be float32, got {arr.dtype}")
    if not np.all(np.isfinite(arr)):
        raise _err(node, f"{what} holds NaN or Inf")
    return np.ascontiguousarray(arr)


def _static_shape(vi: onnx.ValueInfoProto, what: str) -> tuple[int, ...]:
    t = vi.type.tensor_type
    if t.elem_type != onnx.TensorProto.FLOAT:
        raise GraphError(f"{what} {vi.name!r}: must be float32, got {onnx.TensorProto.DataType.Name(t.elem_type)}")
    if not t.HasField("shape"):
        raise GraphError(f"{what} {vi.name!r}: has no shape (static shapes required)")
    dims = []
    for i, d in enumerate(t.shape.dim):
        if not d.HasField("dim_value"):
            raise GraphError(f"{what} {vi.name!r}: dimension {i} is dynamic "
                             f"({d.dim_param or 'unknown'}); static shapes required")
        dims.append(int(d.dim_value))
    return tuple(dims)


def _vector_shape(shape: tuple[int, ...], what: str) -> int:
    if len(shape) == 1 or (len(shape) == 2 and shape[0] == 1):
        return int(shape[-1])
    raise GraphError(f"{what}: shape {shape} is not (n,) or (1, n) (batch size 1)")


def _broadcast_const(node: onnx.NodeProto, c: np.ndarray, shape: tuple[int, ...]) -> tuple[np.ndarray, tuple[int, ...]]:
    n = shape[-1] if shape else 1
    try:
        out_shape = np.broadcast_shapes(c.shape, shape)
    except ValueError:
        raise _err(node, f"constant of shape {c.shape} does not broadcast against {shape}") from None
    if int(np.prod(out_shape)) != int(np.prod(shape)):
        raise _err(node, f"constant of shape {c.shape} would grow the tensor {shape} to {out_shape}")
    flat = c.reshape(-1)
    if flat.size not in (1, n):
        raise _err(node, f"constant of shape {c.shape} is neither a scalar nor one value per element ({n})")
    return np.ascontiguousarray(flat), tuple(out_shape)


def load_model(path: str | Path) -> tuple[onnx.ModelProto, str]:
    path = Path(path)
    if not path.is_file():
        raise GraphError(f"{path}: no such ONNX file")
    data = path.read_bytes()
    try:
        model = onnx.load_model_from_string(data)
    except Exception as e:
        raise GraphError(f"{path}: not a readable ONNX file (corrupt or truncated?): {type(e).__name__}") from None
    return model, hashlib.sha256(data).hexdigest()


def read_file(path: str | Path) -> Graph:
    model, sha = load_model(path)
    try:
        return read_model(model, sha)
    except GraphError as e:
        raise GraphError(f"{path}: {e}") from None


def read_model(model: onnx.ModelProto, sha256: str | None = None) -> Graph:
    """Validate and convert; raises GraphError. Inlines local ONNX functions before walking."""
    if sha256 is None:
        sha256 = hashlib.sha256(model.SerializeToString()).hexdigest()
    if any(t.data_location == onnx.TensorProto.EXTERNAL for t in model.graph.initializer):
        raise GraphError("weights live in an external-data sidecar; save the model as one self-contained file")
    try:
        onnx.checker.check_model(model)
    except Exception as e:
        raise GraphError(f"fails onnx.checker: {str(e).splitlines()[0]}") from None
    if model.functions:
        from onnx import inliner
        model = inliner.inline_local_functions(model)
    opset = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), 0)
    g = model.graph
    consts: dict[str, np.ndarray] = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    inputs = [vi for vi in g.input if vi.name not in consts]
    if len(inputs) != 1:
        raise GraphError(f"graph must have exactly one non-constant input, has {len(inputs)}")
    if len(g.output) != 1:
        raise GraphError(f"graph must have exactly one output, has {len(g.output)}")
    in_shape = _static_shape(inputs[0], "input")
    in_dim = _vector_shape(in_shape, f"input {inputs[0].name!r}")
    out_decl = _static_shape(g.output[0], "output")

    cur, shape = inputs[0].name, in_shape
    ops: list[Op] = []
    pending_matmul: Dense | None = None   # a MatMul waiting for its bias Add

    def flush() -> None:
        nonlocal pending_matmul
        if pending_matmul is not None:
            ops.append(pending_matmul)
            pending_matmul = None

    for node in g.node:
        if node.domain not in ("", "ai.onnx"):
            raise _err(node, f"op from domain {node.domain!r} is not supported")
        if node.op_type == "Constant":
            consts[node.output[0]] = _constant_value(node)
            continue
        ins = [i for i in node.input]
        dyn = [i for i in ins if i and i not in consts]
        if not dyn:
            # Constant-only subgraph: fold the few shape ops an exporter may leave behind.
            if node.op_type == "Identity":
                consts[node.output[0]] = consts[ins[0]]
            elif node.op_type == "Transpose":
                perm = _attrs(node).get("perm")
                consts[node.output[0]] = np.ascontiguousarray(np.transpose(consts[ins[0]], perm))
            elif node.op_type == "Reshape" and len(ins) == 2:
                consts[node.output[0]] = consts[ins[0]].reshape([int(v) for v in consts[ins[1]]])
            else:
                raise _err(node, "operating on constants only is not supported (fold it before export)")
            continue
        if dyn != [cur] or ins.count(cur) != 1:
            raise _err(node, f"graph is not a single chain from the input (consumes {dyn}, expected {cur!r})")
        if len(node.output) != 1:
            raise _err(node, "nodes with several outputs are not supported")
        op = node.op_type
        at = _attrs(node)
        n = shape[-1] if shape else 1
        if op == "Add" and pending_matmul is not None and pending_matmul.bias is None:
            other = ins[1] if ins[0] == cur else ins[0]
            c = _f32(node, consts[other], "bias")
            if c.size == pending_matmul.n_out and c.shape in ((n,), (1, n)):
                pending_matmul = Dense(pending_matmul.name + "+" + (node.name or "Add"), pending_matmul.weight,
                                       np.ascontiguousarray(c.reshape(-1)))
                shape = np.broadcast_shapes(shape, c.shape)
                flush()
                cur = node.output[0]
                continue
        flush()
        if op == "Gemm":
            if ins[0] != cur:
                raise _err(node, "the input must be Gemm's A operand")
            if int(at.get("transA", 0)) != 0:
                raise _err(node, "attribute transA=1 is not supported")
            if float(at.get("alpha", 1.0)) != 1.0:
                raise _err(node, f"attribute alpha={at['alpha']} is not supported (only 1.0)")
            if len(shape) != 2 or shape[0] != 1:
                raise _err(node, f"input shape {shape} is not (1, n)")
            b = _f32(node, consts[ins[1]], "B")
            w = b if int(at.get("transB", 0)) else b.T
            if w.ndim != 2 or w.shape[1] != n:
                raise _err(node, f"B of shape {b.shape} does not match input width {n}")
            bias = None
            if len(ins) > 2 and ins[2]:
                c = _f32(node, consts[ins[2]], "C")
                n_out = int(w.shape[0])
                if c.shape not in ((), (1,), (1, 1), (n_out,), (1, n_out)):
                    raise _err(node, f"C of shape {c.shape} does not broadcast to (1, {n_out})")
                beta = np.float32(at.get("beta", 1.0))
                # beta is folded into the bias in float32 (one rounding), documented in docs/export.md
                bias = np.ascontiguousarray(np.broadcast_to(c.reshape(-1) * beta, (w.shape[0],)), dtype=np.float32)
            ops.append(Dense(node.name or "Gemm", np.ascontiguousarray(w, dtype=np.float32), bias))
            shape = (1, int(w.shape[0]))
        elif op == "MatMul":
            if ins[0] != cur:
                raise _err(node, "the input must be MatMul's first operand")
            if len(shape) not in (1, 2) or (len(shape) == 2 and shape[0] != 1):
                raise _err(node, f"input shape {shape} is not (n,) or (1, n)")
            b = _f32(node, consts[ins[1]], "B")
            if b.ndim != 2 or b.shape[0] != n:
                raise _err(node, f"B of shape {b.shape} does not match input width {n}")
            pending_matmul = Dense(node.name or "MatMul", np.ascontiguousarray(b.T), None)
            shape = shape[:-1] + (int(b.shape[1]),)
        elif op in _BINARY:
            other = ins[1] if ins[0] == cur else ins[0]
            c, shape = _broadcast_const(node, _f32(node, consts[other], "constant operand"), shape)
            ops.append(Binary(node.name or op, op, c, const_first=(ins[0] != cur)))
        elif op in _UNARY:
            alpha = float(np.float32(at.get("alpha", 0.01))) if op == "LeakyRelu" else 0.0
            if not np.isfinite(alpha):
                raise _err(node, f"attribute alpha={alpha} is not finite")
            ops.append(Unary(node.name or op, op, alpha))
        elif op == "Clip":
            if opset < 11 or ("min" in at or "max" in at):
                lo, hi = at.get("min"), at.get("max")
            else:
                lo = hi = None
                for k, nm in ((1, "min"), (2, "max")):
                    if len(ins) > k and ins[k]:
                        v = consts[ins[k]]
                        if v.dtype != np.float32:
                            raise _err(node, f"{nm} must be float32, got {v.dtype}")
                        if v.size != 1:
                            raise _err(node, f"{nm} must be a scalar, has shape {v.shape}")
                        if k == 1:
                            lo = float(v.reshape(-1)[0])
                        else:
                            hi = float(v.reshape(-1)[0])
            lo = None if lo is None else float(np.float32(lo))
            hi = None if hi is None else float(np.float32(hi))
            # An infinite bound on its own side is no bound; NaN or a bound at the wrong infinity is refused.
            if (lo is not None and np.isnan(lo)) or (hi is not None and np.isnan(hi)):
                raise _err(node, f"min {lo} / max {hi}: a bound is NaN")
            if lo == float("inf") or hi == float("-inf"):
                raise _err(node, f"min {lo} / max {hi}: the bound would clip every value to infinity")
            lo = None if lo == float("-inf") else lo
            hi = None if hi == float("inf") else hi
            if lo is not None and hi is not None and lo > hi:
                raise _err(node, f"min {lo} > max {hi}")
            ops.append(Clip(node.name or op, lo, hi))
        elif op == "Identity":
            pass
        elif op == "Flatten":
            axis = int(at.get("axis", 1))
            axis = axis + len(shape) if axis < 0 else axis
            shape = (int(np.prod(shape[:axis])), int(np.prod(shape[axis:])))
        elif op == "Reshape":
            if len(ins) < 2 or ins[1] not in consts:
                raise _err(node, "the target shape must be a constant")
            target = [int(v) for v in consts[ins[1]].reshape(-1)]
            target = [shape[i] if v == 0 and i < len(shape) else v for i, v in enumerate(target)]
            if target.count(-1) == 1:
                known = int(np.prod([v for v in target if v != -1]))
                target[target.index(-1)] = int(np.prod(shape)) // max(known, 1)
            if int(np.prod(target)) != int(np.prod(shape)) or any(v < 0 for v in target):
                raise _err(node, f"Reshape from {shape} to {target} changes the size")
            shape = tuple(target)
        else:
            raise _err(node, "op is not supported by the C exporter")
        if shape and int(np.prod(shape)) != shape[-1]:
            raise _err(node, f"result shape {shape} is not a single vector")
        cur = node.output[0]
    flush()
    if g.output[0].name != cur:
        raise GraphError(f"output {g.output[0].name!r} is not the end of the chain ({cur!r})")
    if tuple(out_decl) != tuple(shape):
        raise GraphError(f"output {g.output[0].name!r}: declared shape {out_decl} but the graph computes {shape}")
    out_dim = _vector_shape(tuple(shape), f"output {g.output[0].name!r}")
    return Graph(tuple(ops), in_dim, out_dim, int(opset), f"{model.producer_name} {model.producer_version}".strip(),
                 sha256)


def canonical_sha256(graph: Graph) -> str:
    """sha256 of the network the graph computes, independent of how the ONNX bytes were written: input
    and output widths, then per op its kind, operator, shapes, float32 tensors (raw bytes, C order) and
    scalar attributes. Node names, producer, opset and serialization order of unused fields are left out,
    so two exporters (or exporter versions) that write the same network give the same digest."""
    h = hashlib.sha256()

    def put(tag: str, value: object) -> None:
        h.update(f"{tag}={value!r};".encode())

    put("in_dim", graph.in_dim)
    put("out_dim", graph.out_dim)
    for op in graph.ops:
        put("kind", type(op).__name__)
        if isinstance(op, Dense):
            arrays = {"weight": op.weight, "bias": op.bias}
        elif isinstance(op, Binary):
            arrays = {"const": op.const}
            put("op", op.op)
            put("const_first", bool(op.const_first))
        elif isinstance(op, Unary):
            arrays = {}
            put("op", op.op)
            put("alpha", float(np.float32(op.alpha)).hex())
        else:
            arrays = {}
            put("lo", None if op.lo is None else float(np.float32(op.lo)).hex())
            put("hi", None if op.hi is None else float(np.float32(op.hi)).hex())
        for name, arr in arrays.items():
            if arr is None:
                put(name, None)
                continue
            a = np.ascontiguousarray(arr, dtype="<f4")      # little-endian float32 on any host
            put(name + ".shape", tuple(int(d) for d in a.shape))
            h.update(a.tobytes())
    return h.hexdigest()
