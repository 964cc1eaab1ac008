"""Where a policy fails: success and failures on the grid of the unobserved wind's speed × the start's |r0|.

    python bench/failure_map.py --policy policies/ppo-rajs-s.pt [--episodes 10000] [--seed 1]

Flies `rajs-eval`'s episodes (seed, 0..N−1; `sim.evaluate.run_episodes`) with a policy file or
`baseline` and prints, for every cell of wind speed (`WIND_COARSE_EDGES_MPS`) × horizontal distance
from the pad at the start (`RADIUS_COARSE_EDGES_M`), the success rate, the episodes and the failures, so
the share of all failures each cell holds says which part of Table I (and of the wind) limits the
success rate; then, per wind band, how often each Table I constraint is outside its tolerance within the
landings, and the median |x|, |z| at touchdown (a steady offset that grows with the wind is the mark of a
controller that does not reject the unobserved wind). `rajs-eval` gives the two one-dimensional splits;
this one joins them. Diagnostic only.
"""

from __future__ import annotations

import math

import numpy as np

from sim.evaluate import run_episodes
from sim.stats import wind_bins
from sim.terminal import CONSTRAINED_NAMES
from evaluation.diagnostics import diagnostic_args

WIND_COARSE_EDGES_MPS = (0.0, 5.0, 10.0, 12.5, math.inf)
RADIUS_COARSE_EDGES_M = (0.0, 200.0, 400.0, 600.0, math.inf)


def _label(edges: tuple[float, ...], k: int) -> str:
    hi = "" if not math.isfinite(edges[k + 1]) else format(edges[k + 1], "g")
    return f"{edges[k]:g}-{hi}"


def failure_grid(res: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(episodes, failures) per cell, shape (wind bands, |r0| bands): rows `WIND_COARSE_EDGES_MPS`,
    columns `RADIUS_COARSE_EDGES_M`; a failure is any episode that is not a success."""
    wb = wind_bins(res["wind_mps"], WIND_COARSE_EDGES_MPS)
    r0 = np.hypot(res["initial_obs"][:, 0], res["initial_obs"][:, 2])
    rb = np.searchsorted(np.array(RADIUS_COARSE_EDGES_M[1:-1]), r0, side="right")
    shape = (len(WIND_COARSE_EDGES_MPS) - 1, len(RADIUS_COARSE_EDGES_M) - 1)
    cell = np.ravel_multi_index((wb, rb), shape)
    n = np.bincount(cell, minlength=shape[0] * shape[1]).reshape(shape)
    fail = np.bincount(cell, weights=~res["success"].astype(bool), minlength=n.size).reshape(shape)
    return n, fail.astype(np.int64)


def main() -> None:
    a, cfg, factory = diagnostic_args(__doc__.splitlines()[0], episodes=10000)
    res = run_episodes(cfg, factory, a.episodes, a.seed)
    n, fail = failure_grid(res)
    total = max(int(fail.sum()), 1)
    print(f"{a.policy}: {a.episodes} episodes of seed {a.seed}: success {res['success'].mean():.4f}, "
          f"{int(fail.sum())} failures")
    print("success (episodes) [failures, share of all failures]; rows: wind [m/s], columns: |r0| [m]")
    cols = [_label(RADIUS_COARSE_EDGES_M, j) for j in range(n.shape[1])]
    print(f"  {'wind':<9}" + "".join(f"{c:>28}" for c in cols) + f"{'row':>28}")
    for i in range(n.shape[0]):
        cells = []
        for j in range(n.shape[1]):
            s = 1 - fail[i, j] / n[i, j] if n[i, j] else float("nan")
            cells.append(f"{s:.3f} ({n[i, j]}) [{fail[i, j]}, {fail[i, j] / total:.2f}]")
        rs = 1 - fail[i].sum() / max(n[i].sum(), 1)
        cells.append(f"{rs:.3f} ({n[i].sum()}) [{fail[i].sum()}, {fail[i].sum() / total:.2f}]")
        print(f"  {_label(WIND_COARSE_EDGES_MPS, i):<9}" + "".join(f"{c:>28}" for c in cells))
    landed = res["landed"].astype(bool)
    wb = wind_bins(res["wind_mps"], WIND_COARSE_EDGES_MPS)
    ix, iz = CONSTRAINED_NAMES.index("x"), CONSTRAINED_NAMES.index("z")
    print("within landings, per wind band: share outside each constraint's tolerance; median |x|, |z| [m]")
    print(f"  {'wind':<9}{'landings':>9}  " + " ".join(f"{c:>10}" for c in CONSTRAINED_NAMES) + "   |x|    |z|")
    for i in range(len(WIND_COARSE_EDGES_MPS) - 1):
        m = landed & (wb == i)
        if not m.any():
            continue
        out = (res["normalized_error"][m] > 1.0).mean(0)
        med = np.median(res["physical_error"][m][:, [ix, iz]], 0)
        print(f"  {_label(WIND_COARSE_EDGES_MPS, i):<9}{m.sum():>9}  " + " ".join(f"{v:>10.3f}" for v in out)
              + f"  {med[0]:5.2f}  {med[1]:5.2f}")


if __name__ == "__main__":
    main()
