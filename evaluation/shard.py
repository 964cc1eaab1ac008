"""Evaluation at scale: episode-id ranges flown in this process, in K local processes, or as Ray tasks.

Episode i's initial state, wind and dispersions depend only on (seed, i) (`RocketCore.reset`), and the
statistics of a range are exact, mergeable counts and sums (`sim.stats.EvalStats`), so any split of
0..N−1 into ranges, flown anywhere and merged in any order, gives the same statistics bit for bit.
Ranges are the chunks of `batch_size` ids (episode ids k·B .. (k+1)·B−1), so a run's chunks are the same
whatever the number of workers.

A worker knows a controller only by its name (`policy`, e.g. "baseline", a policy file, "c:DIR"), which
evaluation.resolve turns into a factory once per process, so the job pickles into another process or
onto another machine.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

from sim.config import PlantConfig
from sim.evaluate import run_episodes
from sim.stats import EvalStats

from .resolve import factory_for


class RayUnavailable(RuntimeError):
    """Ray is not installed or the cluster cannot be reached."""


@dataclass(frozen=True)
class Chunk:
    """One unit of work: episodes start..stop−1 of `seed` with the named controller."""

    plant: dict
    policy: str
    seed: int
    start: int
    stop: int
    batch_size: int


def evaluate_chunk(chunk: Chunk) -> EvalStats:
    """Fly one chunk and return its statistics (runs in a worker process or a Ray task)."""
    config = PlantConfig.from_dict(chunk.plant)
    factory = factory_for(chunk.policy, config)
    timings: list[dict] = []
    codes: list[dict] = []

    def on_policy(policy: object) -> None:
        timing = getattr(policy, "timing", None)
        if timing is not None:
            timings.append(timing())
        rc = getattr(policy, "return_codes", None)
        if rc is not None:
            codes.append(rc())

    res = run_episodes(config, factory, chunk.stop - chunk.start, chunk.seed, chunk.batch_size,
                       first_episode=chunk.start, on_policy=on_policy)
    stats = EvalStats.from_results(res)
    for t in timings:
        stats.add_loop_timing(t)
    for c in codes:
        stats.add_return_codes(c)
    return stats


def chunks(config: PlantConfig, policy: str, seed: int, episodes: int, batch_size: int) -> list[Chunk]:
    plant = config.to_dict()
    return [Chunk(plant, policy, seed, a, min(a + batch_size, episodes), batch_size)
            for a in range(0, episodes, batch_size)]


THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _worker_init() -> None:
    # One thread per worker process: K workers on K cores, no oversubscription. The parent already set
    # these for the spawned interpreter; torch, imported later by a controller, reads them too.
    for var in THREAD_VARS:
        os.environ[var] = "1"


def run_local(work: list[Chunk], workers: int, progress: Callable[[int], None] | None = None) -> EvalStats:
    """Fly the chunks in this process (workers = 1) or in `workers` spawned processes; merge the stats."""
    total = EvalStats()
    if workers == 1:
        for c in work:
            total.merge(evaluate_chunk(c))
            if progress is not None:
                progress(c.stop - c.start)
        return total
    import concurrent.futures as cf
    import multiprocessing as mp
    # The workers are spawned with one thread for torch and numpy's BLAS: set before they start (and
    # import numpy), restored after.
    saved = {v: os.environ.get(v) for v in THREAD_VARS}
    os.environ.update({v: "1" for v in THREAD_VARS})
    pool = cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_worker_init)
    try:
        futures = {pool.submit(evaluate_chunk, c): c for c in work}
        for fut in cf.as_completed(futures):
            total.merge(fut.result())          # a failed chunk raises here: the rest is cancelled below
            if progress is not None:
                c = futures[fut]
                progress(c.stop - c.start)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old
    return total


def ray_connect(address: str) -> None:
    """Start ("local") or join ("auto", "ray://host:port", "host:port") a Ray cluster, or RayUnavailable."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable("--ray: Ray is not installed (pip install 'rajs[ray]')") from None
    if ray.is_initialized():
        return
    hostport = address.split("://", 1)[-1]
    if address not in ("local", "auto") and ":" in hostport:
        # ray.init waits minutes for a dead address; a plain TCP connect says so in seconds.
        import socket
        host, _, port = hostport.rpartition(":")
        try:
            socket.create_connection((host, int(port)), timeout=5).close()
        except (OSError, ValueError) as e:
            raise RayUnavailable(f"--ray: cannot reach a Ray cluster at {address!r}: "
                                 f"{getattr(e, 'strerror', None) or e}") from None
    try:
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False,
                     runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}})
        else:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    except Exception as e:          # ConnectionError, TimeoutError, RuntimeError, ray's own errors
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise RayUnavailable(f"--ray: cannot reach a Ray cluster at {address!r}: {first}") from None


def ray_disconnect() -> None:
    """Leave the cluster (and stop the one `local` started in this process)."""
    import ray
    if ray.is_initialized():
        ray.shutdown()


def run_ray(work: list[Chunk], progress: Callable[[int], None] | None = None) -> EvalStats:
    """Fly the chunks as Ray tasks (one CPU each) on the connected cluster; merge the stats."""
    import ray
    task = ray.remote(num_cpus=1)(evaluate_chunk)
    pending = {task.remote(c): c for c in work}
    total = EvalStats()
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                c = pending.pop(ref)
                try:
                    total.merge(ray.get(ref))
                except ray.exceptions.RayTaskError as e:    # the chunk's own error, not Ray's wrapper
                    raise e.as_instanceof_cause() from None
                if progress is not None:
                    progress(c.stop - c.start)
    finally:
        for ref in pending:                                # a failed chunk stops the others
            ray.cancel(ref, force=True)
    return total
