"""Policy input features (train/features.py): the specification on hand-computed cases, the state reset at
an episode's start and at the handover in the trainer and the controllers, version-2 policy files (and
version 1 still read; an unknown feature refused naming it), and the generated C's step function equal to
the golden reference bit for bit in the closed loop (features and commands), on this host and under qemu."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from export import cbuild, cgen, golden, graph as G, onnx_export
from evaluation.cli import main as eval_main
from sim.config import PlantConfig
from sim.core import RocketCore
from train import features as F
from train import policy as P
from train.config import preset
from train.controller import PolicyController
from train.ppo import Trainer
from tests.export_helpers import host_lib

BOTH = ("position_integral", "disturbance_estimate")
ALL = (*BOTH, "near_field")
f32 = np.float32


def _obs(**v) -> np.ndarray:
    names = ("x", "y", "z", "vx", "vy", "vz", "pitch", "yaw", "roll", "pr", "yr", "rr", "n")
    return np.array([[v.get(k, 0.0) for k in names]], dtype=np.float64)


def test_the_features_by_hand():
    fs = F.FeatureState(BOTH, 1, 0.1)
    o1 = _obs(x=10.0, z=-4.0, vx=2.0, vz=-1.0, pitch=88.0, yaw=1.0, n=9.0)
    o2 = _obs(x=12.0, z=-5.0, vx=2.5, vz=-0.5, pitch=89.0, yaw=-2.0, n=10.0)
    v1 = fs.step(o1)
    assert v1.dtype == np.float32 and v1.shape == (1, 4)
    assert v1[0, 0] == f32(f32(0.1) * f32(10.0)) and v1[0, 1] == f32(f32(0.1) * f32(-4.0))
    assert v1[0, 2] == 0.0 and v1[0, 3] == 0.0                   # no previous velocity yet
    v2 = fs.step(o2)
    assert v2[0, 0] == f32(v1[0, 0] + f32(0.1) * f32(12.0))
    inv_dt = f32(1.0) / f32(0.1)
    bx = (f32(90.0) - f32(89.0)) * F.DEG_TO_RAD
    rx = (f32(2.5) - f32(2.0)) * inv_dt - f32(10.0) * bx
    assert v2[0, 2] == f32(f32(0.0) + F.DISTURBANCE_ALPHA * (rx - f32(0.0)))
    bz = -(f32(-2.0) * F.DEG_TO_RAD)
    rz = (f32(-0.5) - f32(-1.0)) * inv_dt - f32(10.0) * bz
    assert v2[0, 3] == f32(F.DISTURBANCE_ALPHA * rz)
    # the integral is bounded; commit=False leaves the state; reset zeroes it
    far = F.FeatureState(("position_integral",), 1, 0.1)
    for _ in range(30):
        far.step(_obs(x=1e6))
    assert far.step(_obs(x=1e6))[0, 0] == F.POSITION_INTEGRAL_MAX
    before = {k: s.copy() for k, s in fs.state.items()}
    fs.step(o1, commit=False)
    assert all(np.array_equal(fs.state[k], before[k]) for k in before)
    fs.reset()
    assert all((s == 0).all() for s in fs.state.values())
    with pytest.raises(F.FeatureError, match="wind_oracle"):
        F.check(("wind_oracle",))


def test_near_field_by_hand():
    """clip(o·(1/s), −1, 1) in float32 for x, y, z, vx, vy, vz; no state (the same values whatever came before)."""
    fs = F.FeatureState(("near_field",), 2, 0.1)
    o = np.concatenate([_obs(x=10.0, y=50.0, z=-30.0, vx=-2.0, vy=-25.0, vz=1.0),
                        _obs(x=0.5, y=2000.0, z=3.0, vx=0.1, vy=-8.0, vz=-7.0)])
    v = fs.step(o)
    assert v.dtype == np.float32 and v.shape == (2, 6) and fs.state["near_field"].shape == (2, 0)
    want = [[f32(10.0) * f32(1 / 25.0), f32(50.0) * f32(1 / 100.0), -1.0, f32(-2.0) * f32(1 / 5.0), -1.0,
             f32(1.0) * f32(1 / 5.0)],
            [f32(0.5) * f32(1 / 25.0), 1.0, f32(3.0) * f32(1 / 25.0), f32(0.1) * f32(1 / 5.0),
             f32(-8.0) * f32(1 / 20.0), -1.0]]
    assert np.array_equal(v, np.array(want, dtype=np.float32))
    np.testing.assert_array_equal(fs.step(o[::-1])[::-1], v)
    assert F.n_outputs(("position_integral", "near_field")) == 8


def test_the_policy_file_version_2_names_its_features_and_version_1_still_reads(tmp_path):
    spec = P.PolicySpec(hidden=(8,), action_mode=P.ActionMode("incremental", 0.4, (0, 0, 0, -1.0)), features=BOTH)
    assert spec.obs_dim == 17 + 4 and spec.to_json()["version"] == 2
    P.save(P.untrained(spec, 0), tmp_path / "v2.pt")
    back = P.load(tmp_path / "v2.pt")
    assert back.spec.features == BOTH and back.spec.to_json()["obs_names"][-4:] == list(F.output_names(BOTH))
    v1 = P.load("policies/ppo-rajs-s.pt")
    assert v1.spec.features == () and v1.spec.to_json()["version"] == 1
    blob = torch.load(tmp_path / "v2.pt", weights_only=True)
    meta = json.loads(blob["metadata"])
    meta["features"] = ["position_integral", "wind_oracle"]
    blob["metadata"] = json.dumps(meta)
    torch.save(blob, tmp_path / "bad.pt")
    with pytest.raises(P.PolicyFileError, match="wind_oracle"):
        P.load(tmp_path / "bad.pt")


def test_the_controller_resets_its_features_at_the_start_and_at_a_handover():
    spec = P.PolicySpec(hidden=(8,), action_mode=P.ActionMode("incremental", 0.4, (0, 0, 0, -1.0)), features=BOTH)
    ctl = PolicyController(P.untrained(spec, 1), 2)
    o = np.vstack([_obs(x=5.0, vx=1.0, pitch=90.0, n=9.0)] * 2)
    for _ in range(3):
        ctl.act(o)
    assert ctl.features.state["position_integral"][1, 0] != 0
    ctl.handover(np.array([1]), np.zeros((1, 4)))
    assert (ctl.features.state["position_integral"][1] == 0).all() and ctl.features.state["position_integral"][0, 0] != 0
    ctl.reset()
    assert all((s == 0).all() for s in ctl.features.state.values())


def test_the_trainer_starts_the_features_when_the_policy_takes_over():
    tiny = dict(num_envs=8, rollout_steps=1, hidden=(8, 8), minibatch_size=8, update_epochs=1, torch_threads=1)
    tr = Trainer(preset("ppo-rajs", guide_fleet=False, handover="time", features=BOTH, **tiny))
    tr.guide_steps[:] = tr.core.steps + 2                     # the baseline flies two more steps
    for _ in range(2):
        tr.rollout()
        assert not tr.features_started.any()
    obs = tr.core.observation()
    running = ~tr.core.done
    tr.rollout()
    assert tr.features_started[running].all()
    ref = F.FeatureState(BOTH, 8, tr.plant.timing.control_period_s)
    ref.step(obs)
    for name in BOTH:
        assert np.array_equal(tr.features.state[name][running], ref.state[name][running])
    assert tr.policy().spec.features == BOTH and tr.obs_dim == 21


GATE2 = (("gate_altitude_m", 2.0), ("gate_vy_mps", -1.0))     # sim/guide.py's variant braking-gate2


def _v2_policy(path: Path, features: tuple[str, ...] = BOTH, guide_gains=()) -> P.Policy:
    """An untrained (32, 32) incremental policy with the features (guide_state modelling the guide with
    guide_gains over the defaults), normalizer fitted to flight scales."""
    spec = P.PolicySpec(hidden=(32, 32), action_mode=P.ActionMode("incremental", 0.4, (0, 0, 0, -1.0)),
                        features=features, plant_config=PlantConfig().replace(
                            termination={"early_termination": False}).to_dict(), name="v2 test",
                        guide_state_gains=guide_gains)
    pol = P.untrained(spec, 5)
    P.save(pol, path)
    return pol


@pytest.mark.parametrize("feats,gains", [(ALL, ()), (("near_field",), ()), ((*ALL, "guide_state"), ()),
                                         ((*ALL, "guide_state"), GATE2)],
                         ids=["all", "stateless-only", "with-guide-state", "with-guide-state-gate2"])
def test_c_step_function_equals_the_golden_bit_for_bit_with_features(tmp_path, feats, gains):
    pol = _v2_policy(tmp_path / "v2.pt", feats, gains)
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    am = pol.spec.action_mode
    step = cgen.StepInfo.from_spec(pol.spec)
    lib = host_lib(g, tmp_path, step=step)
    n = 24
    states = lib.new_states(n)
    lib.reset(states, np.ones(n, bool))
    ref = golden.Controller.from_spec(g, pol.spec, n)
    core = RocketCore(PlantConfig(), n)
    obs = core.reset(4, np.arange(n))
    steps, guide_moved = 0, False
    while not core.done.all() and steps < 400:
        o32 = obs.astype(np.float32)
        cmd_c, rc_c = lib.step(states, o32, np.ones(n, bool))
        cmd_g, rc_g = ref.step(o32)
        assert np.array_equal(rc_c, rc_g)
        assert np.array_equal(cmd_c.view(np.uint32), cmd_g.view(np.uint32)), f"commands differ at step {steps}"
        feat_g = np.concatenate([ref.features.state[f] for f in feats], axis=1)
        if feat_g.shape[1]:
            feat_c = np.array([list(states[i].feat) for i in range(n)], np.float32)
            assert np.array_equal(feat_c.view(np.uint32), feat_g.view(np.uint32)), f"feature state differs at step {steps}"
        else:                                   # no feature state: the C state has no feat member at all
            assert not hasattr(states[0], "feat")
        if "guide_state" in feats:          # its integrators, tilt commands and mass estimate all move
            gs = ref.features.state["guide_state"]
            guide_moved |= bool((np.abs(gs[:, 1]) > 0.1).any() and (np.abs(gs[:, 3]) > 1e-3).any()
                                and (gs[:, 5] < 0.99 * F.guide_state_model().m0_kg).any())
        obs, *_ = core.step(cmd_g.astype(np.float64))
        steps += 1
    assert steps > 50
    assert guide_moved or "guide_state" not in feats
    if "position_integral" in feats:
        assert np.abs(feat_g[:, :2]).max() > 1.0      # the integrals really moved
        # a handover resets the features in both, to the reset values (guide_state's mass estimate: m0)
        lib.handover(states, np.zeros((n, 4), np.float32))
        ref.handover(np.zeros((n, 4), np.float32))
        feat_c = np.array([list(states[i].feat) for i in range(n)], np.float32)
        feat_g = np.concatenate([ref.features.state[f] for f in feats], axis=1)
        assert np.array_equal(feat_c.view(np.uint32), feat_g.view(np.uint32))
        assert all((s == 0).all() for f, s in ref.features.state.items() if f != "guide_state")



@pytest.mark.parametrize("feats,gains", [(ALL, ()), ((*ALL, "guide_state"), ()), ((*ALL, "guide_state"), GATE2)],
                         ids=["all", "with-guide-state", "with-guide-state-gate2"])
def test_a_version_2_policy_exports_and_flies_with_c_pil_golden_and_torch_alike(tmp_path, feats, gains):
    from export.cli import main as export_main
    _v2_policy(tmp_path / "v2.pt", feats, gains)
    assert export_main(["c", "--policy", str(tmp_path / "v2.pt"), "-o", str(tmp_path / "c"), "--vectors", "10"]) == 0
    header = (tmp_path / "c" / "rajs_policy.h").read_text()
    dim = sum(len(F.FEATURES[f].state) for f in feats)
    assert f"RAJS_POLICY_FEAT_STATE_DIM {dim}" in header and "float feat[RAJS_POLICY_FEAT_STATE_DIM]" in header
    manifest = json.loads((tmp_path / "c" / "rajs_policy_manifest.json").read_text())
    assert manifest["features"] == list(feats)
    if shutil.which("qemu-aarch64") and shutil.which("aarch64-linux-gnu-gcc"):
        # the step function's A53 cost is counted beside the forward's: the features cost something, not much
        # (this network's forward is about 3,100 instructions; the shipped one's 55k)
        e = manifest["estimate_a53"]
        assert 20 < e["step_insns"] - e["qemu_insns"] < (1500 if "guide_state" in feats else 600)

    def stats(policy: str, n: int) -> dict:
        out = tmp_path / f"{abs(hash(policy))}-{n}.json"
        assert eval_main(["--policy", policy, "--episodes", str(n), "--seed", "3", "--no-progress",
                          "--json", str(out)]) == 0
        s = json.loads(out.read_text())
        for k in ("policy", "policy_sha256", "c_return_codes", "loop_round_trip"):
            s.pop(k, None)
        return s

    gold = stats(f"golden:{tmp_path / 'v2.pt'}", 16)
    assert stats(f"c:{tmp_path / 'c'}", 16) == gold
    torch_stats = stats(str(tmp_path / "v2.pt"), 16)
    assert torch_stats["termination"] == gold["termination"] and torch_stats["success_rate"] == gold["success_rate"]
    if shutil.which("qemu-aarch64") and shutil.which("aarch64-linux-gnu-gcc"):
        assert stats(f"pil:{tmp_path / 'c'}", 4) == stats(f"golden:{tmp_path / 'v2.pt'}", 4)


@pytest.mark.parametrize("variant", ["braking", "braking-gate2"])
def test_guide_state_is_the_guide_s_own_state_while_the_guide_flies(variant):
    """Stepped on the observations and the guide's own applied commands, the feature's float32 state follows
    the guide's float64 state within float32 rounding and the density table, step for step (the guide flies
    whole flights of 6 starts), and its values are that state scaled: for each named variant of the guide,
    the feature built from that variant's gains."""
    from sim.guide import BrakingGuide, variant_gains
    plant = PlantConfig()
    n = 6
    core = RocketCore(plant, n)
    core.reset(3, np.arange(n))
    guide = BrakingGuide(plant, n, variant_gains(variant))
    fs = F.FeatureState(("guide_state",), n, plant.timing.control_period_s, plant, variant_gains(variant))
    applied = np.tile([0.0, 0.0, 0.0, -1.0], (n, 1))
    moved, steps = False, 0
    while not core.done.all():
        obs = core.observation()
        v = fs.step(obs, applied=applied)
        cmd = guide.act(obs)
        s, live = fs.state["guide_state"], ~core.done
        want = np.stack([guide.int_vy, guide.int_vx, guide.int_vz, guide.tilt_x, guide.tilt_z, guide.mass_kg], axis=1)
        np.testing.assert_allclose(s[live, :3], want[live, :3], atol=1e-3)        # m
        np.testing.assert_allclose(s[live, 3:5], want[live, 3:5], atol=1e-4)      # rad
        np.testing.assert_allclose(s[live, 5], want[live, 5], rtol=1e-5)          # kg
        assert np.array_equal(s[:, 6] > 0.5, guide.stage2)
        assert np.array_equal(v[:, 3], s[:, 3] / f32(0.5)) and np.array_equal(v[:, 0], s[:, 0] / f32(20.0))
        moved |= bool((np.abs(guide.tilt_x) > 1e-3).any())
        applied = cmd
        core.step(cmd)
        steps += 1
    assert moved and steps > 200 and guide.stage2.all() and (v[:, 5] < 1.0).all() and (v[:, 5] > 0.0).all()


def test_guide_state_s_float32_laws_by_hand():
    """One step from the reset state on a hand-built observation: the engine switch, the mass estimate, the
    vertical integral from the descent profile's speed, and the slewed tilt command."""
    m = F.guide_state_model()
    fs = F.FeatureState(("guide_state",), 1, 0.1)
    # high up, three engines, throttle at its top (applied 1): the mass falls by 3·T_max·dt/(Isp·g0)
    o = _obs(x=400.0, y=1500.0, vx=0.0, vy=-150.0, pitch=90.0, n=20.0)
    v = fs.step(o, applied=np.array([[0.0, 0.0, 0.0, 1.0]]))
    s = fs.state["guide_state"][0]
    assert s[6] == 0.0 and v[0, 6] == 0.0
    assert s[5] == f32(m.m0_kg - f32(f32(f32(3.0) * f32(1.0)) * m.thrust_max_n) * m.mdot_dt)
    vy_ref = -np.sqrt(m.v_sw2 + m.two_a1 * (f32(1500.0) - m.y_sw))
    assert s[0] == f32((vy_ref - f32(-150.0)) * m.dt)
    # 400 m out at rest: the reference asks for speed towards the pad, so the tilt command moves towards it
    # by at most one slew step, and the integrators are bounded
    assert -m.slew <= s[3] < 0 and s[3] == -m.slew
    for _ in range(400):
        fs.step(o, applied=np.array([[0.0, 0.0, 0.0, -1.0]]))
    assert abs(fs.state["guide_state"][0, 1]) == m.int_max and fs.state["guide_state"][0, 5] >= m.dry_kg
    # the switch latches once vy reaches v_sw
    fs.step(_obs(y=300.0, vy=-50.0, pitch=90.0, n=10.0), applied=np.array([[0.0, 0.0, 0.0, 0.0]]))
    fs.step(_obs(y=300.0, vy=-80.0, pitch=90.0, n=10.0), applied=np.array([[0.0, 0.0, 0.0, 0.0]]))
    assert fs.state["guide_state"][0, 6] == 1.0


def test_the_c_square_root_is_ieee_s(tmp_path):
    """guide_state's libm-free square root equals IEEE 754's (numpy's) on 200,000 bit patterns spread over
    every exponent, subnormals, zeros and infinities included."""
    pol = _v2_policy(tmp_path / "g.pt", ("guide_state",))
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    am = pol.spec.action_mode
    files = cgen.render(g, "rajs_policy", step=cgen.StepInfo(am.incremental, am.k, am.reset_action, am.handover,
                                                             features=("guide_state",), dt_s=0.1))
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    rng = np.random.default_rng(0)
    bits = np.concatenate([rng.integers(0, 0x7F800001, 200_000, dtype=np.uint32),
                           np.array([0, 1, 2, 0x7FFFFF, 0x800000, 0x7F7FFFFF, 0x7F800000], np.uint32)])
    bits.tofile(tmp_path / "in.bin")
    (tmp_path / "main.c").write_text("""#include <stdio.h>
#include "rajs_policy.c"
int main(int argc, char **argv) {
    FILE *fi = fopen(argv[1], "rb"), *fo = fopen(argv[2], "wb");
    union { float f; uint32_t u; } b;
    while (fread(&b.u, 4, 1, fi) == 1) { b.f = rajs_policy_gs_sqrt(b.f); fwrite(&b.u, 4, 1, fo); }
    fclose(fi); fclose(fo); return 0;
}
""")
    want = np.sqrt(bits.view(np.float32)).view(np.uint32)
    builds = [("host, integer square root", ["gcc"], [])]
    if shutil.which("qemu-aarch64") and shutil.which("aarch64-linux-gnu-gcc"):
        builds += [("aarch64 fsqrt", ["aarch64-linux-gnu-gcc", "-static"], []),
                   ("aarch64 integer", ["aarch64-linux-gnu-gcc", "-static"], ["-DRAJS_POLICY_SOFT_SQRT"])]
    for name, cc, flags in builds:
        exe = tmp_path / "sq"
        cbuild.run([*cc, "-O2", *flags, "-I", str(tmp_path), str(tmp_path / "main.c"), "-o", str(exe)])
        cbuild.run([*(cbuild.qemu_cmd() if "aarch64" in name else []), str(exe), str(tmp_path / "in.bin"),
                    str(tmp_path / "out.bin")])
        got = np.fromfile(tmp_path / "out.bin", dtype=np.uint32)
        assert np.array_equal(got, want), f"{name}: {int((got != want).sum())} square roots differ"


def test_guide_state_resets_to_the_guide_s_start_and_looks_ahead_without_moving():
    plant = PlantConfig()
    fs = F.FeatureState(("guide_state",), 2, 0.1, plant)
    o = np.vstack([_obs(x=300.0, y=2000.0, vx=-20.0, vy=-150.0, pitch=90.0, n=20.0)] * 2)
    a = np.tile([0.0, 0.0, 0.0, 0.5], (2, 1))
    start = fs.state["guide_state"].copy()
    assert start[0, 5] == f32(plant.initial.mass_kg[0]) and (start[0, [0, 1, 2, 3, 4, 6]] == 0).all()
    look = fs.step(o, commit=False, applied=a)
    assert np.array_equal(fs.state["guide_state"], start)
    np.testing.assert_array_equal(fs.step(o, applied=a), look)
    assert not np.array_equal(fs.state["guide_state"], start)
    fs.reset(np.array([1]))
    assert np.array_equal(fs.state["guide_state"][1], start[1]) and not np.array_equal(fs.state["guide_state"][0], start[0])
    with pytest.raises(ValueError, match="applied command"):
        fs.step(o)


def test_a_policy_with_a_feature_the_c_lacks_is_refused_by_the_exporter_naming_it(tmp_path, capsys, monkeypatch):
    """Every feature has its C today: one is marked as lacking it (Feature.exportable False) for the test."""
    import dataclasses
    from export.cli import main as export_main
    monkeypatch.setitem(F.FEATURES, "guide_state", dataclasses.replace(F.FEATURES["guide_state"], exportable=False))
    spec = P.PolicySpec(hidden=(8,), action_mode=P.ActionMode("incremental", 0.4, (0, 0, 0, -1.0)),
                        features=("near_field", "guide_state"))
    P.save(P.untrained(spec, 0), tmp_path / "g.pt")
    out = tmp_path / "c"
    assert export_main(["c", "--policy", str(tmp_path / "g.pt"), "-o", str(out)]) == 2
    assert "guide_state" in capsys.readouterr().err and not out.exists()
    assert eval_main(["--policy", f"golden:{tmp_path / 'g.pt'}", "--episodes", "2", "--seed", "0", "--no-progress"]) == 2
    assert "guide_state" in capsys.readouterr().err
    ctl = PolicyController(P.load(tmp_path / "g.pt"), 3)        # the torch controller flies it
    o = np.vstack([_obs(x=5.0, y=500.0, vy=-50.0, pitch=90.0, n=9.0)] * 3)
    assert ctl.act(o).shape == (3, 4) and ctl.features.state["guide_state"][0, 5] < PlantConfig().initial.mass_kg[0]


def test_a_file_records_the_guide_gains_its_guide_state_models_and_the_c_uses_them(tmp_path):
    """guide_state's model is built from the gains the file records (every GuideGains field, sorted); a
    file that records none (written before the gains were) models the defaults; the generated C's gate
    constants follow the file; an unknown gain is refused naming it."""
    from sim.guide import GuideGains, variant_gains
    pol = _v2_policy(tmp_path / "gate2.pt", ("guide_state",), GATE2)
    loaded = P.load(tmp_path / "gate2.pt")
    assert loaded.spec.guide_state_guide() == variant_gains("braking-gate2")
    assert dict(loaded.spec.guide_state_gains) == dataclasses.asdict(variant_gains("braking-gate2"))
    g = G.read_model(onnx_export.to_onnx(pol, dynamo=False))
    m = golden.Controller.from_spec(g, loaded.spec, 1).features.guide_model
    assert m.h_gate == f32(2.0) and m.v_gate == f32(1.0)
    assert PolicyController(loaded, 1).features.guide_model.h_gate == f32(2.0)
    # an older file: no guide_state_gains key -> the defaults
    meta = loaded.spec.to_json()
    old = {k: v for k, v in meta.items() if k != "guide_state_gains"}
    assert P.PolicySpec.from_json(old).guide_state_guide() == GuideGains()
    assert F.guide_state_model(gains=GuideGains()).h_gate == f32(4.0)
    # the C's constants: the file's gate, not the defaults'
    def gate_line(spec):
        src = cgen.render(g, "rajs_policy", step=cgen.StepInfo.from_spec(spec))["rajs_policy.c"]
        return [ln for ln in src.splitlines() if "const float vy_ref" in ln]
    assert gate_line(loaded.spec) != gate_line(P.PolicySpec.from_json(old)) and gate_line(loaded.spec)
    with pytest.raises(ValueError, match="guide_state_gains: unknown gain 'gate_m'"):
        P.PolicySpec.from_json({**meta, "guide_state_gains": {"gate_m": 2.0}})
    with pytest.raises(ValueError, match="guide_state_gains: only a policy with the guide_state feature"):
        P.PolicySpec(features=("near_field",), guide_state_gains=GATE2)
    # values the guide or the feature's model cannot be built from are refused when the file is read
    for gains, why in (({"gate_vy_mps": 1.0}, "gate_vy_mps < touchdown_vy_mps"),
                       ({"a2_ref_mps2": 0.0}, "a2_ref_mps2: must be > 0"), ({"tau_fraction": float("nan")}, "finite"),
                       ({"kv_lateral": True}, "finite"), ({"tau_fraction": 1.5}, "time to go")):
        with pytest.raises(ValueError, match=why):
            P.PolicySpec.from_json({**meta, "guide_state_gains": gains})
