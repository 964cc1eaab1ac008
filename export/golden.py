"""The golden reference: the exporter's graph evaluated over float32 torch tensors in the C code's order.

Independent of the generated C: it reads the same Graph (from the ONNX file) and performs the same
sequence of IEEE-754 float32 operations, one elementwise torch op at a time (a separate mul then add,
never a fused kernel), so each result is correctly rounded exactly as in the C. It batches over inputs
and across outputs, never within one sum.
"""

from __future__ import annotations

import numpy as np
import torch

from export.graph import Binary, Clip, Dense, Graph, Unary
from export import tanh_approx as ta

OK, ERR_NONFINITE_INPUT, ERR_NONFINITE_OUTPUT, ERR_INVALID_STATE = 0, 1, 2, 3


def _f(v: float) -> torch.Tensor:
    return torch.tensor(v, dtype=torch.float32)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """Mirror of the C NAME_tanh: clamp, odd/even Horner polynomials in x², one division."""
    c = _f(ta.CLAMP)
    xc = torch.where(x > c, c, torch.where(x < -c, -c, x))
    x2 = xc * xc
    p = _f(ta.ALPHA[-1]).expand_as(x2)
    for a in ta.ALPHA[-2::-1]:
        p = p * x2
        p = p + _f(a)
    p = p * xc
    q = _f(ta.BETA[-1]).expand_as(x2)
    for b in ta.BETA[-2::-1]:
        q = q * x2
        q = q + _f(b)
    r = p / q
    ax = torch.where(x < 0, -x, x)
    return torch.where(ax < _f(ta.TINY), x, r)


def _dense(op: Dense, x: torch.Tensor) -> torch.Tensor:
    w = torch.tensor(op.weight)
    if op.bias is not None:
        acc = torch.tensor(op.bias).expand(x.shape[0], op.n_out).clone()
    else:
        acc = torch.zeros((x.shape[0], op.n_out), dtype=torch.float32)
    for i in range(op.n_in):
        prod = w[:, i] * x[:, i:i + 1]    # separate kernel: rounded product
        acc = acc + prod                  # then a rounded add (no FMA)
    return acc


def _apply(op: object, x: torch.Tensor) -> torch.Tensor:
    if isinstance(op, Dense):
        return _dense(op, x)
    if isinstance(op, Binary):
        c = torch.tensor(op.const)
        a, b = (c, x) if op.const_first else (x, c)
        return {"Add": torch.add, "Sub": torch.sub, "Mul": torch.mul, "Div": torch.div}[op.op](a, b)
    if isinstance(op, Unary):
        if op.op == "Tanh":
            return tanh(x)
        if op.op == "Relu":
            return torch.where(x > 0, x, _f(0.0))
        if op.op == "LeakyRelu":
            return torch.where(x < 0, _f(op.alpha) * x, x)
        if op.op == "Sigmoid":          # 0.5·tanh(0.5·x) + 0.5, three rounded ops around the tanh
            t = tanh(_f(0.5) * x)
            return _f(0.5) * t + _f(0.5)
    if isinstance(op, Clip):
        y = x
        if op.lo is not None:
            y = torch.where(y < _f(op.lo), _f(op.lo), y)
        if op.hi is not None:
            y = torch.where(y > _f(op.hi), _f(op.hi), y)
        return y
    raise TypeError(f"unknown op {op!r}")


def _finite_rows(x: torch.Tensor) -> torch.Tensor:
    return torch.isfinite(x).all(dim=1)


def forward(graph: Graph, x: np.ndarray, chunk: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    """(B, in) float32 -> ((B, out) float32, (B,) int32 return codes), as NAME_forward would give."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != graph.in_dim:
        raise ValueError(f"inputs must be (B, {graph.in_dim}), got {x.shape}")
    torch.set_flush_denormal(False)
    outs, rcs = [], []
    with torch.no_grad():
        for s in range(0, x.shape[0], chunk):
            xt = torch.from_numpy(x[s:s + chunk])
            ok_in = _finite_rows(xt)
            # Rows with a bad input are zeroed before evaluation so they cannot disturb anything.
            y = torch.where(ok_in[:, None], xt, _f(0.0))
            for op in graph.ops:
                y = _apply(op, y)
            ok_out = _finite_rows(y)
            rc = torch.where(ok_in, torch.where(ok_out, OK, ERR_NONFINITE_OUTPUT), ERR_NONFINITE_INPUT)
            y = torch.where((rc == OK)[:, None], y, _f(0.0))   # safe value: all zeros
            outs.append(y.numpy().copy())
            rcs.append(rc.to(torch.int32).numpy())
    if not outs:
        return np.zeros((0, graph.out_dim), np.float32), np.zeros((0,), np.int32)
    return np.concatenate(outs), np.concatenate(rcs)


class Controller:
    """Batched golden mirror of the generated NAME_state / NAME_reset / NAME_step."""

    def __init__(self, graph: Graph, incremental: bool, k: float, reset_action: np.ndarray,
                 n: int, obs_dim: int = 13, handover_mode: str = "guide_command",
                 features: tuple[str, ...] = (), dt_s: float = 0.1, plant=None, guide_gains=None) -> None:
        from train.features import FeatureState
        self.graph, self.incremental, self.obs_dim, self.handover_mode = graph, incremental, obs_dim, handover_mode
        self.k = np.float32(k)
        self.reset_action = np.asarray(reset_action, dtype=np.float32)
        self.applied = np.tile(self.reset_action, (n, 1))
        # the one specification (train/features.py); plant and guide_gains: the policy's nominal PlantConfig and
        # the braking guide's GuideGains (guide_state's model)
        self.features = FeatureState(features, n, dt_s, plant, guide_gains)

    @classmethod
    def from_spec(cls, graph: Graph, spec, n: int) -> "Controller":
        """The golden of the step function a policy file's PolicySpec describes, for n controllers."""
        from train.policy import control_period_s, nominal_plant
        am = spec.action_mode
        return cls(graph, am.incremental, am.k, np.array(am.reset_action), n, handover_mode=am.handover,
                   features=spec.features, dt_s=control_period_s(spec.plant_config),
                   plant=nominal_plant(spec.plant_config), guide_gains=spec.guide_state_guide())

    def reset(self, mask: np.ndarray | None = None) -> None:
        if mask is None:
            self.applied[:] = self.reset_action
            self.features.reset()
        else:
            self.applied[mask] = self.reset_action
            self.features.reset(np.flatnonzero(mask))

    def handover(self, guide: np.ndarray) -> np.ndarray:
        """Mirror of NAME_handover for every row: reset; guide_command: each finite guide value clipped
        to [-1, 1] (a non-finite one keeps the reset value); rc 1 if any guide value was non-finite."""
        guide = np.ascontiguousarray(guide, dtype=np.float32)
        self.reset()
        fin = np.isfinite(guide)
        if self.handover_mode == "guide_command":
            g = torch.from_numpy(np.where(fin, guide, np.float32(0.0)))
            clipped = torch.where(g < -1.0, _f(-1.0), torch.where(g > 1.0, _f(1.0), g)).numpy()
            self.applied = np.where(fin, clipped, self.applied).astype(np.float32)
        return np.where(fin.all(axis=1), OK, ERR_NONFINITE_INPUT).astype(np.int32)

    def step(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mirror of NAME_step for every row. The state is checked first: a row whose applied command
        holds a non-finite value or one outside [-1, 1] is reset and returns ERR_INVALID_STATE."""
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        self.applied = np.ascontiguousarray(self.applied, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            valid = (np.isfinite(self.applied) & (self.applied >= -1.0) & (self.applied <= 1.0)).all(axis=1)
        self.applied[~valid] = self.reset_action
        ok = np.isfinite(obs).all(axis=1)
        x = np.concatenate([obs, self.applied], axis=1) if self.incremental else obs
        if self.features.features:
            # The C resets an invalid state and returns before the features; a non-finite observation
            # returns before them too: only the other rows' feature state moves.
            self.features.reset(np.flatnonzero(~valid))
            before = {f: s.copy() for f, s in self.features.state.items()}
            with np.errstate(invalid="ignore", over="ignore"):
                values = self.features.step(obs, applied=self.applied)
            keep = ~(ok & valid)
            for f, s in self.features.state.items():
                s[keep] = before[f][keep]
            x = np.concatenate([x, values], axis=1)
        y, rc = forward(self.graph, x)
        rc = np.where(ok, rc, ERR_NONFINITE_INPUT)
        rc = np.where(valid, rc, ERR_INVALID_STATE).astype(np.int32)
        good = rc == OK
        if self.incremental:
            a = torch.from_numpy(self.applied)
            t = _f(float(self.k)) * torch.from_numpy(y)
            t = a + t
            t = torch.where(t < -1.0, _f(-1.0), torch.where(t > 1.0, _f(1.0), t))
            new = t.numpy()
        else:                           # absolute: clip(a, -1, 1), as the C step does
            t = torch.from_numpy(y)
            new = torch.where(t < -1.0, _f(-1.0), torch.where(t > 1.0, _f(1.0), t)).numpy()
        self.applied = np.where(good[:, None], new, self.applied).astype(np.float32)
        return self.applied.copy(), rc
