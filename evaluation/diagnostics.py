"""The command line the bench/ diagnostics share (failure maps, wind bias, F2 parts, touchdown tails)."""

from __future__ import annotations

import argparse

from sim.config import PlantConfig

from .resolve import resolve_once


def diagnostic_args(description: str, episodes: int, argv: list[str] | None = None):
    """--policy (any rajs-eval controller), --episodes, --seed (default 1, the validation seed).
    Returns (args, plant config, controller factory); a --policy that names nothing exits 2 with a
    one-line error naming it."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--policy", default="policies/shipped.pt", help="any rajs-eval --policy (default: the shipped policy)")
    ap.add_argument("--episodes", type=int, default=episodes, help=f"episodes (default {episodes})")
    ap.add_argument("--seed", type=int, default=1, help="episode seed (default 1)")
    a = ap.parse_args(argv)
    cfg = PlantConfig()
    try:
        return a, cfg, resolve_once(a.policy, cfg)[0]
    except ValueError as e:
        ap.error(str(e))
