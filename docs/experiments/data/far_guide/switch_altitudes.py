"""Experiment 37 (a): where a controller switches to the centre engine, on every flight, by |r0| bin.

    python docs/experiments/data/far_guide/switch_altitudes.py policies/shipped.pt 2000 0

Prints per bin (and for the successes and failures apart) the 1st, 50th and 99th percentile of the base's
altitude at the switch (bench/landability.py controller_flights)."""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "..", "bench"))
import landability as L  # noqa: E402
from sim.config import PlantConfig  # noqa: E402

name, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
cfg = PlantConfig()
f = L.controller_flights(cfg, name, n, seed)
r0 = np.array([np.hypot(s["r"][0], s["r"][2]) for s in L.initial_states(cfg, n, seed)])
y = f["switch_altitude_m"]
print(f"{name}: {n} episodes of seed {seed}; switch altitude (m) percentiles 1 / 50 / 99; flights that never switched: "
      f"{int(np.isnan(y).sum())}")
for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900)):
    for label, sel in (("all", np.ones(n, bool)), ("landed in tolerance", f["success"]), ("failed", ~f["success"])):
        k = (r0 >= lo) & (r0 < hi) & sel & np.isfinite(y)
        if k.any():
            p = np.percentile(y[k], [1, 50, 99])
            print(f"  {lo}-{hi} m {label:>20}: {k.sum():5d} flights  {p[0]:6.0f} / {p[1]:6.0f} / {p[2]:6.0f}")
