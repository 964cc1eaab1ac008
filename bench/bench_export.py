"""Host latency of the generated C forward (native bench and through cffi) next to torch batch-1 and
onnxruntime batch-1, measured in the same run and reported as ratios; plus the Cortex-A53 estimate.

    python bench/bench_export.py [--policy policies/untrained.pt] [--n 20000]
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from export import budget, cbuild, cgen, graph as G, onnx_export
from train import policy as P


def _median_us(fn, n: int) -> float:
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts) * 1e6)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default="policies/untrained.pt")
    ap.add_argument("--n", type=int, default=20000)
    a = ap.parse_args()
    pol = P.load(a.policy)
    model = onnx_export.to_onnx(pol, dynamo=False)
    g = G.read_model(model)
    x = pol.obs_mean.numpy()[None].copy()
    with tempfile.TemporaryDirectory() as td:
        src = Path(td) / "src"
        src.mkdir()
        for k, v in cgen.render(g).items():
            (src / k).write_text(v)
        lib = cbuild.HostLib(cbuild.build_shared(src, "rajs_policy", Path(td) / "lib.so"), "rajs_policy", 17, 4)
        exe = Path(td) / "bench"
        cbuild.run(["gcc", "-O2", "-I", str(src), str(Path(__file__).resolve().parents[1] / "embedded_c" / "bench.c"),
                    str(src / "rajs_policy.c"), "-o", str(exe)])
        native_out = subprocess.run([str(exe), str(a.n)], capture_output=True, text=True, check=True).stdout
        native_us = float(native_out.split("median ")[1].split(" us")[0])
        cffi_us = _median_us(lambda: lib.forward(x), a.n)
        est = budget.estimate(src, "rajs_policy", g)
    torch.set_num_threads(1)
    mod = pol.module().eval()
    xt = torch.from_numpy(x)
    with torch.no_grad():
        torch_us = _median_us(lambda: mod(xt), a.n)
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    ort_us = _median_us(lambda: sess.run(None, {name: x}), a.n)
    print(f"host batch-1 median latency over {a.n} calls (1 thread):")
    for label, us in (("C native (gcc -O2)", native_us), ("C via cffi", cffi_us), ("torch", torch_us),
                      ("onnxruntime", ort_us)):
        print(f"  {label:20s} {us:9.2f} us   torch/this = {torch_us / us:6.2f}x   onnxruntime/this = {ort_us / us:6.2f}x")
    if est.ms_low is not None:
        print(f"Cortex-A53 @ 1.2 GHz: {est.ms_low:.4f} (llvm-mca, L1 hits) .. {est.ms_high:.4f} ms "
              f"({est.qemu_insns} instructions x CPI {budget.CPI_RANGE[1]}); budget 10 ms, aim 0.1 ms")
    else:
        print("Cortex-A53 estimate skipped:", "; ".join(est.skipped))


if __name__ == "__main__":
    main()
