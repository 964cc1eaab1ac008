"""Policy file -> one self-contained ONNX file (normalizer, clip, MLP, action clip), checked against torch."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np
import onnx
import torch

from sim.atomic import atomic_write
from train.policy import Policy

# torch.onnx's registry logs one "torchvision is not installed. Skipping torchvision::..." warning per
# torchvision op on every export; irrelevant to an MLP policy.
_QUIET_LOGGERS = ("torch.onnx._internal.exporter._registration",)


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence the exporter's Python warnings and its registry's torchvision notices, for one export."""
    loggers = [logging.getLogger(n) for n in _QUIET_LOGGERS]
    levels = [lg.level for lg in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for lg in loggers:
            lg.setLevel(logging.ERROR)
        try:
            yield
        finally:
            for lg, lv in zip(loggers, levels):
                lg.setLevel(lv)


def to_onnx(policy: Policy, dynamo: bool = True) -> onnx.ModelProto:
    """Export with torch's default (dynamo) exporter, or the legacy one; static batch-1 shapes."""
    module = policy.module().eval()
    x = torch.zeros(1, policy.spec.obs_dim, dtype=torch.float32)
    with _quiet_exporter():
        if dynamo:
            prog = torch.onnx.export(module, (x,), dynamo=True, input_names=["obs"], output_names=["action"],
                                     external_data=False, optimize=True, verbose=False)
            model = prog.model_proto
        else:
            buf = io.BytesIO()
            torch.onnx.export(module, (x,), buf, dynamo=False, input_names=["obs"], output_names=["action"],
                              opset_version=17)
            model = onnx.load_model_from_string(buf.getvalue())
    # Weights must be embedded: load any tensor the exporter left outside and drop its location.
    for t in model.graph.initializer:
        if t.data_location == onnx.TensorProto.EXTERNAL:
            raise RuntimeError("exporter produced external data; cannot embed")
    model.doc_string = f"rajs policy {policy.spec.name!r} sizes {policy.spec.layer_sizes}"
    onnx.checker.check_model(model)
    return model


def save(model: onnx.ModelProto, path: str | os.PathLike[str]) -> None:
    """One file, no sidecar, written atomically with the usual file mode (sim.atomic.atomic_write)."""
    data = model.SerializeToString()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write(os.fspath(path), lambda f: f.write(data), suffix=".onnx")


def ort_run(model: onnx.ModelProto, x: np.ndarray) -> np.ndarray:
    """Evaluate the batch-1 graph row by row with onnxruntime (single thread, no graph rewrites)."""
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    shape = sess.get_inputs()[0].shape
    x = np.asarray(x, dtype=np.float32)
    return np.stack([sess.run(None, {name: r.reshape(shape)})[0].reshape(-1) for r in x])


def ulp_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| in float32 ULPs of b, per element."""
    a = a.astype(np.float64)
    b32 = np.asarray(b, dtype=np.float32)
    sp = np.spacing(np.abs(b32)).astype(np.float64)
    return np.abs(a - b32.astype(np.float64)) / sp


def compare(policy: Policy, model: onnx.ModelProto, n: int = 256, seed: int = 0) -> float:
    """Max abs difference between onnxruntime and the torch module on normalizer-shaped random inputs."""
    rng = np.random.default_rng(seed)
    x = (rng.normal(size=(n, policy.spec.obs_dim)) * 2 * policy.obs_std.numpy() + policy.obs_mean.numpy())
    x = x.astype(np.float32)
    with torch.no_grad():
        ref = policy.module().eval()(torch.from_numpy(x)).numpy()
    return float(np.max(np.abs(ort_run(model, x) - ref)))
