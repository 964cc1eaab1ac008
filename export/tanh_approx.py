"""The float32 tanh shared by the generated C and the golden reference.

A rational minimax approximation on [-CLAMP, CLAMP] (the coefficients Eigen uses for its float tanh):
odd degree-13 numerator over even degree-6 denominator in x², evaluated by Horner with separate
rounded multiplies and adds, then one division; |x| < TINY returns x. Only +, −, ×, ÷ and comparisons,
so any IEEE-754 float32 implementation of the same sequence gives the same bits. Coefficients are
stored as the float32 values the C literals denote (printed with 9 significant digits).
"""

from __future__ import annotations

import numpy as np

CLAMP = float(np.float32(7.90531110763549805))
TINY = float(np.float32(0.0004))
ALPHA = tuple(float(np.float32(v)) for v in (   # x^1, x^3, ..., x^13
    4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
    -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16))
BETA = tuple(float(np.float32(v)) for v in (    # x^0, x^2, x^4, x^6
    4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06))

# Over all 2^32 float32 inputs (python bench/bench_tanh_exhaustive.py, 630 s here): max abs error
# 4.102e-7, 6.88 ULP, exactly odd, not monotonic. accuracy() samples (tests/test_export_ops.py checks it
# stays within these); quoted in the generated header.
MAX_ABS_ERROR = 4.11e-07
MAX_ULP_ERROR = 6.88


def c_literal(v: float) -> str:
    """Shortest-safe float literal: 9 significant digits round-trip any float32 exactly."""
    s = f"{float(np.float32(v)):.9g}"
    if not any(ch in s for ch in ".en"):
        s += ".0"
    return s + "f"


def accuracy(n: int = 2_000_001) -> dict[str, float]:
    """Max abs error and max ULP error (in float32 ULPs of the true value) against float64 tanh."""
    from export.golden import tanh
    import torch
    x = np.linspace(-10.0, 10.0, n, dtype=np.float32)
    x = np.concatenate([x, np.geomspace(1e-30, 10.0, 200_001, dtype=np.float32)])
    y = tanh(torch.from_numpy(x)).numpy().astype(np.float64)
    t = np.tanh(x.astype(np.float64))
    ulp = np.spacing(np.abs(t).astype(np.float32)).astype(np.float64)
    return {"max_abs": float(np.max(np.abs(y - t))), "max_ulp": float(np.max(np.abs(y - t) / ulp))}
