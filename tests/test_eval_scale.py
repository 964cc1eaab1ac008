"""rajs-eval at scale: the streamed statistics (hand-checked), Wilson intervals, exact sums and the p99
sketch; split invariance over chunks, processes and a local Ray cluster; the generated C in the loop
(host and qemu PIL) against the torch golden, bit for bit; PIL crashes and hangs; bad input; the figures."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from evaluation.resolve import resolve
from export import loop
from evaluation.cli import main as eval_main
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import baseline_factory, fly, run_episodes
from evaluation.shard import chunks, evaluate_chunk, run_local
from sim.stats import EvalStats, ExactSum, LogHistogram, wilson_interval
from sim.terminal import CONSTRAINED_NAMES, Reason
from tests.export_helpers import DEFAULT_POLICY

POLICY = "policies/ppo-rajs-incremental.pt"          # a trained incremental policy


# ------------------------------------------------------------------------------------- arithmetic
def test_wilson_interval_by_hand():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(3.8414588 / 13.8414588, rel=1e-6)        # z²/(n+z²)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2365931, 0.7634069), abs=1e-6)
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(10 / 13.8414588, rel=1e-6)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_exact_sum_does_not_depend_on_the_order():
    v = np.array([1e16, 1.0, -1e16, 1.0, 3e-300, 0.1, 0.2, 0.3])
    assert sum(v) != sum(v[::-1])                       # plain float sums do depend on it
    a, b, c = ExactSum(), ExactSum(), ExactSum()
    a.add(v)
    b.add(v[::-1])
    c.add(v[4:])
    c.merge(_sum(v[:4]))
    from fractions import Fraction
    exact = sum((Fraction(x) for x in v), Fraction(0))
    assert a.fraction() == b.fraction() == c.fraction() == exact
    assert a.mean(8) == float(exact / 8)


def _sum(v):
    s = ExactSum()
    s.add(v)
    return s


def test_log_histogram_quantile_within_its_relative_error():
    rng = np.random.default_rng(0)
    x = np.exp(rng.normal(0, 3, size=20001))
    h = LogHistogram()
    h.add(x[:7000])
    h2 = LogHistogram()
    h2.add(x[7000:])
    h.merge(h2)
    for q in (0.5, 0.9, 0.99):
        exact = np.sort(x)[math.ceil(q * x.size) - 1]                 # nearest rank
        assert abs(h.quantile(q) - exact) <= LogHistogram.rel_error * exact * (1 + 1e-9)
    assert LogHistogram().quantile(0.99) is None


def _results(reasons, normalized, physical, f2, initial, wind=None):
    landed = np.array([r == Reason.LANDED for r in reasons])
    e = np.array(normalized, float)
    out = {"reason": np.array(reasons), "landed": landed, "success": landed & (e <= 1).all(axis=1),
           "normalized_error": e, "physical_error": np.array(physical, float), "f2": np.array(f2),
           "initial_obs": np.array(initial, float)}
    if wind is not None:
        out["wind_mps"] = np.array(wind, float)
    return out


def test_statistics_of_a_hand_checked_set():
    good, tilted = [0.5] * 9, [0.5] * 5 + [2.0] + [0.5] * 3          # tilted: pitch out of tolerance
    phys_good, phys_tilted = [1.0] * 9, [1.0] * 5 + [6.0] + [1.0] * 3
    start_near = [100.0, 2000, 0, -10, -300, 0] + [0] * 7                   # |r0| = 100 m, flying towards the pad
    start_far = [0.0, 2000, 900, 0, -300, 10] + [0] * 7                     # |r0| = 900 m, flying away
    res = _results([Reason.LANDED, Reason.LANDED, Reason.FUEL_EXHAUSTION, Reason.SPEED_REVERSAL],
                   [good, tilted, [9] * 9, [9] * 9], [phys_good, phys_tilted, [50] * 9, [50] * 9],
                   [0.01, 0.03, 0.05, 0.07], [start_near, start_far, start_near, start_far],
                   wind=[[3.0, 4.0], [0.0, -14.0], [-1.0, 0.0], [12.0, 9.0]])       # 5, 14, 1 and 15 m/s
    d = EvalStats.from_results(res).to_dict()
    assert d["episodes"] == 4 and d["success_rate"] == 0.25 and d["landing_rate"] == 0.5
    assert d["success_rate_ci95"] == list(wilson_interval(1, 4))
    assert d["termination"] == {"landed": 0.5, "fuel_exhaustion": 0.25, "speed_reversal": 0.25,
                                "early_termination": 0.0, "time_limit": 0.0}
    assert d["constraints"]["pitch"]["satisfaction_rate"] == 0.5
    assert d["constraints"]["x"]["satisfaction_rate"] == 1.0
    assert d["constraints"]["pitch"]["satisfaction_rate_ci95"] == list(wilson_interval(1, 2))
    assert d["constraints"]["pitch"]["p99_error"] == pytest.approx(6.0, rel=LogHistogram.rel_error)   # within landings
    assert d["constraints"]["x"]["p99_error"] == pytest.approx(1.0, rel=LogHistogram.rel_error)
    assert d["f2"] == pytest.approx(0.04, rel=1e-15)
    radius = {tuple(r["r0_m"]): (r["episodes"], r["success_rate"]) for r in d["by_start"]["radius"]}
    assert radius[(0.0, 200.0)] == (2, 0.5) and radius[(800.0, 1000.0)] == (2, 0.0)
    direction = [(r["episodes"], r["success_rate"]) for r in d["by_start"]["direction"]]
    assert direction[0] == (2, 0.5) and direction[4] == (2, 0.0)          # towards the pad / away from it
    wind = {tuple(r["wind_mps"]): (r["episodes"], r["success_rate"]) for r in d["by_start"]["wind"]}
    assert wind[(0.0, 2.5)] == (1, 0.0) and wind[(5.0, 7.5)] == (1, 1.0)    # 5 m/s falls in [5, 7.5)
    assert wind[(12.5, 15.0)] == (1, 0.0) and wind[(15.0, None)] == (1, 0.0) and wind[(2.5, 5.0)] == (0, None)


def test_run_episodes_reports_each_episodes_true_wind():
    cfg = PlantConfig()
    res = run_episodes(cfg, baseline_factory, 3, 11, first_episode=2)
    core = RocketCore(cfg, 3)
    core.reset(11, np.arange(2, 5))
    assert np.array_equal(res["wind_mps"], core.wind_mps)
    speed = np.hypot(res["wind_mps"][:, 0], res["wind_mps"][:, 1])
    assert ((speed >= cfg.wind.speed_min_mps) & (speed <= cfg.wind.speed_max_mps)).all() and speed.max() > 0


# ----------------------------------------------------------------------------- split invariance
def _stats(policy, seed, start, stop, batch):
    cfg = PlantConfig()
    c = chunks(cfg, policy, seed, stop, batch)
    c = [x for x in c if x.start >= start]
    return run_local(c, 1)


def test_one_run_of_2n_equals_two_runs_of_n_merged_with_a_trained_policy():
    one = _stats(POLICY, 9, 0, 48, 48).to_dict()
    # two runs of N = 24, each in chunks of 7 (batches of 7 and 3 rows: the padded forward keeps the bits)
    cfg = PlantConfig()
    a = run_episodes(cfg, resolve(POLICY, cfg)[0], 24, 9, batch_size=7)
    b = run_episodes(cfg, resolve(POLICY, cfg)[0], 24, 9, batch_size=7, first_episode=24)
    merged = EvalStats.from_results(a).merge(EvalStats.from_results(b)).to_dict()
    assert json.dumps(one, sort_keys=True) == json.dumps(merged, sort_keys=True)
    whole = run_episodes(cfg, resolve(POLICY, cfg)[0], 48, 9, batch_size=48)
    for k in ("terminal_obs", "f2", "time_s"):
        got = np.concatenate([a[k], b[k]])
        assert np.array_equal(np.nan_to_num(got).view(np.uint64), np.nan_to_num(whole[k]).view(np.uint64)), k


def test_cli_workers_2_and_ray_local_write_the_same_json_as_workers_1(tmp_path):
    outs = {}
    for name, extra in (("w1", []), ("w2", ["--workers", "2"]), ("ray", ["--ray", "local"])):
        out = tmp_path / f"{name}.json"
        rc = eval_main(["--policy", POLICY, "--episodes", "60", "--seed", "4", "--batch-size", "16",
                        "--no-progress", "--json", str(out), *extra])
        assert rc == 0
        outs[name] = out.read_bytes()
    assert outs["w1"] == outs["w2"] == outs["ray"]
    d = json.loads(outs["w1"])
    assert d["episodes"] == 60 and "success_rate_ci95" in d and d["policy"] == POLICY


# ------------------------------------------------------------------------------ C in the loop
def _fly_recorded(spec: str, episodes: int, seed: int):
    cfg = PlantConfig()
    factory, _ = resolve(spec, cfg)
    core = RocketCore(cfg, episodes)
    core.reset(seed, np.arange(episodes))
    ctl = factory(cfg, episodes)
    cmds = []
    try:
        fly(core, ctl, lambda a: cmds.append(a.copy()))
    finally:
        if hasattr(ctl, "close"):
            ctl.close()
    return core.episode_results(np.arange(episodes)), np.array(cmds), ctl


@pytest.fixture(scope="module")
def c_folder(tmp_path_factory):
    from export.cli import main as export_main
    out = tmp_path_factory.mktemp("c") / "c"
    assert export_main(["c", "--policy", POLICY, "-o", str(out)]) == 0
    return out


def test_c_and_pil_episodes_equal_the_golden_bit_for_bit(c_folder):
    n, seed = 6, 21
    gold, gcmd, _ = _fly_recorded(f"golden:{POLICY}", n, seed)
    host, hcmd, _ = _fly_recorded(f"c:{c_folder}", n, seed)
    pil, pcmd, ctl = _fly_recorded(f"pil:{c_folder}", n, seed)
    assert gcmd.shape == hcmd.shape == pcmd.shape and gcmd.shape[0] > 100
    for cmd in (hcmd, pcmd):
        assert np.array_equal(cmd.view(np.uint64), gcmd.view(np.uint64)), "applied commands differ"
    for res in (host, pil):
        assert np.array_equal(np.nan_to_num(res["terminal_obs"]).view(np.uint64),
                              np.nan_to_num(gold["terminal_obs"]).view(np.uint64)), "terminal states differ"
        assert (res["reason"] == gold["reason"]).all()
    t = ctl.timing()
    assert t["exchanges"] == gcmd.shape[0] - 1 and 0 < t["max_s"] < PlantConfig().timing.control_period_s
    # the golden (float32, the C's tanh) and the torch policy (float32 torch) fly nearly alike
    torch_res, _, _ = _fly_recorded(POLICY, n, seed)
    assert (torch_res["reason"] == gold["reason"]).mean() >= 0.5


def test_cli_flies_c_and_pil_and_reports_the_round_trip(c_folder, tmp_path, capsys):
    js = {}
    for spec in (f"c:{c_folder}", f"pil:{c_folder}", f"golden:{POLICY}"):
        out = tmp_path / (spec.partition(":")[0] + ".json")
        assert eval_main(["--policy", spec, "--episodes", "5", "--seed", "3", "--no-progress",
                          "--json", str(out)]) == 0
        js[spec.partition(":")[0]] = json.loads(out.read_text())
    text = capsys.readouterr().out
    assert "round trip per exchange" in text
    assert js["pil"]["loop_round_trip"]["exchanges"] > 100
    strip = lambda d: {k: v for k, v in d.items() if k not in ("policy", "policy_sha256", "loop_round_trip")}   # noqa: E731
    assert strip(js["c"]) == strip(js["pil"]) == strip(js["golden"])      # return codes included
    rc = js["c"]["c_return_codes"]
    assert rc["nonzero"] == 0 and rc["by_code"] == {"0": rc["steps"]} and rc["steps"] > 5 * 100
    assert "C step return codes: 0 non-zero" in text


@pytest.mark.parametrize("spec", ["c", "pil", "golden"])
def test_c_return_codes_are_counted_over_running_episodes(spec, c_folder):
    from export.golden import ERR_NONFINITE_INPUT
    cfg = PlantConfig()
    name = f"golden:{POLICY}" if spec == "golden" else f"{spec}:{c_folder}"
    ctl = resolve(name, cfg)[0](cfg, 3)
    obs = np.zeros((3, 13))
    obs[1, 4] = np.nan                   # a sensor fault on row 1
    obs[2, 0] = np.inf                   # and on row 2, whose episode has ended
    try:
        ctl.set_running(np.array([True, True, False]))
        ctl.act(obs)
        ctl.set_running(np.array([True, False, False]))
        ctl.act(np.zeros((3, 13)))
    finally:
        if hasattr(ctl, "close"):
            ctl.close()
    assert ctl.return_codes() == {0: 2, ERR_NONFINITE_INPUT: 1}


def _aarch64_program(tmp_path: Path, name: str, body: str) -> str:
    src = tmp_path / f"{name}.c"
    src.write_text("#include <unistd.h>\n#include <stdio.h>\n#include <time.h>\nint main(void) {" + body + "}\n")
    exe = tmp_path / name
    subprocess.run(["aarch64-linux-gnu-gcc", "-static", "-O1", str(src), "-o", str(exe)], check=True)
    return str(exe)


def test_pil_crash_and_hang_are_reported_as_pil_failures(tmp_path, monkeypatch):
    obs = np.zeros((2, 13))
    crash = _aarch64_program(tmp_path, "crash", "char b[8]; if (read(0, b, 8) < 0) return 1; "
                                                "return *(volatile int *)0;")
    ctl = loop.PILController(crash, 2, 0.1)
    with pytest.raises(loop.PILError, match=r"exited with status -11"):
        ctl.act(obs)
    monkeypatch.setattr(loop, "PIL_START_S", 0.3)
    monkeypatch.setattr(loop, "PIL_HANG_PERIODS", 2)
    hang = _aarch64_program(tmp_path, "hang", "sleep(100); return 0;")
    ctl = loop.PILController(hang, 2, 0.1)
    import time
    t0 = time.perf_counter()
    with pytest.raises(loop.PILError, match=r"hung: no reply within 0\.5"):   # 2 periods + the start allowance
        ctl.act(obs)
    assert time.perf_counter() - t0 < 3.0
    assert ctl.proc.poll() is not None                   # the hung process is gone


def test_pil_exchange_answered_late_is_counted_not_fatal(tmp_path):
    # a stand-in PIL process that answers every exchange of 2 rows correctly in form but 0.15 s late:
    # over the 0.1 s deadline, under the hang limit; the run goes on and timing() counts the late ones
    body = ("unsigned char b[8 + 2 + 2 * 13 * 4]; unsigned char r[2 * 20] = {0}; "
            "for (;;) { size_t got = 0; while (got < sizeof b) { ssize_t k = read(0, b + got, sizeof b - got); "
            "if (k <= 0) return 0; got += (size_t)k; } "
            "struct timespec t = {0, 150000000}; nanosleep(&t, 0); if (write(1, r, sizeof r) != sizeof r) return 1; }")
    slow = _aarch64_program(tmp_path, "slow", body)
    ctl = loop.PILController(slow, 2, 0.1)
    try:
        for _ in range(3):
            cmd = ctl.act(np.zeros((2, 13)))
            assert cmd.shape == (2, 4)
    finally:
        ctl.close()
    t = ctl.timing()
    assert t["exchanges"] == 2 and t["over_deadline"] == 2 and t["deadline_s"] == 0.1   # the first is the start


# --------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("argv, msg", [
    (["--policy", "nonesuch"], "unknown policy 'nonesuch'"),
    (["--episodes", "0"], "--episodes: must be >= 1"),
    (["--episodes", "-3"], "--episodes: must be >= 1"),
    (["--workers", "0"], "--workers: must be >= 1"),
    (["--workers", "2", "--ray", "local"], "--ray conflicts with --workers"),
    (["--compare", "baseline"], "--compare needs --plots"),
    (["--ray", "127.0.0.1:1"], "cannot reach a Ray cluster at '127.0.0.1:1'"),
    (["--ray", "auto"], "cannot reach a Ray cluster at 'auto'"),
    (["--policy", "c:/nonexistent"], "/nonexistent is not a directory"),
    (["--policy", "pil:tests"], "expected one NAME_manifest.json"),
    (["--policy", "golden:/nonexistent.pt"], "is not a policy file"),
])
def test_bad_input_is_one_line_exit_2(argv, msg, capsys):
    assert eval_main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err


def test_c_folder_edited_or_without_a_step_function_is_refused(c_folder, tmp_path, capsys):
    edited = tmp_path / "edited"
    shutil.copytree(c_folder, edited)
    src = next(edited.glob("*_policy.c"))
    src.write_text(src.read_text() + "\n/* edited */\n")
    assert eval_main(["--policy", f"c:{edited}", "--no-progress"]) == 2
    assert "does not match its manifest" in capsys.readouterr().err
    other = tmp_path / "period"
    shutil.copytree(c_folder, other)
    assert eval_main(["--policy", f"c:{other}", "--control-period", "0.05", "--no-progress"]) == 2
    assert "exported for a 0.1 s control period" in capsys.readouterr().err


def test_corrupt_policy_file_and_unwritable_outputs_leave_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a policy")
    js = tmp_path / "out.json"
    assert eval_main(["--policy", str(bad), "--json", str(js), "--no-progress"]) == 2
    assert "--policy" in capsys.readouterr().err and not js.exists()
    f = tmp_path / "file"
    f.write_text("x")
    assert eval_main(["--plots", str(f), "--episodes", "2", "--no-progress"]) == 2
    assert "--plots" in capsys.readouterr().err


# ------------------------------------------------------------------------------------ figures
def test_plots_render(tmp_path, capsys):
    out = tmp_path / "figs"
    assert eval_main(["--policy", POLICY, "--episodes", "12", "--seed", "2", "--no-progress",
                      "--plots", str(out), "--compare", "baseline", "--figure-episodes", "16"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["actions.png", "flight_summary.json", "propellant.png", "success_by_start.png", "success_vs_wind.json",
                     "success_vs_wind.png", "terminal_errors.png", "time_histories.png", "touchdown_dispersion.png",
                     "trajectories.png"]
    bins = json.loads((out / "success_vs_wind.json").read_text())["bins"]
    assert sum(b["episodes"] for b in bins) == 16 and all(0 <= b["wind_mps"][0] < 25 for b in bins)
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert "wrote" in capsys.readouterr().out


def test_the_default_policy_is_still_a_policy(capsys):
    assert eval_main(["--policy", str(DEFAULT_POLICY), "--episodes", "3", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert all(f"    {name} " in out for name in CONSTRAINED_NAMES)


@pytest.mark.parametrize("spec", ["baseline", POLICY, "c"])
def test_compacting_a_chunk_changes_no_bit(spec, c_folder, monkeypatch):
    """Finished episodes leave the batch (sim.evaluate's compaction): every per-episode result stays the
    same bit for bit as flying the whole chunk to the end."""
    import sim.evaluate as ev
    cfg = PlantConfig()
    name = f"c:{c_folder}" if spec == "c" else spec
    factory = ev.baseline_factory if spec == "baseline" else resolve(name, cfg)[0]
    monkeypatch.setattr(ev, "COMPACT_MIN_ENVS", 2)
    monkeypatch.setattr(ev, "COMPACT_BELOW", 0.9)
    calls = []
    real = ev.RocketCore.snapshot
    monkeypatch.setattr(ev.RocketCore, "snapshot", lambda self, idx: calls.append(len(idx)) or real(self, idx))
    compact = run_episodes(cfg, factory, 24, 13, batch_size=24)
    assert len(calls) >= 2                                # it really compacted, more than once
    monkeypatch.setattr(ev, "COMPACT_BELOW", 0.0)
    whole = run_episodes(cfg, factory, 24, 13, batch_size=24)
    for k in whole:
        a, b = np.nan_to_num(compact[k]), np.nan_to_num(whole[k])
        assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), k


def test_success_by_start_bins_use_the_noise_free_start():
    """With --sensor-noise the controller reads noisy observations, but the statistics bin each episode
    by where it really started."""
    from sim.evaluate import baseline_factory
    clean = run_episodes(PlantConfig(), baseline_factory, 4, 5)
    noisy_cfg = PlantConfig().replace(dispersion={"sensor_noise": True})
    noisy = run_episodes(noisy_cfg, baseline_factory, 4, 5)
    assert np.array_equal(noisy["initial_obs"], clean["initial_obs"])
    core = RocketCore(noisy_cfg, 4)
    assert not np.array_equal(core.reset(5, np.arange(4)), clean["initial_obs"])     # the reading is noisy


def test_recorded_flights_hold_each_flight_until_its_end_and_the_quantities_are_physical():
    from evaluation.plots import record_flights
    from sim.evaluate import baseline_factory
    cfg = PlantConfig()
    res = record_flights(cfg, baseline_factory, 8, 5)
    s = res["series"]
    assert set(s) == {"throttle", "thrust_tilt_deg", "alpha_deg", "q_pa", "q_alpha_pa_deg"}
    for i, k in enumerate(res["steps"]):
        col = s["throttle"][:, i]
        assert np.isfinite(col[:k - 1]).all() and np.isnan(col[k:]).all()
    th = s["throttle"][np.isfinite(s["throttle"])]
    assert (th >= cfg.engine.throttle_floor - 1e-9).all() and (th <= 1 + 1e-9).all()
    a = s["alpha_deg"][np.isfinite(s["alpha_deg"])]
    assert (a >= 0).all() and (a <= 180).all()
    qa = s["q_alpha_pa_deg"]
    assert np.allclose(qa[np.isfinite(qa)], (s["q_pa"] * s["alpha_deg"])[np.isfinite(qa)])
    used = res["initial_mass_kg"] - res["terminal_mass_kg"]
    assert (used > 0).all()


def test_figure_episodes_must_be_positive(capsys):
    assert eval_main(["--plots", "/tmp", "--figure-episodes", "0", "--episodes", "2", "--no-progress"]) == 2
    assert "--figure-episodes" in capsys.readouterr().err


def test_the_statistics_of_a_policy_its_golden_and_its_c_name_the_same_network(c_folder, tmp_path):
    import hashlib
    want = hashlib.sha256(Path(POLICY).read_bytes()).hexdigest()
    got = {}
    for name in (POLICY, f"golden:{POLICY}", f"c:{c_folder}"):
        out = tmp_path / f"{len(got)}.json"
        assert eval_main(["--policy", name, "--episodes", "2", "--no-progress", "--json", str(out)]) == 0
        got[name] = json.loads(out.read_text()).get("policy_sha256")
    assert set(got.values()) == {want}
    out = tmp_path / "b.json"
    assert eval_main(["--policy", "baseline", "--episodes", "2", "--no-progress", "--json", str(out)]) == 0
    assert "policy_sha256" not in json.loads(out.read_text())


def test_the_flight_summary_is_the_figures_numbers():
    """flight_summary on hand-made flights: the ellipse is 3σ of the near landings' covariance, the gross
    miss is counted not fitted, medians are over landings, the per-flight peaks over each flight's record."""
    from evaluation.plots import flight_summary
    cfg = PlantConfig()
    rng = np.random.default_rng(3)
    n = 40
    obs = np.zeros((n, 13))
    obs[:, 0] = rng.normal(0.0, 1.0, n)          # x: sigma 1 m
    obs[:, 2] = rng.normal(0.0, 2.0, n)          # z: sigma 2 m
    obs[0, 0] = 60.0                             # a gross miss
    landed = np.ones(n, bool)
    landed[1] = False
    wind = np.zeros((n, 2))
    wind[n // 2:, 0] = 12.0                      # half the flights in the >= 10 m/s band
    dry = cfg.vehicle.dry_mass_kg
    res = {"landed": landed, "terminal_obs": obs, "wind_mps": wind, "reason": np.where(landed, 0, 2),
           "initial_mass_kg": np.full(n, dry + 10_000.0), "terminal_mass_kg": dry + 1000.0 * np.arange(n),
           "steps": np.full(n, 3)}
    tilt = np.full((4, n), np.nan)
    tilt[:3] = np.array([[1.0], [5.0], [2.0]]) * np.arange(1, n + 1)
    res["series"] = {"thrust_tilt_deg": tilt, "throttle": np.where(np.isfinite(tilt), 0.5, np.nan)}
    s = flight_summary(res, cfg)
    assert s["episodes"] == n and s["landings"] == n - 1
    calm, _, windy = s["wind_bands"]
    assert calm["landings"] == n // 2 - 1 and calm["beyond"] == 1 and windy["landings"] == n // 2
    near = landed.copy()
    near[0] = False
    m = near & (wind[:, 0] < 5)
    want = 3 * np.sqrt(np.linalg.eigvalsh(np.cov(np.stack([obs[m, 2], obs[m, 0]]))))
    assert np.allclose(sorted(calm["ellipse"]["semi_axes_3sigma_m"]), sorted(want))
    assert s["propellant_t"]["fuel_exhausted"] == 1
    assert s["propellant_t"]["left_median"] == np.median((1000.0 * np.arange(n))[landed]) / 1000.0
    assert s["max_thrust_tilt_deg"]["median"] == np.median(5.0 * np.arange(1, n + 1))
    assert s["touchdown_throttle_median"] == 0.5
    assert s["touchdown_radius_m"]["p99"] > calm["beyond_m"] > s["touchdown_radius_m"]["median"]   # the miss shows
