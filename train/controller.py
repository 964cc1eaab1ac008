"""A policy file flying the plant: the deterministic controller of a trained (or untrained) policy.

Used by `rajs-eval --policy PATH` and as the guide of cascading jump start. Absolute mode: the command
is the network's clipped output. Incremental mode: the network sees the 13 observations and its own last
command, outputs Δa, and the command becomes clip(a + k·Δa, −1, 1), as the exported C step function does.
Like the C, the controller keeps its own command state: reset() sets it to the policy's reset action,
handover() to the command a guide left (or the reset action, as the policy file says), and nothing the
plant reports replaces it (under a computation delay the plant applies an older command than the one the
controller sent, and the C never sees that). Residual mode: the braking-aware guide (sim/guide.py, wind
unobserved) flies inside the controller with its own state, the network sees its command g and the command
becomes clip(g + k·y, −1, 1). The network runs in float32 torch, in place and in chunks (infer: the exported
graph's function, its tanh as 2·σ(2x) − 1); the C is checked against its own golden reference elsewhere.
"""

from __future__ import annotations

import numpy as np
import torch

from . import policy as pf
from .features import FeatureState


# torch's CPU matmul picks other kernels for very small batches, and their rounding differs in the last
# bit (measured here: batches of 1-10 rows differ from the same rows inside a larger batch, 11 and more
# agree). The forward is therefore always run on at least MIN_ROWS rows, padded with zeros, so that an
# episode's commands do not depend on how many other episodes share its batch (rajs-eval's split
# invariance; tests/test_eval_scale.py).
MIN_ROWS = 64

# The inference forward runs the batch in chunks of this many rows (the fastest of 512-4,096 rows measured
# here: a chunk's activations then fit about a core's L2 cache). Every chunk has at least MIN_ROWS rows, so no row's rounding depends on the chunking.
CHUNK_ROWS = 1024


def _tanh_(x: torch.Tensor) -> torch.Tensor:
    """tanh in place as 2·σ(2x) − 1: torch's float32 sigmoid kernel is about 2× faster on this CPU than its tanh
    (a 4096 × 256 batch: 1.9 ms against 4.2 ms), at most 1.8e-7 from the true tanh (torch's own: 3e-8; the
    generated C's rational tanh: 4.1e-7)."""
    return x.mul_(2.0).sigmoid_().mul_(2.0).sub_(1.0)


@torch.inference_mode()
def infer(module: pf.PolicyModule, x: torch.Tensor) -> torch.Tensor:
    """The deterministic action of `module` for float32 rows `x`: PolicyModule.forward's function (the
    same linear layers, normalizer and clips; the exported graph), computed in place and in chunks, with a
    hidden tanh as 2·σ(2x) − 1 (_tanh_). The evaluation's hot loop: the forward is about half of a policy
    evaluation's time (bench/bench_eval.py). Runs in inference mode (no autograd); `x` is not modified."""
    n = x.shape[0]
    bounds = list(range(0, n, CHUNK_ROWS)) + [n]
    if len(bounds) > 2 and bounds[-1] - bounds[-2] < MIN_ROWS:     # fold a short last chunk into the one before
        del bounds[-2]
    last = len(module.layers) - 1
    tanh = module.activation == "tanh"
    # For a tanh layer, 2·σ(2·(Wh + b)) − 1 as σ((2W)h + 2b), then −1 + 2·s in one pass: scaling by 2 is
    # exact in binary floating point, so this is _tanh_ of the same pre-activation bit for bit, in two
    # passes over the activations instead of four (tests/test_policy.py).
    layers = [(lin.weight * 2.0, lin.bias * 2.0) if tanh and i < last else (lin.weight, lin.bias)
              for i, lin in enumerate(module.layers)]
    minus_one = torch.tensor(-1.0)
    out = torch.empty((n, module.layers[-1].out_features), dtype=torch.float32)
    for a, b in zip(bounds[:-1], bounds[1:]):
        h = (x[a:b] - module.obs_mean).div_(module.obs_std).clamp_(-module.obs_clip, module.obs_clip)
        for i, (weight, bias) in enumerate(layers):
            h = torch.nn.functional.linear(h, weight, bias)
            if i < last:
                h = torch.add(minus_one, h.sigmoid_(), alpha=2.0, out=h) if tanh else module.activate(h)
        torch.clamp(h, -module.action_clip, module.action_clip, out=out[a:b])
    return out


class PolicyController:
    """Batched sim policy (the `sim.evaluate.Policy` protocol) over a policy file."""

    privileged = False

    def __init__(self, policy: pf.Policy, num_envs: int) -> None:
        self.policy = policy
        self.module = policy.module().eval()
        am = policy.spec.action_mode
        self.incremental = am.incremental
        self.command_input = am.command_input          # the network sees a command (applied, or the guide's)
        self.k = float(am.k)
        self.reset_action = np.asarray(am.reset_action, dtype=np.float64)
        self.applied = np.tile(self.reset_action, (num_envs, 1))
        self.features = FeatureState(policy.spec.features, num_envs, pf.control_period_s(policy.spec.plant_config),
                                     plant=pf.nominal_plant(policy.spec.plant_config) if 'guide_state' in policy.spec.features else None,
                                     guide_gains=policy.spec.guide_state_guide())
        self.guide = residual_guide(policy.spec, num_envs) if am.residual else None
        self.correction = np.zeros((num_envs, 4)) if am.correction_state else None   # residual_incremental

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        idx = slice(None) if env_indices is None else env_indices
        self.applied[idx] = self.reset_action
        self.features.reset(env_indices)
        if self.guide is not None:
            self.guide.reset(env_indices)
        if self.correction is not None:
            self.correction[idx] = 0.0

    def handover(self, env_indices: np.ndarray | None, command: np.ndarray) -> None:
        """A guide-to-policy handover in env_indices: the command state becomes the guide's last command
        (clipped to [−1, 1]) for handover = "guide_command", the reset action for "reset_action"."""
        idx = slice(None) if env_indices is None else env_indices
        self.features.reset(env_indices)
        if self.guide is not None:           # the inner guide starts afresh from the command it is given
            self.guide.reset(env_indices)
            self.guide.handover(env_indices, command)
        if self.correction is not None:
            self.correction[idx] = 0.0
        if self.policy.spec.action_mode.handover == "guide_command":
            self.applied[idx] = np.clip(np.asarray(command, dtype=np.float64), -1.0, 1.0)
        else:
            self.applied[idx] = self.reset_action

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the environments `keep` (in that order): the evaluation's batch shrank."""
        self.applied = self.applied[keep]
        self.features.compact(keep)
        if self.guide is not None:
            self.guide.compact(keep)
        if self.correction is not None:
            self.correction = self.correction[keep]

    def network(self, obs: np.ndarray, applied: np.ndarray, features: np.ndarray | None = None) -> np.ndarray:
        """The network's clipped output for (N, 13) observations, (N, 4) applied (residual: guide) commands and the (N, F)
        feature values (none for a policy without features)."""
        x = np.concatenate([obs, applied], axis=1) if self.command_input else obs
        if features is not None and features.shape[1]:
            x = np.concatenate([x, features.astype(np.float64)], axis=1)
        n = x.shape[0]
        if n < MIN_ROWS:
            x = np.concatenate([x, np.zeros((MIN_ROWS - n, x.shape[1]))])
        with torch.inference_mode():
            return infer(self.module, torch.as_tensor(x, dtype=torch.float32)).double().numpy()[:n]

    def act(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """Commands (N, 4) from observations (N, 13) and the controller's own command and feature state."""
        if self.guide is not None:
            g = self.guide.act(obs)
            if self.correction is not None:          # c' = clip(c + k·Δc), a = clip(g + c')
                y = self.network(obs, np.concatenate([g, self.correction], axis=1), self.features.step(obs, applied=self.applied))
                self.correction = np.clip(self.correction + self.k * y, -1.0, 1.0)
                cmd = np.clip(g + self.correction, -1.0, 1.0)
            else:
                cmd = np.clip(g + self.k * self.network(obs, g, self.features.step(obs, applied=self.applied)), -1.0, 1.0)
            self.applied = cmd
            return cmd
        y = self.network(obs, self.applied, self.features.step(obs, applied=self.applied))
        if self.incremental:
            cmd = np.clip(self.applied + self.k * y, -1.0, 1.0)
        else:
            cmd = np.clip(y, -1.0, 1.0)
        self.applied = cmd
        return cmd


def residual_guide(spec: pf.PolicySpec, n: int, plant=None):
    """The classical controller inside a residual policy's step function, for n environments, with the
    gains the file records; `plant` (a PlantConfig) in place of the file's plant (the trainer's)."""
    from sim.guide import BrakingGuide
    if spec.action_mode.guide != "braking":
        raise ValueError(f"action_mode.guide: unknown residual guide {spec.action_mode.guide!r}")
    return BrakingGuide(plant if plant is not None else pf.nominal_plant(spec.plant_config), n, gains=spec.action_mode.gains())


def policy_factory(path: str, plant_config: dict | None = None):
    """A `sim.evaluate.PolicyFactory` for a policy file (loaded and validated once)."""
    policy = pf.load(path, plant_config=plant_config)

    def make(config, n: int) -> PolicyController:
        return PolicyController(policy, n)

    return make, policy
