"""rajs-eval: sim's Table III evaluation, plus trained policies named by their file (`--policy PATH`).

The command lives here, above sim/, because the policy file format belongs to train/ (imports flow
sim ← train ← export). Everything else — statistics, flags, output — is sim.eval_cli's.
"""

from __future__ import annotations

import os
import sys

from sim import eval_cli


def resolve(name: str, config):
    """A policy file as a controller: (factory, description), or a ValueError naming the path."""
    from . import policy as pf
    from .controller import policy_factory

    if os.path.isdir(name):
        raise ValueError(f"--policy: {name} is a directory, not a policy file")
    if not os.path.exists(name):
        return None
    try:
        factory, policy = policy_factory(name)
    except pf.PolicyFileError as e:
        raise ValueError(f"--policy: {e}") from None
    spec = policy.spec
    return factory, (f"policy file {name} ({spec.name}, {spec.action_mode.mode} actions, "
                     f"hidden {list(spec.hidden)}), wind unobserved")


def diagnostic_args(description: str, episodes: int, argv: list[str] | None = None):
    """The bench/ diagnostics' command line: --policy (rajs-eval's names: a policy file, baseline,
    baseline-ff), --episodes, --seed (default 1, the validation seed). Returns (args, plant config,
    controller factory); a --policy that names nothing exits 2 with a one-line error naming it."""
    import argparse

    from sim.config import PlantConfig
    from sim.shard import factory_for

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--policy", default="policies/ppo-rajs-s.pt", help="policy file or 'baseline'")
    ap.add_argument("--episodes", type=int, default=episodes, help=f"episodes (default {episodes})")
    ap.add_argument("--seed", type=int, default=1, help="episode seed (default 1)")
    a = ap.parse_args(argv)
    cfg = PlantConfig()
    try:
        return a, cfg, factory_for(a.policy, cfg, resolve)
    except ValueError as e:
        ap.error(str(e))


def main(argv: list[str] | None = None) -> int:
    return eval_cli.main(argv, resolve=resolve)


if __name__ == "__main__":
    sys.exit(main())
