"""rajs-export: policy -> ONNX -> dependency-free C (docs/export.md).

    rajs-export onnx --policy PATH -o FILE [--legacy]
    rajs-export c (--policy PATH | --onnx FILE) -o DIR [--prefix NAME] [--budget-ms 10] [--vectors 1000]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np


def _fail(msg: str) -> int:
    print(f"rajs-export: error: {msg}", file=sys.stderr)
    return 1


def cmd_onnx(a: argparse.Namespace) -> int:
    from export import onnx_export
    from train.policy import PolicyFileError, load
    try:
        policy = load(a.policy)
    except PolicyFileError as e:
        return _fail(str(e))
    model = onnx_export.to_onnx(policy, dynamo=not a.legacy)
    err = onnx_export.compare(policy, model)
    onnx_export.save(model, a.output)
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


def cmd_c(a: argparse.Namespace) -> int:
    from export import budget, cbuild, cgen, graph as G, vectors
    from train.policy import PolicyFileError, load
    try:
        prefix = cgen.check_prefix(a.prefix)
    except ValueError as e:
        return _fail(str(e))
    policy = None
    try:
        if a.policy:
            from export import onnx_export
            policy = load(a.policy)
            g = G.read_model(onnx_export.to_onnx(policy, dynamo=not a.legacy_onnx))
            source = {"policy": {"name": Path(a.policy).name, "sha256": hashlib.sha256(
                Path(a.policy).read_bytes()).hexdigest()}}
        else:
            g = G.read_file(a.onnx)
            source = {"onnx": {"name": Path(a.onnx).name, "sha256": g.sha256}}
    except (PolicyFileError, G.GraphError) as e:
        return _fail(str(e))
    source["graph"] = {"sha256": g.sha256, "producer": g.producer, "opset": g.opset}
    step = None
    if policy is not None:
        am = policy.spec.action_mode
        step = cgen.StepInfo(am.incremental, am.k, am.reset_action, am.handover)
    try:
        files = cgen.render(g, prefix, _model_info(a.policy, policy, g, prefix), step)
    except ValueError as e:
        return _fail(str(e))
    mean = policy.obs_mean.numpy() if policy is not None else None
    std = policy.obs_std.numpy() if policy is not None else None
    x = vectors.inputs(g.in_dim, a.vectors, seed=1234, mean=mean, std=std, nonfinite=min(12, a.vectors // 10))
    files[f"{prefix}_testvec.h"] = vectors.testvec_header(g, prefix, x)

    out = Path(a.output)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=".rajs-export-"))
    try:
        for name, text in files.items():
            (tmp / name).write_text(text)
        missing = budget.tools_missing()
        est = budget.estimate(tmp, prefix, g)
        fp = budget.footprint(tmp, prefix)
        print(f"network {g.in_dim} -> {g.out_dim}, {g.macs} multiply-adds, {len(g.ops)} ops")
        if est.ms_low is not None or est.ms_high is not None:
            lo = f"{est.ms_low:.4f}" if est.ms_low is not None else "?"
            hi = f"{est.ms_high:.4f}" if est.ms_high is not None else "?"
            print(f"Cortex-A53 @ {budget.CLOCK_HZ / 1e9:g} GHz estimate: {lo} .. {hi} ms per forward "
                  f"(llvm-mca dense-loop lower bound {est.mca_cycles} cycles; qemu {est.qemu_insns} instructions "
                  f"x CPI {budget.CPI_RANGE[0]}..{budget.CPI_RANGE[1]}); budget {a.budget_ms} ms")
        for s in est.skipped:
            print(f"WARNING: budget check incomplete: {s} not available ({', '.join(missing)} missing)")
        worst = est.ms_high if est.ms_high is not None else est.ms_low
        if worst is None:
            print("WARNING: budget check SKIPPED: no cross compiler / llvm-mca / qemu; the code is written unchecked")
        elif worst > a.budget_ms:
            return _fail(f"estimated {worst:.3f} ms per forward exceeds --budget-ms {a.budget_ms}; nothing written")
        if fp is not None:
            print(f"footprint (aarch64 -O2): flash .text {fp.text} B + .rodata {fp.rodata} B; RAM .data {fp.data} B, "
                  f".bss {fp.bss} B, stack {fp.stack_forward} B (forward), {fp.stack_step} B (step)")
        manifest = {
            "exporter": f"rajs-export {cgen.EXPORTER_VERSION}", "format_version": cgen.FORMAT_VERSION,
            "prefix": prefix, "source": source,
            "sizes": {"in_dim": g.in_dim, "out_dim": g.out_dim, "macs": g.macs,
                      "parameters": int(sum(np.asarray(getattr(o, "weight", np.zeros(0))).size +
                                            np.asarray(getattr(o, "bias", None) if getattr(o, "bias", None) is not None
                                                       else np.zeros(0)).size for o in g.ops)),
                      "ops": [getattr(o, "op", type(o).__name__) for o in g.ops]},
            "tile": cgen.TILE, "weights_sha256": cgen.weights_digest(g),
            "estimate_a53": {**est.to_dict(), "clock_hz": budget.CLOCK_HZ, "cpi_range": list(budget.CPI_RANGE),
                             "budget_ms": a.budget_ms},
            "footprint_a53": fp.to_dict() if fp else None,
            "test_vectors": int(x.shape[0]),
            "files": {n: hashlib.sha256(t.encode()).hexdigest() for n, t in sorted(files.items())},
        }
        (tmp / f"{prefix}_manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        for name in sorted(os.listdir(tmp)):
            os.replace(tmp / name, out / name)
    except cbuild.BuildError as e:
        first = str(e).strip().splitlines()
        return _fail(f"the generated C failed to build (an exporter bug; please report it), nothing written: "
                     f"{first[0] if first else e}\n" + "\n".join(first[1:12]))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {out}/{prefix}.h, {prefix}.c, {prefix}_testvec.h ({x.shape[0]} vectors), {prefix}_manifest.json")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rajs-export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    po = sub.add_parser("onnx", help="policy file -> self-contained ONNX")
    po.add_argument("--policy", required=True)
    po.add_argument("-o", "--output", required=True)
    po.add_argument("--legacy", action="store_true", help="use torch's legacy (TorchScript) exporter")
    pc = sub.add_parser("c", help="ONNX (or policy) -> NAME.h, NAME.c, test vectors, manifest")
    src = pc.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy")
    src.add_argument("--onnx")
    pc.add_argument("-o", "--output", required=True)
    pc.add_argument("--prefix", default="rajs_policy")
    pc.add_argument("--budget-ms", type=float, default=10.0)
    pc.add_argument("--vectors", type=int, default=1000, help="self-test vectors to write (default 1000)")
    pc.add_argument("--legacy-onnx", action="store_true", help="with --policy: go through the legacy exporter")
    a = p.parse_args(argv)
    if a.cmd == "c" and a.vectors < 1:
        return _fail("--vectors must be >= 1")
    return cmd_onnx(a) if a.cmd == "onnx" else cmd_c(a)


if __name__ == "__main__":
    sys.exit(main())
