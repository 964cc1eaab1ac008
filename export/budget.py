"""Cortex-A53 latency and footprint estimates for the generated C, bracketing the truth by two methods.

Lower bound: llvm-mca -mcpu=cortex-a53 over the aarch64 gcc -O2 assembly of each dense kernel's inner
loop, times its trip count (assumes every load hits L1, which 279 KiB of weights cannot).
Upper estimate: aarch64 instructions executed per forward, counted under qemu-aarch64 from its
translation-block log (-d in_asm,exec,nochain: each executed block, times its instruction count),
times a cycles-per-instruction range; both converted at the clock below.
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
    mca_cycles: float | None          # lower bound, dense kernels only
    qemu_insns: int | None            # executed instructions per forward
    cycles_low: float | None
    cycles_high: float | None
    ms_low: float | None
    ms_high: float | None
    kernel_cycles_per_iter: dict[str, float]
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
    return [t for t in (A53_CC, "llvm-mca", "qemu-aarch64") if shutil.which(t) is None]


def _functions(asm: str) -> dict[str, list[str]]:
    funcs: dict[str, list[str]] = {}
    cur: list[str] | None = None
    for line in asm.splitlines():
        m = re.match(r"^([A-Za-z_][\w.]*):\s*$", line)
        if m and not m.group(1).startswith("."):
            cur = funcs.setdefault(m.group(1), [])
            continue
        if cur is not None:
            cur.append(line)
    return funcs


def innermost_loop(lines: list[str]) -> list[str]:
    """The shortest label..backward-branch span: the inner loop of a kernel."""
    labels = {}
    best: tuple[int, int] | None = None
    for i, line in enumerate(lines):
        m = re.match(r"^(\.L\w+):", line)
        if m:
            labels[m.group(1)] = i
            continue
        m = re.match(r"^\s+(b(?:\.?[a-z]{2})?|cbnz|cbz|tbnz|tbz)\s+.*?(\.L\w+)\s*$", line)
        if m and m.group(2) in labels:
            start = labels[m.group(2)]
            if best is None or i - start < best[1] - best[0]:
                best = (start, i)
    if best is None:
        return []
    body = [ln for ln in lines[best[0] + 1: best[1] + 1]
            if ln.strip() and not ln.strip().startswith(".") and not re.match(r"^\.L\w+:", ln)]
    return body


def mca_cycles_per_iter(body: list[str], iterations: int = 200) -> float:
    p = subprocess.run(["llvm-mca", "-mtriple=aarch64-linux-gnu", "-mcpu=cortex-a53", f"-iterations={iterations}"],
                       input="\n".join(body) + "\n", capture_output=True, text=True, check=True)
    m = re.search(r"Total Cycles:\s+(\d+)", p.stdout)
    if not m:
        raise RuntimeError(f"llvm-mca: no cycle count in output:\n{p.stdout[:400]}")
    return int(m.group(1)) / iterations


def mca_estimate(src_dir: Path, prefix: str, graph: Graph, work: Path) -> tuple[float, dict[str, float]]:
    asm_path = work / "a53.s"
    cbuild.run([A53_CC, *cbuild.A53, "-O2", "-S", str(src_dir / f"{prefix}.c"), "-o", str(asm_path)])
    per_width: dict[int, float] = {}
    for name, lines in _functions(asm_path.read_text()).items():
        m = re.match(rf"^{re.escape(prefix)}_dense(\d+)(\..*)?$", name)
        if m:
            body = innermost_loop(lines)
            if not body:
                raise RuntimeError(f"{name}: no inner loop found in the assembly")
            w = int(m.group(1))
            per_width[w] = max(per_width.get(w, 0.0), mca_cycles_per_iter(body))
    from export.cgen import TILE
    total = 0.0
    for op in graph.ops:
        if isinstance(op, Dense):
            full, rem = divmod(op.n_out, TILE)
            total += full * op.n_in * per_width[TILE] if full else 0.0
            total += op.n_in * per_width[rem] if rem else 0.0
    return total, {f"dense{w}": c for w, c in sorted(per_width.items())}


def _count_log(log: str) -> int:
    sizes: dict[int, int] = {}
    cur_start, cur_n = None, 0
    for line in log.splitlines():
        if line.startswith("IN:"):
            cur_start, cur_n = None, 0
            continue
        m = re.match(r"^0x([0-9a-f]+):\s+[0-9a-f]{8}\s", line)
        if m:
            if cur_start is None:
                cur_start = int(m.group(1), 16)
            cur_n += 1
            sizes[cur_start] = cur_n
    total = 0
    for m in re.finditer(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/", log, re.M):
        total += sizes.get(int(m.group(1), 16), 0)
    return total


def qemu_insns(src_dir: Path, prefix: str, in_dim: int, work: Path) -> int:
    """Executed instructions per forward: count(R=3) − count(R=1), halved (start-up cancels)."""
    exe = cbuild.build_vecrun(src_dir, prefix, work / "vecrun_a53", cbuild.a53_gcc("-O2"))
    vec = work / "one.bin"
    np.zeros((1, in_dim), np.float32).tofile(vec)
    counts = []
    for reps in (1, 3):
        log = work / f"qemu{reps}.log"
        cbuild.run([*cbuild.qemu_cmd(), "-d", "in_asm,exec,nochain", "-D", str(log), str(exe), "--repeat",
                    str(reps), str(vec)], timeout=300)
        counts.append(_count_log(log.read_text(errors="replace")))
    return (counts[1] - counts[0]) // 2


def estimate(src_dir: Path, prefix: str, graph: Graph) -> Estimate:
    skipped = []
    mca, per_iter, insns = None, {}, None
    with tempfile.TemporaryDirectory() as td:
        work = Path(td)
        if shutil.which(A53_CC) and shutil.which("llvm-mca"):
            mca, per_iter = mca_estimate(src_dir, prefix, graph, work)
        else:
            skipped.append(f"llvm-mca lower bound: needs {A53_CC} and llvm-mca")
        if shutil.which(A53_CC) and shutil.which("qemu-aarch64"):
            insns = qemu_insns(src_dir, prefix, graph.in_dim, work)
        else:
            skipped.append(f"qemu instruction count: needs {A53_CC} and qemu-aarch64")
    lo = mca if mca is not None else (insns * CPI_RANGE[0] if insns is not None else None)
    hi = insns * CPI_RANGE[1] if insns is not None else None
    ms = (lambda c: None if c is None else c / CLOCK_HZ * 1e3)
    return Estimate(mca, insns, lo, hi, ms(lo), ms(hi), per_iter, tuple(skipped))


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
