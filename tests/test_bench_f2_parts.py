"""bench/f2_parts.py: the commands it records give back the plant's own F2, episode by episode; bench/touchdown_tail.py: what it counts as a hard touchdown; bench/failure_map.py: its wind × |r0| cells."""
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


def test_failure_map_puts_each_episode_in_its_wind_and_start_cell():
    mod = bench_module("failure_map")
    # winds 3, 11, 14 m/s (as x, z components) and starts at 100, 500, 700 m; the last two episodes fail
    res = {"wind_mps": np.array([[3.0, 0.0], [0.0, 11.0], [8.4, 11.2], [8.4, 11.2]]),
           "initial_obs": np.array([[100.0, 2000.0, 0.0], [300.0, 2000.0, 400.0], [0.0, 2000.0, 700.0],
                                    [0.0, 2000.0, 100.0]]),
           "success": np.array([True, True, False, False])}
    n, fail = mod.failure_grid(res)
    assert n.shape == (len(mod.WIND_COARSE_EDGES_MPS) - 1, len(mod.RADIUS_COARSE_EDGES_M) - 1)
    assert n.sum() == 4 and fail.sum() == 2
    assert n[0, 0] == 1 and fail[0, 0] == 0              # 3 m/s, 100 m: a success
    assert n[2, 2] == 1 and fail[2, 2] == 0              # 11 m/s, 500 m
    assert n[3, 3] == 1 and fail[3, 3] == 1              # 14 m/s, 700 m: failed
    assert n[3, 0] == 1 and fail[3, 0] == 1              # 14 m/s, 100 m: failed


def test_robustness_conditions_are_flags_rajs_eval_accepts():
    mod = bench_module("robustness")
    from evaluation.cli import build_parser
    parser = build_parser()
    names = [name for name, _ in mod.CONDITIONS]
    assert len(set(names)) == len(names) and names[0] == "nominal" and mod.CONDITIONS[0][1] == []
    for name, flags in mod.CONDITIONS:
        a = parser.parse_args(["--policy", "baseline", *flags])       # argparse exits 2 on an unknown flag
        for f in flags:
            assert getattr(a, f.lstrip("-").replace("-", "_")) is True, (name, f)
