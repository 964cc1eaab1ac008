"""The action mean of several incremental policy files flown as one controller (experiment 40 (b)).

    python docs/experiments/data/margin/ensemble.py EPISODES SEED POLICY [POLICY ...]

Every member keeps the shared command state (the ensemble's own last command) and steps its own feature state
from it; the ensemble's increment is the mean of the members' network outputs and its command clip(a + k·mean).
The members must be incremental files with the same k. Prints the success of rajs-eval's episodes (seed,
0..EPISODES−1), at 600 m and more of initial offset and at 12.5 m/s and more of wind. Diagnostic only: an
ensemble is not an exportable policy file.
"""

import sys

import numpy as np

from sim.config import PlantConfig
from sim.evaluate import run_episodes
from train import policy as pf
from train.controller import PolicyController


class Ensemble:
    privileged = False

    def __init__(self, policies, n: int) -> None:
        self.members = [PolicyController(p, n) for p in policies]
        if not all(m.incremental for m in self.members) or len({m.k for m in self.members}) != 1:
            raise SystemExit("ensemble.py: every member must be an incremental policy with the same k")

    def reset(self, idx=None) -> None:
        for m in self.members:
            m.reset(idx)

    def handover(self, idx, command) -> None:
        for m in self.members:
            m.handover(idx, command)

    def compact(self, keep) -> None:
        for m in self.members:
            m.compact(keep)

    def act(self, obs, wind=None):
        first = self.members[0]
        y = np.mean([m.network(obs, m.applied, m.features.step(obs, applied=m.applied)) for m in self.members], axis=0)
        cmd = np.clip(first.applied + first.k * y, -1.0, 1.0)
        for m in self.members:
            m.applied = cmd
        return cmd


def main() -> None:
    if len(sys.argv) < 4:
        raise SystemExit(__doc__.strip().splitlines()[2].strip())
    episodes, seed, paths = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
    policies = [pf.load(p) for p in paths]
    res = run_episodes(PlantConfig(), lambda config, n: Ensemble(policies, n), episodes, seed)
    ok = res["success"].astype(bool)
    r0 = np.hypot(res["initial_obs"][:, 0], res["initial_obs"][:, 2])
    wind = np.hypot(res["wind_mps"][:, 0], res["wind_mps"][:, 1])
    print(f"{len(paths)} member(s), {episodes} episodes of seed {seed}: success {ok.mean():.4f}; "
          f"600 m and more {ok[r0 >= 600].mean():.3f}; 12.5 m/s and more {ok[wind >= 12.5].mean():.3f}")


if __name__ == "__main__":
    main()
