"""bench/f2_parts.py: the commands it records give back the plant's own F2, episode by episode; bench/touchdown_tail.py: what it counts as a hard touchdown."""
from __future__ import annotations

import numpy as np

from sim.config import PlantConfig
from sim.evaluate import baseline_factory
from tests.bench_helpers import bench_module


def test_recorded_second_differences_reproduce_the_plants_f2():
    mod = bench_module("f2_parts")
    triples, counted, f2_plant, altitude = mod.fly(PlantConfig(), baseline_factory, 6, seed=4)
    assert altitude.shape == counted.shape and altitude[0].min() > 1000.0        # flights start high
    a1, a2, a0 = triples[:, 0], triples[:, 1], triples[:, 2]
    per_step = np.abs(a0 - 2.0 * a1 + a2).mean(-1)
    per_episode = np.where(counted, per_step, 0.0).sum(0) / np.maximum(counted.sum(0), 1)
    assert counted.sum() > 6 * 100                       # whole flights were flown
    assert np.isclose(per_episode.mean(), f2_plant, rtol=1e-9)
    assert f2_plant > 0


def test_touchdown_tail_counts_landings_outside_the_speed_tolerance():
    mod = bench_module("touchdown_tail")
    from sim.terminal import CONSTRAINED_NAMES
    vy = CONSTRAINED_NAMES.index("vy")
    e = np.zeros((4, len(CONSTRAINED_NAMES)))
    e[:, vy] = [0.5, 1.5, 3.0, 2.0]
    res = {"landed": np.array([True, True, True, False]), "normalized_error": e}
    # a soft landing, two hard ones, and a fast episode that never landed (not a touchdown)
    assert mod.hard_touchdowns(res).tolist() == [False, True, True, False]
