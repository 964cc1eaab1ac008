"""One controller semantics: every controller keeps its own command state, so the torch policy file, its
golden reference and its generated C fly the same episodes under every plant option rajs-eval accepts
(alone and combined): the C's statistics equal the golden's exactly, and the torch policy's every count
(success, landings, each ending, each constraint, each start bin) equals the golden's, its mean F2 within
float32 rounding (torch's tanh is not the C's). PIL on a smaller set."""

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

POLICY = "policies/ppo-rajs-s.pt"
OPTIONS = {
    "nominal": [], "no-wind": ["--no-wind"], "wind-max": ["--wind-max", "20"], "shear": ["--shear"],
    "turbulence": ["--turbulence"], "sensor-noise": ["--sensor-noise"], "delay": ["--delay"],
    "dispersions": ["--dispersions"], "early-termination": ["--early-termination"],
    "control-period": ["--control-period", "0.05"], "latency": ["--latency-ms", "50"],
    "gimbal-gain": ["--gimbal-gain", "1.3"], "actuator-lag": ["--actuator-lag-scale", "1.5"],
    "combined": ["--shear", "--turbulence", "--sensor-noise", "--delay", "--dispersions", "--early-termination",
                 "--gimbal-gain", "0.8", "--actuator-lag-scale", "1.2"],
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
    torch_stats = _flat(_stats(tmp_path, POLICY, flags))
    g = _flat(gold)
    assert set(torch_stats) == set(g)
    for k, v in g.items():
        if k in ("f2", "f2_mean") or k.startswith("f2"):
            assert v == pytest.approx(torch_stats[k], rel=1e-3, abs=1e-7), k
        else:
            assert torch_stats[k] == v, (option, k)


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
        gold, c, t = s[f"golden:{POLICY}"], s[f"c:{c_folder}"], _flat(s[POLICY])
        assert c == gold, row["name"]
        for k, v in _flat(gold).items():
            if k.startswith("f2"):
                assert v == pytest.approx(t[k], rel=1e-3, abs=1e-7), (row["name"], k)
            else:
                assert t[k] == v, (row["name"], k)
