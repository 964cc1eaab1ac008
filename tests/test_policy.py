"""The policy file format (train/policy.py): round trip, determinism, validation, the committed default."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
import torch

from train import policy as P
from tests.export_helpers import DEFAULT_POLICY


def _spec(**kw: object) -> P.PolicySpec:
    return P.PolicySpec(hidden=(8, 6), plant_config={"timing": {"control_period_s": 0.1}}, **kw)  # type: ignore[arg-type]


def test_round_trip_and_weights_only(tmp_path: Path) -> None:
    pol = P.untrained(_spec(), seed=3)
    f = tmp_path / "p.pt"
    P.save(pol, f)
    blob = torch.load(f, weights_only=True)          # plain tensors + JSON, no pickled objects
    assert json.loads(blob["metadata"])["hidden"] == [8, 6]
    back = P.load(f)
    assert back.spec == pol.spec
    for a, b in zip(back.weights + back.biases, pol.weights + pol.biases):
        assert torch.equal(a, b)


def test_same_seed_same_bits_other_seed_differs() -> None:
    a, b, c = (P.untrained(_spec(), s) for s in (1, 1, 2))
    assert all(torch.equal(x, y) for x, y in zip(a.weights, b.weights))
    assert not torch.equal(a.weights[0], c.weights[0])


def test_committed_default_policy() -> None:
    pol = P.load(DEFAULT_POLICY)
    s = pol.spec
    from train.features import n_outputs
    assert s.features, "the shipped policy computes input features in its step function"
    assert s.layer_sizes == (13 + 4 + n_outputs(s.features), 256, 256, 4) and s.activation == "tanh"
    assert s.action_mode.mode == "incremental" and s.action_mode.k == pytest.approx(0.4)
    assert not torch.allclose(pol.obs_mean, torch.zeros_like(pol.obs_mean))      # non-trivial normalizer
    assert not torch.allclose(pol.obs_std, torch.ones_like(pol.obs_std))
    from sim.config import PlantConfig
    PlantConfig.from_dict(s.plant_config)          # records a valid plant configuration
    P.load(DEFAULT_POLICY, plant_config=s.plant_config)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(P.PolicyFileError, match="nope.pt: no such policy file"):
        P.load(tmp_path / "nope.pt")


def test_truncated_and_corrupt(tmp_path: Path) -> None:
    data = DEFAULT_POLICY.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(P.PolicyFileError, match="trunc.pt: not a readable policy file"):
        P.load(tmp_path / "trunc.pt")
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(P.PolicyFileError, match="junk.pt"):
        P.load(tmp_path / "junk.pt")


def test_arbitrary_pickle_refused(tmp_path: Path) -> None:
    f = tmp_path / "pickle.pt"
    torch.save({"format": P.FORMAT, "x": _spec()}, f)          # a pickled dataclass
    with pytest.raises(P.PolicyFileError, match="pickle.pt"):
        P.load(f)


def test_inconsistent_tensors_named(tmp_path: Path) -> None:
    pol = P.untrained(_spec(), 0)
    f = tmp_path / "bad.pt"
    P.save(pol, f)
    blob = torch.load(f, weights_only=True)
    blob["tensors"]["layers.1.weight"] = torch.zeros(6, 9)
    torch.save(blob, f)
    with pytest.raises(P.PolicyFileError, match=r"bad.pt: .*layers.1.weight: expected shape \(6, 8\)"):
        P.load(f)
    blob["tensors"]["layers.1.weight"] = torch.full((6, 8), float("nan"))
    torch.save(blob, f)
    with pytest.raises(P.PolicyFileError, match="NaN"):
        P.load(f)
    meta = json.loads(blob["metadata"])
    meta["version"] = 99
    blob["metadata"] = json.dumps(meta)
    torch.save(blob, f)
    with pytest.raises(P.PolicyFileError, match="unsupported version"):
        P.load(f)


def test_plant_mismatch_refused(tmp_path: Path) -> None:
    f = tmp_path / "p.pt"
    P.save(P.untrained(_spec(), 0), f)
    with pytest.raises(P.PolicyFileError, match="different plant configuration"):
        P.load(f, plant_config={"timing": {"control_period_s": 0.2}})


def test_spec_validation() -> None:
    with pytest.raises(ValueError, match="activation"):
        _spec(activation="gelu")
    with pytest.raises(ValueError, match="action_mode.k"):
        P.ActionMode(k=0.0)
    with pytest.raises(ValueError, match="reset_action"):
        P.ActionMode(reset_action=(0.0, 0.0, 2.0, 0.0))
    with pytest.raises(ValueError, match="name"):
        _spec(name="x */ int injected; /*")
    with pytest.raises(ValueError, match="name"):
        _spec(name=5)
    for bad in ("5", 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            _spec(seed=bad)
    assert _spec(name="ppo run-3 v1.2", seed=None).seed is None


def test_non_integer_hidden_sizes_refused(tmp_path: Path) -> None:
    for hidden in ((8.0, 6), (True, 6), (256.9, 256)):
        with pytest.raises(ValueError, match="hidden"):
            P.PolicySpec(hidden=hidden)  # type: ignore[arg-type]
    f = tmp_path / "h.pt"
    P.save(P.untrained(_spec(), 0), f)
    blob = torch.load(f, weights_only=True)
    meta = json.loads(blob["metadata"])
    torch.save({**blob, "metadata": json.dumps(dict(meta, hidden=[8.9, 6]))}, f)
    with pytest.raises(P.PolicyFileError, match="h.pt: .*hidden"):
        P.load(f)


def test_injected_metadata_in_file_refused(tmp_path: Path) -> None:
    f = tmp_path / "inj.pt"
    P.save(P.untrained(_spec(), 0), f)
    blob = torch.load(f, weights_only=True)
    meta = json.loads(blob["metadata"])
    for key, val in (("name", "u */ int injected = 1; /*"), ("seed", "0 */ int injected; /*")):
        m = dict(meta, **{key: val})
        torch.save({**blob, "metadata": json.dumps(m)}, f)
        with pytest.raises(P.PolicyFileError, match=f"inj.pt: .*{key}"):
            P.load(f)


def test_cli_creates_seeded_policy(tmp_path: Path) -> None:
    out = tmp_path / "sub" / "u.pt"
    assert P.main(["--hidden", "32", "16", "--seed", "5", "--activation", "relu", "-o", str(out)]) == 0
    pol = P.load(out)
    assert pol.spec.layer_sizes == (17, 32, 16, 4) and pol.spec.seed == 5
    assert P.main(["--hidden", "0", "-o", str(tmp_path / "x.pt")]) == 2
    assert not (tmp_path / "x.pt").exists()


@pytest.mark.parametrize("activation", ["tanh", "relu", "leaky_relu", "sigmoid"])
def test_controller_inference_is_the_module_function(activation: str) -> None:
    """The evaluation's in-place, chunked forward computes PolicyModule.forward's function (the exported
    graph) to float32 rounding, clips included."""
    from train.controller import infer
    spec = P.PolicySpec(hidden=(64, 64), activation=activation)
    module = P.untrained(spec, seed=3).module().eval()
    x = torch.randn(2500, spec.obs_dim, generator=torch.Generator().manual_seed(1)) * 400.0
    before = x.clone()
    with torch.inference_mode():
        ref = module(x)
    got = infer(module, x)
    assert torch.equal(x, before)                       # the input is left as it was
    assert got.shape == ref.shape and got.dtype == torch.float32
    if activation == "tanh":                            # only the tanh is computed another way
        assert 0 < (got - ref).abs().max().item() < 5e-7
    else:
        assert torch.equal(got, ref)
    assert got.abs().max().item() <= spec.action_clip


def test_controller_inference_tanh_is_tanh_of_the_same_preactivation() -> None:
    """The forward's folded tanh layers (σ of the doubled weights, then −1 + 2·s) give bit for bit what
    _tanh_ gives on each layer's own pre-activation: the fold changes the work, not a single rounding."""
    from train.controller import _tanh_, infer
    spec = P.PolicySpec(hidden=(256, 256), activation="tanh")
    module = P.untrained(spec, seed=7).module().eval()
    with torch.no_grad():                                   # trained-like scales: weights far from init
        for lin in module.layers:
            lin.weight.mul_(3.0)
            lin.bias.normal_(0.0, 0.5, generator=torch.Generator().manual_seed(4))
    x = torch.randn(1500, spec.obs_dim, generator=torch.Generator().manual_seed(3)) * 200.0
    with torch.inference_mode():
        h = (x - module.obs_mean).div_(module.obs_std).clamp_(-module.obs_clip, module.obs_clip)
        for i, lin in enumerate(module.layers):
            h = torch.nn.functional.linear(h, lin.weight, lin.bias)
            if i < len(module.layers) - 1:
                h = _tanh_(h)
        ref = h.clamp(-module.action_clip, module.action_clip)
        assert torch.equal(infer(module, x), ref)


def test_controller_inference_rows_do_not_depend_on_their_batch() -> None:
    """A row's action is bit for bit the same whatever batch (and so whichever chunks) it is computed in:
    an episode's commands must not depend on how many episodes share its batch."""
    from train.controller import CHUNK_ROWS, MIN_ROWS, infer
    spec = P.PolicySpec()
    module = P.untrained(spec, seed=5).module().eval()
    x = torch.randn(3 * CHUNK_ROWS + 17, spec.obs_dim, generator=torch.Generator().manual_seed(2)) * 300.0
    with torch.inference_mode():
        whole = infer(module, x)
        for n, off in [(MIN_ROWS, 0), (MIN_ROWS + 1, 999), (CHUNK_ROWS, 5), (CHUNK_ROWS + 3, 100),
                       (2 * CHUNK_ROWS + MIN_ROWS - 1, 30)]:
            assert torch.equal(infer(module, x[off:off + n].clone()), whole[off:off + n]), (n, off)


def test_inference_tanh_accuracy() -> None:
    """2·σ(2x) − 1 in float32 is within 2e-7 of the true tanh everywhere (the C's tanh: 4.1e-7)."""
    import numpy as np
    from train.controller import _tanh_
    x = torch.linspace(-20.0, 20.0, 400001, dtype=torch.float32)
    got = _tanh_(x.clone()).double()
    err = (got - torch.tanh(x.double())).abs().max().item()
    assert err < 2e-7
    assert np.all(np.diff(got.numpy()) >= 0)          # monotone, as tanh is
