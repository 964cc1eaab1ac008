"""Checkpoint weight averaging (train/average.py): the normalizer folding, the mean, the command line."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from train import average as A
from train import policy as P


def _spec(**kw: object) -> P.PolicySpec:
    return P.PolicySpec(hidden=(8, 6), plant_config={"timing": {"control_period_s": 0.1}}, **kw)  # type: ignore[arg-type]


def _with_normalizer(pol: P.Policy, mean: torch.Tensor, std: torch.Tensor) -> P.Policy:
    """The same function as pol (before the observation clip) written with another normalizer."""
    w0f = pol.weights[0].double() / pol.obs_std.double()
    b0f = pol.biases[0].double() - w0f @ pol.obs_mean.double()
    w0, b0 = w0f * std.double(), b0f + w0f @ mean.double()
    return dataclasses.replace(pol, weights=(w0.float(),) + pol.weights[1:], biases=(b0.float(),) + pol.biases[1:],
                               obs_mean=mean, obs_std=std)


def test_one_network_under_two_normalizers_averages_to_itself() -> None:
    pol = P.untrained(_spec(), seed=1)
    g = torch.Generator().manual_seed(0)
    n = pol.spec.obs_dim
    pol = dataclasses.replace(pol, obs_mean=torch.randn(n, generator=g), obs_std=torch.rand(n, generator=g) + 0.5)
    other = _with_normalizer(pol, torch.randn(n, generator=g), torch.rand(n, generator=g) + 0.5)
    obs = pol.obs_mean + 0.5 * pol.obs_std * torch.randn(64, n, generator=g)
    for p in (pol, other):                                                     # no normalizer clips them
        assert float(((obs - p.obs_mean) / p.obs_std).abs().max()) < p.spec.obs_clip
    ref = pol.module()(obs)
    assert not torch.allclose(other.weights[0], pol.weights[0])               # written differently ...
    assert torch.allclose(other.module()(obs), ref, atol=1e-5)                # ... the same function
    avg = A.average([pol, other])
    assert torch.equal(avg.obs_mean, other.obs_mean) and torch.equal(avg.obs_std, other.obs_std)  # the last's
    assert torch.allclose(avg.module()(obs), ref, atol=1e-5)


def test_same_normalizer_gives_the_arithmetic_mean_of_every_layer() -> None:
    pols = [P.untrained(_spec(), seed=s) for s in (1, 2, 3)]
    avg = A.average(pols, name="swa3:test")
    assert avg.spec.name == "swa3:test"
    for i in range(len(pols[0].weights)):
        assert torch.allclose(avg.weights[i], torch.stack([p.weights[i] for p in pols]).mean(0), atol=1e-6)
        assert torch.allclose(avg.biases[i], torch.stack([p.biases[i] for p in pols]).mean(0), atol=1e-6)
    assert not torch.allclose(avg.weights[1], pols[0].weights[1])


def _first_layer(pol: P.Policy, obs: torch.Tensor) -> torch.Tensor:
    x = ((obs - pol.obs_mean) / pol.obs_std).double()
    return x @ pol.weights[0].double().T + pol.biases[0].double()


def test_distinct_networks_and_normalizers_average_their_first_layers_pre_activations() -> None:
    g = torch.Generator().manual_seed(1)
    pols = []
    for seed in (4, 5, 6):
        pol = P.untrained(_spec(), seed=seed)
        n = pol.spec.obs_dim
        pols.append(dataclasses.replace(pol, obs_mean=torch.randn(n, generator=g),
                                        obs_std=torch.rand(n, generator=g) + 0.5))
    obs = 0.3 * torch.randn(32, n, generator=g)
    for p in pols:
        assert float(((obs - p.obs_mean) / p.obs_std).abs().max()) < p.spec.obs_clip
    avg = A.average(pols)
    want = torch.stack([_first_layer(p, obs) for p in pols]).mean(0)
    assert torch.allclose(_first_layer(avg, obs), want, atol=1e-5)
    assert not torch.allclose(_first_layer(pols[0], obs), want, atol=1e-3)      # the inputs do differ
    with pytest.raises(ValueError, match="policy 0: hidden differs from policy 1's"):
        A.average([P.untrained(P.PolicySpec(hidden=(8, 7), plant_config=pols[0].spec.plant_config), 0), pols[0]])


def _run(tmp_path: Path, steps: tuple[int, ...]) -> Path:
    run = tmp_path / "run"
    for k, step in enumerate(steps):
        P.save(P.untrained(_spec(), seed=10 + k), run / "policies" / f"policy-{step:012d}.pt")
    return run


def test_cli_averages_the_last_k_checkpoints_of_a_run_in_step_order(tmp_path: Path, capsys) -> None:
    run = _run(tmp_path, (300, 100, 200))           # written out of order; the names carry the step
    out = tmp_path / "swa.pt"
    assert A.main([str(run), "--last", "2", "-o", str(out)]) == 0
    got = P.load(out)
    want = A.average([P.load(run / "policies" / f"policy-{s:012d}.pt") for s in (200, 300)])
    assert all(torch.equal(a, b) for a, b in zip(got.weights + got.biases, want.weights + want.biases))
    assert got.spec.name.startswith("swa2:")
    last = P.load(run / "policies" / f"policy-{300:012d}.pt")
    assert torch.equal(got.obs_mean, last.obs_mean) and torch.equal(got.obs_std, last.obs_std)
    assert "2 policies" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["other shape", "empty run", "output is an input", "bad --last", "missing file",
                                  "corrupt file", "given twice"])
def test_cli_refuses_bad_input_naming_it_and_writes_nothing(tmp_path: Path, capsys, case: str) -> None:
    run = _run(tmp_path, (100, 200))
    out = tmp_path / "swa.pt"
    args = [str(run), "-o", str(out)]
    if case == "other shape":
        odd = tmp_path / "odd.pt"
        P.save(P.untrained(P.PolicySpec(hidden=(8, 7), plant_config={"timing": {"control_period_s": 0.1}}), 0), odd)
        args, needle = [str(odd), str(run), "-o", str(out)], f"{odd}: hidden differs"
    elif case == "empty run":
        (tmp_path / "empty").mkdir()
        args, needle = [str(tmp_path / "empty"), "-o", str(out)], "no checkpoint policies"
    elif case == "output is an input":
        target = run / "policies" / f"policy-{200:012d}.pt"
        before = target.read_bytes()
        args, needle, out = [str(run), "-o", str(target)], "is one of the inputs", target
    elif case == "bad --last":
        args, needle = args + ["--last", "0"], "--last: must be >= 1"
    elif case == "missing file":
        args, needle = [str(run), str(tmp_path / "nope.pt"), "-o", str(out)], f"{tmp_path / 'nope.pt'}: no such policy file"
    elif case == "corrupt file":
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"not a zip")
        args, needle = [str(bad), str(run), "-o", str(out)], f"{bad}: not a readable policy file"
    else:
        one = run / "policies" / f"policy-{100:012d}.pt"
        args, needle = [str(run), str(one), "-o", str(out)], f"{one}: given twice"
    assert A.main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    if case == "output is an input":
        assert out.read_bytes() == before
    else:
        assert not out.exists()


def test_plant_records_from_before_a_plant_field_existed_average_with_newer_ones():
    import dataclasses
    from sim.config import PlantConfig
    from train import average as AV
    from train import policy as P
    pol = P.load("policies/untrained.pt")
    old = PlantConfig().to_dict()
    del old["dispersion"]["latency_max_s"]                 # a record written before that field existed
    older = dataclasses.replace(pol.spec, plant_config=old)
    a = P.Policy(older, pol.weights, pol.biases, pol.obs_mean, pol.obs_std)
    b = P.Policy(dataclasses.replace(pol.spec, plant_config=PlantConfig().to_dict()), pol.weights, pol.biases,
                 pol.obs_mean, pol.obs_std)
    AV.average([a, b])
    other = dataclasses.replace(pol.spec, plant_config=PlantConfig().replace(wind={"speed_max_mps": 20.0}).to_dict())
    with pytest.raises(ValueError, match="plant_config"):
        AV.average([P.Policy(other, pol.weights, pol.biases, pol.obs_mean, pol.obs_std), b])
