"""Helpers of the training tests: a run's metrics without its machine-speed columns, and --set arguments."""

from __future__ import annotations

import csv
import json


def metrics(path) -> list[dict]:
    """The rows of a metrics.csv without the wall-clock columns (time/*, charts/SPS), which differ run to run."""
    rows = list(csv.DictReader(open(path)))
    return [{k: v for k, v in r.items() if not k.startswith("time/") and k != "charts/SPS"} for r in rows]


def set_args(settings: dict) -> list[str]:
    """rajs-train's --set FIELD=VALUE arguments for a dict of TrainConfig fields (tuples as JSON lists)."""
    return [x for k, v in settings.items() for x in ("--set", f"{k}={json.dumps(list(v) if isinstance(v, tuple) else v)}")]
