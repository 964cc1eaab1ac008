"""The margin options of the plant and rajs-eval: latency (the previous command held for the first D ms of
each period), a gimbal gain and the servo lag scale; each against an exact equivalent, the flags' mistakes
refused, and the margin read off a success curve (sim.stats.margin) on synthetic curves."""

from __future__ import annotations

import numpy as np
import pytest

from sim.config import ConfigError, PlantConfig
from sim.core import RocketCore
from evaluation.cli import build_parser, config_from_args, main as eval_main
from sim.stats import margin
from tests.sim_helpers import fixed_initial

N, PERIODS = 3, 60


def _commands(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.3, 0.3, (PERIODS, N, 4))
    a[:, :, 3] = rng.uniform(0.2, 1.0, (PERIODS, N))
    return a


def _fly(cfg: PlantConfig, cmds: np.ndarray) -> np.ndarray:
    core = RocketCore(cfg, N)
    core.reset(5, np.arange(N))
    for a in cmds:
        core.step(a)
    return core.Y.copy()


def _plant() -> PlantConfig:
    return fixed_initial(PlantConfig().replace(wind={"enabled": False}))


def test_latency_of_half_a_period_is_a_twice_as_fast_loop_sent_the_commands_late():
    cmds = _commands()
    late = _fly(_plant().replace(timing={"latency_s": 0.05}), cmds)
    # the same physics: a 0.05 s period fed a_{t-1} then a_t in the two halves of each 0.1 s period
    prev = np.concatenate([np.tile([0.0, 0.0, 0.0, -1.0], (1, N, 1)), cmds[:-1]])
    halves = np.stack([prev, cmds], axis=1).reshape(2 * PERIODS, N, 4)
    fast = _fly(_plant().replace(timing={"control_period_s": 0.05}), halves)
    assert np.array_equal(late, fast)
    assert not np.array_equal(late, _fly(_plant(), cmds))


def test_latency_of_a_whole_period_is_the_one_period_delay_and_zero_is_nominal():
    cmds = _commands(1)
    whole = _fly(_plant().replace(timing={"latency_s": 0.1}), cmds)
    assert np.array_equal(whole, _fly(_plant().replace(dispersion={"computation_delay": True}), cmds))
    assert np.array_equal(_fly(_plant().replace(timing={"latency_s": 0.0}), cmds), _fly(_plant(), cmds))


def test_a_gimbal_gain_scales_the_deflection_a_command_asks_for():
    cmds = _commands(2)
    half = cmds.copy()
    half[:, :, :3] *= 0.5
    assert np.array_equal(_fly(_plant().replace(actuator={"gimbal_gain": 2.0}), half), _fly(_plant(), cmds))


def test_a_gimbal_travel_limit_caps_the_deflection_and_leaves_smaller_commands_alone():
    cmds = _commands(3)                                   # |a| <= 0.3 of the full scale: inside a 0.7 travel
    assert np.array_equal(_fly(_plant().replace(actuator={"travel_rel": 0.7}), cmds), _fly(_plant(), cmds))
    cfg = _plant().replace(actuator={"travel_rel": 0.7})
    core = RocketCore(cfg, N)
    core.reset(5, np.arange(N))
    peak = 0.0
    for t in range(30):                                    # full-scale commands, alternating every 1.5 s
        a = np.tile([1.0, -1.0, 1.0, 0.5], (N, 1)) * (1 if (t // 15) % 2 == 0 else -1)
        a[:, 3] = 0.5
        core.step(a)
        peak = max(peak, float(np.abs(core.delta).max()))
    limit = np.deg2rad(cfg.actuator.max_deflection_deg * 0.7)
    assert peak == pytest.approx(limit, rel=1e-12)        # reached, never passed
    nominal = RocketCore(_plant(), N)
    nominal.reset(5, np.arange(N))
    for _ in range(15):
        nominal.step(np.tile([1.0, -1.0, 1.0, 0.5], (N, 1)))
    assert np.abs(nominal.delta).max() > 1.2 * limit      # without the limit the same command goes further


@pytest.mark.parametrize("argv,needle", [
    (["--latency-ms", "15"], "latency_s"), (["--latency-ms", "120"], "latency_s"),
    (["--delay", "--latency-ms", "50"], "--delay"), (["--gimbal-gain", "0"], "gimbal_gain"),
    (["--actuator-lag-scale", "-1"], "--actuator-lag-scale"), (["--gimbal-travel", "1.2"], "travel_rel"),
    (["--gimbal-travel", "0"], "travel_rel")])
def test_margin_flag_mistakes_are_one_line_exit_2(argv, needle, capsys):
    assert eval_main([*argv, "--episodes", "2", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err


def test_the_flags_set_the_plant():
    cfg = config_from_args(build_parser().parse_args(["--latency-ms", "30", "--gimbal-gain", "1.3",
                                                      "--actuator-lag-scale", "1.5", "--gimbal-travel", "0.7"]))
    assert cfg.timing.latency_s == pytest.approx(0.03) and cfg.timing.latency_substeps == 3
    assert cfg.actuator.gimbal_gain == 1.3 and cfg.actuator.lag_s == pytest.approx(0.075)
    assert cfg.actuator.travel_rel == 0.7
    with pytest.raises(ConfigError):
        PlantConfig().replace(timing={"latency_s": 0.2})


def test_margin_on_synthetic_curves():
    x = np.arange(0, 101, 10.0)
    s = np.array([0.96, 0.958, 0.955, 0.952, 0.949, 0.945, 0.93, 0.9, 0.8, 0.6, 0.3])
    # at most one point (0.01) below the nominal 0.96: 0.952 at 30 ms holds, 0.949 at 40 ms does not
    assert margin(x, s, nominal=0.0) == (None, 30.0)
    g = np.round(np.arange(0.5, 1.51, 0.1), 10)
    sg = np.array([0.5, 0.8, 0.94, 0.951, 0.955, 0.96, 0.958, 0.957, 0.953, 0.945, 0.95])
    lo, hi = margin(g, sg, nominal=1.0)
    assert lo == pytest.approx(-0.2) and hi == pytest.approx(0.3)      # 1.4 fails, so 1.5 does not count
    assert margin(g, sg, nominal=1.0, loss=0.5) == pytest.approx((-0.5, 0.5))
    with pytest.raises(ValueError, match="nominal"):
        margin(g, sg, nominal=1.05)


def test_the_margins_bench_writes_its_curves_and_refuses_a_bad_output_first(tmp_path, capsys):
    from tests.bench_helpers import bench_module
    m = bench_module("margins")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert m.main(["--policy", "baseline", "--episodes", "4", "--out", str(blocker / "sub")]) == 2
    assert "margins: error" in capsys.readouterr().err
    out = tmp_path / "m"
    assert m.main(["--policy", "guide", "--episodes", "6", "--workers", "1", "--latency-ms", "0", "50",
                   "--gains", "0.8", "1", "--out", str(out)]) == 0
    import json
    res = json.loads((out / "margins.json").read_text())["controllers"]["guide"]
    assert len(res["latency"]) == 2 and len(res["gain"]) == 2 and 0 <= res["latency"][0] <= 1
    assert (out / "latency.png").stat().st_size > 1000 and (out / "gain.png").is_file()
