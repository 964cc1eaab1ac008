"""Table III side by side: rajs-eval JSON files (and the paper's column) as a Markdown table.

    python bench/results_table.py docs/runs/results/baseline-1e6-seed0.json RUN.json --label baseline --label policy
"""

from __future__ import annotations

import argparse
import json
import sys

# Paper, Table III (PPO-RAJS-S, 10^6 initial conditions).
PAPER = {"success_rate": 0.9739, "landing_rate": 0.9953, "speed_reversal": 0.0043, "fuel_exhaustion": 0.0003,
         "constraints": {"x": (0.9930, 4.5849), "z": (0.9944, 4.2008), "vx": (0.9934, 0.8599),
                         "vy": (0.9831, 1.0869), "vz": (0.9939, 0.8338), "pitch": (0.9949, 1.9780),
                         "yaw": (0.9957, 1.3992), "pitch_rate": (0.9955, 0.6678), "yaw_rate": (0.9955, 0.6511)}}


def _rate(d: dict, key: str) -> str:
    ci = d.get(f"{key}_ci95")
    return f"{d[key]:.4f} [{ci[0]:.4f}, {ci[1]:.4f}]" if ci else f"{d[key]:.4f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("json", nargs="+")
    p.add_argument("--label", action="append", default=[])
    a = p.parse_args(argv)
    runs = [json.load(open(f)) for f in a.json]
    labels = a.label + [f"run {i}" for i in range(len(a.label), len(runs))]
    head = "| | " + " | ".join(f"{lab} ({r['episodes']:,} episodes, seed {r['seed']})" for lab, r in zip(labels, runs))
    print(head + " | paper (PPO-RAJS-S, 10^6) |")
    print("|---" * (len(runs) + 2) + "|")
    print("| success rate | " + " | ".join(_rate(r, "success_rate") for r in runs) + f" | {PAPER['success_rate']} |")
    print("| landing rate | " + " | ".join(_rate(r, "landing_rate") for r in runs) + f" | {PAPER['landing_rate']} |")
    for key, name in (("speed_reversal", "speed reversal"), ("fuel_exhaustion", "fuel exhaustion"),
                      ("early_termination", "early termination"), ("time_limit", "time limit")):
        vals = " | ".join(f"{r['termination'][key]:.4f}" for r in runs)
        print(f"| {name} (of all episodes) | {vals} | {PAPER.get(key, '—')} |")
    print("| mean F2 | " + " | ".join(f"{r['f2']:.5f}" for r in runs) + " | — |")
    print("| **within landings**: satisfaction / p99 error | " + " | " * len(runs) + " |")
    for name, (sat, p99) in PAPER["constraints"].items():
        cells = []
        for r in runs:
            c = r["constraints"][name]
            cells.append("—" if c["satisfaction_rate"] is None else f"{c['satisfaction_rate']:.4f} / {c['p99_error']:.4g}")
        print(f"| {name} | " + " | ".join(cells) + f" | {sat} / {p99} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
