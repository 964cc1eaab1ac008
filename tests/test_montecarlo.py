"""Per-parameter Monte Carlo: every row moves its parameter in the plant (and nothing moves on the nominal
row), the fixed ±3σ draw, the new dispersions' physics, old snapshots, the table command's outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evaluation import montecarlo as mc
from sim.config import ConfigError, PARAMETER_DISPERSIONS, PlantConfig
from sim.core import RocketCore

ROWS = {r.name: r for r in mc.rows()}
N = 6


def _fly(cfg: PlantConfig, steps: int = 15):
    """Observations and states of N episodes of seed 3 flown with one fixed, mildly active command."""
    core = RocketCore(cfg, N)
    core.reset(3)
    obs = [core.observation()]
    cmd = np.tile([0.3, -0.2, 0.1, 0.2], (N, 1))
    for _ in range(steps):
        core.step(cmd)
        obs.append(core.observation())
    return core, np.array(obs), core.Y.copy()


def test_every_parameter_dispersion_has_two_rows_and_the_table_has_them_all():
    assert {d.field for d in mc.DISPERSIONS} == set(PARAMETER_DISPERSIONS)
    assert len(ROWS) == 1 + 2 * len(mc.DISPERSIONS) + 2
    for d in mc.DISPERSIONS:
        for k in (-3, 3):
            disp = ROWS[f"{d.field}{'+' if k > 0 else '-'}3"].config.dispersion
            assert getattr(disp, d.field) == d.sigma and disp.fixed_draw and disp.at_sigma == k
            assert not any(getattr(disp, f) for f in PARAMETER_DISPERSIONS if f != d.field)


@pytest.mark.parametrize("name", sorted(ROWS))
def test_each_row_moves_the_plant_and_the_nominal_row_does_not(name):
    _, obs0, y0 = _fly(PlantConfig())
    _, obs1, y1 = _fly(ROWS[name].config)
    moved = not (np.array_equal(obs0, obs1) and np.array_equal(y0, y1))
    assert moved == (name != "nominal"), name


def test_fixed_draw_puts_the_parameter_exactly_at_the_corner():
    cfg = PlantConfig().replace(dispersion={"thrust_rel": 0.02, "inertia_rel": 0.05, "misalignment_deg": 0.1,
                                            "fixed_draw": True, "at_sigma": -3.0})
    core = RocketCore(cfg, N)
    core.reset(9)
    assert np.array_equal(core.p.thrust_scale, np.full(N, 1.0 - 0.06))
    assert np.array_equal(core.p.inertia_scale, np.full(N, 1.0 - 0.15))
    assert np.allclose(core.p.misalignment_rad, np.deg2rad(-0.3))
    # drawn instead: different per episode, inside 3σ
    core = RocketCore(cfg.replace(dispersion={"fixed_draw": False}), 200)
    core.reset(9)
    s = core.p.inertia_scale
    assert np.unique(s).size == 200 and (np.abs(s - 1.0) <= 0.15 + 1e-12).all() and 0.02 < s.std() < 0.08


def test_a_sensor_bias_is_added_to_the_readings_of_running_episodes_only():
    cfg = PlantConfig().replace(dispersion={"position_bias_m": 0.3, "rate_bias_dps": 0.05,
                                            "fixed_draw": True, "at_sigma": 3.0})
    core = RocketCore(cfg, N)
    core.reset(1)
    bias = core.observation() - core.true_observation()
    assert np.allclose(bias[:, 0:3], 0.9) and np.allclose(bias[:, 9:12], 0.15)
    assert np.allclose(bias[:, 3:9], 0.0) and np.allclose(bias[:, 12], 0.0)
    core.done[:] = True
    assert np.array_equal(core.observation(), core.true_observation())


def test_a_thrust_misalignment_pushes_sideways_with_the_gimbal_centred():
    cfg = PlantConfig(aero=PlantConfig().aero.__class__(enabled=False)).replace(
        wind={"enabled": False}, dispersion={"misalignment_deg": 0.1, "fixed_draw": True, "at_sigma": 3.0})
    core = RocketCore(cfg, 1)
    core.reset(0)
    ctx = core._substep_context(np.zeros((3, 1)), np.ones(1), np.ones(1))
    t = ctx["fx"][0]
    assert ctx["fy"][0] == pytest.approx(-t * np.tan(np.deg2rad(0.3)), rel=1e-3)
    assert ctx["fz"][0] == pytest.approx(t * np.tan(np.deg2rad(0.3)), rel=1e-3)


def test_a_centre_of_mass_offset_keeps_the_base_where_table_i_puts_it():
    off = PlantConfig().replace(dispersion={"cg_offset_m": 0.1, "fixed_draw": True, "at_sigma": 3.0})
    a, b = RocketCore(PlantConfig(), N), RocketCore(off, N)
    a.reset(4)
    b.reset(4)
    assert np.allclose(a.true_observation()[:, :12], b.true_observation()[:, :12], atol=1e-9)   # kinematics
    axis_y = 2 * (b.Y[7] * b.Y[8] + b.Y[6] * b.Y[9])         # body x axis, world-y component (~1: upright)
    assert np.allclose(b.Y[1] - a.Y[1], 0.3 * axis_y, atol=1e-9)


def test_a_snapshot_without_the_new_parameters_restores_them_nominal():
    cfg = PlantConfig().replace(dispersion={"inertia_rel": 0.05, "fixed_draw": True})
    core = RocketCore(cfg, 2)
    core.reset(0)
    snap = core.snapshot(np.arange(2))
    old = {k: v for k, v in snap.items() if k not in {"p.inertia_scale", "p.sensor_bias"}}
    core.restore(np.arange(2), old)
    assert np.array_equal(core.p.inertia_scale, np.ones(2)) and not core.p.sensor_bias.any()
    with pytest.raises(ValueError, match="p.thrust_scale"):
        core.restore(np.arange(2), {k: v for k, v in snap.items() if k != "p.thrust_scale"})


def test_at_sigma_is_limited_to_the_clip():
    with pytest.raises(ConfigError, match="dispersion.at_sigma"):
        PlantConfig().replace(dispersion={"at_sigma": 3.5})
    with pytest.raises(ConfigError, match="dispersion.engine_lag_rel"):
        PlantConfig().replace(dispersion={"engine_lag_rel": 0.4})


def test_worst_names_the_most_frequent_failure():
    from sim.stats import EvalStats
    from sim.evaluate import baseline_factory, run_episodes
    st = EvalStats.from_results(run_episodes(PlantConfig(), baseline_factory, 40, 2))
    name, share = mc.worst(st).split(" ")
    counts = {k: st.landings - st.satisfied[k] for k in st.satisfied}
    counts.update({k: v for k, v in st.reasons.items() if k != "landed"})
    assert counts[name] == max(counts.values()) and share == f"({max(counts.values()) / st.n:.1%})"


def test_the_command_fills_its_markers_and_refuses_a_file_without_them(tmp_path, capsys):
    doc = tmp_path / "fr.md"
    doc.write_text(f"# Flight readiness\n\nbefore\n{mc.MARK_BEGIN}\nold table\n{mc.MARK_END}\nafter\n")
    js = tmp_path / "mc.json"
    argv = ["--policy", "baseline", "--episodes", "3", "--only", "nominal", "--only", "cg_offset_m+3",
            "--no-progress", "--out", str(doc), "--json", str(js)]
    assert mc.main(argv) == 0
    text = doc.read_text()
    assert text.startswith("# Flight readiness\n\nbefore\n") and text.endswith("\nafter\n")
    assert "old table" not in text and "centre of mass along the body axis +0.3 m (3σ)" in text
    rows = json.loads(js.read_text())["rows"]
    assert [r["name"] for r in rows] == ["nominal", "cg_offset_m+3"] and rows[1]["dispersion"]["fixed_draw"]
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    capsys.readouterr()
    assert mc.main(["--policy", "baseline", "--episodes", "3", "--out", str(bare)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--out" in err and "markers" in err and bare.read_text() == "no markers\n"
    assert mc.main(["--policy", "nonesuch", "--episodes", "3"]) == 2
    assert "nonesuch" in capsys.readouterr().err
    assert mc.main(["--policy", "baseline", "--only", "thrust+9"]) == 2
    assert "thrust+9" in capsys.readouterr().err


def test_include_puts_an_earlier_runs_columns_beside_and_refuses_another_experiment(tmp_path, capsys):
    first = tmp_path / "guide.json"
    only = ["--only", "nominal", "--only", "cg_offset_m+3"]
    assert mc.main(["--policy", "guide", "--episodes", "3", *only, "--no-progress", "--json", str(first)]) == 0
    capsys.readouterr()
    doc = tmp_path / "t.md"
    assert mc.main(["--policy", "baseline", "--episodes", "3", *only, "--no-progress", "--include", str(first),
                    "--out", str(doc)]) == 0
    text = doc.read_text()
    head = next(line for line in text.splitlines() if line.startswith("| row |"))
    assert head.index("`baseline`") < head.index("`guide`")               # this run's columns first
    inc = json.loads(first.read_text())
    want = inc["rows"][1]["controllers"]["guide"]["success_rate"]
    row = next(line for line in text.splitlines() if line.startswith("| centre of mass"))
    assert row.split("|")[4].strip().startswith(f"{want:.3f}") and inc["command"] in text
    capsys.readouterr()
    for argv, needle in ((["--episodes", "4"], "episodes"), (["--seed", "1"], "seed"),
                         (["--policy", "guide"], "already a column"),
                         (["--only", "thrust_rel+3"], "thrust_rel+3")):
        base = ["--episodes", "3", "--no-progress", "--include", str(first), *only]
        if "--only" in argv:
            base = ["--episodes", "3", "--no-progress", "--include", str(first)]
        assert mc.main(base + argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and needle in err and "--include" in err, err
    changed = dict(inc, rows=[dict(r, dispersion={**r["dispersion"], "cg_offset_m": 0.2}) for r in inc["rows"]])
    (tmp_path / "changed.json").write_text(json.dumps(changed))
    assert mc.main(["--episodes", "3", *only, "--include", str(tmp_path / "changed.json")]) == 2
    assert "other dispersion settings" in capsys.readouterr().err
    # a file written before a dispersion field existed (the key absent, i.e. at its default) is the same experiment;
    # a key the config does not know is not
    older = dict(inc, rows=[dict(r, dispersion={k: v for k, v in r["dispersion"].items() if k != "latency_max_s"})
                            for r in inc["rows"]])
    (tmp_path / "older.json").write_text(json.dumps(older))
    assert mc.main(["--policy", "baseline", "--episodes", "3", *only, "--no-progress",
                    "--include", str(tmp_path / "older.json")]) == 0
    capsys.readouterr()
    alien = dict(inc, rows=[dict(r, dispersion={**r["dispersion"], "no_such_field": 0.0}) for r in inc["rows"]])
    (tmp_path / "alien.json").write_text(json.dumps(alien))
    assert mc.main(["--episodes", "3", *only, "--include", str(tmp_path / "alien.json")]) == 2
    assert "other dispersion settings" in capsys.readouterr().err
    assert mc.main(["--episodes", "3"]) == 2
    assert "--policy" in capsys.readouterr().err
    # a row missing an included controller's statistics is refused before any flight, naming row and controller
    holed = dict(inc, rows=[dict(r, controllers={}) if r["name"] == "nominal" else r for r in inc["rows"]])
    (tmp_path / "holed.json").write_text(json.dumps(holed))
    assert mc.main(["--policy", "baseline", "--episodes", "3", *only, "--include", str(tmp_path / "holed.json")]) == 2
    err = capsys.readouterr().err
    assert "'nominal'" in err and "'guide'" in err and err.count("\n") == 1
    # --json may not overwrite an --include; a merge run's JSON holds every column of its table
    assert mc.main(["--episodes", "3", *only, "--include", str(first), "--json", str(first)]) == 2
    assert "--json" in capsys.readouterr().err and json.loads(first.read_text()) == inc
    merged = tmp_path / "merged.json"
    assert mc.main(["--policy", "baseline", "--episodes", "3", *only, "--no-progress", "--include", str(first),
                    "--json", str(merged)]) == 0
    m = json.loads(merged.read_text())
    assert m["policies"] == ["baseline", "guide"] and m["included"][0]["command"] == inc["command"]
    assert m["rows"][1]["controllers"]["guide"] == inc["rows"][1]["controllers"]["guide"]


def _episode_bits(cfg: PlantConfig, ids, seed: int = 7, steps: int = 25) -> np.ndarray:
    core = RocketCore(cfg, len(ids))
    core.reset(seed, np.asarray(ids))
    cmd = np.tile([0.4, -0.3, 0.2, 0.1], (len(ids), 1))
    for k in range(steps):
        core.step(cmd * (-1) ** (k // 3))         # a command that changes, so latency matters
    return core.Y.copy()


def test_a_drawn_latency_flies_exactly_like_that_fixed_latency():
    cfg = PlantConfig().replace(dispersion={"latency_max_s": 0.05})
    core = RocketCore(cfg, 40)
    core.reset(7)
    k = core.p.latency_substeps.astype(int)
    assert set(k) == set(range(6))                         # 0..5 substeps of 10 ms
    y = _episode_bits(cfg, range(40))
    for kk in (0, 3, 5):
        i = int(np.flatnonzero(k == kk)[0])
        fixed = PlantConfig().replace(timing={"latency_s": kk * 0.01})
        assert np.array_equal(_episode_bits(fixed, [i])[:, 0], y[:, i]), kk
    with pytest.raises(ConfigError, match="dispersion.latency_max_s"):
        PlantConfig().replace(dispersion={"latency_max_s": 0.08}, timing={"latency_s": 0.05})


def test_a_drawn_gimbal_gain_flies_exactly_like_that_fixed_gain():
    cfg = PlantConfig().replace(dispersion={"gimbal_gain_rel": 0.1, "fixed_draw": True, "at_sigma": -3.0})
    y = _episode_bits(cfg, [0, 1])
    fixed = PlantConfig().replace(actuator={"gimbal_gain": 1.0 - 0.3})
    assert np.allclose(_episode_bits(fixed, [0, 1]), y, rtol=0, atol=1e-9)


def test_a_spread_gimbal_gain_is_uniform_on_its_interval_and_flies_like_that_fixed_gain():
    cfg = PlantConfig().replace(dispersion={"gimbal_gain_spread_rel": 0.3})
    assert cfg.dispersion.any_parameter()
    core = RocketCore(cfg, 4000)
    core.reset(11)
    g = core.p.gimbal_gain
    assert g.min() >= 0.7 and g.max() <= 1.3 and g.min() < 0.71 and g.max() > 1.29
    counts = np.histogram(g, bins=6, range=(0.7, 1.3))[0]  # uniform: each sixth of the interval ~ 667 of 4000
    assert counts.min() > 560 and counts.max() < 780, counts
    other = RocketCore(cfg, 4000)
    other.reset(12)
    assert not np.array_equal(other.p.gimbal_gain, g)       # each seed its own draw
    y = _episode_bits(cfg, [0, 1, 2])
    core = RocketCore(cfg, 3)
    core.reset(7, np.arange(3))                               # _episode_bits' seed and ids
    for i, gain in enumerate(core.p.gimbal_gain):
        fixed = PlantConfig().replace(actuator={"gimbal_gain": float(gain)})
        assert np.allclose(_episode_bits(fixed, [i])[:, 0], y[:, i], rtol=0, atol=1e-9)
    for bad, msg in (({"gimbal_gain_spread_rel": 1.0}, "must be < 1"),
                     ({"gimbal_gain_spread_rel": 0.2, "gimbal_gain_rel": 0.1}, "set one of them")):
        with pytest.raises(ConfigError, match=f"dispersion.gimbal_gain_spread_rel.*{msg}"):
            PlantConfig().replace(dispersion=bad)
