"""One controller semantics: every controller keeps its own command state, so the torch policy file, its
golden reference and its generated C fly the same episodes under every plant option rajs-eval accepts
(alone and combined). The C's statistics equal the golden's exactly (the same float32 arithmetic, bit for
bit). The torch policy file computes the same step function with torch's matmul and tanh, which round
differently in the last bit: step by step its commands stay within float32 rounding of the golden's
(a different semantics, such as re-synchronizing to the plant's applied command, differs by a whole
command increment within a few steps), and its success and landing counts are within one flight of the
golden's (a flight that ends on a tolerance edge can end on the other side of it after a 1e-7 difference
has grown through a few hundred closed-loop steps). PIL on a smaller set."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from evaluation.cli import main as eval_main
from sim.config import PlantConfig
from sim.core import RocketCore
from train import policy as pf
from train.controller import PolicyController

POLICY = "policies/shipped.pt"      # the shipped policy (input features in its step function)
OPTIONS = {
    "nominal": [], "no-wind": ["--no-wind"], "wind-max": ["--wind-max", "20"], "shear": ["--shear"],
    "turbulence": ["--turbulence"], "sensor-noise": ["--sensor-noise"], "delay": ["--delay"],
    "dispersions": ["--dispersions"], "early-termination": ["--early-termination"],
    "control-period": ["--control-period", "0.05"], "latency": ["--latency-ms", "50"],
    "gimbal-gain": ["--gimbal-gain", "1.3"], "gimbal-travel": ["--gimbal-travel", "0.7"],
    "actuator-lag": ["--actuator-lag-scale", "1.5"],
    "combined": ["--shear", "--turbulence", "--sensor-noise", "--delay", "--dispersions", "--early-termination",
                 "--gimbal-gain", "0.8", "--gimbal-travel", "0.9", "--actuator-lag-scale", "1.2"],
}
EPISODES, SEED = 12, 90417


@pytest.fixture(scope="module")
def c_folder(tmp_path_factory):
    from export.cli import main as export_main
    out = tmp_path_factory.mktemp("c") / "c"
    assert export_main(["c", "--policy", POLICY, "-o", str(out), "--vectors", "10"]) == 0
    return out


def _stats(tmp_path, policy: str, flags: list[str], episodes: int = EPISODES) -> dict:
    out = tmp_path / f"{abs(hash((policy, tuple(flags))))}.json"
    assert eval_main(["--policy", policy, "--episodes", str(episodes), "--seed", str(SEED), "--no-progress",
                      "--json", str(out), *flags]) == 0
    s = json.loads(out.read_text())
    for k in ("policy", "policy_sha256", "c_return_codes", "loop_round_trip"):
        s.pop(k, None)
    return s


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_torch_golden_and_c_give_the_same_statistics_under_each_plant_option(option, c_folder, tmp_path):
    flags = OPTIONS[option]
    gold = _stats(tmp_path, f"golden:{POLICY}", flags)
    if option == "control-period":      # the C is fixed to the period it was exported for: it refuses
        assert eval_main(["--policy", f"c:{c_folder}", "--episodes", "2", "--no-progress", *flags]) == 2
    else:
        assert _stats(tmp_path, f"c:{c_folder}", flags) == gold
    _assert_within_one_flight(_stats(tmp_path, POLICY, flags), gold, EPISODES, option)


def _assert_within_one_flight(torch_stats: dict, gold: dict, episodes: int, what: str) -> None:
    assert set(_flat(torch_stats)) == set(_flat(gold)), what
    for k in ("success_rate", "landing_rate"):
        assert abs(torch_stats[k] - gold[k]) * episodes <= 1 + 1e-9, (what, k, torch_stats[k], gold[k])


@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_torch_and_golden_commands_agree_step_by_step_under_each_plant_option(option):
    """Each controller flies its own copy of the plant (the same episodes) for 40 control periods: the
    commands agree within 1e-3 at every step. Measured: 8e-6 to 5e-5 for the shipped policy (its input
    features carry the last-bit differences of torch's tanh and matmul, and of its float64 command
    integration, through their own integrators), 3e-7 to 7e-7 for the version-1 policies/ppo-rajs-s.pt;
    the old semantics under --delay (re-synchronizing to the plant's applied command) differs by 2.0."""
    from evaluation.cli import build_parser, config_from_args
    from export import golden, graph as G, onnx_export
    cfg = config_from_args(build_parser().parse_args(["--policy", POLICY, *OPTIONS[option]]))
    policy = pf.load(POLICY)
    n = EPISODES
    cores = [RocketCore(cfg, n), RocketCore(cfg, n)]
    obs = [c.reset(seed=SEED, episode_ids=np.arange(n)) for c in cores]
    ctl = PolicyController(policy, n)
    ref = golden.Controller.from_spec(G.read_model(onnx_export.to_onnx(policy, dynamo=False)), policy.spec, n)
    ctl.reset()
    ref.reset()
    worst = 0.0
    for _ in range(40):
        live = ~cores[0].done
        a = ctl.act(obs[0])
        b, _ = ref.step(np.asarray(obs[1], np.float32))
        if live.any():
            worst = max(worst, float(np.abs(a - b.astype(np.float64))[live].max()))
        obs = [cores[0].step(a)[0], cores[1].step(b.astype(np.float64))[0]]
    assert worst < 1e-3, (option, worst)
    assert np.array_equal(cores[0].done, cores[1].done), option


@pytest.mark.skipif(shutil.which("qemu-aarch64") is None or shutil.which("aarch64-linux-gnu-gcc") is None,
                    reason="needs the aarch64 cross build (scripts/setup.sh installs it)")
@pytest.mark.parametrize("option", ["delay", "combined"])
def test_pil_equals_the_golden_under_the_delay_and_the_combination(option, c_folder, tmp_path):
    flags = OPTIONS[option]
    assert _stats(tmp_path, f"pil:{c_folder}", flags, 4) == _stats(tmp_path, f"golden:{POLICY}", flags, 4)


def test_the_policy_controller_keeps_its_own_command_under_a_delay():
    # the plant applies the previous period's command; the controller integrates its own, as the C does
    cfg = PlantConfig().replace(dispersion={"computation_delay": True})
    policy = pf.load(POLICY)
    n = 4
    core = RocketCore(cfg, n)
    obs = core.reset(seed=3)
    ctl = PolicyController(policy, n)
    sent = []
    for _ in range(5):
        cmd = ctl.act(obs)
        sent.append(cmd.copy())
        obs, *_ = core.step(cmd)
        np.testing.assert_array_equal(ctl.applied, cmd)          # its state is what it sent
    np.testing.assert_array_equal(core.applied, sent[-2])        # the actuator got the one before
    # an explicit handover is the only way in from outside
    ctl.handover(np.array([1]), np.array([[0.5, -0.5, 2.0, 0.0]]))
    np.testing.assert_array_equal(ctl.applied[1], [0.5, -0.5, 1.0, 0.0])


# The Monte Carlo's plants (each new dispersion at a corner, and everything drawn together): the figures of
# docs/flight-readiness.md are the torch policy's, so its C and golden must fly them alike too.
MC_ROWS = ("all", "gimbal_gain_rel-3", "misalignment_deg+3", "cg_offset_m+3", "position_bias_m+3",
           "engine_lag_rel+3", "servo_lag_rel-3", "inertia_rel+3", "normal_rel-3")


def test_torch_golden_and_c_give_the_same_statistics_on_the_monte_carlo_plants(c_folder, tmp_path):
    from evaluation import montecarlo as mc
    rows = [r for r in MC_ROWS if r in {x.name for x in mc.rows()}]
    assert rows == list(MC_ROWS)
    out = tmp_path / "mc.json"
    argv = ["--policy", POLICY, "--policy", f"golden:{POLICY}", "--policy", f"c:{c_folder}",
            "--episodes", "8", "--seed", str(SEED), "--no-progress", "--json", str(out)]
    for r in rows:
        argv += ["--only", r]
    assert mc.main(argv) == 0
    for row in json.loads(out.read_text())["rows"]:
        s = {k: {x: y for x, y in v.items() if x not in ("policy", "policy_sha256", "c_return_codes")}
             for k, v in row["controllers"].items()}
        gold, c, t = s[f"golden:{POLICY}"], s[f"c:{c_folder}"], s[POLICY]
        assert c == gold, row["name"]
        _assert_within_one_flight(t, gold, 8, row["name"])
