"""Training hyperparameters: one frozen, validated dataclass, and the presets that name the paper's methods.

Every benchmark method of the paper is a preset of the same trainer, not a copy of it:

- `paper`      the paper's hyperparameter table as written (RLlib naming: 30 SGD epochs over a 20,000-step
               batch with RLlib's default minibatch of 128, an adaptive KL penalty with target 0.01,
               entropy 0.007; RAJS with H̄ = 18 s, P_thresh = 0.3, α = 1/1500). Kept for comparison;
               it costs more than a day of a 2-core machine per 10⁸ steps.
- `ppo`        no guide: the policy flies every episode from the top.
- `ppo-track`  no guide; a shaped quadratic reward for tracking the baseline's reference trajectory
               (its vy(y) profile and its lateral velocity reference −r/τ) on top of the terminal reward.
- `ppo-jsrl`   JSRL-Random: guide horizon H ~ U(0, H̄), no annealing (β stays 1).
- `ppo-rajs`   Random Annealing Jump Start: handover on the guide's time to go τ ~ U(0, τ̄(β)), β annealed
               to 0 on the success rate; incremental actions; a success bonus and the constraint sum
               added to the landing reward (deviations, each with its evidence in docs/experiments/).
- `ppo-rajs-s` cascading jump start: a trained PPO-RAJS policy (`--guide`) is the guide, the actions are
               increments a' = clip(a + k·Δa, −1, 1) and ε·‖Δa‖² is added to the policy loss.

All but `paper` share speed-oriented settings (batch of about 2 × 10⁴
plant steps per iteration, 4 epochs, minibatch 1,024, early stop on approximate KL).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from sim.config import ConfigError, PlantConfig
from sim.guide import GuideGains, guide_variants

PRESETS = ("paper", "ppo", "ppo-track", "ppo-jsrl", "ppo-rajs", "ppo-rajs-s")
BRAKING_GUIDES = tuple(guide_variants())     # the braking-aware guide's named variants (sim/guide.py)
GUIDES = ("none", "baseline", *BRAKING_GUIDES, "policy")
ANNEALS = ("none", "success", "ramp")
KL_MODES = ("early_stop", "early_stop_minibatch", "adaptive_penalty")
REWARDS = ("terminal", "track")
HANDOVERS = ("time", "time_to_go")
NORMALIZERS = ("running", "guide_flights", "tracking")


SECTIONS = ("run", "ppo", "network", "curriculum", "reward", "smoothness", "runtime")
"""The sections a recipe stage's overrides are grouped in (`[stage.ppo]`, `[stage.curriculum]`, ...);
"run" (preset, seed) is set by the stage's preset and the command's --seed, not by an override."""

CHANGES = ("fixed", "network", "state", "fork", "runtime")
"""When a field may change, from strictest to loosest:
- "fixed":   set once by the preset and the seed;
- "network": fixes the networks' shapes and inputs: a warm start (--init) needs the source run's value;
- "state":   shapes the run's state (environments, guide, buffers): kept by a fork;
- "fork":    the update, the anneal and the reward terms: a fork (a new run from another run's
             checkpoint) may change it;
- "runtime": how fast a run goes, or how often it checkpoints, not what it computes: a resumed run may
             change it."""


def _f(default: Any, section: str, change: str) -> Any:
    """A TrainConfig field with its section and its change class (see SECTIONS, CHANGES)."""
    assert section in SECTIONS and change in CHANGES
    return dataclasses.field(default=default, metadata={"section": section, "change": change})


class TrainConfigError(ValueError):
    """A training configuration value is invalid; the message names the field."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO: the batch each iteration collects, the update over it and its KL control."""

    num_envs: int = _f(1024, "ppo", "state")
    """Environments stepped at once by the batched plant."""
    rollout_steps: int = _f(20, "ppo", "fork")
    """Control steps per environment per iteration; an iteration collects num_envs × rollout_steps plant steps
    (guide steps included), of which only the exploration policy's enter the PPO batch."""
    learning_rate: float = _f(3e-4, "ppo", "fork")
    """Adam step size (the paper's 3e-4)."""
    anneal_lr: bool = _f(False, "ppo", "fork")
    """Linearly anneal the learning rate to 0 over --steps (CleanRL's option)."""
    anneal_lr_steps: int = _f(0, "ppo", "fork")
    """With anneal_lr: the global plant step at which the learning rate reaches 0 (0: the run's --steps), so
    that a schedule can span a recipe's stages: lr = learning_rate · max(1 − step/anneal_lr_steps, 0)."""
    gamma: float = _f(0.995, "ppo", "fork")
    """Discount factor γ."""
    gae_lambda: float = _f(0.97, "ppo", "fork")
    """GAE λ."""
    update_epochs: int = _f(4, "ppo", "fork")
    """Passes over the batch per iteration (RLlib's num_sgd_iter: the paper's "30 gradient iterations")."""
    fast_update_epochs: int = _f(0, "ppo", "fork")
    """Passes over the batch while the success gate's P is at least fast_update_min_success, instead of
    update_epochs (0: always update_epochs). While a jump start's success is well above its gate, β falls at
    its full pace whatever the update learns, so fewer passes cost no curriculum progress and the update's
    wall clock falls with them."""
    fast_update_min_success: float = _f(0.6, "ppo", "fork")
    """The P (Trainer.gate_success, the moving success the gate uses) from which fast_update_epochs apply;
    below it, or before P is defined, update_epochs."""
    minibatch_size: int = _f(1024, "ppo", "fork")
    """Samples per gradient step."""
    clip_coef: float = _f(0.2, "ppo", "fork")
    """PPO's surrogate clip ε."""
    kl_mode: str = _f("early_stop", "ppo", "fork")
    """"early_stop": stop the epochs once the approximate KL at the end of an epoch exceeds 1.5 × target_kl
    (CleanRL's reading); "early_stop_minibatch": check before every gradient step instead (SB3's), which
    bounds what one epoch can move a policy whose std has shrunk;
    "adaptive_penalty": add kl_coef·KL(old‖new) to the loss and adapt kl_coef (RLlib's reading of kl_target)."""
    target_kl: float = _f(0.01, "ppo", "fork")
    """The KL target of either mode."""
    kl_coef_init: float = _f(0.2, "ppo", "state")
    """Initial KL penalty coefficient (adaptive_penalty; RLlib's default)."""
    start_std: float = _f(0.0, "ppo", "fork")
    """The exploration std, on every action channel, that a fork or a warm start (--init) begins with in place
    of its source checkpoint's (0: the source's). Applied once, when the run begins; a resumed run keeps the
    std it has reached; a later fork of that run sets it again unless it changes this field."""
    ent_coef: float = _f(0.0, "ppo", "fork")
    """Entropy bonus coefficient (the paper's 0.007; 0 by default, docs/experiments/ gives the evidence)."""
    vf_coef: float = _f(0.5, "ppo", "fork")
    """Value-loss weight."""
    max_grad_norm: float = _f(0.5, "ppo", "fork")
    """Global gradient-norm clip."""
    critic_warmup_steps: int = _f(0, "ppo", "fork")
    """For the first critic_warmup_steps plant steps only the value network learns (every loss on the policy,
    the surrogate, the entropy bonus, the smoothness and F2 terms and the imitation loss, is left out of the
    update): a policy that starts competent (a residual policy starts as its guide) is not moved by the
    advantages of an untrained critic."""


@dataclass(frozen=True)
class NetworkConfig:
    """The actor and critic networks, their inputs and the action they command."""

    hidden: tuple[int, ...] = _f((256, 256), "network", "network")
    """Hidden layer sizes of the policy and value networks (tanh). The policy's is the exported shape."""
    init_std: float = _f(0.3, "network", "state")
    """Initial standard deviation of the Gaussian policy (state-independent log-std)."""
    privileged_critic: bool = _f(True, "network", "network")
    """Give the value network the true wind (asymmetric actor-critic); the policy never sees it."""
    obs_clip: float = _f(10.0, "network", "state")
    """Normalized observations are clipped to ±obs_clip (stored in the policy file)."""
    normalizer: str = _f("running", "network", "state")
    """Where the input normalizer's mean and std come from. "running": the running moments of the inputs
    the policy itself flies, updated every iteration. "tracking": the same moments over a sliding window
    (normalizer_window_steps), the networks' first layers compensated at each update. "guide_flights": the moments of normalizer_flights
    whole guide flights from Table I starts, fitted before the first iteration and then fixed, so the
    inputs of the whole flight stay distinct (within ±obs_clip) while a jump start's policy still flies
    only the last seconds (needs a guide; the command channels' std is at least 0.5)."""
    normalizer_flights: int = _f(256, "network", "state")
    """Guide flights whose inputs fit the normalizer = "guide_flights"."""
    normalizer_window_steps: int = _f(5_000_000, "network", "state")
    """With normalizer = "tracking": the moments follow about the last normalizer_window_steps policy inputs
    (the older ones are forgotten), and each time they change, the first layer of the actor and of the
    critic is rewritten so that both compute the same function of the raw input as before wherever neither
    normalizer clips: the scale follows a reverse curriculum's growing states without shifting what the
    networks had learned under it."""
    action_mode: str = _f("absolute", "network", "network")
    """"absolute" (the network outputs the command), "incremental" (it outputs Δa and sees the applied
    command) or "residual" (the braking-aware guide, wind unobserved, flies inside the policy and the
    network adds a correction k·y to its command g, seeing g; with curriculum.guide = "none" every episode
    is a whole flight, with "braking" the jump start hands the guide's flight, its state included, to the
    guide inside the policy), or "residual_incremental" (the same with the correction a state c the network
    increments, c' = clip(c + k·Δc, −1, 1), command clip(g + c', −1, 1), seeing g and c: the exploration noise
    then drifts slowly, which a feedback guide does not simply reject like white noise)."""
    action_k: float = _f(0.4, "network", "state")
    """k of the incremental update a' = clip(a + k·Δa, −1, 1), of the residual command clip(g + k·y, −1, 1),
    or of the residual correction's increment."""
    features: tuple[str, ...] = _f((), "network", "network")
    """Input features the policy's step function computes and appends to the network input
    (train/features.py: "position_integral", "disturbance_estimate", "near_field", "guide_state"); () for none."""


@dataclass(frozen=True)
class CurriculumConfig:
    """The jump start: the guide, when the policy takes over, how β anneals, the episodes' mix."""

    guide: str = _f("baseline", "curriculum", "state")
    """Who flies the first H of an episode: "none", the PID "baseline", the braking-aware classical guide
    "braking" (sim/guide.py, rajs-eval's `guide`) or one of its named variants ("braking-gate2": the terminal
    gate at 2 m and −1 m/s, rajs-eval's `guide-gate2`), or a trained "policy" (--guide FILE). A braking
    variant's gains are also those of the `guide_state` input and of a residual policy's inner guide."""
    guide_policy: str = _f("", "curriculum", "state")
    """Path of the guide policy file when guide = "policy"."""
    guide_horizon_max_s: float = _f(30.0, "curriculum", "fork")
    """H̄ in seconds of flight: H ~ U(0, H̄·β) per episode. Flights here last 25-28 s, so H̄ = 30 s lets the
    curriculum start at touchdown; the paper's 18 leaves the policy at least the last 8 s."""
    guide_fleet: bool = _f(True, "curriculum", "state")
    """Fly the guide in a separate fleet that leaves snapshots_per_flight handover snapshots per flight, and
    start the training episodes from them (same handover distribution, K-fold fewer guide steps); False:
    every training episode flies its own guide prefix (Algorithm 1 literally)."""
    fleet_envs: int = _f(256, "curriculum", "state")
    """Environments of the guide fleet."""
    snapshots_per_flight: int = _f(8, "curriculum", "state")
    """K: handover points drawn per guide flight."""
    handover: str = _f("time", "curriculum", "state")
    """When the policy takes over. "time" (the paper's): after H ~ U(0, H̄·β) seconds of flight. "time_to_go"
    (a reverse curriculum): once the guide's planned time to go falls to τ ~ U(0, τ̄), τ̄ = handover_min_s +
    (H̄ − handover_min_s)·(1 − β), so at β = 1 the policy flies only the last seconds and at β = 0 all of it."""
    handover_min_s: float = _f(2.0, "curriculum", "fork")
    """τ̄ at β = 1 for handover = "time_to_go" (seconds of flight left to the policy at most)."""
    full_flight_beta: float = _f(0.0, "curriculum", "fork")
    """β_f for handover = "time_to_go": below it, a share 1 − β/β_f of the episodes is flown whole by the
    policy (the rest hands over at τ ~ U(0, τ̄(β)) as above), so the episodes reach Table I's whole flights
    gradually instead of all at once at β = 0 (where τ ~ U(0, H̄) still hands most of them over
    mid-flight). 0: off (all whole flights at once at β = 0)."""
    full_flight_share: float = _f(0.0, "curriculum", "fork")
    """For handover = "time_to_go": a share of the episodes flown whole by the policy at every β (drawn
    independently of full_flight_beta's), so a learner warm-started from a policy that already flies whole
    descents (rajs-train --init) keeps the early flight in its batch while the curriculum trains the end
    (without it the early flight drops out of the batch and is forgotten). 0: off."""
    upper_flight_share: float = _f(0.0, "curriculum", "fork")
    """For handover = "time_to_go": a share of the episodes the policy flies from the flight's first step only
    until the guide's planned time to go falls to the handover window's τ̄(β); there the episode is cut (a
    truncation, bootstrapped with the critic's value) and not counted in P or the episode statistics. The
    policy so practises the upper flight the reverse curriculum has not reached yet, with the critic's value of
    the states the curriculum already trains as the outcome. Their inputs do not enter the running
    normalizer's moments (normalizer = "running"): the upper flight's scale would move what the policy learnt
    near the pad under it. 0: off."""
    high_wind_share: float = _f(0.0, "curriculum", "fork")
    """Share of the training episodes whose mean wind speed is re-drawn from U(high_wind_min_mps, the
    plant's maximum), heading kept: more practice where the unobserved wind costs precision.
    Evaluation keeps the plant's U(min, max). 0: off (the plant's draw for every episode)."""
    high_wind_min_mps: float = _f(10.0, "curriculum", "fork")
    """Lower bound of the re-drawn wind speed of high_wind_share's episodes."""
    far_start_share: float = _f(0.0, "curriculum", "fork")
    """Share of the training episodes whose initial horizontal offset (x, z) is re-drawn uniformly over the
    part of Table I's box at least far_start_min_m from the pad (the rest of the initial state kept): more
    practice at the far starts. Evaluation keeps Table I's draw. 0: off."""
    far_start_min_m: float = _f(400.0, "curriculum", "fork")
    """Smallest horizontal distance from the pad of far_start_share's re-drawn starts."""
    plant: dict = dataclasses.field(default_factory=dict, metadata={"section": "curriculum", "change": "fork"})
    """Changes to the training environments' plant (and the guide's), by sim.config.PlantConfig section, e.g.
    {"dispersion": {"thrust_rel": 0.02, "latency_max_s": 0.05}, "wind": {"speed_max_mps": 20.0}}: domain
    randomization. Evaluation and a recipe's select stage keep the nominal plant unless told otherwise (a
    select stage's `plants`). {}: the nominal plant."""
    anneal: str = _f("success", "curriculum", "fork")
    """How β falls: "none" (JSRL), "success" (paper: β ← max(β − α·I(P ≥ P_thresh), 0) per iteration)
    or "ramp" (the paper's alternative: β = clip(1 − steps/anneal_ramp_steps, 0, 1))."""
    success_threshold: float = _f(0.3, "curriculum", "fork")
    """P_thresh of the success-gated anneal."""
    anneal_step: float = _f(1.0 / 1500.0, "curriculum", "fork")
    """α: the β decrement per iteration whose moving success P ≥ P_thresh."""
    success_window: int = _f(1000, "curriculum", "state")
    """Episodes in the moving success rate P (only episodes the exploration policy flew a part of)."""
    gate_frontier_share: float = _f(0.0, "curriculum", "fork")
    """The success gate on the frontier: P counts only the window's episodes whose policy took over at a
    planned time to go of at least this share of the handover window τ̄(β) (whole flights always count), so
    that β falls only when the longest handovers succeed, not on an average the short ones carry. 0: every
    policy-flown episode (the paper's P). Needs handover = "time_to_go"."""
    anneal_ramp_steps: int = _f(40_000_000, "curriculum", "fork")
    """Plant steps over which the ramp takes β from 1 to 0."""
    imitation_coef: float = _f(0.0, "curriculum", "fork")
    """c of an imitation loss c·β·mean‖μ(x) − y*‖² on the guide fleet's own steps: the policy's mean output
    on the input x it would see flying the guide's state from the start of the flight, y* the output that
    reproduces the guide's command (incremental: clip((g − a)/k, −1, 1), a the applied command; absolute:
    g). The policy then flies the early flight the way the guide does before it takes it over, while PPO
    trains the part it flies; β (the guide's share) fades the loss out. 0: off."""
    imitation_buffer_steps: int = _f(200_000, "curriculum", "state")
    """Guide-fleet steps kept for the imitation loss (the newest; a ring buffer, in the checkpoint)."""


@dataclass(frozen=True)
class RewardConfig:
    """The training reward (the plant's terminal reward, and what is added to it) and episode ends."""

    kind: str = _f("terminal", "reward", "state")
    """"terminal" (the paper's: zero until the end, log-proximity on landings) or "track" (PPO-Track)."""
    track_coef: float = _f(0.05, "reward", "fork")
    """Weight per second of flight of the quadratic tracking penalty (reward = "track")."""
    success_bonus: float = _f(0.0, "reward", "fork")
    """Added to the terminal reward of a successful landing (0: the paper's reward). A deviation: the
    paper's log(1 + p·max e) changes by < 0.1 between 1 and 2 tolerances, so crossing into success
    carries almost no signal."""
    success_margin: float = _f(1.0, "reward", "fork")
    """The landings success_bonus and propellant_bonus_per_t pay: those with every normalized error
    |s − s_target|/s_range at most this (1: every landing within the Table I tolerances, the evaluation's
    success). Below 1 only a landing with that margin to every tolerance is paid, so a landing on the edge of
    the box earns no bonus; the evaluation's success is unchanged."""
    propellant_bonus_per_t: float = _f(0.0, "reward", "fork")
    """Added to the terminal reward of a successful landing per tonne of propellant left at touchdown (the
    terminal mass less the vehicle's dry mass): a successful landing that spent less propellant scores more,
    so the policy is paid for the margin a lighter or less efficient vehicle needs (0: off; a deviation from
    the paper)."""
    constraint_reward: float = _f(0.0, "reward", "fork")
    """Weight w of w·max(b − Σ_i log(1 + p·e_i), 0) added on landings (0: the paper's reward). The sum over
    the nine constraints sees every constraint, where max e sees only the worst one (a landing tilted 5°
    scores like an upright one while a lateral error dominates); it is largest (b) for a landing on target
    in every constraint, 2.64 with all nine at their tolerance, zero only far outside (all nine beyond
    about 4.8 tolerances, or one beyond about 320)."""
    guide_shaping_coef: float = _f(0.0, "reward", "fork")
    """c of a dense term towards the braking guide's plan added to the reward of every step the exploration
    policy flies (how: guide_shaping_kind), from Φ(s) = −c·min(‖v − v_ref(s)‖, 50 m/s)/(10 m/s): v the
    centre of mass's velocity, v_ref the braking-aware guide's reference at that state (the lateral speed it
    can still brake to zero over the remaining distance, sim.guide, and the vertical descent profile;
    default gains, the plant's mass, the noise-free observation). Each step then pays for closing on the
    guide's plan, where the landing reward comes only at touchdown. In the potential form (Φ = 0 at an
    episode's end) the terms of an episode sum to −Φ(first state) whatever the policy does, so the best
    policy is the unshaped one's (Ng, Harada and Russell 1999). 0: off."""
    guide_shaping_kind: str = _f("potential", "reward", "fork")
    """How guide_shaping_coef's Φ enters the reward: "potential" (γ·Φ(s') − Φ(s), the best policy
    unchanged; an actor-critic whose critic has learnt V − Φ gets the same TD errors as without it) or
    "penalty" (Φ(s')·dt/1 s on each flown step: a cost per second of flight off the guide's plan, which
    changes what the policy optimizes, and pays for ending the flight sooner) or "descent" (Φ(s')·Δh/100 m,
    Δh the step's loss of altitude: a cost per metre of descent off the plan, the same whatever the flight
    time, largest where the vehicle falls fastest and vanishing near the ground)."""
    guide_shaping_vertical: bool = _f(True, "reward", "fork")
    """Whether guide_shaping_coef's ‖v − v_ref‖ counts the vertical speed against the descent profile
    (True) or only the horizontal velocity against the lateral reference (False)."""
    early_termination: bool = _f(True, "reward", "state")
    """End episodes from which success is kinematically impossible (y <= y_min(vy))."""


@dataclass(frozen=True)
class SmoothnessConfig:
    """Losses on the policy's increments that make the commanded flight smooth (F2)."""

    smooth_coef: float = _f(0.0, "smoothness", "fork")
    """ε of the smoothness loss ε·‖Δa‖² on the policy's mean increment (paper 0.01 for PPO-RAJS-S)."""
    f2_coef: float = _f(0.0, "smoothness", "fork")
    """λ of a temporal smoothness loss λ·mean_i |μ_i(x̂_t) − μ_i(x_{t−1})| over consecutive steps the
    exploration policy flew in one episode (μ the clamped mean increment; CAPS's temporal term, Mysore et al.
    2021, in F2's L1 form), where x̂_t is the next input with the command the mean policy would have
    applied (`Trainer.deterministic_successor`). With a' = a + k·μ this is F2/k of the mean policy where no
    command saturates, so it targets F2 directly, where ε·‖Δa‖² only shrinks the increments (0: off; a
    deviation from the paper)."""
    f2_min_altitude_m: float = _f(0.0, "smoothness", "fork")
    """The F2 loss (f2_coef) acts only on steps flown above this altitude (m, the observation's y at step t;
    the others weigh 0 in its mean over all consecutive pairs, so each step above keeps the weight it has
    without the gate); 0: on every step."""
    f2_max_offset_m: float = _f(0.0, "smoothness", "fork")
    """The F2 loss (f2_coef) acts only on steps flown within this horizontal distance of the pad (m, the
    observation's hypot(x, z) at step t; the others weigh 0 in its mean over all consecutive pairs, as for
    f2_min_altitude_m, and both gates may be combined), so a far start's divert is left out of the loss
    until it has closed in; 0: no such gate."""


@dataclass(frozen=True)
class RuntimeConfig:
    """How fast a run goes and how often it checkpoints; not what it computes."""

    torch_threads: int = _f(2, "runtime", "runtime")
    """torch intra-op threads of the update (and the rollout's forward passes)."""
    checkpoint_steps: int = _f(2_500_000, "runtime", "runtime")
    """Plant steps between checkpoints: at the end of the first iteration at or past each multiple of it
    (and at the run's end) the run writes checkpoint.pt and keeps that checkpoint's policy as
    policies/policy-<global step>.pt, so which checkpoint policies exist does not depend on the machine's
    speed."""
    checkpoint_minutes: float = _f(5.0, "runtime", "runtime")
    """Wall-clock minutes between safety checkpoints (checkpoint.pt only, never a checkpoint policy: what
    they hold depends on the machine's speed) and one on SIGINT/SIGTERM; 0: none between the step ones."""

@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one PPO(-RAJS) run, in sections (as sim.config.PlantConfig). Units in names; steps are
    plant control steps (0.1 s). Field names are unique across sections, so the flat name of a field
    (`learning_rate`) and its dotted one (`ppo.learning_rate`) both name it (--set, presets, replace)."""

    preset: str = _f("ppo-rajs", "run", "fixed")
    """Which of PRESETS this configuration was built from (recorded; checked on resume)."""
    seed: int = _f(0, "run", "fixed")
    """Seeds the networks, the action noise, the guide horizons and the training episodes' initial states."""
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    network: NetworkConfig = dataclasses.field(default_factory=NetworkConfig)
    curriculum: CurriculumConfig = dataclasses.field(default_factory=CurriculumConfig)
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    smoothness: SmoothnessConfig = dataclasses.field(default_factory=SmoothnessConfig)
    runtime: RuntimeConfig = dataclasses.field(default_factory=RuntimeConfig)

    def __post_init__(self) -> None:
        for sec, cls in SECTION_TYPES.items():
            if not isinstance(getattr(self, sec), cls):
                raise TrainConfigError(f"{sec}: must be a {cls.__name__}, got {type(getattr(self, sec)).__name__}")
        f = _Flat(self.flat())

        def bad(name: str, msg: str) -> None:
            raise TrainConfigError(f"{_dotted(name)}: {msg}")

        for name, v in f.items():
            if isinstance(v, float) and not math.isfinite(v):
                bad(name, f"must be finite, got {v!r}")
        for sec in SECTION_TYPES:
            section = getattr(self, sec)
            for fld in dataclasses.fields(section):
                v = getattr(section, fld.name)
                if fld.type in ("bool", bool) and not isinstance(v, bool):
                    bad(fld.name, f"must be true or false, got {v!r}")
        if f.preset not in PRESETS:
            bad("preset", f"must be one of {PRESETS}, got {f.preset!r}")
        for name in ("num_envs", "rollout_steps", "update_epochs", "minibatch_size", "success_window",
                     "fleet_envs", "snapshots_per_flight", "normalizer_flights", "normalizer_window_steps",
                     "anneal_ramp_steps", "torch_threads", "checkpoint_steps", "imitation_buffer_steps"):
            v = f[name]
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                bad(name, f"must be a positive integer, got {v!r}")
        if isinstance(f.seed, bool) or not isinstance(f.seed, int) or not 0 <= f.seed < 2**31:
            bad("seed", f"must be an integer in [0, 2^31), got {f.seed!r}")
        if isinstance(f.fast_update_epochs, bool) or not isinstance(f.fast_update_epochs, int) \
                or f.fast_update_epochs < 0:
            bad("fast_update_epochs", f"must be a non-negative integer, got {f.fast_update_epochs!r}")
        if not 0 <= f.fast_update_min_success <= 1:
            bad("fast_update_min_success", f"must lie in [0, 1], got {f.fast_update_min_success}")
        if isinstance(f.anneal_lr_steps, bool) or not isinstance(f.anneal_lr_steps, int) or f.anneal_lr_steps < 0:
            bad("anneal_lr_steps", f"must be a non-negative integer, got {f.anneal_lr_steps!r}")
        if not 0 < f.learning_rate < 1:
            bad("learning_rate", f"must lie in (0, 1), got {f.learning_rate}")
        if not 0 < f.gamma <= 1:
            bad("gamma", f"must lie in (0, 1], got {f.gamma}")
        if not 0 <= f.gae_lambda <= 1:
            bad("gae_lambda", f"must lie in [0, 1], got {f.gae_lambda}")
        for name in ("clip_coef", "target_kl", "init_std", "obs_clip", "max_grad_norm", "action_k"):
            if not f[name] > 0:
                bad(name, f"must be > 0, got {f[name]}")
        for name in ("ent_coef", "start_std", "vf_coef", "kl_coef_init", "smooth_coef", "f2_coef", "f2_min_altitude_m",
                     "f2_max_offset_m", "track_coef", "guide_horizon_max_s",
                     "success_bonus", "propellant_bonus_per_t", "constraint_reward", "guide_shaping_coef",
                     "anneal_step", "checkpoint_minutes", "handover_min_s", "imitation_coef"):
            if f[name] < 0:
                bad(name, f"must be >= 0, got {f[name]}")
        if not 0 < f.success_margin <= 1:
            bad("success_margin", f"must lie in (0, 1], got {f.success_margin}")
        if f.guide_shaping_kind not in ("potential", "penalty", "descent"):
            bad("guide_shaping_kind", f"must be 'potential', 'penalty' or 'descent', got {f.guide_shaping_kind!r}")
        if not 0 <= f.full_flight_beta <= 1:
            bad("full_flight_beta", f"must lie in [0, 1], got {f.full_flight_beta}")
        if not 0 <= f.high_wind_share <= 1:
            bad("high_wind_share", f"must lie in [0, 1], got {f.high_wind_share}")
        if not f.high_wind_min_mps >= 0:
            bad("high_wind_min_mps", f"must be >= 0, got {f.high_wind_min_mps}")
        if not 0 <= f.far_start_share <= 1:
            bad("far_start_share", f"must lie in [0, 1], got {f.far_start_share}")
        if not 0 <= f.full_flight_share < 1:
            bad("full_flight_share", f"must lie in [0, 1), got {f.full_flight_share}")
        if f.full_flight_share > 0 and f.handover != "time_to_go":
            bad("full_flight_share", "needs handover = 'time_to_go'")
        if not 0 <= f.upper_flight_share < 1:
            bad("upper_flight_share", f"must lie in [0, 1), got {f.upper_flight_share}")
        if f.upper_flight_share > 0 and (f.handover != "time_to_go" or f.guide == "none"):
            bad("upper_flight_share", "needs handover = 'time_to_go' and a guide")
        if not 0 <= f.success_threshold <= 1:
            bad("success_threshold", f"must lie in [0, 1], got {f.success_threshold}")
        if not 0 <= f.gate_frontier_share <= 1:
            bad("gate_frontier_share", f"must lie in [0, 1], got {f.gate_frontier_share}")
        if f.gate_frontier_share > 0 and f.handover != "time_to_go":
            bad("gate_frontier_share", "needs handover = 'time_to_go'")
        if not f.hidden or not all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= 4096
                                      for h in f.hidden):
            bad("hidden", f"need one or more layer sizes in [1, 4096], got {f.hidden!r}")
        for name, allowed in (("guide", GUIDES), ("anneal", ANNEALS), ("kl_mode", KL_MODES), ("handover", HANDOVERS),
                              ("kind", REWARDS), ("action_mode", ("absolute", "incremental", "residual", "residual_incremental")),
                              ("normalizer", NORMALIZERS)):
            if f[name] not in allowed:
                bad(name, f"must be one of {allowed}, got {f[name]!r}")
        if f.action_mode.startswith("residual") and (f.guide not in ("none", *BRAKING_GUIDES)
                                            or (f.guide in BRAKING_GUIDES and not f.guide_fleet)):
            bad("action_mode", f"{f.action_mode!r} flies the braking guide inside the policy: needs curriculum.guide = "
                f"'none', or a braking variant {BRAKING_GUIDES} with guide_fleet (the inner guide takes over the fleet guide's state), "
                f"got {f.guide!r}{'' if f.guide_fleet else ' without guide_fleet'}")
        if f.imitation_coef > 0 and (f.guide not in (*BRAKING_GUIDES, "policy") or not f.guide_fleet
                                     or f.action_mode not in ("absolute", "incremental")):
            bad("imitation_coef", "the imitation loss copies a guide flown in the fleet: needs curriculum.guide "
                f"{BRAKING_GUIDES} or 'policy' with guide_fleet and action_mode 'absolute' or 'incremental' (guide is "
                f"{f.guide!r}, guide_fleet {f.guide_fleet}, action_mode {f.action_mode!r})")
        if f.imitation_coef > 0 and f.imitation_buffer_steps < f.fleet_envs:
            bad("imitation_buffer_steps", f"must hold at least one control period of the guide fleet "
                f"(fleet_envs = {f.fleet_envs}), got {f.imitation_buffer_steps}")
        if isinstance(f.critic_warmup_steps, bool) or not isinstance(f.critic_warmup_steps, int) or f.critic_warmup_steps < 0:
            bad("critic_warmup_steps", f"must be a non-negative integer, got {f.critic_warmup_steps!r}")
        if f.normalizer == "guide_flights" and f.guide == "none":
            bad("normalizer", "'guide_flights' needs a guide (curriculum.guide is 'none')")
        if f.guide == "policy" and not f.guide_policy:
            bad("guide_policy", "guide = 'policy' needs a guide policy file (--guide FILE)")
        if f.guide != "policy" and f.guide_policy:
            bad("guide_policy", f"a guide policy file is only used with guide = 'policy' (guide is {f.guide!r})")
        for name, what in (("smooth_coef", "the smoothness loss ε·‖Δa‖²"),
                           ("f2_coef", "the temporal smoothness loss on consecutive increments")):
            if f[name] > 0 and f.action_mode != "incremental":
                bad(name, f"{what} needs action_mode = 'incremental'")
        if not isinstance(f.plant, dict):
            bad("plant", f"must be a table of plant sections, got {f.plant!r}")
        try:
            plant = self.training_plant()
        except (ConfigError, TypeError) as e:
            bad("plant", str(e))
        if f.far_start_min_m < 0:
            bad("far_start_min_m", f"must be >= 0 m, got {f.far_start_min_m}")
        if f.far_start_share > 0:
            far = plant.initial.farthest_offset_m()
            if not f.far_start_min_m < far:
                bad("far_start_min_m", f"must lie in [0, {far:.1f}) m (the farthest corner of Table I's "
                                       f"initial box), got {f.far_start_min_m}")
        from .features import FeatureError, check
        try:
            check(f.features)
        except FeatureError as e:
            bad("features", str(e))
        if "guide_state" in f.features and f.action_mode not in ("incremental", "absolute"):
            bad("features", f"guide_state needs the network's own command (action_mode 'incremental' or 'absolute'), "
                            f"not {f.action_mode!r}")
        if f.action_k > 2:
            bad("action_k", f"must lie in (0, 2], got {f.action_k}")

    def training_plant(self) -> PlantConfig:
        """The plant the training environments fly: nominal, with curriculum.plant's changes and the
        reward section's early termination."""
        plant = PlantConfig().replace(**self.curriculum.plant)
        return plant.replace(termination={"early_termination": self.reward.early_termination})

    @property
    def guide_gains(self) -> GuideGains:
        """The braking guide's gains this run flies and builds its `guide_state` input from: curriculum.guide's
        variant, GuideGains' defaults when the guide is not a braking variant."""
        g = self.curriculum.guide
        return guide_variants()[g] if g in BRAKING_GUIDES else GuideGains()

    @property
    def batch_steps(self) -> int:
        """Plant steps per iteration (guide steps included)."""
        return self.ppo.num_envs * self.ppo.rollout_steps

    def flat(self) -> dict[str, Any]:
        """Every field by its flat name (preset, seed, then each section's fields)."""
        out: dict[str, Any] = {"preset": self.preset, "seed": self.seed}
        for sec in SECTION_TYPES:
            part = getattr(self, sec)
            out.update({f.name: getattr(part, f.name) for f in dataclasses.fields(part)})
        return out

    def to_dict(self) -> dict[str, Any]:
        """Nested, JSON-ready: {"preset", "seed", "ppo": {...}, "network": {...}, ...}."""
        d = dataclasses.asdict(self)
        d["network"]["hidden"] = list(self.network.hidden)
        d["network"]["features"] = list(self.network.features)
        return d

    @classmethod
    def from_flat(cls, **values: Any) -> "TrainConfig":
        """A configuration from flat (or dotted) field names; unknown names are refused, naming them."""
        parts: dict[str, dict[str, Any]] = {sec: {} for sec in SECTION_TYPES}
        top: dict[str, Any] = {}
        for name, v in values.items():
            key = flat_name(name)
            sec = FIELD_SECTION.get(key)
            if sec is None:
                raise TrainConfigError(f"{name}: unknown training option")
            if key in ("hidden", "features") and isinstance(v, list):
                v = tuple(v)
            (top if sec == "run" else parts[sec])[key] = v
        try:
            return cls(**top, **{sec: SECTION_TYPES[sec](**kw) for sec, kw in parts.items()})
        except TypeError as e:
            raise TrainConfigError(f"{e}") from None

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        """From to_dict()'s nested form, or the flat form of older run folders and checkpoints (where the
        reward kind was the field "reward")."""
        flat: dict[str, Any] = {}
        for k, v in d.items():
            if k in SECTION_TYPES and isinstance(v, dict):
                unknown = sorted(set(v) - {f.name for f in dataclasses.fields(SECTION_TYPES[k])})
                if unknown:
                    raise TrainConfigError(f"{k}.{unknown[0]}: unknown training option")
                flat.update(v)
            else:
                flat[LEGACY_NAMES.get(k, k)] = v
        return cls.from_flat(**flat)

    def replace(self, **changes: Any) -> "TrainConfig":
        """A copy with fields changed, by flat or dotted name (validated)."""
        return TrainConfig.from_flat(**{**self.flat(), **{flat_name(k): v for k, v in changes.items()}})


SECTION_TYPES: dict[str, type] = {"ppo": PPOConfig, "network": NetworkConfig, "curriculum": CurriculumConfig,
                                  "reward": RewardConfig, "smoothness": SmoothnessConfig, "runtime": RuntimeConfig}
LEGACY_NAMES = {"reward": "kind"}
"""Flat names of older run folders and checkpoints that a field has since changed."""


def _all_fields() -> list[dataclasses.Field]:
    top = [f for f in dataclasses.fields(TrainConfig) if f.name not in SECTION_TYPES]
    return top + [f for cls in SECTION_TYPES.values() for f in dataclasses.fields(cls)]


FIELD_SECTION = {f.name: f.metadata["section"] for f in _all_fields()}
"""Each field's section, by its flat name."""


def _dotted(name: str) -> str:
    sec = FIELD_SECTION.get(name, "run")
    return name if sec == "run" else f"{sec}.{name}"


def flat_name(name: str) -> str:
    """The flat name of a field given flat ("gamma"), dotted ("ppo.gamma") or by an older name."""
    sec, dot, rest = name.partition(".")
    if dot and sec in SECTION_TYPES and FIELD_SECTION.get(rest) == sec:
        return rest
    return LEGACY_NAMES.get(name, name)


class _Flat(dict):
    """The flat view that __post_init__ validates, with attribute access (f.learning_rate)."""

    __getattr__ = dict.__getitem__


def fields_where(*, change: str | None = None, section: str | None = None) -> frozenset[str]:
    """Flat names of the TrainConfig fields of one change class and/or one section."""
    return frozenset(f.name for f in _all_fields()
                     if (change is None or f.metadata["change"] == change)
                     and (section is None or f.metadata["section"] == section))


RUNTIME_FIELDS = fields_where(change="runtime")
"""Fields a resumed run may set."""
FORK_FIELDS = RUNTIME_FIELDS | fields_where(change="fork")
"""Fields a fork may change."""
NETWORK_FIELDS = fields_where(change="network")
"""Fields a warm start (--init) must share with its source run."""


def section_of(name: str) -> str:
    """The section of a TrainConfig field (KeyError for an unknown name)."""
    return FIELD_SECTION[flat_name(name)]


def preset(name: str, **overrides: Any) -> TrainConfig:
    """The named preset with field overrides (validated)."""
    if name not in PRESETS:
        raise TrainConfigError(f"preset: must be one of {PRESETS}, got {name!r}")
    base: dict[str, Any] = {}
    if name == "paper":
        # The paper's table as written, in RLlib's reading (see TrainConfig.update_epochs / kl_mode).
        base = dict(num_envs=1000, rollout_steps=20, update_epochs=30, minibatch_size=128,
                    kl_mode="adaptive_penalty", target_kl=0.01, ent_coef=0.007, init_std=1.0,
                    privileged_critic=False, guide="baseline", guide_fleet=False, guide_horizon_max_s=18.0, anneal="success",
                    success_threshold=0.3, anneal_step=1.0 / 1500.0)
    elif name == "ppo":
        base = dict(guide="none", anneal="none")
    elif name == "ppo-track":
        base = dict(guide="none", anneal="none", kind="track")
    elif name == "ppo-jsrl":
        base = dict(guide="baseline", anneal="none")
    elif name == "ppo-rajs":
        # The paper's success-gated anneal, gated at the guide's own success rate (the baseline
        # succeeds 0.107 here, so the paper's P_thresh = 0.3 asks a policy to beat its guide threefold
        # from mid-flight handovers before β moves at all), with a larger step α to fit this budget.
        # Handover on the guide's time to go (a reverse curriculum: at β = 1 the policy flies the last
        # ≤ 2 s, at β = 0 all of it), from guide-fleet snapshots (16 per guide flight).
        # Incremental actions and two terms added to the landing reward (a success bonus and the
        # constraint sum): at equal steps β fell to 0.27 by 51 M steps with them, where the paper's
        # reward reached 0.61 (incremental) and 0.69 (absolute) by 38-43 M (docs/experiments/).
        base = dict(guide="baseline", anneal="success", success_threshold=0.1, anneal_step=1.0 / 500.0,
                    handover="time_to_go", snapshots_per_flight=16, action_mode="incremental",
                    success_bonus=1.0, constraint_reward=1.0)
    elif name == "ppo-rajs-s":
        base = dict(guide="policy", anneal="success", success_threshold=0.3, anneal_step=1.0 / 500.0,
                    handover="time_to_go", snapshots_per_flight=16, action_mode="incremental", smooth_coef=0.01,
                    success_bonus=1.0, constraint_reward=1.0)
    base.update(overrides)
    return TrainConfig.from_flat(preset=name, **base)


def reference_markdown() -> str:
    """The configuration reference (docs/training.md): every field by section, with its default, its change
    class and its docstring, read from this module's source."""
    import ast
    import inspect
    import sys
    tree = ast.parse(inspect.getsource(sys.modules[__name__]))
    docs: dict[str, str] = {}
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        for a, b in zip(cls.body, cls.body[1:]):
            if (isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr)
                    and isinstance(getattr(b, "value", None), ast.Constant)):
                docs[a.target.id] = " ".join(str(b.value.value).split())
    fields = {f.name: f for f in _all_fields()}
    defaults = TrainConfig().flat()
    out = []
    for section in SECTIONS:
        names = [n for n in fields if fields[n].metadata["section"] == section]
        title = "run (top level)" if section == "run" else section
        out += [f"### `{title}`", "", "| field | default | change | what it does |", "|---|---|---|---|"]
        for n in names:
            d = defaults[n]
            shown = "—" if d in ("", None) else f"`{d!r}`"
            out.append(f"| `{n}` | {shown} | {fields[n].metadata['change']} | {docs.get(n, '').replace('|', '/')} |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(reference_markdown())
