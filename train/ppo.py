"""PPO with Random Annealing Jump Start over the batched plant, readable top to bottom (CleanRL style).

One iteration:
  1. Rollout. N environments of `sim.core.RocketCore` step together for T control periods. Each episode
     draws a guide horizon H ~ U(0, H̄·β) (seconds of flight, rounded to control steps); for its first H
     steps the guide flies (the plant's built-in PID baseline through the `use_baseline` mask, or a trained
     policy for cascading jump start), then the exploration policy. Only the exploration policy's steps
     enter the PPO batch (the guide's are off-policy for PPO and never do); episodes flown wholly by the
     guide are not counted in the success rate P that gates β.
  2. Advantages by GAE over each environment's column of steps,
        δ_t = r_t + γ·V(s_{t+1})·(1 − d_t) + γ·V(s_T)·[truncated_t] − V(s_t),   A_t = δ_t + γλ(1 − d_t)·A_{t+1},
     where d_t marks any episode end; a time-limit truncation bootstraps from the value of its last state.
  3. PPO update: clipped surrogate  L = −E[min(ρA, clip(ρ, 1 − ε, 1 + ε)A)]  (ρ = π/π_old), value MSE,
     entropy bonus, optional smoothness ε_s·‖Δa‖² on the mean increment and λ·|μ(x̂_t) − μ(x_{t−1})| on
     consecutive ones (F2/k; x̂_t the next input with the mean policy's own command), and KL control: either an early
     stop once approx KL > 1.5·target (CleanRL/SB3), or RLlib's adaptive penalty β_KL·KL(π_old‖π) with
     β_KL ×1.5 when KL > 2·target and ×0.5 when KL < target/2 (the reading of the paper's table); optional
     imitation of the guide c·β·‖μ(x) − y*‖² on a minibatch of the guide fleet's own steps (y* the output
     that gives the guide's command; curriculum.imitation_coef).
  4. β annealing: "success" (the paper's Algorithm 1)  β ← max(β − α·I(P ≥ P_thresh), 0)  once per
     iteration, or "ramp"  β = clip(1 − steps/S_ramp, 0, 1)  on plant steps. With gate_frontier_share s > 0,
     P counts only the episodes the policy took over at a planned time to go ≥ s·τ̄(β) (and whole flights).

Reward (the paper's): zero at every step, max(b − log(1 + p·max e), 0) on landings, zero on other endings;
the kinematic early termination ends hopeless episodes. PPO-Track adds a quadratic penalty for leaving
the baseline's reference trajectory.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Iterator
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from sim.baseline import BaselineController
from sim.guide import BrakingGuide
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.terminal import ACTION_DIM, OBS_DIM, Reason

from . import policy as pf
from .config import TrainConfig
from .controller import residual_guide
from .features import FeatureState, policy_input
from .curriculum import (GUIDE_KEY, NOT_YET, GuideFleet, anneal_beta, curriculum_draws, handover_window_s, make_guide,
                         sample_guide_steps, sample_handover_tau)

# Training episodes draw their initial states from this plant seed offset + the run seed, so that the
# evaluation seeds users pick (0, 1, 2, ...) are never seen in training.
TRAIN_SEED_OFFSET = 1_000_000


def guide_path(cfg: TrainConfig, base_dir: str | Path | None) -> Path | None:
    """The guide policy file of a guide = "policy" run: cfg.curriculum.guide_policy, relative to base_dir if relative."""
    if cfg.curriculum.guide != "policy":
        return None
    p = Path(cfg.curriculum.guide_policy)
    return p if p.is_absolute() or base_dir is None else Path(base_dir) / p


# ------------------------------------------------------------------------------------ networks
def mlp(sizes: tuple[int, ...], out_gain: float) -> nn.Sequential:
    """tanh MLP with orthogonal init (√2 on hidden layers, out_gain on the last), as in CleanRL."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        lin = nn.Linear(a, b)
        last = i == len(sizes) - 2
        nn.init.orthogonal_(lin.weight, out_gain if last else math.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class Agent(nn.Module):
    """Gaussian policy (tanh MLP mean, state-independent log-std) and a separate value network."""

    def __init__(self, obs_dim: int, critic_extra: int, hidden: tuple[int, ...], init_std: float) -> None:
        super().__init__()
        self.actor_mean = mlp((obs_dim, *hidden, ACTION_DIM), out_gain=0.01)
        self.actor_logstd = nn.Parameter(torch.full((ACTION_DIM,), math.log(init_std)))
        self.critic = mlp((obs_dim + critic_extra, *hidden, 1), out_gain=1.0)

    def value(self, x_critic: torch.Tensor) -> torch.Tensor:
        return self.critic(x_critic).squeeze(-1)

    def dist(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean = self.actor_mean(x)
        return mean, self.actor_logstd.expand_as(mean)


def gaussian_logp(a: torch.Tensor, mean: torch.Tensor, logstd: torch.Tensor) -> torch.Tensor:
    return (-0.5 * ((a - mean) / logstd.exp()) ** 2 - logstd - 0.5 * math.log(2 * math.pi)).sum(-1)


def gaussian_kl(mean0: torch.Tensor, logstd0: torch.Tensor, mean1: torch.Tensor, logstd1: torch.Tensor) -> torch.Tensor:
    """KL(N0 ‖ N1) per sample, summed over the action dimensions."""
    var0, var1 = (2 * logstd0).exp(), (2 * logstd1).exp()
    return (logstd1 - logstd0 + (var0 + (mean0 - mean1) ** 2) / (2 * var1) - 0.5).sum(-1)


# ----------------------------------------------------------------------- observation normalizer
TRACKING_VAR_FLOOR = 1e-6
"""Least variance of a "tracking" normalizer channel, so that a channel first seen (nearly) constant cannot
scale its first-layer column by orders of magnitude when it starts to vary."""


def moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """(mean, variance, count) over the rows of x: all a RunningMeanStd needs of a batch."""
    if x.shape[0] == 0:
        return np.zeros(x.shape[1]), np.zeros(x.shape[1]), 0
    return x.mean(axis=0), x.var(axis=0), int(x.shape[0])


@dataclass
class RunningMeanStd:
    """Running mean and variance (parallel algorithm of Chan et al.), float64, as gymnasium's."""

    mean: np.ndarray
    var: np.ndarray
    count: float = 1e-4

    @classmethod
    def zeros(cls, dim: int) -> "RunningMeanStd":
        return cls(np.zeros(dim), np.ones(dim))

    def update(self, x: np.ndarray) -> None:
        self.update_from_moments(*moments(x))

    def update_from_moments(self, b_mean: np.ndarray, b_var: np.ndarray, b_n: int, window: int | None = None) -> None:
        """Merge a batch given by its mean, variance and size (what update(x) merges). window: weigh the old
        moments as at most window − b_n samples, so that they cover about the last `window` samples."""
        if b_n == 0:
            return
        if window is not None:
            self.count = min(self.count, max(window - b_n, 0))
        delta, tot = b_mean - self.mean, self.count + b_n
        m2 = self.var * self.count + b_var * b_n + delta**2 * self.count * b_n / tot
        self.mean, self.var, self.count = self.mean + delta * b_n / tot, m2 / tot, tot

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var + 1e-8)


def refit_first_layer(lin: nn.Linear, cols: int, old: RunningMeanStd, new_mean: np.ndarray, new_std: np.ndarray,
                      adam_state: dict | None = None) -> None:
    """Rewrite lin (whose first `cols` inputs are normalized observations) so that it computes on
    x̂₂ = (x − m₂)/s₂ what it computed on x̂₁ = (x − m₁)/s₁: x̂₁ = r·x̂₂ + (m₂ − m₁)/s₁ with r = s₂/s₁, so
    W' = W·diag(r) and b' = b + W·(m₂ − m₁)/s₁ (exact wherever neither normalizer clips). Adam's moments of
    those columns are carried into the new parametrization (∂L/∂W' = ∂L/∂W · diag(1/r))."""
    r = torch.as_tensor(new_std / old.std, dtype=torch.float32)
    shift = torch.as_tensor((new_mean - old.mean) / old.std, dtype=torch.float32)
    with torch.no_grad():
        w = lin.weight[:, :cols].clone()
        lin.bias += w @ shift
        lin.weight[:, :cols] = w * r
        st = (adam_state or {}).get(lin.weight)
        if st and "exp_avg" in st:
            st["exp_avg"][:, :cols] /= r
            st["exp_avg_sq"][:, :cols] /= r * r


# ----------------------------------------------------------------------------------- GAE
def gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, boot: np.ndarray,
        next_value: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalized advantage estimation over (T, N) columns.

    dones[t]: the episode ended at step t (terminated or truncated); boot[t]: V of the last state of an
    episode truncated at step t (0 otherwise); next_value: V(s_T) after the rollout. Returns (A, A + V).
    """
    T = rewards.shape[0]
    adv = np.zeros_like(rewards)
    last = np.zeros_like(next_value)
    for t in reversed(range(T)):
        nxt = next_value if t == T - 1 else values[t + 1]
        live = 1.0 - dones[t]
        delta = rewards[t] + gamma * (nxt * live + boot[t]) - values[t]
        last = delta + gamma * lam * live * last
        adv[t] = last
    return adv, adv + values


# ----------------------------------------------------------------------------- PPO losses
def clipped_surrogate(ratio: torch.Tensor, adv: torch.Tensor, clip_coef: float) -> torch.Tensor:
    """PPO's policy loss −E[min(ρ·A, clip(ρ, 1 − ε, 1 + ε)·A)]."""
    return torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)).mean()


def value_loss(pred: torch.Tensor, ret: torch.Tensor) -> torch.Tensor:
    """½·E[(V(s) − R)²], R the GAE return."""
    return 0.5 * ((pred - ret) ** 2).mean()


def gaussian_entropy(logstd: torch.Tensor) -> torch.Tensor:
    """Entropy of the diagonal Gaussian policy, Σ_i (log σ_i + ½ + ½·log 2π), averaged over the minibatch."""
    return (logstd + 0.5 + 0.5 * math.log(2 * math.pi)).sum(-1).mean()


def smoothness_loss(mean: torch.Tensor) -> torch.Tensor:
    """‖Δa‖² of the clamped mean increment (the paper's ε·‖Δa‖² term of PPO-RAJS-S, before ε)."""
    return (mean.clamp(-1, 1) ** 2).sum(-1).mean()


def imitation_loss(mean: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Behaviour cloning of the guide: mean‖μ(x) − y*‖² over the sampled guide-fleet steps."""
    return (mean - target).pow(2).sum(-1).mean()


def normalize_advantages(a: torch.Tensor) -> torch.Tensor:
    """Per-minibatch advantage normalization (CleanRL's norm_adv)."""
    return (a - a.mean()) / (a.std() + 1e-8)


def consecutive_pairs(valid: np.ndarray, dones: np.ndarray) -> np.ndarray:
    """(T, N) mask of steps t whose step t − 1 the exploration policy flew in the same episode: both steps
    valid (not the guide's) and no episode end at t − 1. Step 0 of a rollout has no pair."""
    v = valid.astype(bool)
    pair = np.zeros_like(v)
    pair[1:] = v[1:] & v[:-1] & ~dones[:-1].astype(bool)
    return pair


def temporal_smoothness(mean: torch.Tensor, mean_prev: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """mean_i |μ_i(s_t) − μ_i(s_{t−1})| of the clamped mean increments: F2/k of the mean policy wherever
    the command a' = clip(a + k·μ, −1, 1) does not saturate (F2 = mean_i |a_t − 2a_{t−1} + a_{t−2}|).
    With a per-pair weight (0/1: the pairs the loss acts on) the mean stays over all pairs, so a pair's
    weight in the loss does not depend on how many others the weight removes."""
    diff = (mean.clamp(-1, 1) - mean_prev.clamp(-1, 1)).abs()
    return diff.mean() if weight is None else (diff.mean(-1) * weight).mean()


def adapt_kl_coef(kl_coef: float, kl: float, target_kl: float) -> float:
    """RLlib's adaptive KL penalty: ×1.5 when KL > 2·target, ×0.5 when KL < target/2."""
    if kl > 2.0 * target_kl:
        return kl_coef * 1.5
    if kl < 0.5 * target_kl:
        return kl_coef * 0.5
    return kl_coef


def guide_flight_inputs(cfg: TrainConfig, plant: PlantConfig, guide_file: Path | None,
                        plant_seed: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The policy's inputs along cfg.network.normalizer_flights whole guide flights from Table I starts (plant
    seed `plant_seed`, episode ids above the training core's): per control period, the inputs of the flights
    still flying and their flight times (s), up to the end of the last flight."""
    n = cfg.network.normalizer_flights
    core = RocketCore(plant, n)
    core.reset(plant_seed, np.arange(2**41, 2**41 + n))
    guide = make_guide(cfg, plant, guide_file, n)
    features = FeatureState(cfg.network.features, n, plant.timing.control_period_s, plant, cfg.guide_gains)
    incremental = cfg.network.action_mode == "incremental"
    alive = np.ones(n, dtype=bool)
    while alive.any():
        obs = core.observation()
        yield policy_input(obs, core.applied, features, incremental)[alive], core.time_s[alive]
        if guide is None:
            _, _, term, trunc, _ = core.step(np.zeros((n, ACTION_DIM)), use_baseline=np.ones(n, dtype=bool))
        else:
            _, _, term, trunc, _ = core.step(guide.act(obs))
        alive &= ~(term | trunc)


def guide_flight_normalizer(cfg: TrainConfig, plant: PlantConfig, guide_file: Path | None,
                            plant_seed: int) -> RunningMeanStd:
    """The moments of the policy's inputs (observation, applied command, features) along the whole guide
    flights of guide_flight_inputs, every control period of each flight up to its end."""
    acc = RunningMeanStd(np.zeros(0), np.zeros(0), 0.0)
    for x, _ in guide_flight_inputs(cfg, plant, guide_file, plant_seed):
        b_mean, b_var, b_n = moments(x)
        if acc.count == 0:
            acc = RunningMeanStd(b_mean, b_var, float(b_n))
        else:
            acc.update_from_moments(b_mean, b_var, b_n)
    if cfg.network.action_mode == "incremental":
        # a command channel the guide hardly moves (roll) would map the policy's own commands on it towards
        # ±obs_clip: its std is at least half the command range's half-width (U(−1, 1) has 0.58)
        cmd = slice(OBS_DIM, OBS_DIM + ACTION_DIM)
        acc.var[cmd] = np.maximum(acc.var[cmd], 0.5**2)
    return acc


# ---------------------------------------------------------------------------------- trainer
@dataclass
class CorrectionState:
    """A residual_incremental policy's correction c per environment (N, 4), reset to 0 at an episode's start."""

    correction: np.ndarray


@dataclass
class EpisodeLog:
    """Finished episodes of the current iteration (policy-flown ones only, for P)."""

    success: list = field(default_factory=list)
    reward: list = field(default_factory=list)
    length_s: list = field(default_factory=list)
    f2: list = field(default_factory=list)
    guided_s: list = field(default_factory=list)
    reasons: list = field(default_factory=list)
    guide_only: int = 0
    segments: int = 0          # upper-flight segments ended (not episodes: not in the lists above)


class Trainer:
    """Holds the plant, the agent and every piece of state a checkpoint must restore."""

    def __init__(self, cfg: TrainConfig, plant: PlantConfig | None = None, device: str = "cpu",
                 base_dir: str | Path | None = None, fit_normalizer: bool = True) -> None:
        """base_dir: the folder a relative cfg.curriculum.guide_policy is read from (the run folder); default: the
        working directory. fit_normalizer=False skips fitting the guide-flight normalizer (a checkpoint
        being restored brings its own)."""
        self.cfg = cfg
        self.guide_file = guide_path(cfg, base_dir)
        self.provenance: dict = {}        # recipe, stage, seed and the guide's and init's sha256 (recorded)
        self.device = torch.device(device)
        plant = plant if plant is not None else cfg.training_plant()
        if cfg.reward.early_termination != plant.termination.early_termination:
            plant = plant.replace(termination={"early_termination": cfg.reward.early_termination})
        self.plant = plant
        torch.set_num_threads(cfg.runtime.torch_threads)
        torch.manual_seed(cfg.seed)
        self.incremental = cfg.network.action_mode == "incremental"
        self.residual = cfg.network.action_mode.startswith("residual")
        self.res_incremental = cfg.network.action_mode == "residual_incremental"
        self.global_step = 0
        self.obs_dim = self.policy_spec().obs_dim
        self.critic_extra = 2 if cfg.network.privileged_critic else 0
        self.agent = Agent(self.obs_dim, self.critic_extra, cfg.network.hidden, cfg.network.init_std).to(self.device)
        self.optimizer = torch.optim.Adam(self.agent.parameters(), lr=cfg.ppo.learning_rate, eps=1e-5)
        self.obs_rms = RunningMeanStd.zeros(self.obs_dim)
        self.gen = torch.Generator().manual_seed(cfg.seed)        # action noise and minibatch order
        self.rng = np.random.default_rng(cfg.seed)                 # guide horizons
        self.beta = 1.0 if cfg.curriculum.guide != "none" else 0.0
        self.kl_coef = cfg.ppo.kl_coef_init
        self.iteration = 0
        self.window: list[float] = []                              # moving success of policy-flown episodes
        self.window_ttg: list[float] = []                          # their planned time to go at the takeover (s)
        # Moments of the last rollout's policy inputs, merged into obs_rms at the next iteration's start.
        self.pending = moments(np.zeros((0, self.obs_dim)))
        self.guide = None
        self.use_fleet = cfg.curriculum.guide != "none" and cfg.curriculum.guide_fleet
        if not self.use_fleet:                 # a guide controller flying its prefix in the training core
            self.guide = make_guide(cfg, plant, self.guide_file, cfg.ppo.num_envs)
        n = cfg.ppo.num_envs
        self.plant_seed = TRAIN_SEED_OFFSET + cfg.seed
        self.core = RocketCore(self.plant, n)
        self.core.reset(self.plant_seed, np.arange(n))
        curriculum_draws(self.core, np.arange(n), cfg, self.plant, self.rng)
        # Episode ids of the training core's own fresh episodes live above the guide fleet's.
        self.next_episode = 2**40 + n
        # The policy's input features (train/features.py), reset when the policy takes over an episode.
        self.features = FeatureState(cfg.network.features, n, self.plant.timing.control_period_s, self.plant,
                                     cfg.guide_gains)
        self.features_started = np.zeros(n, dtype=bool)
        self.takeover_ttg = np.zeros(n)                  # planned time to go at the policy's first step (s)
        # residual: the guide inside the policy, one per environment, with its own state (train/controller.py)
        self.res_guide = residual_guide(self.policy_spec(), n, self.plant) if self.residual else None
        self.res_corr = CorrectionState(np.zeros((n, ACTION_DIM))) if self.res_incremental else None
        self.guide_steps = np.zeros(n, dtype=np.int64)     # the step at which the policy takes over
        self.handover_tau = np.full(n, np.inf)
        self.segment = np.zeros(n, dtype=bool)           # an upper-flight segment (curriculum.upper_flight_share)
        self.fleet = (GuideFleet(cfg, self.plant, self.rng, self.beta, self.guide_file, self.plant_seed,
                                 imitation_dim=self.obs_dim) if self.use_fleet else None)
        self._start_episodes(np.arange(n))
        self.track_ref = BaselineController(self.plant, 1) if cfg.reward.kind == "track" else None
        self.shaping_ref = BrakingGuide(self.plant, n, cfg.guide_gains) if cfg.reward.guide_shaping_coef > 0 else None
        if cfg.network.normalizer == "guide_flights" and fit_normalizer:
            self.obs_rms = guide_flight_normalizer(cfg, self.plant, self.guide_file, self.plant_seed)

    # -------------------------------------------------------------------------- inputs
    def _policy_input(self, obs: np.ndarray, commit: bool = True, guide_cmd: np.ndarray | None = None) -> np.ndarray:
        """The training core's policy inputs (policy_input) for its observations obs. Residual: the command
        columns hold the inner guide's command (guide_cmd; without it, the guide's look-ahead command)."""
        if self.residual:
            g = guide_cmd if guide_cmd is not None else self.res_guide.peek(obs)
            if self.res_corr is not None:
                g = np.concatenate([g, self.res_corr.correction], axis=1)
            return policy_input(obs, g, self.features, True, commit)
        return policy_input(obs, self.core.applied, self.features, self.incremental, commit)

    def _normalize(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.obs_rms.mean) / self.obs_rms.std, -self.cfg.network.obs_clip, self.cfg.network.obs_clip)

    def _critic_input(self, xn: np.ndarray) -> np.ndarray:
        if not self.cfg.network.privileged_critic:
            return xn
        return np.concatenate([xn, self.core.wind_mps / 15.0], axis=1)

    def _tracking_penalty(self, obs: np.ndarray) -> np.ndarray:
        """PPO-Track: −c·dt·(Δvy² + Δvx² + Δvz²)/(10 m/s)² against the baseline's reference trajectory."""
        ref = self.track_ref
        y = obs[:, 1]
        vy_ref, _ = ref.vy_reference(y)
        tau = np.maximum(ref.gains.tau_fraction * ref.time_to_go(y), ref.gains.tau_min_s)
        err = ((obs[:, 4] - vy_ref) ** 2 + (obs[:, 3] + obs[:, 0] / tau) ** 2 + (obs[:, 5] + obs[:, 2] / tau) ** 2)
        return -self.cfg.reward.track_coef * self.plant.timing.control_period_s * np.minimum(err / 100.0, 10.0)

    def guide_potential(self, obs: np.ndarray | None = None) -> np.ndarray:
        """Φ(s) of the guide shaping (RewardConfig.guide_shaping_coef), (N,), of the core's current states
        (obs: their noise-free observation, taken from the core when not given):
        −c·min(‖v_cm − v_ref‖, 50 m/s)/(10 m/s) with the braking guide's lateral and vertical reference."""
        ref, core = self.shaping_ref, self.core
        if obs is None:
            obs = core.true_observation()
        mass = core.Y[13].copy()
        ref.mass_kg = mass                          # the reference's braking authority at the plant's mass
        lat = ref.lateral_state(obs, mass)
        vx_ref, vz_ref = ref.lateral_velocity_reference(lat, np.maximum(obs[:, 12], 1.0), ref.stage2)
        vy_ref, _ = ref.vy_reference(obs[:, 1])
        err_vy = obs[:, 4] - vy_ref if self.cfg.reward.guide_shaping_vertical else 0.0
        err = np.sqrt((lat[:, 3] - vx_ref) ** 2 + err_vy ** 2 + (lat[:, 5] - vz_ref) ** 2)
        return -self.cfg.reward.guide_shaping_coef * np.minimum(err, 50.0) / 10.0

    def gate_success(self) -> float | None:
        """P of the success gate: the moving success of the window's policy-flown episodes, or with
        gate_frontier_share = s only of those whose policy took over at a planned time to go ≥ s·τ̄(β) (whole
        flights always count). None (β holds) until at least min(success_window, 100) episodes count."""
        cur = self.cfg.curriculum
        w = np.asarray(self.window, dtype=np.float64)
        if cur.gate_frontier_share > 0:
            ttg = np.asarray(self.window_ttg, dtype=np.float64)
            w = w[ttg >= cur.gate_frontier_share * min(handover_window_s(self.beta, self.cfg), cur.guide_horizon_max_s)]
        return float(w.mean()) if w.size >= min(cur.success_window, 100) else None

    # ------------------------------------------------------------------------- rollout
    def rollout(self) -> tuple[dict[str, np.ndarray], EpisodeLog]:
        cfg, core, agent = self.cfg, self.core, self.agent
        T, n = cfg.ppo.rollout_steps, cfg.ppo.num_envs
        buf = {k: np.zeros((T, n)) for k in ("reward", "done", "boot", "value", "logp", "valid", "altitude_m",
                                              "offset_m")}
        buf["x"] = np.zeros((T, n, self.obs_dim), dtype=np.float32)
        buf["xc"] = np.zeros((T, n, self.obs_dim + self.critic_extra), dtype=np.float32)
        buf["action"] = np.zeros((T, n, ACTION_DIM), dtype=np.float32)
        log = EpisodeLog()
        raw_inputs = []
        std = agent.actor_logstd.detach().exp().cpu()
        dt = self.plant.timing.control_period_s
        shaping = cfg.reward.guide_shaping_kind if self.shaping_ref is not None else None
        for t in range(T):
            obs = core.observation()
            if cfg.curriculum.handover == "time_to_go" and cfg.curriculum.guide != "none":
                due = (self.guide_steps == NOT_YET) & (core.baseline.time_to_go(obs[:, 1]) <= self.handover_tau)
                self.guide_steps[due] = core.steps[due]
            flying = core.steps >= self.guide_steps                  # the exploration policy's turn
            taking_over = flying & ~self.features_started            # the handover (or the start) step
            if taking_over.any():
                self.features.reset(np.flatnonzero(taking_over))
                self.features_started |= taking_over
                if cfg.curriculum.handover == "time_to_go":      # a whole flight (from its first step): ∞
                    self.takeover_ttg[taking_over] = np.where(core.steps[taking_over] == 0, np.inf,
                                                              core.baseline.time_to_go(obs[taking_over, 1]))
            g_res = self.res_guide.act(obs) if self.residual else None
            x_raw = self._policy_input(obs, guide_cmd=g_res)
            xn = self._normalize(x_raw)
            xc = self._critic_input(xn)
            with torch.inference_mode():
                xt = torch.as_tensor(xn, dtype=torch.float32, device=self.device)
                mean = agent.actor_mean(xt).cpu()
                value = agent.value(torch.as_tensor(xc, dtype=torch.float32, device=self.device)).cpu()
                noise = torch.randn(mean.shape, generator=self.gen)
                action = mean + std * noise
                logp = gaussian_logp(action, mean, agent.actor_logstd.detach().cpu())
            a = action.double().numpy()
            if self.incremental:
                cmd = np.clip(core.applied + cfg.network.action_k * np.clip(a, -1.0, 1.0), -1.0, 1.0)
            elif self.res_incremental:                # the guide's command plus the incremented correction
                corr = np.clip(self.res_corr.correction + cfg.network.action_k * np.clip(a, -1.0, 1.0), -1.0, 1.0)
                self.res_corr.correction = corr
                cmd = np.clip(g_res + corr, -1.0, 1.0)
            elif self.residual:                       # the guide's command plus the network's correction
                cmd = np.clip(g_res + cfg.network.action_k * np.clip(a, -1.0, 1.0), -1.0, 1.0)
            else:
                cmd = np.clip(a, -1.0, 1.0)
            use_baseline = np.zeros(n, dtype=bool)
            if cfg.curriculum.guide == "baseline":
                use_baseline = ~flying
            elif self.guide is not None:              # a policy guide flying its prefix in this core
                g = self.guide.act(obs)
                cmd = np.where(flying[:, None], cmd, g)
            phi = self.guide_potential() if shaping == "potential" else None
            y_before = core.true_observation()[:, 1] if shaping == "descent" else None
            _, reward, terminated, truncated, info = core.step(cmd, use_baseline=use_baseline)
            if shaping == "potential":                # γ·Φ(s') − Φ(s), Φ = 0 once the episode has ended
                phi_next = np.where(terminated, 0.0, self.guide_potential())
                reward = reward + np.where(flying, cfg.ppo.gamma * phi_next - phi, 0.0)
            elif shaping == "penalty":                # a cost per second off the guide's plan: Φ(s')·dt
                reward = reward + np.where(flying, self.guide_potential() * dt, 0.0)
            elif shaping == "descent":                # a cost per metre of descent off the plan: Φ(s')·Δh/100 m
                after = core.true_observation()
                drop = np.maximum(y_before - after[:, 1], 0.0)
                reward = reward + np.where(flying, self.guide_potential(after) * drop / 100.0, 0.0)
            if self.track_ref is not None:
                reward = reward + np.where(flying, self._tracking_penalty(obs), 0.0)
            if (cfg.reward.success_bonus or cfg.reward.constraint_reward or cfg.reward.propellant_bonus_per_t) \
                    and terminated.any():
                reward = reward + self._landing_shaping(np.flatnonzero(terminated))
            if self.segment.any():                    # an upper-flight segment ends where the handover window begins
                ttg = core.baseline.time_to_go(core.observation()[:, 1])
                truncated = truncated | (self.segment & flying & ~terminated & ~truncated
                                         & (ttg <= handover_window_s(self.beta, cfg)))
            ended = terminated | truncated
            boot = np.zeros(n)
            if truncated.any():
                ti = np.flatnonzero(truncated)
                xb = self._normalize(self._policy_input(core.observation(), commit=False)[ti])
                xcb = self._critic_input(np.zeros((n, self.obs_dim)))[ti]
                xcb[:, :self.obs_dim] = xb
                with torch.inference_mode():
                    boot[ti] = agent.value(torch.as_tensor(xcb, dtype=torch.float32, device=self.device)).cpu().numpy()
            buf["x"][t], buf["xc"][t], buf["action"][t] = xn, xc, action.numpy()
            buf["value"][t], buf["logp"][t] = value.numpy(), logp.numpy()
            buf["reward"][t], buf["done"][t], buf["boot"][t] = reward, ended, boot
            buf["valid"][t], buf["altitude_m"][t] = flying, obs[:, 1]
            buf["offset_m"][t] = np.hypot(obs[:, 0], obs[:, 2])         # horizontal distance from the pad
            # The running normalizer's moments leave the upper-flight segments out: their scale would shift
            # what the policy has learnt near the pad under it (the tracking normalizer compensates it).
            moments_of = flying & ~self.segment if cfg.network.normalizer == "running" else flying
            raw_inputs.append(x_raw[moments_of])
            if ended.any():
                self._finish(np.flatnonzero(ended), log, reward)
        obs = core.observation()
        xn = self._normalize(self._policy_input(obs, commit=False))
        with torch.inference_mode():
            next_value = agent.value(torch.as_tensor(self._critic_input(xn), dtype=torch.float32,
                                                     device=self.device)).cpu().numpy()
        buf["next_value"] = next_value
        self.pending = moments(np.concatenate(raw_inputs) if raw_inputs else np.zeros((0, self.obs_dim)))
        self.global_step += T * n
        if self.fleet is not None:                        # the guide's plant steps count too
            self.global_step += self.fleet.steps_flown
            self.fleet.steps_flown = 0
            log.guide_only += self.fleet.guide_only
            self.fleet.guide_only = 0
        return buf, log

    def _landing_shaping(self, idx: np.ndarray) -> np.ndarray:
        """The optional terms added on landings (zero by default, see RewardConfig.success_bonus,
        propellant_bonus_per_t and constraint_reward): (bonus + c·propellant left in t)·I(max_i e_i <= m)
        + w·max(b − Σ_i log(1 + p·e_i), 0) on landings, as an (N,) array; m is success_margin (1: I(success))."""
        cfg, rew = self.cfg, self.plant.reward
        res = self.core.episode_results(idx)
        paid = res["success"] if cfg.reward.success_margin == 1.0 else \
            res["landed"] & (res["normalized_error"].max(axis=1) <= cfg.reward.success_margin)
        near = np.maximum(rew.b - np.log1p(rew.p * res["normalized_error"]).sum(axis=1), 0.0)
        per_success = np.full(idx.size, cfg.reward.success_bonus)
        if cfg.reward.propellant_bonus_per_t:
            left_t = np.maximum(res["terminal_mass_kg"] - self.plant.vehicle.dry_mass_kg, 0.0) / 1000.0
            per_success = per_success + cfg.reward.propellant_bonus_per_t * left_t
        extra = np.zeros(self.core.num_envs)
        extra[idx] = np.where(res["landed"], per_success * paid + cfg.reward.constraint_reward * near, 0.0)
        return extra

    def _finish(self, idx: np.ndarray, log: EpisodeLog, reward: np.ndarray) -> None:
        """Record the episodes that ended in environments idx, then start new ones there."""
        core, cfg = self.core, self.cfg
        res = core.episode_results(idx)
        flown = (self.guide_steps[idx] != NOT_YET) & (core.steps[idx] > self.guide_steps[idx])   # policy flew a step
        log.guide_only += int((~flown).sum())
        log.segments += int(self.segment[idx].sum())
        flown &= ~self.segment[idx]                      # upper-flight segments: neither in P nor in the statistics
        for k in np.flatnonzero(flown):
            log.success.append(float(res["success"][k]))
            log.reward.append(float(reward[idx[k]]))
            log.length_s.append(float(res["time_s"][k]))
            log.f2.append(float(res["f2"][k]))
            log.guided_s.append(float(min(self.guide_steps[idx[k]], core.steps[idx[k]]) * self.plant.timing.control_period_s))
            log.reasons.append(int(res["reason"][k]))
        self.window.extend(float(s) for s in res["success"][flown])
        self.window = self.window[-cfg.curriculum.success_window:]
        self.window_ttg.extend(float(t) for t in self.takeover_ttg[idx][flown])
        self.window_ttg = self.window_ttg[-cfg.curriculum.success_window:]
        if self.fleet is None:
            self._fresh_flights(idx)
        self._start_episodes(idx)

    def _fresh_flights(self, idx: np.ndarray) -> None:
        """New initial states in environments idx, from the training core's own episode ids."""
        ids = np.arange(self.next_episode, self.next_episode + idx.size)
        self.next_episode += idx.size
        self.core.reset(self.plant_seed, ids, env_indices=idx)
        curriculum_draws(self.core, idx, self.cfg, self.plant, self.rng)

    def _start_episodes(self, idx: np.ndarray) -> None:
        """Draw the guide horizon (or the time-to-go handover τ) of the episodes starting in idx."""
        cfg = self.cfg
        self.features_started[idx] = False
        if self.fleet is not None:                       # start from the guide fleet's handover states
            snap = self.fleet.pop(idx.size, self.beta)
            inner = {k[len(GUIDE_KEY):]: snap.pop(k) for k in list(snap) if k.startswith(GUIDE_KEY)}
            self.core.restore(idx, snap)
            self.guide_steps[idx] = self.core.steps[idx]
        elif cfg.curriculum.handover == "time_to_go" and cfg.curriculum.guide != "none":
            self.handover_tau[idx] = sample_handover_tau(self.rng, idx.size, self.beta, cfg)
            self.guide_steps[idx] = NOT_YET
        else:
            self.guide_steps[idx] = sample_guide_steps(self.rng, idx.size, self.beta, cfg,
                                                       self.plant.timing.control_period_s)
        self.segment[idx] = False
        seg = idx[:0]
        if cfg.curriculum.upper_flight_share > 0:     # drawn only when set: runs without it unchanged
            seg = idx[self.rng.uniform(0.0, 1.0, idx.size) < cfg.curriculum.upper_flight_share]
            if seg.size:                              # a fresh flight, the policy from its first step
                self._fresh_flights(seg)
                self.guide_steps[seg] = 0
                self.segment[seg] = True
        if self.guide is not None:
            self.guide.reset(idx)
        if self.res_corr is not None:
            self.res_corr.correction[idx] = 0.0
        if self.res_guide is not None:
            self.res_guide.reset(idx)
            if self.fleet is not None:               # the inner guide continues the fleet guide's flight
                state = self.res_guide.state()
                for k, v in inner.items():
                    state[k][idx] = v
                self.res_guide.set_state(state)
            if seg.size:                             # a segment's flight is fresh: so is its inner guide
                self.res_guide.reset(seg)

    def f2_term(self, x_prev: torch.Tensor, x: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
        """The F2 loss of consecutive policy inputs (normalized, as in the batch): mean|μ(x̂_t) − μ(x_{t−1})|
        with x̂_t = `deterministic_successor` (the gradient flows through both μ's, as in the closed loop),
        optionally weighted per pair (`temporal_smoothness`)."""
        mu_prev = self.agent.actor_mean(x_prev)
        return temporal_smoothness(self.agent.actor_mean(self.deterministic_successor(x_prev, x, mu_prev)), mu_prev,
                                   weight)

    def deterministic_successor(self, x_prev: torch.Tensor, x: torch.Tensor, mu_prev: torch.Tensor) -> torch.Tensor:
        """x_t with its applied-command part replaced by the command the MEAN policy would have applied,
        clip(a_{t−2} + k·μ(x_{t−1}), −1, 1). The batch's x_t carries the exploration noise there (the noisy
        increment the plant applied), which the deterministic policy never sees: on the raw pair the F2
        term mostly teaches insensitivity to the applied command, not a smooth flight (the seventh run)."""
        cols = slice(OBS_DIM, OBS_DIM + ACTION_DIM)                         # the applied command's columns
        m = torch.as_tensor(self.obs_rms.mean[cols], dtype=x.dtype, device=x.device)
        sd = torch.as_tensor(self.obs_rms.std[cols], dtype=x.dtype, device=x.device)
        a_prev = x_prev[:, cols] * sd + m                                     # a_{t−2}, un-normalized
        a_det = torch.clamp(a_prev + self.cfg.network.action_k * mu_prev.clamp(-1, 1), -1.0, 1.0)
        a_det = ((a_det - m) / sd).clamp(-self.cfg.network.obs_clip, self.cfg.network.obs_clip)
        return torch.cat([x[:, :cols.start], a_det, x[:, cols.stop:]], 1)

    # -------------------------------------------------------------------------- update
    def policy_batch(self, buf: dict[str, np.ndarray], adv: np.ndarray, ret: np.ndarray) -> dict[str, torch.Tensor]:
        """The rollout's exploration-policy steps as tensors (the guide's steps never enter). With the F2
        loss: each step's previous input ("x_prev"), whether it has one in the same episode ("pair"), and the
        0/1 gate of f2_min_altitude_m / f2_max_offset_m ("gate"; None: every pair)."""
        cfg, dev = self.cfg, self.device
        valid = buf["valid"].astype(bool)
        b = {"x": torch.as_tensor(buf["x"][valid], device=dev), "xc": torch.as_tensor(buf["xc"][valid], device=dev),
             "action": torch.as_tensor(buf["action"][valid], device=dev),
             "logp": torch.as_tensor(buf["logp"][valid], dtype=torch.float32, device=dev),
             "adv": torch.as_tensor(adv[valid], dtype=torch.float32, device=dev),
             "ret": torch.as_tensor(ret[valid], dtype=torch.float32, device=dev)}
        if cfg.smoothness.f2_coef > 0:
            b["x_prev"] = torch.as_tensor(np.concatenate([buf["x"][:1], buf["x"][:-1]])[valid], device=dev)
            b["pair"] = torch.as_tensor(consecutive_pairs(buf["valid"], buf["done"])[valid], device=dev)
            b["gate"] = None
            if cfg.smoothness.f2_min_altitude_m > 0 or cfg.smoothness.f2_max_offset_m > 0:
                keep = np.ones(valid.shape, dtype=bool)
                if cfg.smoothness.f2_min_altitude_m > 0:
                    keep &= buf["altitude_m"] > cfg.smoothness.f2_min_altitude_m
                if cfg.smoothness.f2_max_offset_m > 0:
                    keep &= buf["offset_m"] <= cfg.smoothness.f2_max_offset_m
                b["gate"] = torch.as_tensor(keep[valid], dtype=torch.float32, device=dev)
        return b

    def minibatch_losses(self, b: dict[str, torch.Tensor], i: torch.Tensor, mean: torch.Tensor,
                         logstd: torch.Tensor, ratio: torch.Tensor, old_mean: torch.Tensor,
                         old_logstd: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every term of the minibatch's loss, each a named function; the total is "loss"."""
        cfg = self.cfg
        zero = torch.zeros(())
        out = {"policy": clipped_surrogate(ratio, normalize_advantages(b["adv"][i]), cfg.ppo.clip_coef),
               "value": value_loss(self.agent.value(b["xc"][i]), b["ret"][i]),
               "entropy": gaussian_entropy(logstd), "smoothness": zero, "temporal": zero, "kl": zero}
        actor = self.global_step > cfg.ppo.critic_warmup_steps      # critic_warmup_steps: only the critic learns
        loss = ((out["policy"] - cfg.ppo.ent_coef * out["entropy"]) if actor else 0.0) + cfg.ppo.vf_coef * out["value"]
        if cfg.smoothness.smooth_coef > 0 and actor:   # ε·‖Δa‖² on the mean increment (what the exported policy applies)
            out["smoothness"] = smoothness_loss(mean)
            loss = loss + cfg.smoothness.smooth_coef * out["smoothness"]
        if cfg.smoothness.f2_coef > 0 and actor:    # λ·mean|μ(x̂_t) − μ(x_{t−1})| over consecutive policy steps, gated
            has_prev = b["pair"][i]
            w = b["gate"][i][has_prev] if b["gate"] is not None else None
            acting = has_prev if w is None else w > 0               # the pairs the loss acts on
            if bool(acting.any()):
                out["temporal"] = self.f2_term(b["x_prev"][i][has_prev], b["x"][i][has_prev], w)
                loss = loss + cfg.smoothness.f2_coef * out["temporal"]
        if cfg.ppo.kl_mode == "adaptive_penalty":
            out["kl"] = gaussian_kl(old_mean[i], old_logstd[i], mean, logstd).mean()
            loss = loss + self.kl_coef * out["kl"]
        out["imitation"] = zero
        if "imitation_x" in b and actor:            # c·β·‖μ(x) − y*‖² on a minibatch of the guide's own steps
            j = torch.randint(b["imitation_x"].shape[0], (i.shape[0],), generator=self.gen).to(self.device)
            out["imitation"] = imitation_loss(self.agent.actor_mean(b["imitation_x"][j]), b["imitation_y"][j])
            loss = loss + cfg.curriculum.imitation_coef * self.beta * out["imitation"]
        out["loss"] = loss
        return out

    def update_epochs(self) -> int:
        """This iteration's passes over the batch: fast_update_epochs while the gate's P ≥
        fast_update_min_success, else update_epochs."""
        ppo = self.cfg.ppo
        if ppo.fast_update_epochs > 0:
            p = self.gate_success()
            if p is not None and p >= ppo.fast_update_min_success:
                return ppo.fast_update_epochs
        return ppo.update_epochs

    def update(self, buf: dict[str, np.ndarray]) -> dict[str, float]:
        """GAE, then update_epochs() passes of clipped-surrogate PPO over minibatches, with KL control."""
        cfg, agent = self.cfg, self.agent
        adv, ret = gae(buf["reward"], buf["value"], buf["done"], buf["boot"], buf["next_value"],
                       cfg.ppo.gamma, cfg.ppo.gae_lambda)
        b = self.policy_batch(buf, adv, ret)
        imit = self.fleet.imitation if self.fleet is not None else None
        if imit is not None and len(imit) > 0 and self.beta > 0 and cfg.curriculum.imitation_coef > 0:
            b["imitation_x"] = torch.as_tensor(self._normalize(imit.x[:len(imit)]), dtype=torch.float32,
                                               device=self.device)
            b["imitation_y"] = torch.as_tensor(imit.y[:len(imit)], device=self.device)
        nb = b["x"].shape[0]
        stats = {"samples": nb}
        if nb < 2:
            return stats
        with torch.no_grad():
            old_mean, old_logstd = agent.dist(b["x"])
            old_logstd = old_logstd.clone()           # a copy, not a view of the parameter Adam updates
        if cfg.ppo.anneal_lr:
            end = cfg.ppo.anneal_lr_steps or self.total_steps
            frac = max(1.0 - self.global_step / max(end, 1), 0.0)
            self.optimizer.param_groups[0]["lr"] = frac * cfg.ppo.learning_rate
        n_mb = max(1, round(nb / cfg.ppo.minibatch_size))               # minibatches of about minibatch_size
        clipfracs, approx_kl, n_grad = [], 0.0, 0
        zero = torch.zeros(())
        losses = {"policy": zero, "value": zero, "entropy": zero, "smoothness": zero, "temporal": zero, "kl": zero,
                  "imitation": zero}
        stopped = False
        for epoch in range(self.update_epochs()):
            perm = torch.randperm(nb, generator=self.gen).to(self.device)
            for i in torch.chunk(perm, n_mb):
                mean, logstd = agent.dist(b["x"][i])
                logratio = gaussian_logp(b["action"][i], mean, logstd) - b["logp"][i]
                ratio = logratio.exp()
                with torch.no_grad():
                    approx_kl = float(((ratio - 1) - logratio).mean())
                    clipfracs.append(float(((ratio - 1.0).abs() > cfg.ppo.clip_coef).float().mean()))
                if cfg.ppo.kl_mode == "early_stop_minibatch" and approx_kl > 1.5 * cfg.ppo.target_kl:
                    stopped = True                      # SB3: this minibatch already drifted too far
                    break
                losses = self.minibatch_losses(b, i, mean, logstd, ratio, old_mean, old_logstd)
                loss = losses["loss"]
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"iteration {self.iteration + 1}: non-finite loss ({float(loss.detach())}) "
                                             f"in epoch {epoch + 1}")
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), cfg.ppo.max_grad_norm)
                self.optimizer.step()
                n_grad += 1
            if stopped or (cfg.ppo.kl_mode == "early_stop" and approx_kl > 1.5 * cfg.ppo.target_kl):
                stopped = True                          # CleanRL: the epoch ended past the KL bound
                break
        with torch.no_grad():
            mean, logstd = agent.dist(b["x"])
            kl_full = float(gaussian_kl(old_mean, old_logstd, mean, logstd).mean())
        if cfg.ppo.kl_mode == "adaptive_penalty":
            self.kl_coef = adapt_kl_coef(self.kl_coef, kl_full, cfg.ppo.target_kl)
        for p in agent.parameters():
            if not bool(torch.isfinite(p).all()):
                raise FloatingPointError(f"iteration {self.iteration + 1}: non-finite network parameters")
        valid = buf["valid"].astype(bool)
        var_y = np.var(ret[valid])
        v = {k: float(t.detach()) for k, t in losses.items() if k != "loss"}
        stats.update({
            "losses/policy_loss": v["policy"], "losses/value_loss": v["value"],
            "losses/entropy": v["entropy"], "losses/smoothness": v["smoothness"],
            "losses/temporal_smoothness": v["temporal"], "losses/imitation": v["imitation"],
            "losses/approx_kl": approx_kl, "losses/kl": kl_full,
            "losses/kl_coef": self.kl_coef, "losses/clipfrac": float(np.mean(clipfracs)) if clipfracs else 0.0,
            "losses/explained_variance": (float(1 - np.var(ret[valid] - buf["value"][valid]) / var_y)
                                          if var_y > 0 else float("nan")),
            "losses/grad_steps": n_grad, "losses/early_stop": int(stopped),
            "charts/action_std": float(agent.actor_logstd.detach().exp().mean()),
        })
        return stats

    def _track_normalizer(self) -> None:
        """normalizer = "tracking": merge the last rollout's moments over the sliding window and rewrite the
        first layers so that the actor and critic keep their function (refit_first_layer). The first merge,
        over the placeholder (0, 1) moments, only fits: there is no learned scale to keep yet."""
        old = RunningMeanStd(self.obs_rms.mean.copy(), self.obs_rms.var.copy(), self.obs_rms.count)
        self.obs_rms.update_from_moments(*self.pending, window=self.cfg.network.normalizer_window_steps)
        self.obs_rms.var = np.maximum(self.obs_rms.var, TRACKING_VAR_FLOOR)
        if old.count < 1 or self.pending[2] == 0:
            return
        for net in (self.agent.actor_mean, self.agent.critic):
            refit_first_layer(net[0], self.obs_dim, old, self.obs_rms.mean, self.obs_rms.std, self.optimizer.state)

    # ----------------------------------------------------------------------- iteration
    total_steps = 0          # the run's --steps (for anneal_lr); set by the caller

    def iterate(self) -> dict[str, float]:
        """One rollout + update + β step; returns the iteration's metrics (CleanRL names)."""
        t0 = time.perf_counter()
        step0 = self.global_step
        if self.cfg.network.normalizer == "running":
            self.obs_rms.update_from_moments(*self.pending)   # stats of the previous rollout, frozen for this one
        elif self.cfg.network.normalizer == "tracking":
            self._track_normalizer()
        buf, log = self.rollout()
        t1 = time.perf_counter()
        stats = self.update(buf)
        t2 = time.perf_counter()
        self.iteration += 1
        p = self.gate_success()
        self.beta = anneal_beta(self.beta, self.cfg, p, self.global_step) if self.cfg.curriculum.guide != "none" else 0.0
        m = {
            "iteration": self.iteration, "global_step": self.global_step,
            "charts/beta": self.beta,
            "charts/guide_horizon_s": (self.cfg.curriculum.guide_horizon_max_s * self.beta if self.cfg.curriculum.handover == "time"
                                       else handover_window_s(self.beta, self.cfg)),
            "charts/success_rate": p if p is not None else float("nan"),
            "charts/episodes": len(log.success), "charts/guide_only_episodes": log.guide_only,
            "charts/episode_success": float(np.mean(log.success)) if log.success else float("nan"),
            "charts/episodic_return": float(np.mean(log.reward)) if log.reward else float("nan"),
            "charts/episodic_length_s": float(np.mean(log.length_s)) if log.length_s else float("nan"),
            "charts/guided_s": float(np.mean(log.guided_s)) if log.guided_s else float("nan"),
            "charts/f2": float(np.mean(log.f2)) if log.f2 else float("nan"),
            "charts/landed": float(np.mean(np.array(log.reasons) == Reason.LANDED)) if log.reasons else float("nan"),
            "charts/early_termination": float(np.mean(np.array(log.reasons) == Reason.EARLY_TERMINATION))
            if log.reasons else float("nan"),
            "charts/learning_rate": self.optimizer.param_groups[0]["lr"],
            "time/rollout_s": t1 - t0, "time/update_s": t2 - t1,
            "charts/SPS": (self.global_step - step0) / max(t2 - t0, 1e-9),
        }
        m.update(stats)
        return m

    # ------------------------------------------------------------------------- export
    def policy_spec(self, name: str | None = None) -> pf.PolicySpec:
        """The policy file's description of the network this run trains (its input size, action mode, the
        residual guide's gains: every GuideGains field, so the file flies this guide whatever the defaults)."""
        cfg = self.cfg
        residual = cfg.network.action_mode.startswith("residual")
        am = pf.ActionMode(mode=cfg.network.action_mode, k=cfg.network.action_k, reset_action=(0.0, 0.0, 0.0, -1.0),
                           handover="guide_command", guide="braking" if residual else "",
                           guide_gains=tuple(asdict(cfg.guide_gains).items()) if residual else ())
        return pf.PolicySpec(hidden=tuple(cfg.network.hidden), activation="tanh", obs_clip=cfg.network.obs_clip,
                             action_clip=1.0, action_mode=am, plant_config=self.plant.replace(
                                 termination={"early_termination": False}).to_dict(),
                             name=name or cfg.preset, seed=None, features=cfg.network.features,
                             guide_state_gains=tuple(asdict(cfg.guide_gains).items())
                             if "guide_state" in cfg.network.features else (),
                             provenance={**self.provenance, "plant_steps": self.global_step})

    def policy(self, name: str | None = None) -> pf.Policy:
        """The deterministic policy (mean action) as a policy file object, normalizer included."""
        spec = self.policy_spec(name)
        lins = [m for m in self.agent.actor_mean if isinstance(m, nn.Linear)]
        return pf.Policy(spec=spec,
                         weights=tuple(l.weight.detach().cpu().float().clone() for l in lins),
                         biases=tuple(l.bias.detach().cpu().float().clone() for l in lins),
                         obs_mean=torch.tensor(self.obs_rms.mean, dtype=torch.float32),
                         obs_std=torch.tensor(self.obs_rms.std, dtype=torch.float32))
