"""Where a RAJS run stands: its policy against its guide from the same handover states, per constraint.

Loads a run's checkpoint, draws handover states from its guide fleet at the run's β (or --beta), and flies
each twice: the policy's deterministic (mean) action from there, and the guide from there (the same state
restored into a second plant). Reports success, landing and per-constraint satisfaction for both, by
handover time-to-go band, so one sees which constraint the policy still misses and where.

    python bench/diagnose_handover.py RUN --episodes 4000 [--beta B]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from sim.core import RocketCore
from sim.terminal import CONSTRAINED_NAMES
from train import checkpoint as ckpt
from train.controller import PolicyController


def fly(core: RocketCore, act) -> dict:
    n = core.num_envs
    while not core.done.all():
        obs = core.observation()
        if act is None:
            core.step(np.zeros((n, 4)), use_baseline=np.ones(n, bool))
        else:
            core.step(act(obs, core))
    return core.episode_results(np.arange(n))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="rajs-train run folder (with checkpoint.pt)")
    ap.add_argument("--episodes", type=int, default=4000, help="handover states (default 4000)")
    ap.add_argument("--beta", type=float, help="β to draw handovers at (default: the run's)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    tr = ckpt.load(f"{a.run}/checkpoint.pt")
    if tr.fleet is None:
        raise SystemExit("diagnose_handover: the run has no guide fleet")
    if a.beta is not None:
        tr.beta = a.beta
    tr.fleet.queue = {}
    tr.fleet.start(np.arange(tr.fleet.g), tr.beta)    # fresh flights at this β
    snap = tr.fleet.pop(a.episodes, tr.beta)
    plant = tr.plant.replace(termination={"early_termination": False})
    ctl = PolicyController(tr.policy(), a.episodes)
    pol_core, gd_core = RocketCore(plant, a.episodes), RocketCore(plant, a.episodes)
    for c in (pol_core, gd_core):
        c.reset(0)
        c.restore(np.arange(a.episodes), snap)
    ttg = pol_core.baseline.time_to_go(pol_core.observation()[:, 1])
    t0 = pol_core.time_s.copy()
    ctl.handover(None, pol_core.applied)              # the policy continues from the guide's last command
    pol = fly(pol_core, lambda obs, core: ctl.act(obs))
    gd = fly(gd_core, None)
    flown = pol["time_s"] - t0
    print(f"run {a.run}: β {tr.beta:.3f}, {a.episodes} handover states, policy flies {flown.mean():.1f} s on average "
          f"(planned time to go at handover: median {np.median(ttg):.1f} s)")
    bands = [(0, 2), (2, 5), (5, 10), (10, 20), (20, 99)]
    print(f"{'time to go':>12} {'n':>6} {'success pol/guide':>18} " + " ".join(f"{n[:6]:>11}" for n in CONSTRAINED_NAMES))
    for lo, hi in bands + [(0, 99)]:
        m = (ttg >= lo) & (ttg < hi)
        if not m.any():
            continue
        ep, eg = pol["normalized_error"][m] <= 1, gd["normalized_error"][m] <= 1
        sat = " ".join(f"{ep[:, k].mean():>5.2f}/{eg[:, k].mean():<5.2f}" for k in range(len(CONSTRAINED_NAMES)))
        label = f"{lo}-{hi} s" if (lo, hi) != (0, 99) else "all"
        print(f"{label:>12} {m.sum():>6} {pol['success'][m].mean():>8.3f}/{gd['success'][m].mean():<9.3f} {sat}")
    print("(per constraint: fraction of episodes within the Table I tolerance, policy/guide)")


if __name__ == "__main__":
    main()
