"""Cortex-A53 latency and footprint estimates for the generated C, over the whole forward.

Both methods start from the same measurement: the aarch64 gcc -O2 build of the real generated code runs
one forward under qemu-aarch64, whose translation-block log (-d in_asm,exec,nochain) gives every
executed block in order; the blocks inside the generated functions (NAME_forward, its dense kernels,
the inlined activations: input checks, every layer, output checks) expand into the executed
instruction stream (`forward_trace`).
- Lower bound: llvm-mca -mcpu=cortex-a53 over that whole stream, once through. It models the A53's
  in-order dual issue, latencies and pipes, but every load as an L1 hit: the weights (279 KiB) do not
  fit the A53's 32 KiB L1 data cache, so the real forward is slower by the cost of streaming them.
- Upper estimate: the stream's instruction count times a cycles-per-instruction range (CPI_RANGE).
Both at CLOCK_HZ. The step function (NAME_step) adds its state checks, input features and the clip and
increment of 4 commands to a forward: `step_instructions` counts a whole step the same way.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from export import cbuild
from export.graph import Dense, Graph

CLOCK_HZ = 1.2e9
CPI_RANGE = (1.0, 2.5)   # in-order dual issue, L1 hits .. L2-fed weight stream (assumption, docs/export.md)
A53_CC = "aarch64-linux-gnu-gcc"


@dataclass(frozen=True)
class Estimate:
    mca_cycles: float | None          # lower bound: llvm-mca over the whole forward's executed stream
    qemu_insns: int | None            # executed instructions per forward (the same stream's length)
    cycles_low: float | None
    cycles_high: float | None
    ms_low: float | None
    ms_high: float | None
    skipped: tuple[str, ...]          # why a method could not run

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Footprint:
    text: int
    rodata: int
    data: int
    bss: int
    stack_forward: int | None         # forward's frame plus its deepest callee
    stack_step: int | None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def tools_missing() -> list[str]:
    return [t for t in (A53_CC, "aarch64-linux-gnu-objdump", "aarch64-linux-gnu-nm", "llvm-mca", "qemu-aarch64")
            if shutil.which(t) is None]


def _symbol_ranges(exe: Path, keep) -> list[tuple[int, int]]:
    """Address ranges [start, end) of the functions of a static executable whose name keep() accepts."""
    out = cbuild.run(["aarch64-linux-gnu-nm", "-S", "--defined-only", str(exe)]).stdout
    ranges = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2].lower() == "t" and keep(parts[3]):
            start, size = int(parts[0], 16), int(parts[1], 16)
            ranges.append((start, start + size))
    return ranges


def _disassembly(exe: Path) -> dict[int, str]:
    """address -> instruction text (GNU syntax) that llvm-mca reads; branch and literal targets become
    a local label (their timing does not depend on where they point)."""
    out = cbuild.run(["aarch64-linux-gnu-objdump", "-d", "--no-show-raw-insn", str(exe)]).stdout
    insns = {}
    for line in out.splitlines():
        m = re.match(r"^\s+([0-9a-f]+):\s+(\S+)\s*(.*)$", line)
        if not m:
            continue
        op, args = m.group(2), m.group(3).split("//")[0].strip()
        if "<" in args:
            args = re.sub(r"(#?0x)?[0-9a-f]+ <[^>]*>", "L0", args)
        insns[int(m.group(1), 16)] = f"{op}\t{args}" if args else op
    return insns


def executed_trace(exe: Path, keep, args: list[str], work: Path) -> list[str]:
    """The instructions a static aarch64 executable runs under qemu inside the functions keep(name)
    accepts, in execution order, from qemu's translation-block log (each executed block expanded into
    its instructions)."""
    log = work / f"{exe.name}.trace.log"
    cbuild.run([*cbuild.qemu_cmd(), "-d", "in_asm,exec,nochain", "-D", str(log), str(exe), *args], timeout=300)
    text = log.read_text(errors="replace")
    blocks: dict[int, list[int]] = {}
    cur: list[int] | None = None
    for line in text.splitlines():
        if line.startswith("IN:"):
            cur = None
            continue
        m = re.match(r"^0x([0-9a-f]+):\s+[0-9a-f]{8}\s", line)
        if m:
            addr = int(m.group(1), 16)
            if cur is None:
                cur = blocks.setdefault(addr, [])
                cur.clear()
            cur.append(addr)
    ranges = _symbol_ranges(exe, keep)
    dis = _disassembly(exe)
    trace: list[str] = []
    for m in re.finditer(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/", text, re.M):
        start = int(m.group(1), 16)
        if any(a <= start < b for a, b in ranges):
            if start not in blocks:
                raise RuntimeError(f"qemu trace of {exe.name}: block 0x{start:x} executed but never disassembled")
            for a in blocks[start]:
                if a not in dis:
                    raise RuntimeError(f"qemu trace of {exe.name}: no disassembly for 0x{a:x}")
                trace.append(dis[a])
    log.unlink()
    if not ranges or not trace:
        raise RuntimeError(f"qemu trace of {exe.name}: no executed instructions found in the measured functions "
                           f"(unexpected qemu -d log or nm output)")
    return trace


def forward_trace(src_dir: Path, prefix: str, in_dim: int, work: Path, cc: "cbuild.Compiler | None" = None
                  ) -> list[str]:
    """The instructions one NAME_forward executes (with its kernels and inlined activations), in order.
    The input is all zeros: the forward has no data-dependent branches except the input and output
    checks, which pass."""
    exe = cbuild.build_vecrun(src_dir, prefix, work / "trace_a53", cc or cbuild.a53_gcc("-O2"))
    vec = work / "zero.bin"
    np.zeros((1, in_dim), np.float32).tofile(vec)
    return executed_trace(exe, lambda name: name.startswith(f"{prefix}_"), ["--repeat", "1", str(vec)], work)


STEP_REPEATS = 4
"""Control periods traced for the step function's cost (the mean per period is reported)."""


def step_instructions(src_dir: Path, prefix: str, obs: np.ndarray, cc: "cbuild.Compiler | None" = None) -> float | None:
    """Mean aarch64 instructions per NAME_step call (the forward included) over one vehicle's first
    STEP_REPEATS control periods from `obs`, counted like the forward's; None without the tools."""
    if not (shutil.which(A53_CC) and all(shutil.which(t) for t in ("aarch64-linux-gnu-objdump", "aarch64-linux-gnu-nm",
                                                                   "qemu-aarch64"))):
        return None
    with tempfile.TemporaryDirectory() as td:
        work = Path(td)
        exe = cbuild.build_vecrun(src_dir, prefix, work / "step_a53", cc or cbuild.a53_gcc("-O2"),
                                  harness="harness_step.c.j2", step=True)
        vec = work / "obs.bin"
        np.asarray(obs, np.float32).tofile(vec)
        trace = executed_trace(exe, lambda name: name.startswith(f"{prefix}_") and name != f"{prefix}_reset",
                               [str(STEP_REPEATS), str(vec)], work)
    return len(trace) / STEP_REPEATS


def trace_mca_cycles(trace: list[str]) -> int:
    """llvm-mca (Cortex-A53 model) over a whole executed instruction stream, once through."""
    p = subprocess.run(["llvm-mca", "-mtriple=aarch64-linux-gnu", "-mcpu=cortex-a53", "-iterations=1"],
                       input="L0:\n" + "\n".join(trace) + "\n", capture_output=True, text=True)
    m = re.search(r"Total Cycles:\s+(\d+)", p.stdout)
    if p.returncode != 0 or not m:
        raise RuntimeError(f"llvm-mca failed on the trace: {(p.stderr or p.stdout)[:400]}")
    return int(m.group(1))


def estimate(src_dir: Path, prefix: str, graph: Graph, cc: "cbuild.Compiler | None" = None) -> Estimate:
    skipped = []
    mca, insns = None, None
    tools = ("aarch64-linux-gnu-objdump", "aarch64-linux-gnu-nm", "qemu-aarch64")
    if shutil.which(A53_CC) and all(shutil.which(t) for t in tools):
        try:
            with tempfile.TemporaryDirectory() as td:
                trace = forward_trace(src_dir, prefix, graph.in_dim, Path(td), cc)
            insns = len(trace)
            if shutil.which("llvm-mca"):
                mca = trace_mca_cycles(trace)
            else:
                skipped.append("llvm-mca lower bound: needs llvm-mca")
        except (RuntimeError, subprocess.TimeoutExpired) as e:       # never a silent 0 ms estimate
            insns, mca = None, None
            skipped.append(f"qemu trace of the forward failed: {str(e).splitlines()[0] if str(e) else e!r}")
    else:
        skipped.append(f"qemu trace of the forward: needs {A53_CC}, {', '.join(tools)}")
    lo = mca if mca is not None else (insns * CPI_RANGE[0] if insns is not None else None)
    hi = insns * CPI_RANGE[1] if insns is not None else None
    ms = (lambda c: None if c is None else c / CLOCK_HZ * 1e3)
    return Estimate(mca, insns, lo, hi, ms(lo), ms(hi), tuple(skipped))


def footprint(src_dir: Path, prefix: str) -> Footprint | None:
    """Sections of the aarch64 -O2 object, and stack from -fstack-usage."""
    size_tool = "aarch64-linux-gnu-size"
    if not (shutil.which(A53_CC) and shutil.which(size_tool)):
        return None
    with tempfile.TemporaryDirectory() as td:
        obj = Path(td) / f"{prefix}.o"
        cbuild.run([A53_CC, *cbuild.A53, "-O2", "-fstack-usage", "-c", str(src_dir / f"{prefix}.c"), "-o", str(obj)])
        out = cbuild.run([size_tool, "-A", str(obj)]).stdout
        sec: dict[str, int] = {}
        for line in out.splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
                key = parts[0].split(".")[1]
                sec[key] = sec.get(key, 0) + int(parts[1])
        frames: dict[str, int] = {}
        for line in obj.with_suffix(".su").read_text().splitlines():
            loc, nbytes, _ = line.rsplit("\t", 2)
            frames[loc.rsplit(":", 1)[-1]] = int(nbytes)
    callees = max((v for k, v in frames.items() if "_dense" in k or k.endswith("_tanh")), default=0)
    fwd = frames.get(f"{prefix}_forward")
    step = frames.get(f"{prefix}_step")
    return Footprint(text=sec.get("text", 0), rodata=sec.get("rodata", 0), data=sec.get("data", 0),
                     bss=sec.get("bss", 0), stack_forward=None if fwd is None else fwd + callees,
                     stack_step=None if step is None or fwd is None else step + fwd + callees)
