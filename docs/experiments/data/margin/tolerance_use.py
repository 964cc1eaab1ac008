"""How close to the edge of the Table I box a controller lands, and where in it (experiment 40 (a)).

    python docs/experiments/data/margin/tolerance_use.py POLICY EPISODES SEED

Flies rajs-eval's episodes (seed, 0..EPISODES−1) with any rajs-eval --policy and prints: the success and
landing rates; of the successes, how many have their worst normalized error max_i |s_i − s_target|/s_range above
0.6, 0.7, 0.8 and 0.9 (how much of the box the landings use) and which constraint is the worst; of the landed
failures, how many lie within 1.1, 1.25, 1.5 and 2 tolerances (near misses); per band of the start's horizontal
distance from the pad, the touchdown position along the start's direction (positive: short of the pad, on the
side the flight came from) and across it; and the success the same touchdowns would have if each were moved
d m further along the start's direction (d = 1 … 4 m: whether a steady undershoot is what fails). Diagnostic only.
"""

import sys

import numpy as np

from evaluation.resolve import resolve_once
from sim.config import PlantConfig
from sim.evaluate import run_episodes
from sim.terminal import CONSTRAINED_NAMES, normalized_errors

R0_BANDS_M = ((0, 200), (200, 400), (400, 600), (600, np.inf))


def main() -> None:
    if len(sys.argv) != 4:
        raise SystemExit(__doc__.strip().splitlines()[2].strip())
    cfg = PlantConfig()
    factory = resolve_once(sys.argv[1], cfg)[0]
    res = run_episodes(cfg, factory, int(sys.argv[2]), int(sys.argv[3]))
    ne = res["normalized_error"]
    e = ne.max(axis=1)
    ok, landed = res["success"].astype(bool), res["landed"].astype(bool)
    missed = landed & ~ok
    print(f"{sys.argv[1]}: {ok.size} episodes of seed {sys.argv[3]}: success {ok.mean():.4f}, landed {landed.mean():.4f}")
    print("  successes with max e above " + ", ".join(f"{t}: {int((ok & (e > t)).sum())}" for t in (0.6, 0.7, 0.8, 0.9)))
    worst = ne[ok].argmax(axis=1)
    print("  worst constraint of the successes: " + ", ".join(f"{n} {int((worst == i).sum())}" for i, n in enumerate(CONSTRAINED_NAMES)))
    print(f"  landed failures {int(missed.sum())}, within " + ", ".join(f"{t}: {int((missed & (e <= t)).sum())}" for t in (1.1, 1.25, 1.5, 2.0))
          + f"; not landed {int((~landed).sum())}")
    t = res["terminal_obs"]
    x0, z0 = res["initial_obs"][:, 0], res["initial_obs"][:, 2]
    r0 = np.hypot(x0, z0)
    ux, uz = x0 / np.maximum(r0, 1e-9), z0 / np.maximum(r0, 1e-9)
    along, across = t[:, 0] * ux + t[:, 2] * uz, -t[:, 0] * uz + t[:, 2] * ux
    print("  touchdown along / across the start's direction [m], landings per |r0| band:")
    for lo, hi in R0_BANDS_M:
        band = (r0 >= lo) & (r0 < hi)
        m = landed & band
        print(f"    {lo:g}-{hi:g} m: {int(m.sum())} landings, success {ok[band].mean():.3f}; along {along[m].mean():5.2f} ± {along[m].std():4.2f}, "
              f"across {across[m].mean():5.2f} ± {across[m].std():4.2f}")
    shifted = []
    for d in (1.0, 2.0, 3.0, 4.0):
        moved = t.copy()
        moved[:, 0] -= d * ux
        moved[:, 2] -= d * uz
        shifted.append(f"{d:g} m: {(landed & (normalized_errors(moved, cfg.terminal) <= 1.0).all(axis=1)).mean():.4f}")
    print("  success with every touchdown moved d m further along the start's direction: " + ", ".join(shifted))


if __name__ == "__main__":
    main()
