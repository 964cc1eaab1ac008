"""CMA-ES over the braking-aware guide's gains: how far can the classical peer go by tuning alone?

    pip install cma          # experiment only (not a project dependency)
    python docs/experiments/data/guide_search/cmaes.py --episodes 1000 --seed 1 --generations 20 --out OUT.json

Every candidate flies the same episodes (plant seed `--seed`, ids 0..N−1: common random numbers, so two
candidates differ by their gains only) with `sim.guide.BrakingGuide` and the gains GuideGains(**defaults ×
exp(θ)) for the searched fields below; the objective is the success rate. θ = 0 is the shipped guide. The
search runs in log space (every searched gain stays positive; `authority_use` and `braking_share` are
clipped to ≤ 1). Writes the best gains found, per generation, to --out (JSON, atomically). Seed 1 is the
validation seed; the held-out figure is a separate `rajs-eval` run on seed 0.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from dataclasses import asdict

from multiprocessing import Pool

import numpy as np

from sim.config import ConfigError, PlantConfig
from sim.core import RocketCore
from sim.guide import BrakingGuide, GuideGains

SEARCHED = ("tau_fraction", "tau_min_s", "kv_lateral", "kv_lateral_stage2", "ki_lateral", "tilt_max_deg",
            "tilt_narrow_m", "tilt_rate_dps", "braking_share", "a1_ref_mps2", "a2_ref_mps2", "kv_vertical",
            "ki_vertical", "att_kp", "att_krate", "authority_use", "k_axial")
CAPPED = {"authority_use": 1.0, "braking_share": 1.0}


def gains_of(theta: np.ndarray) -> GuideGains:
    base = asdict(GuideGains())
    for name, t in zip(SEARCHED, theta):
        v = base[name] * float(np.exp(t))
        base[name] = min(v, CAPPED[name]) if name in CAPPED else v
    return GuideGains(**base)


def success(gains: GuideGains, plant: PlantConfig, seed: int, n: int) -> float:
    core = RocketCore(plant, n)
    core.reset(seed, np.arange(n))
    guide = BrakingGuide(plant, n, gains)
    while not core.done.all():
        core.step(guide.act(core.observation()))
    return float(core.episode_results(np.arange(n))["success"].mean())


def _score(args) -> float:
    theta, seed, n = args
    try:
        return success(gains_of(theta), PlantConfig(), seed, n)
    except ConfigError:                # a gain set the guide refuses
        return 0.0


def write_json(path: str, obj: dict) -> None:
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-")
    with os.fdopen(fd, "w") as f:
        json.dump(obj, f, indent=1)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def main() -> int:
    import cma
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--generations", type=int, default=20)
    p.add_argument("--popsize", type=int, default=12)
    p.add_argument("--sigma", type=float, default=0.15, help="initial step in log space")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--init", help="start from the search mean (theta_mean) of an earlier --out JSON")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    plant = PlantConfig()
    base = success(GuideGains(), plant, a.seed, a.episodes)
    print(f"shipped guide: {base:.4f}", flush=True)
    start = np.zeros(len(SEARCHED))
    if a.init:
        with open(a.init) as f:
            start = np.asarray(json.load(f)["theta_mean"])
        base = success(gains_of(start), plant, a.seed, a.episodes)
        print(f"start (--init's search mean): {base:.4f}", flush=True)
    es = cma.CMAEvolutionStrategy(start, a.sigma,
                                  {"popsize": a.popsize, "seed": 1, "verbose": -9})
    best, best_theta, history = base, start.copy(), []
    for gen in range(a.generations):
        thetas = es.ask()
        with Pool(a.workers) as pool:
            vals = pool.map(_score, [(np.asarray(th), a.seed, a.episodes) for th in thetas])
        es.tell(thetas, [-v for v in vals])
        k = int(np.argmax(vals))
        if vals[k] > best:
            best, best_theta = vals[k], np.asarray(thetas[k])
        centre = success(gains_of(np.asarray(es.mean)), plant, a.seed, a.episodes)   # the search's own estimate
        history.append({"generation": gen + 1, "best": max(vals), "mean": float(np.mean(vals)),
                        "search_mean": centre})
        print(f"gen {gen + 1}: best {max(vals):.4f} mean {np.mean(vals):.4f} search mean {centre:.4f}  "
              f"(so far {best:.4f})", flush=True)
        write_json(a.out, {"episodes": a.episodes, "seed": a.seed, "start": base, "best": best,
                           "gains": {n: getattr(gains_of(best_theta), n) for n in SEARCHED},
                           "theta": best_theta.tolist(), "theta_mean": np.asarray(es.mean).tolist(),
                           "search_mean": centre,
                           "gains_mean": {n: getattr(gains_of(np.asarray(es.mean)), n) for n in SEARCHED},
                           "history": history})
    return 0


if __name__ == "__main__":
    sys.exit(main())
