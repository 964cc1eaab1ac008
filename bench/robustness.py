"""Robustness: each controller's success on the same episodes with the plant's off-nominal options, one at a time.

    python bench/robustness.py --policy policies/ppo-rajs-s.pt --policy baseline [--episodes 10000] [--seed 0]

Runs `rajs-eval` (the project's own command, `--workers 2`) for every controller on the nominal plant and
with each of the plant options a flight computer's designer asks about: sensor noise, a one-control-period
computation delay between command and actuator, 1-sigma dispersions of thrust, Isp, drag, centre of
pressure and initial mass, Dryden turbulence, log-law wind shear, and all of them at once. The
controllers were trained (or tuned) on the nominal plant only, so this measures how far their success
carries, not a trained robustness. Prints a markdown table (success with its 95 % Wilson interval,
landing rate) and writes each run's JSON under --out if given (CONTROLLER-CONDITION.json). Same seed, same episodes for every column.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CONDITIONS = (
    ("nominal", []),
    ("sensor noise", ["--sensor-noise"]),
    ("delay 1 period", ["--delay"]),
    ("dispersions", ["--dispersions"]),
    ("turbulence", ["--turbulence"]),
    ("shear", ["--shear"]),
    ("all of them", ["--sensor-noise", "--delay", "--dispersions", "--turbulence", "--shear"]),
)


def run(policy: str, flags: list[str], episodes: int, seed: int, out: Path) -> dict:
    cmd = ["rajs-eval", "--policy", policy, "--episodes", str(episodes), "--seed", str(seed), "--workers", "2",
           "--no-progress", "--json", str(out), *flags]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", action="append", required=True,
                    help="controller as rajs-eval names it (a policy file, baseline, ...); repeat for more (required)")
    ap.add_argument("--episodes", type=int, default=10000, help="episodes per run (default 10000)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the JSONs (default: none kept)")
    ap.add_argument("--condition", action="append", default=None, choices=[n for n, _ in CONDITIONS],
                    help="fly only these conditions (repeatable); the table is then read from --out's JSONs of "
                         "every condition, the ones flown now and the ones kept from before (default: all)")
    a = ap.parse_args(argv)
    if a.condition and a.out is None:
        ap.error("--condition needs --out (the other conditions' JSONs are read from there)")
    tmp = tempfile.TemporaryDirectory()
    folder = a.out if a.out is not None else Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    rows = {name: [] for name, _ in CONDITIONS}
    for k, policy in enumerate(a.policy):
        for name, flags in CONDITIONS:
            stem = Path(policy.split(":")[-1]).stem or f"controller{k}"
            path = folder / f"{stem}-{name.replace(' ', '_')}.json"
            if a.condition is None or name in a.condition:
                d = run(policy, flags, a.episodes, a.seed, path)
            else:
                d = json.loads(path.read_text())
                if d["episodes"] != a.episodes or d["seed"] != a.seed:
                    raise SystemExit(f"robustness: {path} is of {d['episodes']} episodes of seed {d['seed']}")
            lo, hi = d["success_rate_ci95"]
            rows[name].append(f"{d['success_rate']:.4f} [{lo:.4f}, {hi:.4f}], landing {d['landing_rate']:.4f}")
            print(f"{policy}: {name}: {rows[name][-1]}", file=sys.stderr, flush=True)
    print(f"| {a.episodes:,} episodes, seed {a.seed} | " + " | ".join(a.policy) + " |")
    print("|---|" + "---|" * len(a.policy))
    for name, flags in CONDITIONS:
        print(f"| {name} (`{' '.join(flags) or 'no flag'}`) | " + " | ".join(rows[name]) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
