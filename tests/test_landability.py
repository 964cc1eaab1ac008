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
                                         (["--episodes", "0"], "--episodes"), (["--gimbal-deg", "0"], "--gimbal-deg")])
def test_mistakes_are_refused_before_the_work(argv, needle, tmp_path, capsys):
    assert L.main(["--episodes", "2", *[x.format(tmp=tmp_path) for x in argv]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err
