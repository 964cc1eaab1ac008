"""Checkpoint weight averaging: one policy file whose network is the mean of several checkpoints' networks.

    python -m train.average RUN [--last K] -o FILE
    python -m train.average POLICY.pt POLICY.pt ... -o FILE

Stochastic weight averaging (Izmailov et al., 2018, "Averaging Weights Leads to Wider Optima and Better
Generalization") applied after the fact to the policies a run saved at its checkpoints
(RUN/policies/policy-<global step>.pt, step order). Late in a run whose learning rate anneals, the
checkpoints lie in one basin but each sits at a different point of PPO's noisy walk: the ninth run's last
ten checkpoints succeed in 0.9345-0.9525 of the same 2,000 episodes of seed 1, and the mean network of
all 15 of its checkpoints in 0.9586 of 10,000 episodes of seed 1, against 0.9464 for the best single
checkpoint on the same episodes (docs/experiments/14-tenth-run-checkpoint-averaging.md). How the mean is taken: every file
computes W0·(x − m)/s + b0 in its first layer with its own running normalizer (m, s), so each is first
folded into the layer (W0/s, b0 − W0·m/s), the folded layers and all later layers are averaged (float64,
then float32), and the mean first layer is unfolded again with the LAST file's normalizer, which the
written file keeps. For observations that no file's normalizer clips (±obs_clip in normalized units),
the first layer's pre-activation is then exactly the mean of the inputs' pre-activations; the tanh
layers make the mean network a new function, not the mean of the functions, which is why the result
must be evaluated (rajs-eval) like any other policy.

Every input must have the same network shape, activation, clips, action mode and plant configuration;
a file that differs is refused, naming it and the field, and so is a file given twice (it would weigh
double). Nothing is written unless every input loads.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Sequence

import torch

from . import policy as pf
from .cli import HISTORY            # a run's checkpoint policies: RUN/policies/policy-<global step>.pt

PROG = "python -m train.average"


def checkpoint_policies(run: Path) -> list[Path]:
    """A run folder's checkpoint policy files, in global-step order (their names carry the step, 12 digits)."""
    files = sorted((run / HISTORY).glob("policy-*.pt"))
    if not files:
        raise ValueError(f"{run}: a run folder with no checkpoint policies ({run / HISTORY}/policy-*.pt)")
    return files


KIND_FIELDS = ("hidden", "activation", "obs_clip", "action_clip", "action_mode", "plant_config", "features",
               "guide_state_gains")


def average(policies: Sequence[pf.Policy], name: str | None = None, sources: Sequence[str] | None = None) -> pf.Policy:
    """The mean network of `policies` (see the module docstring), with the last one's normalizer. They must
    be of one kind (`KIND_FIELDS`); a ValueError names the first that is not (by `sources`, or its index)."""
    if not policies:
        raise ValueError("nothing to average")
    last = policies[-1]
    label = list(sources) if sources is not None else [f"policy {k}" for k in range(len(policies))]
    for k, p in enumerate(policies[:-1]):
        for field in KIND_FIELDS:
            a, b = getattr(p.spec, field), getattr(last.spec, field)
            # plant records compare as plants: one written before a plant field existed reads as its default
            same = pf.same_plant_config(a, b) if field == "plant_config" else a == b
            if not same:
                raise ValueError(f"{label[k]}: {field} differs from {label[-1]}'s; "
                                 "only policies of one kind can be averaged")
    f64 = torch.float64
    # W0·(x − m)/s + b0 = (W0/s)·x + (b0 − (W0/s)·m): the normalizer folded into the first layer
    folded = [p.weights[0].to(f64) / p.obs_std.to(f64) for p in policies]
    w0 = torch.stack(folded).mean(0)
    b0 = torch.stack([p.biases[0].to(f64) - w @ p.obs_mean.to(f64) for p, w in zip(policies, folded)]).mean(0)
    m, s = last.obs_mean.to(f64), last.obs_std.to(f64)
    weights = [w0 * s] + [torch.stack([p.weights[i].to(f64) for p in policies]).mean(0)
                          for i in range(1, len(last.weights))]
    biases = [b0 + w0 @ m] + [torch.stack([p.biases[i].to(f64) for p in policies]).mean(0)
                              for i in range(1, len(last.biases))]
    spec = last.spec if name is None else dataclasses.replace(last.spec, name=name)
    return dataclasses.replace(last, spec=spec, weights=tuple(w.float().contiguous() for w in weights),
                               biases=tuple(b.float().contiguous() for b in biases))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Average the networks of several policy files (SWA).",
                                epilog="Exit status: 0 on success, 2 on a usage or input error, 1 if the output cannot be written "
                                       "(nothing written in either case).")
    p.add_argument("inputs", nargs="+", metavar="RUN_OR_POLICY",
                   help="a run folder (its checkpoint policies, RUN/policies/policy-*.pt, in step order) "
                        "or policy files, in the order given; the last one's normalizer is kept")
    p.add_argument("--last", type=int, default=None, metavar="K",
                   help="average only the last K of the inputs' policies (default: all)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="policy file to write, atomically; missing directories are created (required)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    try:
        pf.check_output_option(a.output)
        if a.last is not None and a.last < 1:
            raise ValueError(f"--last: must be >= 1, got {a.last}")
        paths: list[Path] = []
        for item in map(Path, a.inputs):
            paths += checkpoint_policies(item) if item.is_dir() else [item]
        if a.last is not None:
            paths = paths[-a.last:]
        resolved = [p.resolve() for p in paths]
        if Path(a.output).resolve() in resolved:
            raise ValueError(f"-o: {a.output} is one of the inputs")
        seen: set[Path] = set()
        for p, r in zip(paths, resolved):
            if r in seen:
                raise ValueError(f"{p}: given twice (it would weigh double)")
            seen.add(r)
        policies = [pf.load(p) for p in paths]
        name = f"swa{len(paths)}:{policies[-1].spec.name}"[:64]
        result = average(policies, name=name, sources=[str(p) for p in paths])
    except (ValueError, pf.PolicyFileError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    try:
        pf.save(result, a.output)
    except OSError as e:
        print(f"{PROG}: error: -o: {a.output}: cannot write: {e.strerror or e}", file=sys.stderr)
        return 1
    print(f"{a.output}: the mean network of {len(paths)} policies, {paths[0]} ... {paths[-1]} "
          f"(normalizer of the last)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
