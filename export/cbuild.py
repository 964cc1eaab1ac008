"""Build the generated C (host shared library for cffi, or a vector runner for host/qemu) and run it."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror")
A53 = ("-mcpu=cortex-a53", "-mfix-cortex-a53-835769")
QEMU_SYSROOT = "/usr/aarch64-linux-gnu"


class BuildError(RuntimeError):
    pass


@dataclass(frozen=True)
class Compiler:
    """A C compiler invocation: cc plus target flags (e.g. clang --target=aarch64-linux-gnu)."""

    name: str                       # label for reports
    cmd: tuple[str, ...]            # e.g. ("gcc",) or ("clang", "--target=aarch64-linux-gnu")
    aarch64: bool = False
    flags: tuple[str, ...] = field(default=())

    def available(self) -> bool:
        return shutil.which(self.cmd[0]) is not None


def host_gcc(*flags: str) -> Compiler:
    return Compiler("gcc " + " ".join(flags), ("gcc",), False, flags)


def host_clang(*flags: str) -> Compiler:
    return Compiler("clang " + " ".join(flags), ("clang",), False, flags)


def a53_gcc(*flags: str) -> Compiler:
    return Compiler("aarch64 gcc " + " ".join(flags), ("aarch64-linux-gnu-gcc",), True, A53 + flags)


def a53_clang(*flags: str) -> Compiler:
    return Compiler("aarch64 clang " + " ".join(flags), ("clang", "--target=aarch64-linux-gnu"), True, A53 + flags)


def qemu_cmd() -> list[str]:
    return ["qemu-aarch64", "-cpu", "cortex-a53", "-L", QEMU_SYSROOT]


def _render_harness(template: str, prefix: str, step: bool) -> str:
    env = jinja2.Environment(loader=jinja2.PackageLoader("export", "templates"), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True)
    return env.get_template(template).render(P=prefix, P_U=prefix.upper(), step=step)


def run(cmd: list[str], **kw: Any) -> subprocess.CompletedProcess[str]:
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if p.returncode != 0:
        raise BuildError(f"command failed ({p.returncode}): {' '.join(cmd)}\n{p.stdout}{p.stderr}")
    return p


def compile_object(cc: Compiler, src: Path, out: Path, extra: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """extra (e.g. STRICT) comes before cc.flags, so a -std=... in cc.flags wins over STRICT's -std=c99."""
    return run([*cc.cmd, *extra, *cc.flags, "-c", str(src), "-o", str(out)])


def build_shared(src_dir: Path, prefix: str, out: Path, cc: Compiler | None = None, step: bool = False) -> Path:
    """NAME.c (strict flags) + the batch harness into a shared library for cffi."""
    cc = cc or host_gcc("-O2")
    out.parent.mkdir(parents=True, exist_ok=True)
    h = out.parent / f"{prefix}_batch.c"
    h.write_text(_render_harness("harness_batch.c.j2", prefix, step))
    run([*cc.cmd, *cc.flags, "-fPIC", "-shared", "-I", str(src_dir), str(src_dir / f"{prefix}.c"), str(h),
         "-o", str(out)])
    return out


def build_vecrun(src_dir: Path, prefix: str, out: Path, cc: Compiler, harness: str = "harness_vecrun.c.j2",
                 step: bool = False) -> Path:
    """Static runner of the generated code (the vector runner, or another harness template such as
    harness_pil.c.j2); the generated code is compiled with the strict flags, the harness without."""
    out.parent.mkdir(parents=True, exist_ok=True)
    obj = out.with_suffix(".policy.o")
    compile_object(cc, src_dir / f"{prefix}.c", obj, STRICT)
    h = out.parent / f"{out.name}_main.c"
    h.write_text(_render_harness(harness, prefix, step))
    run([*cc.cmd, *cc.flags, "-static", "-I", str(src_dir), str(h), str(obj), "-o", str(out)])
    return out


def run_vecrun(exe: Path, x: np.ndarray, out_dim: int, aarch64: bool, timeout: float = 600) -> tuple[np.ndarray, np.ndarray]:
    x = np.ascontiguousarray(x, dtype=np.float32)
    with tempfile.TemporaryDirectory() as td:
        fi, fo = Path(td) / "in.bin", Path(td) / "out.bin"
        x.tofile(fi)
        run([*(qemu_cmd() if aarch64 else []), str(exe), str(fi), str(fo)], timeout=timeout)
        raw = fo.read_bytes()
    n = x.shape[0]
    y = np.frombuffer(raw[: 4 * n * out_dim], dtype=np.float32).reshape(n, out_dim)
    rc = np.frombuffer(raw[4 * n * out_dim:], dtype=np.int32)
    return y.copy(), rc.copy()


def feature_state_dim(src_dir: Path, prefix: str) -> int:
    """NAME_FEAT_STATE_DIM of a generated header (0 for a step function without input features)."""
    import re
    m = re.search(rf"#define {prefix.upper()}_FEAT_STATE_DIM (\d+)", (Path(src_dir) / f"{prefix}.h").read_text())
    return int(m.group(1)) if m else 0


class HostLib:
    """The host build loaded through cffi (ABI mode): forward over batches, and the controller step."""

    def __init__(self, so: Path, prefix: str, in_dim: int, out_dim: int, step: bool = False,
                 obs_dim: int = 13, cmd_dim: int = 4, feat_dim: int = 0) -> None:
        import cffi
        self.ffi = cffi.FFI()
        P = prefix
        cdef = (f"int {P}_forward(const float *in, float *out);\n"
                f"long {P}_forward_batch(const float *in, float *out, int *rc, long n);\n")
        if step:
            feat = f" float feat[{feat_dim}];" if feat_dim else ""
            cdef += (f"typedef struct {{ float applied[{cmd_dim}];{feat} }} {P}_state;\n"
                     f"void {P}_reset({P}_state *s);\n"
                     f"int {P}_handover({P}_state *s, const float *guide);\n"
                     f"int {P}_step({P}_state *s, const float *obs, float *cmd);\n"
                     f"void {P}_reset_batch({P}_state *s, const unsigned char *mask, long n);\n"
                     f"void {P}_step_batch({P}_state *s, const float *obs, float *cmd, int *rc, "
                     f"const unsigned char *active, long n);\n")
        self.ffi.cdef(cdef)
        self.lib = self.ffi.dlopen(str(so))
        self.P, self.in_dim, self.out_dim, self.obs_dim, self.cmd_dim = P, in_dim, out_dim, obs_dim, cmd_dim

    def _ptr(self, a: np.ndarray, ctype: str) -> Any:
        return self.ffi.cast(ctype, self.ffi.from_buffer(a))

    def forward_batch(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.ascontiguousarray(x, dtype=np.float32)
        assert x.ndim == 2 and x.shape[1] == self.in_dim
        y = np.zeros((x.shape[0], self.out_dim), np.float32)
        rc = np.zeros(x.shape[0], np.int32)
        getattr(self.lib, f"{self.P}_forward_batch")(self._ptr(x, "float *"), self._ptr(y, "float *"),
                                                     self._ptr(rc, "int *"), x.shape[0])
        return y, rc

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        x = np.ascontiguousarray(x, dtype=np.float32).reshape(self.in_dim)
        y = np.zeros(self.out_dim, np.float32)
        rc = getattr(self.lib, f"{self.P}_forward")(self._ptr(x, "float *"), self._ptr(y, "float *"))
        return y, int(rc)

    def new_states(self, n: int) -> Any:
        return self.ffi.new(f"{self.P}_state[{n}]")

    def reset(self, states: Any, mask: np.ndarray) -> None:
        m = np.ascontiguousarray(mask, dtype=np.uint8)
        getattr(self.lib, f"{self.P}_reset_batch")(states, self._ptr(m, "unsigned char *"), m.shape[0])

    def handover(self, states: Any, guide: np.ndarray) -> np.ndarray:
        """NAME_handover on states[i] with guide[i] for each row; returns the return codes."""
        guide = np.ascontiguousarray(guide, dtype=np.float32)
        fn = getattr(self.lib, f"{self.P}_handover")
        return np.array([fn(states + i, self._ptr(guide[i], "float *")) for i in range(guide.shape[0])], np.int32)

    def applied(self, states: Any, n: int) -> np.ndarray:
        return np.array([list(states[i].applied) for i in range(n)], np.float32).reshape(n, self.cmd_dim)

    def step(self, states: Any, obs: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        n = obs.shape[0]
        cmd = np.zeros((n, self.cmd_dim), np.float32)
        rc = np.zeros(n, np.int32)
        act = np.ascontiguousarray(active, dtype=np.uint8)
        getattr(self.lib, f"{self.P}_step_batch")(states, self._ptr(obs, "float *"), self._ptr(cmd, "float *"),
                                                  self._ptr(rc, "int *"), self._ptr(act, "unsigned char *"), n)
        return cmd, rc
