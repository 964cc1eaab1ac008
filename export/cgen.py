"""Render a Graph (read from ONNX) into NAME.h and NAME.c through the Jinja2 templates in export/templates/."""

from __future__ import annotations

import dataclasses
import hashlib
import re
from dataclasses import dataclass
from typing import Any

import jinja2
import numpy as np

from export import tanh_approx as ta
from export.graph import Binary, Clip, Dense, Graph, Unary

EXPORTER_VERSION = "0.1.0"
FORMAT_VERSION = 1
TILE = 32          # outputs per weight tile ([tile][input][32]) and per register tile on x86 (8 SSE registers)
HALF_TILE = 16     # AArch64's register tile: a 32-tile as two 16-output passes (4 NEON q-registers each)
UNROLL = 8         # inputs per inner-loop iteration of the dense kernel on AArch64 (docs/export.md: tilings)


@dataclass(frozen=True)
class StepInfo:
    """What the controller step function needs from the policy file's metadata."""

    incremental: bool
    k: float
    reset_action: tuple[float, ...]
    handover: str
    obs_dim: int = 13
    cmd_dim: int = 4
    cmd_names: tuple[str, ...] = ("pitch_gimbal", "yaw_gimbal", "roll_gimbal", "throttle")
    features: tuple[str, ...] = ()    # input features (train/features.py), computed in the step function
    dt_s: float = 0.1                 # the control period the features integrate over
    plant_config: dict | None = None  # the policy's nominal plant (PlantConfig.to_dict), for guide_state's model
    guide_gains: tuple[tuple[str, float], ...] = ()  # guide_state's braking-guide gains (name, value); (): defaults

    @property
    def in_dim(self) -> int:
        from train.features import n_outputs
        return self.obs_dim + (self.cmd_dim if self.incremental else 0) + n_outputs(self.features)

    @classmethod
    def from_spec(cls, spec) -> "StepInfo":
        """The step function a policy file's PolicySpec describes: its action mode, input features, control
        period and nominal plant."""
        from train.policy import control_period_s
        am = spec.action_mode
        return cls(am.incremental, am.k, am.reset_action, am.handover, features=spec.features,
                   dt_s=control_period_s(spec.plant_config), plant_config=spec.plant_config,
                   guide_gains=spec.guide_state_gains)


@dataclass(frozen=True)
class ModelInfo:
    """Documentation for the header. Only stable content: no timestamps, no machine paths."""

    description: str
    lines: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_desc: tuple[str, ...] = ()
    call_period: str = "not specified by the ONNX file"
    command: str = "rajs-export c --onnx MODEL.onnx -o DIR"


_PREFIX_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,40}$")
_COMMENT_UNSAFE = re.compile(r"[^A-Za-z0-9_ .:/+=-]")


def comment_safe(text: object, limit: int = 120) -> str:
    """Untrusted text (ONNX node names, policy name, producer) for a C block comment: every character
    outside [A-Za-z0-9_ .:/+=-] becomes '_' (so no '*/', no newline, no quote), cut to `limit`."""
    s = _COMMENT_UNSAFE.sub("_", str(text))
    return s if len(s) <= limit else s[:limit - 3] + "..."

OBS_UNITS = {
    "x_m": "x, north, m", "y_m": "y, up (altitude), m", "z_m": "z, east, m",
    "vx_mps": "vx, m/s", "vy_mps": "vy (up), m/s", "vz_mps": "vz, m/s",
    "pitch_deg": "pitch phi about z, deg (vertical = 90)", "yaw_deg": "yaw psi, deg", "roll_deg": "roll gamma, deg",
    "pitch_rate_dps": "pitch rate, deg/s", "yaw_rate_dps": "yaw rate, deg/s", "roll_rate_dps": "roll rate, deg/s",
    "axial_load_mps2": "axial load (specific force along the body axis), m/s^2",
}


def check_prefix(prefix: str) -> str:
    if not _PREFIX_RE.match(prefix):
        raise ValueError(f"--prefix {prefix!r}: must be a C identifier of at most 41 characters")
    return prefix


def _floats(arr: np.ndarray, per_line: int = 8) -> str:
    vals = [ta.c_literal(v) for v in np.asarray(arr, dtype=np.float32).reshape(-1).tolist()]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return ",\n".join("    " + ln for ln in lines)


def tile_layout(weight: np.ndarray, tile: int = TILE) -> np.ndarray:
    """(out, in) -> flat: full tiles [t][i][k], then the remainder tile [i][k], so each tile streams contiguously."""
    n_out, n_in = weight.shape
    full = n_out // tile
    parts = [weight[: full * tile].reshape(full, tile, n_in).transpose(0, 2, 1).reshape(-1)]
    if n_out % tile:
        parts.append(weight[full * tile:].T.reshape(-1))
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.float32)


def weights_digest(graph: Graph) -> str:
    h = hashlib.sha256()
    for op in graph.ops:
        h.update(type(op).__name__.encode() + repr(getattr(op, "op", "")).encode())
        for name in ("weight", "bias", "const"):
            v = getattr(op, name, None)
            if v is not None:
                h.update(np.ascontiguousarray(v, dtype=np.float32).tobytes())
        for name in ("lo", "hi", "alpha", "const_first"):
            if hasattr(op, name):
                h.update(repr(getattr(op, name)).encode())
    return h.hexdigest()


def _elementwise(P: str, op: object, idx: int, n: int, tensors: list[dict[str, Any]]) -> dict[str, Any]:
    if isinstance(op, Binary):
        sym = {"Add": "+", "Sub": "-", "Mul": "*", "Div": "/"}[op.op]
        if op.const.size == 1 and n != 1:
            c = ta.c_literal(float(op.const[0]))
        else:
            name = f"{P}_c{idx}"
            tensors.append({"name": name, "size": op.const.size, "body": _floats(op.const),
                            "comment": f"op {idx} ({comment_safe(op.name)}): {op.op} operand"})
            c = f"{name}[j]"
        stmt = f"x[j] = {c} {sym} x[j];" if op.const_first else f"x[j] = x[j] {sym} {c};"
        return {"kind": "elem", "n": n, "stmt": stmt, "comment": f"op {idx}: {op.op} ({comment_safe(op.name)})"}
    if isinstance(op, Unary):
        stmt = {
            "Tanh": f"x[j] = {P}_tanh(x[j]);",
            "Relu": "x[j] = x[j] > 0.0f ? x[j] : 0.0f;",
            "LeakyRelu": f"x[j] = x[j] < 0.0f ? {ta.c_literal(op.alpha)} * x[j] : x[j];",
            "Sigmoid": f"x[j] = 0.5f * {P}_tanh(0.5f * x[j]) + 0.5f;",
        }[op.op]
        return {"kind": "elem", "n": n, "stmt": stmt, "comment": f"op {idx}: {op.op} ({comment_safe(op.name)})"}
    if isinstance(op, Clip):
        parts = []
        if op.lo is not None:
            lo = ta.c_literal(op.lo)
            parts.append(f"x[j] = x[j] < {lo} ? {lo} : x[j];")
        if op.hi is not None:
            hi = ta.c_literal(op.hi)
            parts.append(f"x[j] = x[j] > {hi} ? {hi} : x[j];")
        return {"kind": "elem", "n": n, "stmt": " ".join(parts) or "(void)x[j];",
                "comment": f"op {idx}: Clip [{op.lo}, {op.hi}] ({comment_safe(op.name)})"}
    raise TypeError(op)


def c_unsupported(spec) -> str | None:
    """Why a policy file's spec (train.policy.PolicySpec) has no C step function, or None when it has one: a
    residual policy (its guide has no C) or an input feature the C does not implement."""
    from train.features import not_exportable
    if spec.action_mode.residual:
        return (f"a residual policy (action mode 'residual', guide {spec.action_mode.guide!r}) has no C step "
                "function yet: the exporter does not generate its guide in C")
    missing = not_exportable(spec.features)
    if missing:
        return f"input feature {missing[0]!r} has no C implementation: the exporter cannot generate its step function"
    return None


def _feature_context(step: StepInfo) -> dict[str, Any]:
    """The template's view of the step function's input features: each one's state and input offsets and
    its float32 constants as C literals (train/features.py is the specification)."""
    from train import features as F
    s_off, in_off = 0, step.obs_dim + (step.cmd_dim if step.incremental else 0)
    feats = []
    dt = np.float32(step.dt_s)
    for name in step.features:
        f = F.FEATURES[name]
        if not f.exportable:
            raise ValueError(f"input feature {name!r} has no C implementation (train/features.py)")
        feats.append({"name": name, "doc": f.doc, "s": s_off, "in": in_off, "state": ", ".join(f.state) or "none"})
        s_off += len(f.state)
        in_off += len(f.outputs)
    ctx = {"features": feats, "feat_state_dim": s_off,
           "f_dt": ta.c_literal(float(dt)), "f_inv_dt": ta.c_literal(float(np.float32(1.0) / dt)),
           "f_imax": ta.c_literal(float(F.POSITION_INTEGRAL_MAX)), "f_alpha": ta.c_literal(float(F.DISTURBANCE_ALPHA)),
           "f_deg": ta.c_literal(float(F.DEG_TO_RAD)),
           "f_near": [(col, ta.c_literal(float(g))) for col, g in F.NEAR_FIELD_GAIN], "gs": None, "feat_reset": []}
    if "guide_state" in step.features:
        ctx["gs"] = _guide_state_context(step)
        at = next(f["s"] for f in feats if f["name"] == "guide_state")
        m0 = ctx["gs"]["m0_kg"]
        ctx["feat_reset"] = [(at + F.GUIDE_STATE_NAMES.index("mass_kg"), m0)]
    return ctx


def _guide_state_context(step: StepInfo) -> dict[str, Any]:
    """guide_state's float32 constants and tables as C literals (train/features.py guide_state_model)."""
    from train import features as F
    from train.policy import guide_gains_of, nominal_plant
    m = F.guide_state_model(nominal_plant(step.plant_config), step.dt_s, guide_gains_of(step.guide_gains, "guide_gains"))
    lit = lambda v: ta.c_literal(float(v))              # noqa: E731
    out: dict[str, Any] = {}
    for f in dataclasses.fields(m):
        v = getattr(m, f.name)
        if isinstance(v, np.ndarray):
            out[f.name] = ", ".join(lit(x) for x in v) if v.size < 16 else _floats(v)
        elif not isinstance(v, bool):
            out[f.name] = lit(v)
    out.update(aero=m.aero, n_mach=len(m.mach), n_density=len(m.density), isa_step_m=f"{F.ISA_STEP_M:g}",
               tiny=lit(np.float32(1e-9)), half_pi=lit(np.float32(0.5 * np.pi)),
               scale_int=lit(F.GUIDE_STATE_SCALE[0]), scale_tilt=lit(F.GUIDE_STATE_SCALE[3]))
    return out


def render(graph: Graph, prefix: str = "rajs_policy", model: ModelInfo | None = None,
           step: StepInfo | None = None) -> dict[str, str]:
    """Returns {"NAME.h": text, "NAME.c": text}. Deterministic: same graph and info, same bytes."""
    P = check_prefix(prefix)
    model = model or ModelInfo(description=f"ONNX graph sha256 {graph.sha256}")
    if step is not None and (step.in_dim != graph.in_dim or graph.out_dim != step.cmd_dim):
        raise ValueError(f"step function: graph is {graph.in_dim} -> {graph.out_dim}, the policy metadata "
                         f"needs {step.in_dim} -> {step.cmd_dim}")
    tensors: list[dict[str, Any]] = []
    ops: list[dict[str, Any]] = []
    widths: set[tuple[int, int]] = set()      # dense kernels: (outputs per pass, weight row stride)
    n = graph.in_dim
    dims = [graph.in_dim]
    for idx, op in enumerate(graph.ops):
        if isinstance(op, Dense):
            wname, bname = f"{P}_w{idx}", f"{P}_b{idx}"
            tensors.append({"name": wname, "size": op.weight.size, "body": _floats(tile_layout(op.weight)),
                            "comment": f"op {idx} ({comment_safe(op.name)}): dense {op.n_in} -> {op.n_out} weights, tiled by {TILE}"})
            bias = op.bias if op.bias is not None else np.zeros(op.n_out, np.float32)
            tensors.append({"name": bname, "size": op.n_out, "body": _floats(bias),
                            "comment": f"op {idx}: bias" + ("" if op.bias is not None else " (none: +0.0f)")})
            calls = []
            full, rem = divmod(op.n_out, TILE)
            if full:         # the full tiles: one 32-output pass each (x86) or two 16-output passes (AArch64)
                calls.append({"full": True, "w_off": 0, "off": 0, "tiles": full})
                widths.update({(TILE, TILE), (HALF_TILE, TILE)})
            if rem:
                calls.append({"full": False, "width": rem, "stride": rem, "w_off": full * TILE * op.n_in,
                              "off": full * TILE, "tiles": 1})
                widths.add((rem, rem))
            ops.append({"kind": "dense", "w": wname, "b": bname, "n_in": op.n_in, "calls": calls,
                        "comment": f"op {idx}: dense {op.n_in} -> {op.n_out} ({comment_safe(op.name)})"})
            n = op.n_out
            dims.append(n)
        else:
            ops.append(_elementwise(P, op, idx, n, tensors))
    uses_tanh = any(isinstance(o, Unary) and o.op in ("Tanh", "Sigmoid") for o in graph.ops)
    net_desc = " -> ".join(str(d) for d in dims) + ", ops: " + ", ".join(
        (o.op if hasattr(o, "op") else type(o).__name__) for o in graph.ops)
    in_names = model.input_names or tuple(f"input {i}" for i in range(graph.in_dim))
    input_lines = [f"[{i:2d}] {OBS_UNITS.get(nm, nm)}" for i, nm in enumerate(in_names)]
    output_lines = list(model.output_desc) or [f"[{j}] output {j}" for j in range(graph.out_dim)]
    guards = {(TILE, TILE): "whole", (HALF_TILE, TILE): "halves"}    # the full-tile kernels, one per build
    ctx: dict[str, Any] = {
        "P": P, "P_U": P.upper(), "exporter_version": EXPORTER_VERSION, "format_version": FORMAT_VERSION,
        "tile": TILE, "model_desc": model.description, "model_lines": model.lines, "net_desc": net_desc,
        "command": model.command, "in_dim": graph.in_dim, "out_dim": graph.out_dim,
        "input_lines": input_lines, "output_lines": output_lines, "call_period": model.call_period,
        "tanh_abs": f"{ta.MAX_ABS_ERROR:.3g}", "tanh_ulp": f"{ta.MAX_ULP_ERROR:.3g}",
        "max_width": graph.max_width, "tensors": tensors, "ops": ops, "kernels": [{"w": w, "s": st, "guard": guards.get((w, st))} for w, st in sorted(widths, reverse=True)],
        "half_tile": HALF_TILE,
        "unroll": UNROLL, "uses_tanh": uses_tanh, "tiny": ta.c_literal(ta.TINY), "clamp": ta.c_literal(ta.CLAMP),
        "alpha": [ta.c_literal(a) for a in ta.ALPHA], "beta": [ta.c_literal(b) for b in ta.BETA],
        "step": None,
    }
    if step is not None:
        ctx["step"] = {
            "mode": "incremental" if step.incremental else "absolute", "incremental": step.incremental,
            "k": f"{float(np.float32(step.k)):.9g}", "k_lit": ta.c_literal(step.k),
            "obs_dim": step.obs_dim, "cmd_dim": step.cmd_dim, "cmd_names": ", ".join(step.cmd_names),
            "reset_action": [ta.c_literal(v) for v in step.reset_action],
            "reset_action_str": ", ".join(ta.c_literal(v) for v in step.reset_action),
            "handover": step.handover,
            "handover_desc": ("applied = the guide's last command, clipped to [-1, 1]."
                              if step.handover == "guide_command" else "applied = the reset value."),
            **_feature_context(step),
        }
    comment_texts = [model.description, *model.lines, *input_lines, *output_lines, model.call_period,
                     model.command, net_desc] + [t["comment"] for t in tensors] + [o["comment"] for o in ops]
    for t in comment_texts:
        if "*/" in t or "/*" in t or "\n" in t or "\r" in t:
            raise ValueError(f"text for a C comment would end or nest the comment: {t!r}")
    env = jinja2.Environment(loader=jinja2.PackageLoader("export", "templates"), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True, autoescape=False)
    return {f"{P}.h": env.get_template("policy.h.j2").render(ctx),
            f"{P}.c": env.get_template("policy.c.j2").render(ctx)}
