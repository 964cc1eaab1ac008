"""Controllers in the loop for `rajs-eval`: the generated C flying the plant.

- `c:DIR`      the folder `rajs-export c` wrote, built for this host and called through cffi (software
               in the loop): each control period the plant's observation goes in as float32, the C step
               function (NAME_step, which applies the increments of an incremental policy itself) returns
               the command.
- `pil:DIR`    the same folder cross-compiled for aarch64 (`-mcpu=cortex-a53`, static) and run under
               `qemu-aarch64 -cpu cortex-a53` as a separate process; every control period the plant sends
               the observations over a pipe and waits for the commands (the harness is
               templates/harness_pil.c.j2). Our stand-in for the paper's hardware-in-the-loop test. Each
               exchange is due within one control period: the exchanges answered later are counted
               (`over_deadline` in the statistics; qemu on a shared machine is no real-time target), and
               one unanswered for PIL_HANG_PERIODS periods stops the run with "hung" (a dead process with
               its exit status), reported as a PIL failure, not a policy one.
               Rows are sent in exchanges of at most PIL_ROWS controllers, each a vehicle of its own.
- `golden:FILE` the torch golden reference (`export.golden`) of a policy file's graph: the specification
               the C is checked against, flying the plant, so that C and PIL episodes can be compared
               with it bit for bit.

This module sits in export/, the top of the import chain (sim ← train ← export), because it needs all
three: the plant's evaluation (sim), the policy file (train) and the C (export).
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import json
import os
import selectors
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from export import cbuild

PIL_ROWS = 64                  # controllers per exchange with the PIL process (each answered in one period)
PIL_MAX_ROWS = 8192            # controllers one PIL process holds (the harness's state array)
PIL_START_S = 10.0             # allowance for qemu's start-up before the first reply
PIL_HANG_PERIODS = 10          # an exchange unanswered this many control periods means a hung process


class LoopError(ValueError):
    """A controller folder or file that cannot fly the plant; the message names it and the problem."""


class PILError(RuntimeError):
    """The PIL process crashed, hung or answered garbage (a PIL failure, not a policy failure)."""


@dataclass(frozen=True)
class CFolder:
    path: Path
    prefix: str
    manifest: dict
    digest: str                       # of the .c and .h, for build caching


def read_folder(spec: str, config) -> CFolder:
    """Validate a `rajs-export c` folder for flying `config`'s plant (LoopError names what is wrong)."""
    kind, _, name = spec.partition(":")
    d = Path(name)
    if not name or not d.is_dir():
        raise LoopError(f"--policy {kind}:DIR: {name or '(empty)'} is not a directory")
    manifests = sorted(d.glob("*_manifest.json"))
    if len(manifests) != 1:
        raise LoopError(f"--policy {kind}:{name}: expected one NAME_manifest.json (the folder `rajs-export c` "
                        f"writes), found {len(manifests)}")
    try:
        manifest = json.loads(manifests[0].read_text())
        prefix = manifest["prefix"]
        files = manifest["files"]
        plant = manifest.get("plant") or {}
        if not (isinstance(prefix, str) and isinstance(files, dict) and isinstance(plant, dict)
                and isinstance(plant.get("control_period_s", 0.0), (int, float))):
            raise TypeError("prefix, files or plant of the wrong type")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise LoopError(f"--policy {kind}:{name}: {manifests[0].name} is not a rajs-export manifest ({e})") from None
    h = hashlib.sha256()
    for fname in (f"{prefix}.c", f"{prefix}.h"):
        p = d / fname
        if not p.is_file():
            raise LoopError(f"--policy {kind}:{name}: {fname} is missing")
        text = p.read_text()
        if files.get(fname) != hashlib.sha256(text.encode()).hexdigest():
            raise LoopError(f"--policy {kind}:{name}: {fname} does not match its manifest (edited after the export?)")
        h.update(text.encode())
    if f"{prefix}_step(" not in (d / f"{prefix}.h").read_text():
        raise LoopError(f"--policy {kind}:{name}: the C has no step function (exported from an ONNX graph); "
                        f"export it from the policy file: rajs-export c --policy FILE -o DIR")
    period = plant.get("control_period_s")
    if period is not None and abs(period - config.timing.control_period_s) > 1e-12:
        raise LoopError(f"--policy {kind}:{name}: exported for a {period:g} s control period, the plant runs at "
                        f"{config.timing.control_period_s:g} s")
    if plant.get("obs_dim") not in (None, 13) or plant.get("cmd_dim") not in (None, 4):
        raise LoopError(f"--policy {kind}:{name}: made for another plant (observations {plant.get('obs_dim')}, "
                        f"commands {plant.get('cmd_dim')}; this plant has 13 and 4)")
    return CFolder(d.resolve(), prefix, manifest, h.hexdigest())


def _scratch() -> Path:
    d = Path(tempfile.mkdtemp(prefix="rajs-loop-"))
    atexit.register(shutil.rmtree, d, True)
    return d


@functools.lru_cache(maxsize=8)
def _host_lib(path: str, prefix: str, digest: str) -> cbuild.HostLib:
    so = cbuild.build_shared(Path(path), prefix, _scratch() / f"lib{prefix}.so", step=True)
    return cbuild.HostLib(so, prefix, 0, 0, step=True, feat_dim=cbuild.feature_state_dim(Path(path), prefix))


@functools.lru_cache(maxsize=8)
def _pil_exe(path: str, prefix: str, digest: str) -> str:
    out = _scratch() / f"{prefix}_pil"
    return str(cbuild.build_vecrun(Path(path), prefix, out, cbuild.a53_gcc("-O2"), "harness_pil.c.j2", step=True))


class _ReturnCodes:
    """Counts NAME_step's return code per control step of the episodes still running (the evaluation
    says which with set_running before each act), so a non-zero code is reported, not lost."""

    _running: np.ndarray | None = None

    def set_running(self, running: np.ndarray) -> None:
        self._running = np.asarray(running, dtype=bool)

    def _count(self, rc: np.ndarray) -> None:
        if not hasattr(self, "_codes"):
            self._codes: dict[int, int] = {}
        rc = np.asarray(rc).reshape(-1)
        if self._running is not None:
            rc = rc[self._running]
        for code, k in zip(*np.unique(rc, return_counts=True)):
            self._codes[int(code)] = self._codes.get(int(code), 0) + int(k)

    def return_codes(self) -> dict[int, int]:
        return dict(getattr(self, "_codes", {}))


class CController(_ReturnCodes):
    """The generated step function on this host (cffi): one NAME_state per environment."""

    privileged = False

    def __init__(self, lib: cbuild.HostLib, n: int) -> None:
        self.lib, self.n = lib, n
        self.states = lib.new_states(n)
        lib.reset(self.states, np.ones(n, bool))
        self.active = np.ones(n, dtype=bool)

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        mask = np.zeros(self.n, bool)
        mask[slice(None) if env_indices is None else env_indices] = True
        self.lib.reset(self.states, mask)

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the environments `keep` (in that order), each with its NAME_state as it is."""
        states = self.lib.new_states(len(keep))
        size = self.lib.ffi.sizeof(states[0])
        for j, i in enumerate(np.asarray(keep).tolist()):
            self.lib.ffi.memmove(states + j, self.states + i, size)
        self.states, self.n = states, len(keep)
        self.active = np.ones(self.n, dtype=bool)

    def act(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        cmd, rc = self.lib.step(self.states, np.asarray(obs, np.float32), self.active)
        self._count(rc)
        return cmd.astype(np.float64)


class PILController(_ReturnCodes):
    """The aarch64 build under qemu as a separate process, one exchange per PIL_ROWS rows per period."""

    privileged = False

    def __init__(self, exe: str, n: int, period_s: float, timeout_s: float | None = None) -> None:
        """timeout_s: how long an exchange may go unanswered before the process counts as hung
        (PIL_HANG_PERIODS control periods unless given); the deadline of an exchange is one period."""
        self.n, self.period_s = n, period_s
        self.timeout_s = PIL_HANG_PERIODS * period_s if timeout_s is None else timeout_s
        if n > PIL_MAX_ROWS:
            raise PILError(f"a PIL process serves at most {PIL_MAX_ROWS} controllers: use --batch-size {PIL_MAX_ROWS} "
                           f"or less")
        self.proc = self._start(exe)
        self.ops = np.full(n, 2, np.uint8)                                  # reset on the first step
        self.round_trips: list[float] = []
        self.steps = 0
        self.started = False

    @staticmethod
    def _start(exe: str) -> subprocess.Popen:
        return subprocess.Popen([*cbuild.qemu_cmd(), exe], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, bufsize=0)

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        self.ops[slice(None) if env_indices is None else env_indices] = 2

    def _fail(self, proc: subprocess.Popen, what: str, hung: bool = False) -> PILError:
        if hung:
            proc.kill()                     # a hung process gets no second chance
        try:
            code = proc.wait(timeout=2)     # EOF can come before the exit status is ready
        except subprocess.TimeoutExpired:
            code = None
        err = b""
        if code is not None and proc.stderr is not None:
            err = proc.stderr.read() or b""
        detail = what if hung or code is None else f"exited with status {code}"
        self.close()
        tail = err.decode(errors="replace").strip().splitlines()
        return PILError(f"PIL process {detail} at control step {self.steps}" + (f": {tail[-1]}" if tail else ""))

    def _read(self, proc: subprocess.Popen, size: int, deadline: float) -> bytes:
        buf = bytearray()
        fd = proc.stdout.fileno()
        with selectors.DefaultSelector() as sel:
            sel.register(fd, selectors.EVENT_READ)
            while len(buf) < size:
                left = deadline - time.perf_counter()
                if left <= 0 or not sel.select(left):
                    raise self._fail(proc, f"hung: no reply within {deadline - self._sent:.3f} s", hung=True)
                chunk = os.read(fd, size - len(buf))
                if not chunk:
                    raise self._fail(proc, "closed its output")
                buf += chunk
        return bytes(buf)

    def act(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        obs32 = np.ascontiguousarray(obs, dtype=np.float32)
        cmd = np.zeros((self.n, 4), np.float64)
        rcs = np.zeros(self.n, np.int32)
        proc = self.proc
        for a in range(0, self.n, PIL_ROWS):
            b = min(a + PIL_ROWS, self.n)
            rows = b - a
            msg = np.array([a, rows], np.int32).tobytes() + self.ops[a:b].tobytes() + obs32[a:b].tobytes()
            self._sent = time.perf_counter()
            try:
                view = memoryview(msg)
                while view:                                  # an unbuffered pipe may take part of it
                    view = view[proc.stdin.write(view):]
            except (BrokenPipeError, OSError):
                raise self._fail(proc, "closed its input") from None
            allowance = 0.0 if self.started else PIL_START_S
            reply = self._read(proc, rows * 16 + rows * 4, self._sent + self.timeout_s + allowance)
            if self.started:
                self.round_trips.append(time.perf_counter() - self._sent)
            self.started = True
            cmd[a:b] = np.frombuffer(reply[:rows * 16], np.float32).reshape(rows, 4)
            rcs[a:b] = np.frombuffer(reply[rows * 16:rows * 20], np.int32)
        self._count(rcs)
        self.ops[:] = 1
        self.steps += 1
        return cmd

    def timing(self) -> dict:
        rt = np.array(self.round_trips)
        return {"exchanges": int(rt.size), "total_s": float(rt.sum()), "max_s": float(rt.max()) if rt.size else 0.0,
                "rows_per_exchange": min(PIL_ROWS, self.n), "over_deadline": int((rt > self.period_s).sum()),
                "deadline_s": self.period_s}

    def close(self) -> None:
        proc = self.proc
        if proc.poll() is None:
            try:
                proc.stdin.write(np.zeros(2, np.int32).tobytes())
                proc.stdin.close()
                proc.wait(timeout=2)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()
        for f in (proc.stdin, proc.stdout, proc.stderr):
            try:
                f.close()
            except OSError:
                pass


class GoldenLoop(_ReturnCodes):
    """The torch golden reference of a policy file's graph, with the C step function's semantics."""

    privileged = False

    def __init__(self, graph, spec, n: int) -> None:
        from export import golden
        self.ref = golden.Controller.from_spec(graph, spec, n)

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        mask = None
        if env_indices is not None:
            mask = np.zeros(self.ref.applied.shape[0], bool)
            mask[env_indices] = True
        self.ref.reset(mask)

    def compact(self, keep: np.ndarray) -> None:
        self.ref.applied = self.ref.applied[keep]
        self.ref.features.compact(keep)

    def act(self, obs: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        cmd, rc = self.ref.step(np.asarray(obs, np.float32))
        self._count(rc)
        return cmd.astype(np.float64)


@functools.lru_cache(maxsize=8)
def _golden_graph(path: str, mtime_ns: int):
    from export import cgen, graph as G, onnx_export
    from train import policy as pf
    policy = pf.load(path)
    why = cgen.c_unsupported(policy.spec)
    if why:
        raise LoopError(f"golden:{path}: no golden reference: {why}")
    return G.read_model(onnx_export.to_onnx(policy, dynamo=False)), policy.spec


def resolve(name: str, config):
    """The controllers of the generated C and its golden: c:DIR, pil:DIR, golden:FILE -> (factory,
    description), or a LoopError naming the folder or file (evaluation.resolve dispatches here)."""
    if name.startswith(("c:", "pil:")):
        folder = read_folder(name, config)
        tag = name.partition(":")[0]
        try:
            if tag == "c":
                lib = _host_lib(str(folder.path), folder.prefix, folder.digest)
                return ((lambda cfg, n: CController(lib, n)),
                        f"generated C in {folder.path} on this host (cffi), prefix {folder.prefix}")
            missing = [t for t in ("aarch64-linux-gnu-gcc", "qemu-aarch64") if shutil.which(t) is None]
            if missing:
                raise LoopError(f"--policy {name}: needs {' and '.join(missing)} (scripts/setup.sh installs them)")
            exe = _pil_exe(str(folder.path), folder.prefix, folder.digest)
        except cbuild.BuildError as e:
            first = (str(e).strip().splitlines() or ["build failed"])[0]
            raise LoopError(f"--policy {name}: the C failed to build: {first}") from None
        period = config.timing.control_period_s
        return ((lambda cfg, n: PILController(exe, n, period)),
                f"generated C in {folder.path}, aarch64 build under qemu-aarch64 -cpu cortex-a53, one pipe "
                f"exchange per control period (deadline {period:g} s; hung after {PIL_HANG_PERIODS * period:g} s)")
    if name.startswith("golden:"):
        path = name.partition(":")[2]
        if not os.path.isfile(path):
            raise LoopError(f"--policy golden:FILE: {path or '(empty)'} is not a policy file")
        from train import policy as pf
        try:
            graph, spec = _golden_graph(os.path.abspath(path), os.stat(path).st_mtime_ns)
        except pf.PolicyFileError as e:
            raise LoopError(f"--policy {name}: {e}") from None
        return ((lambda cfg, n: GoldenLoop(graph, spec, n)),
                f"torch golden reference of {path} (the C's specification), wind unobserved")
    raise LoopError(f"--policy {name}: not a c:DIR, pil:DIR or golden:FILE controller")
