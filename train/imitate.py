"""DAgger: copy a guide controller into the policy network, as a recipe stage before reinforcement learning.

A reverse curriculum spends most of its plant steps teaching the policy what its guide already does. A
competent guide can instead be copied first (Ross et al., 2011, "A reduction of imitation learning and
structured prediction to no-regret online learning"): round r flies `starts_per_round` fresh training starts,
a share guide_share_decay^r of them by the guide and the rest by the network being trained, and labels every
state either of them visits with the output that reproduces the guide's command there (y* = clip((g − a)/k,
−1, 1) for an incremental policy, a the controller's own command; g for an absolute one). The network is then
fitted to every round's labels so far (the aggregate data set) by Adam on mean‖μ(x) − y*‖². Flying its own
states is what separates DAgger from behaviour cloning: a copy that only saw the guide's flights drifts off
them and never learnt the way back.

The states are what the policy sees in flight: the observation, the controller's own command state and the
input features (train/features.py), stepped from the start of the flight. The network flies as the trainer's
actor mean does (clipped increment, command clipped to [−1, 1]); the inputs are normalized by the stage's
normalizer, which therefore should be one that does not move (network.normalizer = "guide_flights").

Run by a recipe stage of kind "imitate" (train/recipe.py): the stage's [stage.imitate] table is an
ImitateConfig, its other sections the TrainConfig of the run the copy is made for. In the stage folder:
data/round-NN.npz (each round's inputs and labels, float32), imitate-state.pt (the network, Adam and the
counters after the last finished round), metrics.csv (one row a round), policies/policy-<plant steps>.pt
(each round's policy, for a select stage), and at the end checkpoint.pt (a trainer checkpoint that a train
stage can `init` from or `fork`) and policy.pt. A killed stage resumes at its next round and gives the same
result: every round draws from generators seeded by (seed, round) alone.
"""

from __future__ import annotations

import dataclasses
import io
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sim.atomic import atomic_write
from sim.core import RocketCore

from . import checkpoint as ckpt
from . import policy as pf
from .config import BRAKING_GUIDES
from .curriculum import curriculum_draws, guide_targets, make_guide
from .features import FeatureState, policy_input
from .ppo import Trainer, imitation_loss

STATE, DATA, METRICS = "imitate-state.pt", "data", "metrics.csv"
METRIC_KEYS = ("round", "guide_share", "plant_steps", "samples", "losses/imitation", "learning_rate", "time/wall_s")
FIRST_EPISODE = 2**41
"""Episode ids of the stage's starts (training seed): above the trainer's own (2^40 + …) and the guide fleet's."""


class ImitateConfigError(ValueError):
    """An [stage.imitate] value is invalid; the message names the field."""


@dataclass(frozen=True)
class ImitateConfig:
    """The DAgger schedule of an imitate stage."""

    rounds: int = 12
    """Rounds of fly, label, fit; the stage's output is the network after the last."""
    starts_per_round: int = 512
    """Fresh training starts flown in each round (its plant steps are about 350 per start)."""
    guide_share_decay: float = 0.5
    """Round r flies this power r of its starts by the guide and the rest by the network (round 0: all by the guide)."""
    first_epochs: int = 20
    """Passes over the data set after round 0."""
    epochs: int = 8
    """Passes over the aggregate data set after every later round."""
    minibatch_size: int = 1024
    """Labelled states per Adam step."""
    learning_rate: float = 1e-3
    """Adam's step size up to late_from_round."""
    late_learning_rate: float = 2e-4
    """Adam's step size from round late_from_round on (a copy fitted at the first rate throughout swings
    between rounds)."""
    late_from_round: int = 6
    """The first round fitted at late_learning_rate."""

    def __post_init__(self) -> None:
        for name in ("rounds", "starts_per_round", "first_epochs", "epochs", "minibatch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ImitateConfigError(f"imitate.{name}: must be an integer >= 1, got {v!r}")
        if isinstance(self.late_from_round, bool) or not isinstance(self.late_from_round, int) or self.late_from_round < 0:
            raise ImitateConfigError(f"imitate.late_from_round: must be an integer >= 0, got {self.late_from_round!r}")
        if not 0.0 <= self.guide_share_decay <= 1.0:
            raise ImitateConfigError(f"imitate.guide_share_decay: must lie in [0, 1], got {self.guide_share_decay!r}")
        for name in ("learning_rate", "late_learning_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 < v < 1.0:
                raise ImitateConfigError(f"imitate.{name}: must lie in (0, 1), got {v!r}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ImitateConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        for key in d:
            if key not in known:
                raise ImitateConfigError(f"imitate.{key}: unknown field (fields: {', '.join(sorted(known))})")
        return cls(**d)

    def guide_share(self, r: int) -> float:
        return 1.0 if r == 0 else self.guide_share_decay ** r

    def round_lr(self, r: int) -> float:
        return self.late_learning_rate if r >= self.late_from_round else self.learning_rate


def check_trainer(tr: Trainer) -> None:
    """Refuse (ValueError naming the field) a run the copy cannot be made for."""
    cfg = tr.cfg
    if cfg.network.action_mode not in ("incremental", "absolute"):
        raise ValueError(f"network.action_mode: an imitate stage copies a guide into an incremental or absolute "
                         f"policy, not {cfg.network.action_mode!r}")
    if cfg.curriculum.guide not in (*BRAKING_GUIDES, "policy"):
        raise ValueError(f"curriculum.guide: an imitate stage needs a guide controller to copy (a braking variant or a "
                         f"guide policy), got {cfg.curriculum.guide!r}")


def _seeds(seed: int, r: int) -> tuple[np.random.Generator, torch.Generator]:
    ss = np.random.SeedSequence([seed, r])
    return np.random.default_rng(ss), torch.Generator().manual_seed(int(ss.generate_state(1, np.uint64)[0] >> 1))


def collect(tr: Trainer, n: int, first_id: int, guide_share: float, rng: np.random.Generator,
            stop=lambda: False) -> tuple[np.ndarray, np.ndarray, int]:
    """Fly n training starts (a share guide_share by the guide, the rest by the network) and return the
    policy inputs of every flying step, their labels and the plant steps flown."""
    cfg, plant = tr.cfg, tr.plant
    incremental, k = tr.incremental, cfg.network.action_k
    core = RocketCore(plant, n)
    core.reset(tr.plant_seed, np.arange(first_id, first_id + n))
    curriculum_draws(core, np.arange(n), cfg, plant, rng)
    guide = make_guide(cfg, plant, tr.guide_file, n)
    guide.reset(None)
    feats = FeatureState(cfg.network.features, n, plant.timing.control_period_s, plant, cfg.guide_gains)
    by_guide = rng.uniform(size=n) < guide_share
    command = core.applied.copy()                       # the controller's own command state
    xs, ys, steps = [], [], 0
    while not stop():
        run = ~core.done
        if not run.any():
            return np.concatenate(xs), np.concatenate(ys), steps
        obs = core.observation()
        x = policy_input(obs, command, feats, incremental)
        guide.handover(None, command)                   # the guide continues from the command flown
        g = guide.act(obs)
        xs.append(x[run].astype(np.float32))
        ys.append(guide_targets(g, command, incremental, k)[run].astype(np.float32))
        with torch.inference_mode():
            mu = tr.agent.actor_mean(torch.as_tensor(tr._normalize(x), dtype=torch.float32)).double().numpy()
        mu = np.clip(mu, -1.0, 1.0)
        own = np.clip(command + k * mu, -1.0, 1.0) if incremental else mu
        command = np.where(by_guide[:, None], np.clip(g, -1.0, 1.0), own)
        core.step(command)
        steps += int(run.sum())
    raise KeyboardInterrupt


def fit(tr: Trainer, opt: torch.optim.Optimizer, x: np.ndarray, y: np.ndarray, epochs: int, minibatch: int,
        gen: torch.Generator) -> float:
    """Adam on mean‖μ(x) − y*‖² over the data set for `epochs` passes; the last pass's mean loss."""
    xn = torch.as_tensor(tr._normalize(x), dtype=torch.float32)
    yt = torch.as_tensor(y)
    total = 0.0
    for _ in range(epochs):
        perm = torch.randperm(len(xn), generator=gen)
        total = 0.0
        for i in range(0, len(xn), minibatch):
            b = perm[i:i + minibatch]
            loss = imitation_loss(tr.agent.actor_mean(xn[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
    return total / len(xn)


def _save_npz(path: Path, **arrays) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write(str(path), lambda f: f.write(buf.getvalue()), suffix=".npz")


def run(tr: Trainer, icfg: ImitateConfig, folder: Path, seed: int, name: str) -> int:
    """The stage's rounds in `folder` (resuming after its last finished round); 0 when done, 128 + signal
    when stopped by one (the finished rounds kept)."""
    from .cli import CHECKPOINT, HISTORY, POLICY
    check_trainer(tr)
    folder = Path(folder)
    (folder / DATA).mkdir(parents=True, exist_ok=True)
    opt = torch.optim.Adam(tr.agent.actor_mean.parameters(), lr=icfg.learning_rate)
    done, plant_steps, wall = 0, 0, 0.0
    if (folder / STATE).is_file():
        st = torch.load(folder / STATE, weights_only=True)
        tr.agent.actor_mean.load_state_dict(st["actor_mean"])
        opt.load_state_dict(st["optimizer"])
        done, plant_steps, wall = int(st["rounds_done"]), int(st["plant_steps"]), float(st["wall_s"])
    else:
        (folder / METRICS).write_text(",".join(METRIC_KEYS) + "\n")
    xs, ys = [], []
    for r in range(done):
        with np.load(folder / DATA / f"round-{r:02d}.npz") as z:
            xs.append(z["x"]); ys.append(z["y"])
    stop = {"signal": None}

    def on_signal(signum, frame):
        stop["signal"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.perf_counter() - wall
    try:
        for r in range(done, icfg.rounds):
            rng, gen = _seeds(seed, r)
            share = icfg.guide_share(r)
            try:
                x, y, steps = collect(tr, icfg.starts_per_round, FIRST_EPISODE + r * icfg.starts_per_round, share,
                                      rng, stop=lambda: stop["signal"] is not None)
            except KeyboardInterrupt:
                break
            _save_npz(folder / DATA / f"round-{r:02d}.npz", x=x, y=y)
            xs.append(x); ys.append(y)
            plant_steps += steps
            for group in opt.param_groups:
                group["lr"] = icfg.round_lr(r)
            xa, ya = np.concatenate(xs), np.concatenate(ys)
            loss = fit(tr, opt, xa, ya, icfg.first_epochs if r == 0 else icfg.epochs, icfg.minibatch_size, gen)
            wall = time.perf_counter() - t0
            (folder / HISTORY).mkdir(exist_ok=True)
            tr.global_step, tr.iteration = plant_steps, r + 1
            pol = tr.policy(name=f"{name} seed {seed} round {r}")
            pf.save(pol, folder / HISTORY / f"policy-{plant_steps:012d}.pt")
            state = {"rounds_done": r + 1, "plant_steps": plant_steps, "wall_s": wall,
                     "actor_mean": tr.agent.actor_mean.state_dict(), "optimizer": opt.state_dict()}
            atomic_write(str(folder / STATE), lambda f: torch.save(state, f), suffix=".pt")
            with open(folder / METRICS, "a") as mf:
                mf.write(",".join(str(v) for v in (r, f"{share:.6g}", plant_steps, len(xa), f"{loss:.6g}",
                                                   f"{icfg.round_lr(r):.6g}", f"{wall:.1f}")) + "\n")
            print(f"rajs-train: imitate round {r}: guide share {share:.3f}, {len(xa):,} samples, loss "
                  f"{loss:.5f}, {plant_steps:,} plant steps, {wall:.0f} s", flush=True)
            if stop["signal"] is not None:
                break
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if stop["signal"] is not None:
        print(f"rajs-train: stopped by signal {stop['signal']}: imitate stage {name} kept {len(xs)} rounds in "
              f"{folder}", flush=True)
        return 128 + stop["signal"]
    tr.global_step, tr.iteration = plant_steps, icfg.rounds
    ckpt.save(tr, folder / CHECKPOINT)
    pf.save(tr.policy(name=f"{name} seed {seed}"), folder / POLICY)      # last: marks the stage done
    print(f"rajs-train: imitate stage {name} done: {icfg.rounds} rounds, {plant_steps:,} plant steps, "
          f"{wall:.0f} s; policy {folder / POLICY}", flush=True)
    return 0
