"""The jump-start curriculum: who flies the start of each training episode, and when the policy takes over.

RAJS (the paper's Algorithm 1) lets a guide fly the first H ~ U(0, H̄·β) seconds of each episode and the
exploration policy the rest, and anneals β from 1 to 0 as the policy's success rate P passes P_thresh:

    β ← max(β − α·I(P ≥ P_thresh), 0)        once per iteration ("success"), or
    β = clip(1 − steps/S_ramp, 0, 1)          on plant steps ("ramp"; "none" keeps β: JSRL).

A reverse-curriculum reading hands over on the guide's planned time to go instead: once it falls to
τ ~ U(0, τ̄(β)), τ̄(β) = τ_min + (H̄ − τ_min)·(1 − β). The guide fleet flies the guide ahead of the
training environments and leaves K handover snapshots per flight (the same handover distribution, K-fold
fewer guide steps). The trainer talks to this module through these functions and GuideFleet's
start / pop; nothing here reads the trainer's state.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.config import PlantConfig
from sim.core import RocketCore
from sim.terminal import ACTION_DIM

from . import policy as pf
from .config import BRAKING_GUIDES, TrainConfig
from .controller import PolicyController
from .features import FeatureState, policy_input


def anneal_beta(beta: float, cfg: TrainConfig, success_rate: float | None, global_step: int) -> float:
    """The next β. success: β − α·I(P ≥ P_thresh), floored at 0 (no estimate of P yet: unchanged)."""
    if cfg.curriculum.anneal == "none":
        return beta
    if cfg.curriculum.anneal == "ramp":
        return float(min(max(1.0 - global_step / cfg.curriculum.anneal_ramp_steps, 0.0), 1.0))
    if success_rate is not None and success_rate >= cfg.curriculum.success_threshold:
        beta = beta - cfg.curriculum.anneal_step
    return float(max(beta, 0.0))


NOT_YET = np.iinfo(np.int64).max      # handover step of an episode whose time-to-go handover is still ahead


def sample_guide_steps(rng: np.random.Generator, n: int, beta: float, cfg: TrainConfig,
                       control_period_s: float) -> np.ndarray:
    """H ~ U(0, H̄·β) seconds per episode, as whole control steps (the guide flies steps 0..H−1)."""
    if cfg.curriculum.guide == "none":
        return np.zeros(n, dtype=np.int64)
    h_s = rng.uniform(0.0, cfg.curriculum.guide_horizon_max_s * beta, n)
    return np.floor(h_s / control_period_s).astype(np.int64)


def handover_window_s(beta: float, cfg: TrainConfig) -> float:
    """τ̄ of the time-to-go handover: handover_min_s at β = 1, H̄ at β → 0, unbounded at β = 0 (no guide)."""
    if beta <= 0.0:
        return math.inf
    return cfg.curriculum.handover_min_s + (cfg.curriculum.guide_horizon_max_s - cfg.curriculum.handover_min_s) * (1.0 - beta)


def sample_handover_tau(rng: np.random.Generator, n: int, beta: float, cfg: TrainConfig) -> np.ndarray:
    """τ ~ U(0, τ̄(β)) per episode: the policy takes over once the guide's planned time to go is <= τ
    (below β = full_flight_beta, τ = ∞ — the policy flies it all — with probability 1 − β/full_flight_beta;
    and with probability full_flight_share at every β)."""
    w = handover_window_s(beta, cfg)
    if math.isinf(w) or cfg.curriculum.guide == "none":
        return np.full(n, np.inf)
    tau = rng.uniform(0.0, w, n)
    if beta < cfg.curriculum.full_flight_beta:     # a share 1 − β/β_f flies the whole episode (τ = ∞: no guide step)
        tau[rng.uniform(0.0, 1.0, n) >= beta / cfg.curriculum.full_flight_beta] = np.inf
    if cfg.curriculum.full_flight_share > 0:       # and a fixed share at every β (drawn only when set: old runs unchanged)
        tau[rng.uniform(0.0, 1.0, n) < cfg.curriculum.full_flight_share] = np.inf
    return tau



def make_guide(cfg: TrainConfig, plant: PlantConfig, guide_file: Path | None, n: int):
    """The guide controller of n environments: a policy file's, the braking-aware guide, or None (the
    plant's built-in PID baseline flies, or no guide)."""
    if cfg.curriculum.guide == "policy":
        return PolicyController(pf.load(guide_file), n)
    if cfg.curriculum.guide in BRAKING_GUIDES:
        from sim.guide import BrakingGuide
        return BrakingGuide(plant, n, cfg.guide_gains)
    return None


def redraw_wind(core: RocketCore, idx: np.ndarray, cfg: TrainConfig, plant: PlantConfig,
                rng: np.random.Generator) -> None:
    """high_wind_share: re-draw the wind speed of that share of the episodes just reset in idx from
    U(high_wind_min_mps, the plant's maximum), heading kept (draws nothing when the share is 0)."""
    w = plant.wind
    if cfg.curriculum.high_wind_share <= 0 or not w.enabled or idx.size == 0:
        return
    pick = idx[rng.uniform(0.0, 1.0, idx.size) < cfg.curriculum.high_wind_share]
    lo = min(cfg.curriculum.high_wind_min_mps, w.speed_max_mps)
    core.set_wind_speed(pick, rng.uniform(lo, w.speed_max_mps, pick.size))


def redraw_start(core: RocketCore, idx: np.ndarray, cfg: TrainConfig, plant: PlantConfig,
                 rng: np.random.Generator) -> None:
    """far_start_share: re-draw the initial horizontal offset of that share of the episodes just reset in
    idx, uniformly over Table I's box outside far_start_min_m of the pad (by rejection: the box's own
    uniform draw, kept where far enough), the rest of their state kept; draws nothing when the share is 0."""
    c = cfg.curriculum
    if c.far_start_share <= 0 or idx.size == 0:
        return
    pick = idx[rng.uniform(0.0, 1.0, idx.size) < c.far_start_share]
    (xc, xh), (zc, zh) = plant.initial.x_m, plant.initial.z_m
    x, z = np.empty(pick.size), np.empty(pick.size)
    todo = np.arange(pick.size)
    while todo.size:
        tx = xc + xh * rng.uniform(-1.0, 1.0, todo.size)
        tz = zc + zh * rng.uniform(-1.0, 1.0, todo.size)
        ok = np.hypot(tx, tz) >= c.far_start_min_m
        x[todo[ok]], z[todo[ok]] = tx[ok], tz[ok]
        todo = todo[~ok]
    core.set_horizontal_offset(pick, x, z)


def curriculum_draws(core: RocketCore, idx: np.ndarray, cfg: TrainConfig, plant: PlantConfig,
                     rng: np.random.Generator) -> None:
    """The training curriculum's re-draws of the episodes just reset in idx: the wind (high_wind_share),
    then the initial offset (far_start_share). Each draws nothing when its share is 0."""
    redraw_wind(core, idx, cfg, plant, rng)
    redraw_start(core, idx, cfg, plant, rng)


def guide_targets(command: np.ndarray, applied: np.ndarray, incremental: bool, k: float) -> np.ndarray:
    """The network outputs that reproduce the guide's commands: clip((g − a)/k, −1, 1) for an incremental
    policy whose command state is a, clip(g, −1, 1) for an absolute one."""
    return np.clip((command - applied) / k, -1.0, 1.0) if incremental else np.clip(command, -1.0, 1.0)


class ImitationBuffer:
    """The guide fleet's own steps as (input, target) pairs for the imitation loss (curriculum.imitation_coef).

    x is what the policy would see flying the guide's state from the start of the flight: the observation,
    the applied command (incremental) and the input features, their state stepped along the guide's flight
    from its start (as in a whole flight of the policy's own); y is the network output that reproduces the
    guide's command g: clip((g − a)/k, −1, 1) for an incremental policy (a the applied command), g for an
    absolute one. A ring buffer of the newest `capacity` steps; every array is checkpointed. (A fork that
    switches the loss on starts the feature state at 0 in the fleet's flights already under way.)"""

    def __init__(self, cfg: TrainConfig, plant: PlantConfig, n: int, obs_dim: int) -> None:
        cap = cfg.curriculum.imitation_buffer_steps
        self.incremental = cfg.network.action_mode == "incremental"
        self.k = cfg.network.action_k
        self.x = np.zeros((cap, obs_dim), dtype=np.float32)
        self.y = np.zeros((cap, ACTION_DIM), dtype=np.float32)
        self.cursor = np.zeros(2, dtype=np.int64)          # [next row to write, rows filled]
        self.features = FeatureState(cfg.network.features, n, plant.timing.control_period_s, plant, cfg.guide_gains)

    def __len__(self) -> int:
        return int(self.cursor[1])

    def record(self, obs: np.ndarray, applied: np.ndarray, command: np.ndarray) -> None:
        """One control period of the fleet: its inputs and the outputs that give the guide's commands."""
        x = policy_input(obs, applied, self.features, self.incremental)
        y = guide_targets(command, applied, self.incremental, self.k)
        cap = self.x.shape[0]
        rows = (self.cursor[0] + np.arange(x.shape[0])) % cap
        self.x[rows], self.y[rows] = x, y
        self.cursor[0] = (self.cursor[0] + x.shape[0]) % cap
        self.cursor[1] = min(self.cursor[1] + x.shape[0], cap)


GUIDE_KEY = "guide_state."
"""Prefix of the guide's own state in a fleet snapshot (a residual policy's inner guide takes it over)."""


class GuideFleet:
    """Jump-start states without flying a guide prefix for every training episode.

    G environments fly the guide from fresh initial states. Each guide flight draws K handover points
    (H ~ U(0, H̄·β), or the time-to-go τ ~ U(0, τ̄(β))) and leaves a snapshot of its whole plant state at
    each; a training environment then starts its episode from one snapshot, and the exploration policy
    flies it from there. The guide and the plant are deterministic, so the state after H guide steps from
    initial state i is the same whether the guide flies it once or K times: each episode's handover state
    has exactly RAJS's distribution, K episodes share an initial state, and the guide's plant steps per
    training episode fall K-fold. Handover points a flight never reaches (it ended first) are the fully
    guided episodes of Algorithm 1: dropped, counted, never in P. For a residual policy the snapshot also
    holds the guide's own state (GUIDE_KEY...), so the guide inside the policy continues the guide's flight.
    """

    def __init__(self, cfg: TrainConfig, plant: PlantConfig, rng: np.random.Generator, beta: float,
                 guide_file: Path | None, plant_seed: int, imitation_dim: int = 0) -> None:
        """rng: the run's generator (handover draws and the high-wind mix come from its stream); beta: β for
        the first flights; guide_file: the guide policy (None: the plant's built-in baseline); imitation_dim:
        the policy's input size, for the imitation buffer (curriculum.imitation_coef > 0)."""
        self.cfg, self.plant, self.rng = cfg, plant, rng
        self.g = max(1, cfg.curriculum.fleet_envs)
        self.k = cfg.curriculum.snapshots_per_flight
        self.core = RocketCore(plant, self.g)
        self.seed = plant_seed
        self.next_episode = 0
        self.targets = np.zeros((self.g, self.k), dtype=np.int64)     # handover step per point (time)
        self.taus = np.zeros((self.g, self.k))                        # handover time to go per point
        self.pending = np.zeros((self.g, self.k), dtype=bool)         # points not yet emitted
        self.guide = make_guide(cfg, plant, guide_file, self.g)
        self.carry_guide_state = cfg.network.action_mode.startswith("residual")
        self.queue: dict[str, np.ndarray] = {}
        self.guide_only = 0
        self.steps_flown = 0
        self.imitation = (ImitationBuffer(cfg, plant, self.g, imitation_dim) if cfg.curriculum.imitation_coef > 0
                          else None)
        self.start(np.arange(self.g), beta)

    def start(self, idx: np.ndarray, beta: float) -> None:
        """Fresh guide flights in fleet environments idx, with handover points drawn at β."""
        cfg = self.cfg
        ids = np.arange(self.next_episode, self.next_episode + idx.size)
        self.next_episode += idx.size
        self.core.reset(self.seed, ids, env_indices=idx)
        curriculum_draws(self.core, idx, cfg, self.plant, self.rng)
        m = idx.size * self.k
        if cfg.curriculum.handover == "time_to_go":
            self.taus[idx] = sample_handover_tau(self.rng, m, beta, cfg).reshape(idx.size, self.k)
        else:
            self.targets[idx] = sample_guide_steps(self.rng, m, beta, cfg,
                                                   self.plant.timing.control_period_s).reshape(idx.size, self.k)
        self.pending[idx] = True
        if self.guide is not None:
            self.guide.reset(idx)
        if self.imitation is not None:
            self.imitation.features.reset(idx)

    def __len__(self) -> int:
        return 0 if not self.queue else next(iter(self.queue.values())).shape[0]

    def _push(self, snap: dict[str, np.ndarray]) -> None:
        self.queue = snap if not self.queue else {k: np.concatenate([self.queue[k], v]) for k, v in snap.items()}

    def pop(self, m: int, beta: float) -> dict[str, np.ndarray]:
        """m snapshots, oldest first; flies the guide fleet on (new flights drawn at β) until there are that many."""
        idle = 0
        while len(self) < m:
            before = len(self)
            self.fly(beta)
            idle = idle + 1 if len(self) == before else 0
            if idle > 5000:      # 500 s of flight time without one handover point reached
                raise RuntimeError("guide fleet: the guide's flights end before any handover point (a guide "
                                   "that crashes or is cut by the early termination before its time to go "
                                   "falls to τ); use a better guide or handover = 'time'")
        out = {k: v[:m] for k, v in self.queue.items()}
        self.queue = {k: v[m:] for k, v in self.queue.items()}
        return out

    def fly(self, beta: float) -> None:
        """One control period of the fleet: emit the snapshots that are due, then step the guide."""
        core, cfg = self.core, self.cfg
        obs = core.observation()
        if cfg.curriculum.handover == "time_to_go":
            due = self.pending & (core.baseline.time_to_go(obs[:, 1])[:, None] <= self.taus)
        else:
            due = self.pending & (self.targets == core.steps[:, None])
        rows, _ = np.nonzero(due)
        if rows.size:
            snap = core.snapshot(rows)
            if self.carry_guide_state:        # a residual policy's inner guide continues from the fleet guide's state
                snap.update({f"{GUIDE_KEY}{k}": v[rows] for k, v in self.guide.state().items()})
            self._push(snap)
            self.pending &= ~due
        g = self.g
        if self.guide is not None:
            cmd = self.guide.act(obs)
            if self.imitation is not None:
                self.imitation.record(obs, core.applied, cmd)
            _, _, term, trunc, _ = core.step(cmd)
        else:
            _, _, term, trunc, _ = core.step(np.zeros((g, ACTION_DIM)), use_baseline=np.ones(g, dtype=bool))
        self.steps_flown += g
        # A flight whose points are all emitted, or that ended, makes way for a fresh initial state.
        over = (term | trunc) | ~self.pending.any(axis=1)
        if over.any():
            idx = np.flatnonzero(over)
            self.guide_only += int(self.pending[idx].sum())
            self.start(idx, beta)
