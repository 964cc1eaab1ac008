"""rajs-eval: sim's Table III evaluation at scale, with every kind of controller this project makes.

The command lives in export/, the top of the import chain (sim ← train ← export), because it flies
all of them: the baselines (sim), policy files (train) and the generated C on this host (`c:DIR`),
on the Cortex-A53 under qemu (`pil:DIR`) and its torch golden reference (`golden:FILE`) (export.loop).
Statistics, flags, sharding and output are sim.eval_cli's.
"""

from __future__ import annotations

import sys

from sim import eval_cli

from .loop import resolve


def main(argv: list[str] | None = None) -> int:
    return eval_cli.main(argv, resolve=resolve)


if __name__ == "__main__":
    sys.exit(main())
