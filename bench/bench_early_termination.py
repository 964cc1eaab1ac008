"""How much earlier the kinematic early termination ends hopeless episodes (issue: it is for that).

Flies the same episodes (seed, 0..N-1) with the bound off and on, for the PID baseline and for two
poor controllers of the kind an early training policy resembles (random commands held for 1 s; a
throttle stuck at 70 %), and reports per controller: the fraction cut, the mean control steps saved
per cut episode and per episode, and that no success was lost.

    python bench/bench_early_termination.py --episodes 2000 --seed 7
"""

from __future__ import annotations

import argparse

import numpy as np

from sim.config import PlantConfig
from sim.evaluate import baseline_factory, run_episodes
from sim.terminal import Reason


class _Random:
    """Uniform random commands, each held for `hold` control steps (seeded, per episode batch)."""

    privileged = False

    def __init__(self, n: int, seed: int, hold: int = 10):
        self.rng, self.n, self.hold, self.t = np.random.default_rng(seed), n, hold, 0
        self.a = self.rng.uniform(-1, 1, (n, 4))

    def reset(self, env_indices=None) -> None:
        pass

    def act(self, obs, wind=None):
        self.t += 1
        if self.t % self.hold == 0:
            self.a = self.rng.uniform(-1, 1, (self.n, 4))
        return self.a


class _Stuck:
    privileged = False

    def reset(self, env_indices=None) -> None:
        pass

    def act(self, obs, wind=None):
        a = np.zeros((obs.shape[0], 4))
        a[:, 3] = 0.0                # 70 % throttle: neither the full burn nor the floor
        return a


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2000, help="episodes per controller (default 2000)")
    ap.add_argument("--seed", type=int, default=7, help="episode seed (default 7)")
    a = ap.parse_args()
    cfg = PlantConfig()
    cfg_on = cfg.replace(termination={"early_termination": True})
    controllers = {
        "baseline": baseline_factory,
        "random (held 1 s)": lambda c, n: _Random(n, a.seed),
        "stuck throttle 70%": lambda c, n: _Stuck(),
    }
    print(f"early termination, {a.episodes} episodes, seed {a.seed}, control period "
          f"{cfg.timing.control_period_s} s")
    print(f"{'controller':<20} {'cut':>7} {'steps/cut ep':>13} {'steps saved/ep':>15} "
          f"{'saved %':>8} {'success off/on':>15}")
    for name, factory in controllers.items():
        off = run_episodes(cfg, factory, a.episodes, a.seed)
        on = run_episodes(cfg_on, factory, a.episodes, a.seed)
        cut = on["reason"] == Reason.EARLY_TERMINATION
        period = cfg.timing.control_period_s
        saved = np.round((off["time_s"] - on["time_s"]) / period)
        per_cut = saved[cut].mean() if cut.any() else 0.0
        total_off = np.round(off["time_s"] / period).sum()
        print(f"{name:<20} {cut.mean():>7.3f} {per_cut:>13.1f} {saved.mean():>15.2f} "
              f"{100 * saved.sum() / total_off:>7.1f}% {off['success'].mean():>7.4f}/{on['success'].mean():.4f}")
        assert (on["success"] == off["success"]).all(), "early termination changed a success"


if __name__ == "__main__":
    main()
