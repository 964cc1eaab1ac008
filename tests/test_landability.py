"""bench/landability.py, the trajectory-optimization study of which starts any controller could land: its
aerodynamic tables are the plant's, its starts are the plant's draw, a start lands at the nominal gimbal and a far one
not with half a degree, and its mistakes (a bad output path, sizes) are refused before the work."""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from sim.config import PlantConfig
from sim.core import RocketCore
from tests.bench_helpers import bench_module

L = bench_module("landability")


def test_the_tables_are_the_plants_interpolation():
    a = PlantConfig().aero
    f = L._piecewise_linear(a.mach_table, a.axial_coeff_table)
    x = casadi.SX.sym("x")
    g = casadi.Function("g", [x], [f(x)])
    for m in np.linspace(-0.2, 1.6, 37):
        assert float(g(m)) == pytest.approx(float(np.interp(m, a.mach_table, a.axial_coeff_table)), abs=1e-12)


def test_the_starts_are_the_plants_draw():
    cfg = PlantConfig()
    starts = L.initial_states(cfg, 5, 7)
    core = RocketCore(cfg, 5)
    core.reset(7)
    assert np.allclose([s["r"] for s in starts], core.Y[0:3].T)
    assert np.allclose([s["wind"] for s in starts], np.stack([core.p.wind_x_mps, core.p.wind_z_mps], 1))
    assert np.allclose([s["b"] for s in starts], [[0.0, 1.0, 0.0]] * 5, atol=0.02)      # near vertical


def test_a_start_lands_with_the_gimbal_and_a_far_one_not_with_half_a_degree():
    near = {"r": [60.0, 2000.0, -40.0], "v": [5.0, -280.0, 3.0], "m": 50000.0, "b": [0.0, 1.0, 0.0],
            "wind": [4.0, -2.0]}
    nominal = L.Problem(PlantConfig(), 8.0).solve(near)
    assert nominal["status"] == "solved" and nominal["slack"] <= 1e-3
    assert 0 < nominal["propellant_left_kg"] < 10000 and nominal["t1_s"] > 0 and nominal["t2_s"] > 0
    far = {"r": [450.0, 2000.0, 300.0], "v": [30.0, -300.0, 20.0], "m": 50000.0, "b": [0.0, 1.0, 0.0],
           "wind": [10.0, 5.0]}
    weak = L.Problem(PlantConfig(), 0.5).solve(far)         # 0.5°: the attitude turns too slowly for the divert
    assert weak["status"] == "solved" and weak["slack"] > 1.0


@pytest.mark.parametrize("argv,needle", [(["--json", "{tmp}"], "is a folder"),
                                         (["--json", "{tmp}/no/such/x.json"], "not a writable folder"),
                                         (["--episodes", "0"], "--episodes"), (["--gimbal-deg", "0"], "--gimbal-deg"),
                                         (["--failures-of", "guide", "--gimbal-deg", "8", "5.6"], "give one"),
                                         (["--failures-of", "no-such-controller"], "--failures-of"),
                                         (["--failures-of", "guide", "--min-offset-m", "-1"], "--min-offset-m"),
                                         (["--failures-of", "guide", "--policy", "baseline"], "--policy"),
                                         (["--failures-of", "guide", "--gimbal-deg", "9"], "at most the plant's"),
                                         (["--min-offset-m", "400"], "only with --failures-of"),
                                         (["--policy", "no-such-controller"], "--policy"),
                                         (["--failures-of", "{tmp}"], "--failures-of")])
def test_mistakes_are_refused_before_the_work(argv, needle, tmp_path, capsys):
    assert L.main(["--episodes", "2", *[x.format(tmp=tmp_path) for x in argv]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err


def test_a_controllers_failures_are_solved_beside_its_flights(tmp_path):
    """--failures-of: the flights are the controller's own (as rajs-eval flies them), and only its failures at
    least --min-offset-m out are solved, each reported beside the flight."""
    from sim.evaluate import run_episodes, BUILTIN_POLICIES
    cfg = PlantConfig()
    flown = L.controller_flights(cfg, "baseline", 6, 0)
    ref = run_episodes(cfg, BUILTIN_POLICIES["baseline"][0], 6, 0)
    assert np.array_equal(flown["success"], ref["success"]) and np.allclose(flown["time_s"], ref["time_s"])
    reached = np.isfinite(flown["switch_altitude_m"])
    assert reached.any() and np.all((flown["switch_altitude_m"][reached] > 50) & (flown["switch_altitude_m"][reached] < 2000))
    radius = np.array([np.hypot(s["r"][0], s["r"][2]) for s in L.initial_states(cfg, 6, 0)])
    failed = np.flatnonzero(~flown["success"])
    assert failed.size                                    # the baseline lands about one start in ten
    far = failed[np.argmax(radius[failed])]
    out = tmp_path / "f.json"
    assert L.main(["--failures-of", "baseline", "--episodes", "6", "--min-offset-m", f"{radius[far] - 1e-6}",
                   "--workers", "1", "--json", str(out)]) == 0
    got = __import__("json").loads(out.read_text())
    assert [r["episode"] for r in got["rows"]] == [int(far)] and got["failures"] == failed.size
    row = got["rows"][0]
    assert row["flown"]["time_s"] == pytest.approx(float(flown["time_s"][far]))
    assert row["status"] == "solved" and row["slack"] is not None and row["flown_end"] in ("landed", "fuel_exhaustion", "speed_reversal")
    assert row["optimum"]["time_s"] is None or row["optimum"]["time_s"] > 5
