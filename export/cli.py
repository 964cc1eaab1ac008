"""rajs-export: policy -> ONNX -> dependency-free C (docs/export.md).

    rajs-export onnx --policy PATH -o FILE [--legacy]
    rajs-export c (--policy PATH | --onnx FILE) -o DIR [--prefix NAME] [--budget-ms 10] [--vectors 1000]

Exit status: 0 on success; 2 on a usage or input error (bad option, unreadable or unsupported input,
unwritable output path: found before any work, nothing written); 1 when the export ran and was refused
(budget exceeded) or failed (generated C that does not build, an output write error): nothing written.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from sim.atomic import OutputPathError, atomic_write, check_output_dir, check_output_file, make_dirs, remove_dirs
from sim.terminal import OBS_DIM

EXIT_USAGE = 2      # usage or input error: nothing ran, nothing written
EXIT_FAILED = 1     # the export ran and was refused or failed: nothing written


def _fail(msg: str, code: int = EXIT_USAGE) -> int:
    print(f"rajs-export: error: {msg}", file=sys.stderr)
    return code


def cmd_onnx(a: argparse.Namespace) -> int:
    try:
        check_output_file(a.output, create_parents=True)
    except OutputPathError as e:
        return _fail(f"-o: {e}")
    from export import onnx_export
    from train.policy import PolicyFileError, load
    try:
        policy = load(a.policy)
    except PolicyFileError as e:
        return _fail(f"--policy: {e}")
    model = onnx_export.to_onnx(policy, dynamo=not a.legacy)
    err = onnx_export.compare(policy, model)
    try:
        onnx_export.save(model, a.output)
    except OSError as e:
        return _fail(f"-o: {a.output}: cannot write: {e.strerror or e}", EXIT_FAILED)
    print(f"wrote {a.output} ({os.path.getsize(a.output)} bytes, opset "
          f"{model.opset_import[0].version}, {'legacy' if a.legacy else 'dynamo'} exporter); "
          f"onnxruntime vs torch: max abs difference {err:.3e}")
    return 0


def _model_info(policy_path: str | None, policy: object | None, graph: object, prefix: str) -> object:
    from export.cgen import ModelInfo, comment_safe
    if policy is None:
        return ModelInfo(description=f"ONNX graph sha256 {graph.sha256}",  # type: ignore[attr-defined]
                         lines=(f"producer: {comment_safe(graph.producer or 'unknown')}, "  # type: ignore[attr-defined]
                                f"opset {graph.opset}",),  # type: ignore[attr-defined]
                         command=f"rajs-export c --onnx MODEL.onnx -o DIR --prefix {prefix}")
    spec = policy.spec  # type: ignore[attr-defined]
    digest = hashlib.sha256(Path(policy_path).read_bytes()).hexdigest()  # type: ignore[arg-type]
    timing = spec.plant_config.get("timing", {})
    period = timing.get("control_period_s") if isinstance(timing, dict) else None
    if period is not None and (isinstance(period, bool) or not isinstance(period, (int, float))
                               or not (0 < period < float("inf"))):
        raise ValueError(f"{policy_path}: plant_config.timing.control_period_s must be a positive number, "
                         f"got {period!r}")
    am = spec.action_mode
    if am.incremental:
        outs = tuple(f"[{j}] delta {n}: the step function applies a' = clip(a + {am.k:g}*delta, -1, 1)"
                     for j, n in enumerate(("pitch gimbal", "yaw gimbal", "roll gimbal", "throttle")))
    else:
        outs = tuple(f"[{j}] {n} command, normalised, in [-{spec.action_clip:g}, {spec.action_clip:g}]"
                     for j, n in enumerate(("pitch gimbal", "yaw gimbal", "roll gimbal", "throttle")))
    names = tuple(spec.to_json()["obs_names"])
    names = tuple(n if not n.startswith("applied_") else f"currently applied {n[8:]} command, [-1, 1]" for n in names)
    return ModelInfo(
        description=(f"rajs policy '{comment_safe(spec.name, 64)}' (seed {comment_safe(spec.seed)}), "
                     f"policy file sha256 {digest}"),
        lines=(f"{spec.activation} MLP, hidden {list(spec.hidden)}, obs clip +-{spec.obs_clip:g} after "
               f"(obs - mean)/std, action clip +-{spec.action_clip:g}, action mode {am.mode}",
               "frame: origin on the ground at the target, y up, x north, z east; position/velocity of the base"),
        input_names=names, output_desc=outs + (
            ("range [-%g, %g] (clipped in the graph)" % (spec.action_clip, spec.action_clip)),),
        call_period=(f"{period:g} s (the plant's control period)" if period else "not given in the policy file"),
        command=f"rajs-export c --policy POLICY.pt -o DIR --prefix {prefix}")


def _plant_section(policy: object | None) -> dict | None:
    """What `rajs-eval c:DIR / pil:DIR` checks against the plant it flies (None for an ONNX export)."""
    if policy is None:
        return None
    from sim.terminal import ACTION_DIM, OBS_DIM
    pc = policy.spec.plant_config  # type: ignore[attr-defined]
    timing = pc.get("timing", {}) if isinstance(pc, dict) else {}
    return {"control_period_s": timing.get("control_period_s") if isinstance(timing, dict) else None,
            "obs_dim": OBS_DIM, "cmd_dim": ACTION_DIM,
            "config_sha256": hashlib.sha256(json.dumps(pc, sort_keys=True).encode()).hexdigest()}


def _estimate_line(est: object, budget_ms: float) -> str | None:
    from export import budget
    if est.ms_low is None and est.ms_high is None:  # type: ignore[attr-defined]
        return None
    lo = f"{est.ms_low:.4f}" if est.ms_low is not None else "?"  # type: ignore[attr-defined]
    hi = f"{est.ms_high:.4f}" if est.ms_high is not None else "?"  # type: ignore[attr-defined]
    how = []
    if est.mca_cycles is not None:  # type: ignore[attr-defined]
        how.append(f"lower bound: llvm-mca over the whole forward, {est.mca_cycles:.0f} cycles, L1 hits")  # type: ignore[attr-defined]
    if est.qemu_insns is not None:  # type: ignore[attr-defined]
        how.append(f"upper: qemu {est.qemu_insns} instructions x CPI {budget.CPI_RANGE[0]:g}..{budget.CPI_RANGE[1]:g}")  # type: ignore[attr-defined]
    return (f"Cortex-A53 @ {budget.CLOCK_HZ / 1e9:g} GHz estimate: {lo} .. {hi} ms per forward "
            f"({'; '.join(how)}); budget {budget_ms:g} ms")


def _footprint_line(fp: object) -> str:
    stack = []
    if fp.stack_forward is not None:  # type: ignore[attr-defined]
        stack.append(f"{fp.stack_forward} B (forward)")  # type: ignore[attr-defined]
    if fp.stack_step is not None:  # type: ignore[attr-defined]
        stack.append(f"{fp.stack_step} B (step)")  # type: ignore[attr-defined]
    return (f"footprint (aarch64 -O2): flash .text {fp.text} B + .rodata {fp.rodata} B; RAM .data {fp.data} B, "  # type: ignore[attr-defined]
            f".bss {fp.bss} B, stack {', '.join(stack) or 'not measured'}")


def cmd_c(a: argparse.Namespace) -> int:
    from export import budget, cbuild, cgen, graph as G, vectors
    from train.policy import PolicyFileError, load
    try:
        prefix = cgen.check_prefix(a.prefix)
    except ValueError as e:
        return _fail(str(e))
    try:
        check_output_dir(a.output)
    except OutputPathError as e:
        return _fail(f"-o: {e}")
    policy = None
    try:
        if a.policy:
            from export import onnx_export
            policy = load(a.policy)
            why = cgen.c_unsupported(policy.spec)
            if why:
                return _fail(f"--policy: {a.policy}: {why} (the network alone: rajs-export onnx)")
            g = G.read_model(onnx_export.to_onnx(policy, dynamo=not a.legacy_onnx))
            source = {"policy": {"name": Path(a.policy).name, "sha256": hashlib.sha256(
                Path(a.policy).read_bytes()).hexdigest()}}
        else:
            g = G.read_file(a.onnx)
            source = {"onnx": {"name": Path(a.onnx).name, "sha256": g.sha256}}
    except PolicyFileError as e:
        return _fail(f"--policy: {e}")
    except G.GraphError as e:
        return _fail(f"--onnx: {e}" if not a.policy else str(e))
    # The network itself, hashed canonically: the dynamo exporter's bytes vary with onnx/onnxscript
    # versions, the op list read from them does not (docs/export.md, "The manifest").
    source["graph"] = {"sha256": G.canonical_sha256(g), "producer": g.producer, "opset": g.opset}
    step = None
    if policy is not None:
        step = cgen.StepInfo.from_spec(policy.spec)
    try:
        files = cgen.render(g, prefix, _model_info(a.policy, policy, g, prefix), step)
    except ValueError as e:
        return _fail(str(e))
    mean = policy.obs_mean.numpy() if policy is not None else None
    std = policy.obs_std.numpy() if policy is not None else None
    x = vectors.inputs(g.in_dim, a.vectors, seed=1234, mean=mean, std=std, nonfinite=min(12, a.vectors // 10))
    files[f"{prefix}_testvec.h"] = vectors.testvec_header(g, prefix, x)

    # Build and measure in a scratch directory; the output directory is created and written only
    # once everything succeeded, so a refused or failed export leaves nothing behind.
    with tempfile.TemporaryDirectory(prefix="rajs-export-") as td:
        tmp = Path(td)
        try:
            for name, text in files.items():
                (tmp / name).write_text(text)
            missing = budget.tools_missing()
            est = budget.estimate(tmp, prefix, g)
            fp = budget.footprint(tmp, prefix)
            step_insns = None
            if step is not None and est.qemu_insns is not None:
                try:       # from the normalizer's mean observation: a typical mid-descent state
                    step_insns = budget.step_instructions(tmp, prefix, policy.obs_mean.numpy()[:OBS_DIM])
                except (RuntimeError, subprocess.TimeoutExpired) as e:
                    print(f"WARNING: step function not measured: {str(e).splitlines()[0] if str(e) else e!r}")
        except cbuild.BuildError as e:
            first = str(e).strip().splitlines()
            return _fail(f"the generated C failed to build (an exporter bug; please report it), nothing written: "
                         f"{first[0] if first else e}\n" + "\n".join(first[1:12]), EXIT_FAILED)
    print(f"network {g.in_dim} -> {g.out_dim}, {g.macs} multiply-adds, {len(g.ops)} ops")
    line = _estimate_line(est, a.budget_ms)
    if line:
        print(line)
    for s in est.skipped:
        print(f"WARNING: budget check incomplete: {s} not available ({', '.join(missing)} missing)")
    worst = est.ms_high if est.ms_high is not None else est.ms_low
    if worst is None:
        print("WARNING: budget check SKIPPED: no cross compiler / llvm-mca / qemu; the code is written unchecked")
    elif worst > a.budget_ms:
        return _fail(f"estimated {worst:.3f} ms per forward exceeds --budget-ms {a.budget_ms:g}; nothing written",
                     EXIT_FAILED)
    if step_insns is not None:
        print(f"step function: {step_insns:,.0f} A53 instructions per control period (mean of the first "
              f"{budget.STEP_REPEATS}): the forward's {est.qemu_insns:,} + {step_insns - est.qemu_insns:,.0f} for the "
              f"state checks{', input features' if step.features else ''} and the command update")
    if fp is not None:
        print(_footprint_line(fp))
    manifest = {
        "exporter": f"rajs-export {cgen.EXPORTER_VERSION}", "format_version": cgen.FORMAT_VERSION,
        "prefix": prefix, "source": source,
        "sizes": {"in_dim": g.in_dim, "out_dim": g.out_dim, "macs": g.macs,
                  "parameters": int(sum(np.asarray(getattr(o, "weight", np.zeros(0))).size +
                                        np.asarray(getattr(o, "bias", None) if getattr(o, "bias", None) is not None
                                                   else np.zeros(0)).size for o in g.ops)),
                  "ops": [getattr(o, "op", type(o).__name__) for o in g.ops]},
        "plant": _plant_section(policy),
        **({"features": list(policy.spec.features)} if policy is not None and policy.spec.features else {}),
        **({"guide_state_gains": dict(policy.spec.guide_state_gains)}
           if policy is not None and policy.spec.guide_state_gains else {}),
        "tile": cgen.TILE, "weights_sha256": cgen.weights_digest(g),
        "estimate_a53": {**est.to_dict(), "clock_hz": budget.CLOCK_HZ, "cpi_range": list(budget.CPI_RANGE),
                         "budget_ms": a.budget_ms, "step_insns": step_insns},
        "footprint_a53": fp.to_dict() if fp else None,
        "test_vectors": int(x.shape[0]),
        "files": {n: hashlib.sha256(t.encode()).hexdigest() for n, t in sorted(files.items())},
    }
    files[f"{prefix}_manifest.json"] = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    out = Path(a.output)
    created: list[str] = []
    written: list[Path] = []
    try:
        created = make_dirs(out)
        for name in sorted(files):
            data = files[name].encode()
            atomic_write(str(out / name), lambda f, d=data: f.write(d), suffix=Path(name).suffix)
            written.append(out / name)
    except OSError as e:
        if created:                     # a directory we made holds only what we wrote: take it back
            for p in written:
                p.unlink(missing_ok=True)
            remove_dirs(created)
        return _fail(f"-o: {out}: cannot write: {e.strerror or e}"
                     + ("" if created or not written else f" (after writing {', '.join(p.name for p in written)})"),
                     EXIT_FAILED)
    print(f"wrote {out}/{prefix}.h, {prefix}.c, {prefix}_testvec.h ({x.shape[0]} vectors), {prefix}_manifest.json")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rajs-export", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{onnx,c}")
    po = sub.add_parser("onnx", help="policy file -> one self-contained ONNX file",
                        description="Export a policy file as one self-contained ONNX file (weights embedded), "
                                    "checked with onnx.checker and against torch with onnxruntime.")
    po.add_argument("--policy", required=True, metavar="FILE", help="policy file to export (required)")
    po.add_argument("-o", "--output", required=True, metavar="FILE",
                    help="ONNX file to write, atomically; missing directories are created (required)")
    po.add_argument("--legacy", action="store_true",
                    help="use torch's legacy (TorchScript) exporter (default: the dynamo exporter)")
    pc = sub.add_parser("c", help="ONNX (or policy) -> NAME.h, NAME.c, test vectors, manifest",
                        description="Translate an ONNX graph (or a policy file, exported in memory) into "
                                    "dependency-free C99 with self-test vectors, a Cortex-A53 budget check "
                                    "and a manifest.")
    src = pc.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", metavar="FILE",
                     help="policy file: exported to ONNX in memory, plus the controller step function from its "
                          "metadata (exactly one of --policy / --onnx is required)")
    src.add_argument("--onnx", metavar="FILE",
                     help="ONNX file: the forward function only, no step function "
                          "(exactly one of --policy / --onnx is required)")
    pc.add_argument("-o", "--output", required=True, metavar="DIR",
                    help="directory for NAME.h, NAME.c, NAME_testvec.h, NAME_manifest.json; created if missing, "
                         "written only when the export succeeds (required)")
    pc.add_argument("--prefix", default="rajs_policy", metavar="NAME",
                    help="C identifier that prefixes every symbol, macro and file name (default: rajs_policy)")
    pc.add_argument("--budget-ms", type=float, default=10.0, metavar="MS",
                    help="refuse the export (exit 1, nothing written) when the Cortex-A53 estimate per forward "
                         "exceeds MS milliseconds (default: 10)")
    pc.add_argument("--vectors", type=int, default=1000, metavar="N",
                    help="self-test vectors to write into NAME_testvec.h (default: 1000)")
    pc.add_argument("--legacy-onnx", action="store_true",
                    help="with --policy only: go through torch's legacy exporter (default: the dynamo exporter)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.cmd == "c":
        if a.legacy_onnx and a.onnx:
            return _fail("--legacy-onnx applies only with --policy (an --onnx file is read as it is)")
        if a.vectors < 1:
            return _fail(f"--vectors: must be >= 1, got {a.vectors}")
        if not (math.isfinite(a.budget_ms) and a.budget_ms > 0):
            return _fail(f"--budget-ms: must be a positive number, got {a.budget_ms:g}")
    return cmd_onnx(a) if a.cmd == "onnx" else cmd_c(a)


if __name__ == "__main__":
    sys.exit(main())
