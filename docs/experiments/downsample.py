"""A small learning curve of a run: every k-th row of its metrics.csv plus the last, a few columns.

    python docs/experiments/downsample.py RUN docs/experiments/curves/NAME.csv [--rows 300]

RUN is a rajs-train run folder (its metrics.csv is read) or a metrics CSV. The output keeps the columns
below that the input has, in that order, with the values exactly as written (no reformatting), and at
most --rows rows: k = ceil(n / (rows - 1)), rows 0, k, 2k, ... and the last row. `python -m train.plot`
draws the result like the run folder (a CSV has no config.json: give --offset for a run started with
--init). Standard library only.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

COLUMNS = ("iteration", "global_step", "charts/success_rate", "charts/beta", "charts/guide_horizon_s",
           "charts/episode_success", "charts/episodic_return", "charts/landed", "charts/early_termination",
           "charts/f2", "charts/action_std", "charts/learning_rate", "losses/approx_kl", "losses/imitation")


def downsample(src: Path, dst: Path, rows: int = 300) -> int:
    """Write the downsampled curve of `src` (a run folder or a metrics CSV) to `dst`; return its row count."""
    if src.is_dir():
        src = src / "metrics.csv"
    with open(src, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        body = [r for r in reader if r]
    if not body:
        raise ValueError(f"{src}: no rows")
    keep = [c for c in COLUMNS if c in header]
    idx = [header.index(c) for c in keep]
    k = max(1, math.ceil(len(body) / (rows - 1)))
    picked = list(range(0, len(body), k))
    if picked[-1] != len(body) - 1:
        picked.append(len(body) - 1)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open(dst, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(keep)
        for i in picked:
            r = body[i]
            w.writerow([r[j] if j < len(r) else "" for j in idx])
    return len(picked)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="run folder or metrics CSV")
    p.add_argument("output", help="CSV file to write")
    p.add_argument("--rows", type=int, default=300, help="at most this many rows (default 300)")
    a = p.parse_args(argv)
    if a.rows < 2:
        p.error("--rows: at least 2")
    n = downsample(Path(a.run), Path(a.output), a.rows)
    print(f"{a.output}: {n} rows", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
