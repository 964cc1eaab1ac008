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


def main(argv: list[str] | None = None) -> int:
    return eval_cli.main(argv, resolve=resolve)


if __name__ == "__main__":
    sys.exit(main())
