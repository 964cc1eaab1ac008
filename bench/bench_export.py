"""The generated C against its peers, in one run: host batch-1 latency of ours (native and through cffi),
onnxruntime, torch and emx-onnx-cgen's C; and on the Cortex-A53 the instructions one forward executes
and llvm-mca's cycles over that whole executed stream, for ours and emx-onnx-cgen, gcc and clang at
-O2 and -O3.

    python bench/bench_export.py [--policy FILE] [--n 20000] [--json FILE]

emx-onnx-cgen (the peer) is installed by this bench only, into a private venv under
~/.cache/rajs-bench (`--emx PATH` to use an existing executable); it is not a dependency of rajs.
The A53 figures come from export.budget.forward_trace: the aarch64 build runs one forward under qemu,
the executed blocks inside the generated functions are expanded into the instruction stream, its length
is the instruction count and llvm-mca -mcpu=cortex-a53 over it gives cycles (every load an L1 hit: a
lower bound, the weights do not fit the A53's L1). Host latencies vary run to run on a shared machine:
compare the ratios of one run. Run it on an idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from export import budget, cbuild, cgen, graph as G, onnx_export  # noqa: E402
from train import policy as P  # noqa: E402

EMX_VERSION = "1.4.0"
CLOCK_HZ = budget.CLOCK_HZ

EMX_BENCH = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
void model(const float obs[restrict 1][%(IN)d], float action[restrict 1][%(OUT)d]);
static double now_s(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + ts.tv_nsec * 1e-9; }
static int cmp(const void *a, const void *b) { double x = *(const double *)a, y = *(const double *)b; return (x > y) - (x < y); }
int main(int argc, char **argv) {
    long i, n = argc > 1 ? atol(argv[1]) : 10000;
    double *t = malloc(sizeof(double) * (size_t)n);
    float in[1][%(IN)d] = {{0}}, out[1][%(OUT)d];
    volatile float sink = 0.0f;
    in[0][1] = 1000.0f;
    for (i = 0; i < n; ++i) {
        double t0 = now_s();
        in[0][0] = (float)(i %% 100);
        model((const float (*)[%(IN)d])in, out);
        t[i] = now_s() - t0;
        sink += out[0][0];
    }
    qsort(t, (size_t)n, sizeof(double), cmp);
    printf("model: median %%.3f us, min %%.3f us over %%ld calls\n", t[n / 2] * 1e6, t[0] * 1e6, n);
    return 0;
}
"""

EMX_ONCE = r"""
void model(const float obs[restrict 1][%(IN)d], float action[restrict 1][%(OUT)d]);
int main(void) {
    float in[1][%(IN)d] = {{0}}, out[1][%(OUT)d];
    model((const float (*)[%(IN)d])in, out);
    return out[0][0] != out[0][0];
}
"""


def _median_us(fn, n: int) -> float:
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts) * 1e6)


def emx_executable(path: str | None) -> str:
    if path:
        return path
    venv = Path.home() / ".cache" / "rajs-bench" / f"emx-{EMX_VERSION}"
    exe = venv / "bin" / "emx-onnx-cgen"
    if not exe.exists():
        print(f"installing emx-onnx-cgen {EMX_VERSION} into {venv} (the bench's peer, not a rajs dependency)")
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", f"emx-onnx-cgen=={EMX_VERSION}"], check=True)
    return str(exe)


def emx_trace(src: Path, in_dim: int, out_dim: int, cc: cbuild.Compiler, work: Path) -> list[str]:
    """emx's model() executed once under qemu: the blocks inside model.c's functions, in order."""
    main = work / "emx_once.c"
    main.write_text(EMX_ONCE % {"IN": in_dim, "OUT": out_dim})
    obj = work / "model.o"
    cbuild.run([*cc.cmd, *cc.flags, "-std=c99", "-c", str(src), "-o", str(obj)])
    names = set()
    for line in cbuild.run(["aarch64-linux-gnu-nm", "--defined-only", str(obj)]).stdout.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[1].lower() == "t":
            names.add(parts[2])
    exe = work / "emx_once"
    cbuild.run([*cc.cmd, *cc.flags, "-static", str(main), str(obj), "-lm", "-o", str(exe)])
    return budget.executed_trace(exe, lambda sym: sym in names, [], work)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=str(REPO / "policies" / "ppo-rajs-s.pt"))
    ap.add_argument("--n", type=int, default=20000, help="timed calls per host measurement")
    ap.add_argument("--emx", help="an emx-onnx-cgen executable (default: install it for this bench)")
    ap.add_argument("--json", help="also write the figures as JSON")
    a = ap.parse_args(argv)
    pol = P.load(a.policy)
    model = onnx_export.to_onnx(pol, dynamo=False)
    g = G.read_model(model)
    x = pol.obs_mean.numpy()[None].copy()
    out: dict = {"policy": a.policy, "macs": g.macs, "host_us": {}, "a53": {}}
    emx = emx_executable(a.emx)
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        src = tmp / "src"
        src.mkdir()
        for k, v in cgen.render(g).items():
            (src / k).write_text(v)
        onnx_path = tmp / "model.onnx"
        onnx_path.write_bytes(model.SerializeToString())
        emx_dir = tmp / "emx"
        emx_dir.mkdir()
        emx_c = emx_dir / "model.c"
        cbuild.run([emx, "compile", str(onnx_path), str(emx_c), "--model-name", "model",
                    "--large-weight-threshold", "1000000000"])

        # ---- host, batch 1, one thread
        exe = tmp / "bench_ours"
        cbuild.run(["gcc", "-O2", "-I", str(src), str(REPO / "embedded_c" / "bench.c"), str(src / "rajs_policy.c"),
                    "-o", str(exe)])
        lib = cbuild.HostLib(cbuild.build_shared(src, "rajs_policy", tmp / "lib.so"), "rajs_policy", g.in_dim, g.out_dim)
        (emx_dir / "bench.c").write_text(EMX_BENCH % {"IN": g.in_dim, "OUT": g.out_dim})
        emx_exe = tmp / "bench_emx"
        cbuild.run(["gcc", "-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", str(emx_dir / "bench.c"), str(emx_c),
                    "-lm", "-o", str(emx_exe)])
        torch.set_num_threads(1)
        mod = pol.module().eval()
        xt = torch.from_numpy(x)
        import onnxruntime as ort
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
        name = sess.get_inputs()[0].name
        for _round in range(2):               # interleaved rounds; the best of each is reported
            for label, fn in (
                ("ours, C native (gcc -O2)", lambda: float(re.search(r"median ([0-9.]+) us", subprocess.run(
                    [str(exe), str(a.n)], capture_output=True, text=True, check=True).stdout).group(1))),
                ("ours, C via cffi", lambda: _median_us(lambda: lib.forward(x), a.n)),
                ("emx-onnx-cgen C native (gcc -O2)", lambda: float(re.search(r"median ([0-9.]+) us", subprocess.run(
                    [str(emx_exe), str(a.n)], capture_output=True, text=True, check=True).stdout).group(1))),
                ("onnxruntime", lambda: _median_us(lambda: sess.run(None, {name: x}), a.n)),
                ("torch", lambda: _median_us(lambda: mod(xt), a.n)),
            ):
                with torch.no_grad():
                    us = fn()
                out["host_us"][label] = min(us, out["host_us"].get(label, float("inf")))
        ort_us = out["host_us"]["onnxruntime"]
        print(f"host batch-1 latency, 1 thread, median of {a.n} calls (best of 2 interleaved rounds):")
        for label, us in out["host_us"].items():
            print(f"  {label:34s} {us:9.2f} us   this/onnxruntime = {us / ort_us:5.2f}")

        # ---- Cortex-A53: executed instructions and llvm-mca cycles of one forward
        have = not budget.tools_missing()
        if not have:
            print("A53 figures skipped: missing", ", ".join(budget.tools_missing()))
        else:
            print(f"Cortex-A53 (qemu trace of one forward; llvm-mca -mcpu=cortex-a53 over it, L1 hits; "
                  f"{CLOCK_HZ / 1e9:g} GHz):")
            print(f"  {'build':18s} {'ours insns':>11s} {'ours cycles':>12s} {'ours us':>8s} "
                  f"{'emx insns':>10s} {'emx cycles':>11s} {'emx us':>8s}")
            for cc in (cbuild.a53_gcc("-O2"), cbuild.a53_gcc("-O3"), cbuild.a53_clang("-O2"), cbuild.a53_clang("-O3")):
                if not cc.available():
                    continue
                work = tmp / cc.name.replace(" ", "_")
                work.mkdir()
                ours = budget.forward_trace(src, "rajs_policy", g.in_dim, work, cc)
                ours_c = budget.trace_mca_cycles(ours)
                theirs = emx_trace(emx_c, g.in_dim, g.out_dim, cc, work)
                theirs_c = budget.trace_mca_cycles(theirs)
                label = cc.name.replace("aarch64 ", "")
                out["a53"][label] = {"ours_insns": len(ours), "ours_cycles": ours_c, "ours_us": ours_c / CLOCK_HZ * 1e6,
                                     "emx_insns": len(theirs), "emx_cycles": theirs_c,
                                     "emx_us": theirs_c / CLOCK_HZ * 1e6}
                r = out["a53"][label]
                print(f"  {label:18s} {r['ours_insns']:>11,d} {ours_c:>12,d} {r['ours_us']:>8.1f} "
                      f"{r['emx_insns']:>10,d} {theirs_c:>11,d} {r['emx_us']:>8.1f}")
            limit = g.macs / 4 * 2 * 1.0 / CLOCK_HZ * 1e6
            print(f"  arithmetic floor: {g.macs:,d} MACs as 4-lane fmul + fadd at llvm-mca's 1 per cycle = "
                  f"{limit:.1f} us")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
