"""The exporter's float32 tanh against float64 tanh over every finite float32 input (all 2^32 bit patterns).

    python bench/bench_tanh_exhaustive.py [--chunk-log2 16] [--chunks N]

Evaluates `export.golden.tanh` (the float32 torch mirror of the generated C's NAME_tanh, bit-exact with
it by tests/test_export_ops.py) on every finite float32, in chunks of 2^chunk-log2 bit patterns: each
chunk takes the non-negative patterns b (uint32 -> view float32 -> torch) and the negative patterns
b | 0x80000000 together, so oddness is checked bit for bit, f(−x) == −f(x) (±0 included). The NaN and
±Inf patterns are not part of the sweep.

Reports, against np.tanh in float64:
  * max abs error, and max ULP error in float32 ULPs of the true value (np.spacing of float32(|tanh|):
    the definition of export.tanh_approx.accuracy(), which samples [−10, 10] and tiny magnitudes),
    measured on x >= 0 and, in any chunk that is not exactly odd, on its x < 0 half too (where a chunk
    is odd bit for bit, its x < 0 errors are the same numbers);
  * whether the function is exactly odd;
  * monotonicity: along increasing x (for x ≥ 0 the bit order is the value order; for x < 0 the
    reverse), the largest step back between neighbouring floats, f(x_i) − f(x_{i+1}) > 0, and the
    largest drop below an earlier output, max over i < j of f(x_i) − f(x_j) (measured on x >= 0; the
    x < 0 side is its mirror where the chunk is odd, and is checked for steps back where it is not).

`--chunks N` stops after N chunks and `--start HEX` begins at that non-negative bit pattern (probes);
the printout says how much was covered.
Single-threaded on purpose (torch.set_num_threads(1)).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from export.golden import tanh

POS_FINITE_END = 0x7F800000          # +Inf; every pattern below it (0 .. 0x7F7FFFFF) is a finite x >= +0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunk-log2", type=int, default=16, help="bit patterns per chunk = 2^this (default 16: fits the L2 cache)")
    ap.add_argument("--chunks", type=int, default=0, help="stop after this many chunks (default 0: all)")
    ap.add_argument("--start", type=lambda v: int(v, 0), default=0,
                    help="first non-negative bit pattern, e.g. 0x3f000000 (default 0)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    step = 1 << a.chunk_log2
    starts = list(range(a.start, POS_FINITE_END, step))
    if a.chunks:
        starts = starts[:a.chunks]
    max_abs = (0.0, 0.0)       # (error, x)
    max_ulp = (0.0, 0.0)
    odd = True
    odd_fail_x = None
    back_step = (0.0, 0.0)     # largest f(x_i) - f(x_{i+1}) along increasing x, with x_i
    back_drop = (0.0, 0.0)     # largest running-max(f) - f(x_j), with x_j
    run_max = -np.inf          # running max of f along increasing x >= 0 (continued across chunks)
    prev_last = None           # f at the last x of the previous chunk (x >= 0 side)
    prev_x = 0.0
    covered = 0
    t0 = time.perf_counter()
    for k, s in enumerate(starts):
        e = min(s + step, POS_FINITE_END)
        bits = np.arange(s, e, dtype=np.uint32)
        xp = bits.view(np.float32)
        xn = (bits | np.uint32(0x80000000)).view(np.float32)
        yp = tanh(torch.from_numpy(xp)).numpy()
        yn = tanh(torch.from_numpy(xn)).numpy()
        covered += 2 * bits.size
        # oddness, bit for bit
        neg_yp = (yp.view(np.uint32) ^ np.uint32(0x80000000))
        bad = neg_yp != yn.view(np.uint32)
        if bad.any():
            odd = False
            if odd_fail_x is None:
                odd_fail_x = float(xp[np.flatnonzero(bad)[0]])
        # accuracy: when the chunk is exactly odd, f(−x) = −f(x) bit for bit and the true tanh is odd, so
        # the x < 0 half has exactly the errors of the x >= 0 half; otherwise it is measured too.
        for x, y in ((xp, yp),) + (((xn, yn),) if bad.any() else ()):
            t = np.tanh(x.astype(np.float64))
            err = np.abs(y.astype(np.float64) - t)
            i = int(np.argmax(err))
            if err[i] > max_abs[0]:
                max_abs = (float(err[i]), float(x[i]))
            ulp = np.spacing(np.abs(t).astype(np.float32)).astype(np.float64)
            ue = err / ulp
            i = int(np.argmax(ue))
            if ue[i] > max_ulp[0]:
                max_ulp = (float(ue[i]), float(x[i]))
        # monotonicity along increasing x >= 0 (the x < 0 side is its mirror when odd; checked below if not)
        y64 = yp.astype(np.float64)
        seq = y64 if prev_last is None else np.concatenate([[prev_last], y64])
        xs = xp if prev_last is None else np.concatenate([np.float32([prev_x]), xp])
        d = seq[:-1] - seq[1:]
        i = int(np.argmax(d))
        if d[i] > back_step[0]:
            back_step = (float(d[i]), float(xs[i]))
        cm = np.maximum.accumulate(np.concatenate([[run_max], y64]))[1:]
        drop = cm - y64
        i = int(np.argmax(drop))
        if drop[i] > back_drop[0]:
            back_drop = (float(drop[i]), float(xp[i]))
        run_max, prev_last, prev_x = float(cm[-1]), float(y64[-1]), float(xp[-1])
        if not odd:
            # x < 0 side: bit order is decreasing x, so f must be non-decreasing along the bits.
            yn64 = yn.astype(np.float64)
            dn = yn64[:-1] - yn64[1:]   # f(x_{b}) - f(x_{b+1}) with x_{b+1} < x_b: > 0 is fine
            worst = float((-dn).max()) if dn.size else 0.0
            if worst > back_step[0]:
                back_step = (worst, float("nan"))
        if k == 0:
            per = time.perf_counter() - t0
            print(f"first chunk: {2 * bits.size:,} inputs in {per:.2f} s "
                  f"(full sweep ≈ {per * len(range(0, POS_FINITE_END, step)) / 60:.1f} min)", flush=True)
        elif k % 4096 == 0:
            print(f"  {k}/{len(starts)} chunks, {time.perf_counter() - t0:.0f} s", flush=True)
    total = 2 * POS_FINITE_END
    print(f"covered {covered:,} of {total:,} finite float32 inputs ({100 * covered / total:.1f} %) "
          f"in {time.perf_counter() - t0:.0f} s")
    print(f"max abs error  {max_abs[0]:.3e} at x = {max_abs[1]:.9g}")
    print(f"max ULP error  {max_ulp[0]:.3f} at x = {max_ulp[1]:.9g}")
    print(f"exactly odd    {odd}" + ("" if odd else f" (first failure at x = {odd_fail_x:.9g})"))
    mono = back_step[0] == 0.0
    print(f"monotonic      {mono}" + ("" if mono else
          f": largest step back between neighbouring floats {back_step[0]:.3e} after x = {back_step[1]:.9g}; "
          f"largest drop below an earlier output {back_drop[0]:.3e} at x = {back_drop[1]:.9g}"))


if __name__ == "__main__":
    main()
