"""Where a RAJS run stands: its policy against its own guide, from the guide's handover states or after a guide prefix.

Two views of a run's checkpoint (its deterministic policy, the mean action; its own guide: the braking-aware
guide with its gains, a guide policy file, or the plant's PID baseline):

- handovers (default): draws handover states from the run's guide fleet at the run's β (or --beta) and flies
  each twice, the policy from there and the guide from there (the same state restored into a second plant,
  the guide restarted from the command it left). Success, landing and per-constraint satisfaction for both,
  by the handover's planned time to go.
- --prefix-s T ...: fresh starts of a held-out seed (--seed); the guide flies the first T seconds, then the
  policy the rest (its command state from the guide's last command, its feature state reset: the trainer's
  handover semantics; a residual policy's inner guide restarts from that command, the controller's handover,
  where the trainer hands it the fleet guide's own state), with the share of the landings within each
  Table I constraint's tolerance (which one a handover fails). T = 0 is the policy's own whole flight (what rajs-eval measures), a T beyond the
  flight is the guide alone. It says how much of the descent the policy can fly: the curriculum's β falls
  on the training success averaged over all handovers, which can pass its gate while the long ones fail.

    python bench/diagnose_handover.py RUN --episodes 4000 [--beta B]
    python bench/diagnose_handover.py RUN --prefix-s 0 2 5 8 12 16 --episodes 500 [--seed 1]
"""

from __future__ import annotations

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from sim.config import PlantConfig  # noqa: E402
from sim.core import RocketCore  # noqa: E402
from sim.guide import BrakingGuide  # noqa: E402
from sim.terminal import CONSTRAINED_NAMES  # noqa: E402
from train import checkpoint as ckpt  # noqa: E402
from train.controller import PolicyController  # noqa: E402


def fresh_guide(guide, plant: PlantConfig, n: int):
    """A new controller like the run's guide `guide` (its fleet's) for n environments; None: the PID baseline."""
    if guide is None:
        return None
    if isinstance(guide, PolicyController):
        return PolicyController(guide.policy, n)
    if isinstance(guide, BrakingGuide):
        return BrakingGuide(plant, n, gains=guide.gains)
    raise TypeError(f"diagnose_handover: unknown guide {type(guide).__name__}")


def step_guide(core: RocketCore, guide, obs: np.ndarray) -> None:
    if guide is None:
        core.step(np.zeros((core.num_envs, 4)), use_baseline=np.ones(core.num_envs, bool))
    else:
        core.step(guide.act(obs))


def fly(core: RocketCore, act) -> dict:
    while not core.done.all():
        act(core.observation())
    return core.episode_results(np.arange(core.num_envs))


def prefix(tr, plant: PlantConfig, seconds: list[float], episodes: int, seed: int) -> list[dict]:
    """Per T in `seconds`: the guide flies the first T s of `episodes` fresh starts of `seed`, the policy the rest."""
    policy, dt = tr.policy(), plant.timing.control_period_s
    out = []
    for t in seconds:
        core = RocketCore(plant, episodes, builtin_baseline=tr.fleet.guide is None)
        core.reset(seed, np.arange(episodes))
        guide = fresh_guide(tr.fleet.guide, plant, episodes)
        if guide is not None:
            guide.reset()
        ctl = PolicyController(policy, episodes)
        ctl.reset()
        steps = int(round(t / dt))
        for _ in range(steps):
            if core.done.all():
                break
            step_guide(core, guide, core.observation())
        if steps > 0:
            ctl.handover(None, core.applied.copy())
        start = ctl.applied.copy()
        res = fly(core, lambda obs: core.step(ctl.act(obs)))
        landed = res["landed"].astype(bool)
        out.append({"prefix_s": t, "success_rate": float(res["success"].mean()),
                    "landing_rate": float(landed.mean()),
                    # per Table I constraint: the share of the landings within its tolerance
                    "within": ((res["normalized_error"][landed] <= 1.0).mean(0) if landed.any()
                               else np.full(len(CONSTRAINED_NAMES), np.nan)),
                    "success": res["success"], "time_s": res["time_s"], "start_command": start})
    return out


def handovers(tr, plant: PlantConfig, episodes: int) -> tuple[np.ndarray, dict, dict]:
    """Handover states of the run's fleet at its β: (planned time to go, policy results, guide results)."""
    tr.fleet.queue = {}
    tr.fleet.start(np.arange(tr.fleet.g), tr.beta)    # fresh flights at this β
    snap = tr.fleet.pop(episodes, tr.beta)
    ctl = PolicyController(tr.policy(), episodes)
    guide = fresh_guide(tr.fleet.guide, plant, episodes)
    pol_core, gd_core = RocketCore(plant, episodes), RocketCore(plant, episodes)
    for c in (pol_core, gd_core):
        c.reset(0)
        c.restore(np.arange(episodes), snap)
    ttg = pol_core.baseline.time_to_go(pol_core.observation()[:, 1])
    ctl.handover(None, pol_core.applied.copy())      # the policy continues from the guide's last command
    if guide is not None:
        guide.reset()
        guide.handover(None, gd_core.applied.copy())
    pol = fly(pol_core, lambda obs: pol_core.step(ctl.act(obs)))
    gd = fly(gd_core, lambda obs: step_guide(gd_core, guide, obs))
    return ttg, pol, gd


def main(argv: list[str] | None = None) -> list[dict] | None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="rajs-train run folder (with checkpoint.pt)")
    ap.add_argument("--episodes", type=int, default=4000, help="handover states or starts (default 4000)")
    ap.add_argument("--beta", type=float, help="β to draw handovers at (default: the run's; handover view only)")
    ap.add_argument("--prefix-s", type=float, nargs="+", metavar="T",
                    help="guide prefixes (s) flown before the policy takes over, from fresh starts of --seed")
    ap.add_argument("--seed", type=int, default=1, help="episode seed of --prefix-s (default 1: held out; prefix view only)")
    a = ap.parse_args(argv)
    if a.episodes < 1:
        ap.error(f"--episodes: must be >= 1, got {a.episodes}")
    for t in a.prefix_s or []:
        if not (math.isfinite(t) and t >= 0):
            ap.error(f"--prefix-s: each T must be a finite number of seconds >= 0, got {t}")
    if a.beta is not None and not 0 <= a.beta <= 1:
        ap.error(f"--beta: must lie in [0, 1], got {a.beta}")
    path = os.path.join(a.run, "checkpoint.pt")
    if not os.path.isfile(path):
        ap.error(f"{path}: no checkpoint (give a rajs-train run folder)")
    torch.set_num_threads(1)
    tr = ckpt.load(path)
    if tr.fleet is None:
        ap.error(f"{a.run}: the run has no guide fleet")
    if a.beta is not None:
        tr.beta = a.beta
    plant = tr.plant.replace(termination={"early_termination": False})
    if a.prefix_s:
        rows = prefix(tr, plant, a.prefix_s, a.episodes, a.seed)
        print(f"run {a.run}: β {tr.beta:.3f}; {a.episodes} starts of seed {a.seed}; the guide flies the first T s")
        for r in rows:
            print(f"  guide {r['prefix_s']:>5.1f} s, then the policy: success {r['success_rate']:.3f}, "
                  f"landed {r['landing_rate']:.3f}, flight time median {np.median(r['time_s']):.1f} s")
        print("  within tolerance, share of the landings: " + " ".join(f"{n:>10}" for n in CONSTRAINED_NAMES))
        for r in rows:
            print(f"  guide {r['prefix_s']:>5.1f} s{'':>27}" + " ".join(f"{v:>10.3f}" for v in r["within"]))
        return rows
    ttg, pol, gd = handovers(tr, plant, a.episodes)
    print(f"run {a.run}: β {tr.beta:.3f}, {a.episodes} handover states (planned time to go at handover: "
          f"median {np.median(ttg):.1f} s)")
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
    return None


if __name__ == "__main__":
    main()
