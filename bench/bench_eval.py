"""Evaluation throughput: episodes per second of `rajs-eval` at 1 and K workers, and where the time goes.

    python bench/bench_eval.py --policy policies/shipped.pt --episodes 10000 --workers 1 2 [--peer baseline] [--repeat 5]

For each worker count it runs the same sharded evaluation rajs-eval runs (evaluation.shard over evaluation.resolve)
and reports episodes/s and the projected wall clock for 10^6 episodes. A single-process pass
with a timing wrapper around the controller splits the time into plant stepping and policy forward
(torch, one thread) — the peer each is measured against is the other, in the same run. Run it on an
idle machine: every process here is CPU-bound. The peer (default: the PID baseline, the bare plant plus a
cheap controller) flies the same episodes on the same workers in the same run: the ratio of episodes/s
says what the policy forward and its bookkeeping cost, whatever the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from evaluation.resolve import resolve  # noqa: E402
from evaluation import shard  # noqa: E402
from sim.atomic import OutputPathError, atomic_write, check_output_file  # noqa: E402
from sim.config import PlantConfig  # noqa: E402
from sim.evaluate import run_episodes  # noqa: E402


class Timed:
    """Wraps a controller and accumulates the seconds spent in its act()."""

    def __init__(self, inner, clock: list) -> None:
        self.inner, self.clock = inner, clock
        self.privileged = getattr(inner, "privileged", False)

    def reset(self, env_indices=None) -> None:
        self.inner.reset(env_indices)

    def compact(self, keep) -> None:
        self.inner.compact(keep)

    def act(self, obs, wind=None):
        t0 = time.perf_counter()
        out = self.inner.act(obs, wind=wind)
        self.clock[0] += time.perf_counter() - t0
        return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="policies/shipped.pt")
    p.add_argument("--episodes", type=int, default=10000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=4096)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--no-split", action="store_true", help="skip the one-process plant/policy split")
    p.add_argument("--peer", default="baseline",
                   help="controller flown on the same episodes and workers in the same run, the ratio's "
                        "denominator (default: baseline, the bare plant plus a cheap controller; 'none': skip)")
    p.add_argument("--repeat", type=int, default=1,
                   help="pairs of (policy, peer) runs, alternating; the medians are reported (default: 1)")
    p.add_argument("--json", help="write the figures as JSON")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error(f"--repeat: must be >= 1, got {a.repeat}")
    if a.json:
        try:
            check_output_file(a.json)
        except OutputPathError as e:
            p.error(str(e))
    import torch
    torch.set_num_threads(1)
    cfg = PlantConfig()
    factory, desc = resolve(a.policy, cfg)
    print(f"policy: {desc}\n{a.episodes} episodes, seed {a.seed}, batch {a.batch_size}, {os.cpu_count()} CPUs")

    out = {"policy": a.policy, "episodes": a.episodes, "batch_size": a.batch_size}
    # Where the time goes: one process, controller timed.
    if not a.no_split:
        clock = [0.0]
        t0 = time.perf_counter()
        res = run_episodes(cfg, lambda c, n: Timed(factory(c, n), clock), a.episodes, a.seed, a.batch_size)
        total = time.perf_counter() - t0
        steps = int(res["time_s"].sum() / cfg.timing.control_period_s + 0.5)
        out["split"] = {"total_s": total, "policy_forward_s": clock[0], "plant_and_rest_s": total - clock[0],
                        "episode_steps": steps}
        print(f"one process: {total:.1f} s, {a.episodes / total:,.0f} episodes/s; policy forward {clock[0]:.1f} s "
              f"({100 * clock[0] / total:.0f} %), plant and the rest {total - clock[0]:.1f} s "
              f"({100 * (total - clock[0]) / total:.0f} %); {steps:,} episode steps flown")

    def rate(policy: str, k: int):
        work = shard.chunks(cfg, policy, a.seed, a.episodes, a.batch_size)
        t0 = time.perf_counter()
        stats = shard.run_local(work, k)
        dt = time.perf_counter() - t0
        return dt, a.episodes / dt, stats.successes / stats.n

    # The policy and its peer alternate, `repeat` times each: on a shared machine the speed drifts between
    # minutes, and a ratio of neighbouring runs sees less of that drift than one of two separate passes.
    out["repeat"] = a.repeat
    out["workers"] = {}
    if a.peer != "none":
        out["peer"] = {"policy": a.peer, "workers": {}}
    for k in a.workers:
        runs, peer_runs = [], []
        for _ in range(a.repeat):
            dt, eps, success = rate(a.policy, k)
            runs.append(eps)
            print(f"--workers {k}: {dt:.1f} s, {eps:,.0f} episodes/s -> 10^6 episodes in {1e6 / eps / 60:.1f} min "
                  f"(success {success:.4f})")
            if a.peer != "none":
                peer_runs.append(rate(a.peer, k)[1])
                print(f"--workers {k}: {a.peer} {peer_runs[-1]:,.0f} episodes/s on the same episodes; "
                      f"{a.policy} / {a.peer} = {eps / peer_runs[-1]:.2f}x")
        eps = float(np.median(runs))
        out["workers"][str(k)] = {"episodes_per_s": eps, "episodes_per_s_runs": runs,
                                  "projected_1e6_min": 1e6 / eps / 60, "success_rate": success}
        if a.peer != "none":
            ratios = [r / q for r, q in zip(runs, peer_runs)]
            out["peer"]["workers"][str(k)] = {"episodes_per_s": float(np.median(peer_runs)),
                                              "episodes_per_s_runs": peer_runs,
                                              "ratio": float(np.median(ratios)), "ratio_runs": ratios}
            if a.repeat > 1:
                print(f"--workers {k}: median ratio {np.median(ratios):.2f}x over {a.repeat} pairs "
                      f"(range {min(ratios):.2f}-{max(ratios):.2f})")
    base = out["workers"].get("1")
    for k, v in out["workers"].items():
        if base and k != "1":
            print(f"speed-up of {k} workers over 1: {v['episodes_per_s'] / base['episodes_per_s']:.2f}x")
    if a.json:
        atomic_write(a.json, lambda f: f.write((json.dumps(out, indent=2) + "\n").encode()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
