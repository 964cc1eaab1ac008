"""Training throughput: rajs's PPO beside Stable-Baselines3's PPO on the same Gymnasium vector env.

Both train the same (256, 256) tanh actor and critic on the same plant (`RocketLanding-v0`'s batched vector
env, kinematic early termination on), with the same number of environments, rollout length, epochs and
minibatch size, for the same number of iterations; plant steps per second are reported with updates
included, both split into sampling (plant + policy forward) and update. It ends with what equal work
allows at most: the update's forward and backward passes alone (the matmul work any PPO pays for these
epochs and minibatches) plus our sampling time, against SB3's time per iteration. SB3 is installed by this
benchmark only (into the running venv, if missing); it is not a dependency of rajs.

    python bench/bench_train.py --iterations 8

Run it on an idle machine: it is a timing.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time

import numpy as np


def ensure_sb3() -> None:
    if importlib.util.find_spec("stable_baselines3") is None:
        print("installing stable-baselines3 for this benchmark only ...", flush=True)
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check",
                               "stable-baselines3", "torch==2.13.0"])


def make_sb3_vecenv(num_envs: int, config):
    """SB3's VecEnv interface over our Gymnasium vector env (same-step autoreset, final obs in infos)."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
    from sim.env import RocketLandingVectorEnv

    class Adapter(VecEnv):
        def __init__(self):
            self.venv = RocketLandingVectorEnv(num_envs, config=config)
            super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
            self._actions = None

        def reset(self):
            obs, _ = self.venv.reset(seed=12345)
            return obs.astype(np.float32)

        def step_async(self, actions):
            self._actions = np.asarray(actions, dtype=np.float64)

        def step_wait(self):
            obs, rew, term, trunc, info = self.venv.step(self._actions)
            done = term | trunc
            infos = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = info["final_obs"][i].astype(np.float32)
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            return obs.astype(np.float32), rew.astype(np.float32), done, infos

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.venv, attr_name, None)] * self.num_envs

        def set_attr(self, attr_name, value, indices=None):
            pass

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * self.num_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

        def seed(self, seed=None):
            return [None] * self.num_envs

    return Adapter()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=8, help="PPO iterations per trainer (default 8)")
    ap.add_argument("--num-envs", type=int, default=1024, help="environments (default 1024)")
    ap.add_argument("--rollout-steps", type=int, default=20, help="steps per env per iteration (default 20)")
    ap.add_argument("--epochs", type=int, default=4, help="epochs per iteration (default 4)")
    ap.add_argument("--minibatch", type=int, default=1024, help="minibatch size (default 1024)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads for both (default 2)")
    ap.add_argument("--profile", action="store_true", help="also print torch.profiler's table of one rajs update")
    a = ap.parse_args()
    import torch
    from torch import nn
    from sim.config import PlantConfig
    from train.config import preset
    from train.ppo import Trainer

    torch.set_num_threads(a.threads)
    steps = a.iterations * a.num_envs * a.rollout_steps
    print(f"PPO, (256, 256) tanh actor and critic, {a.num_envs} envs x {a.rollout_steps} steps, {a.epochs} epochs, "
          f"minibatch {a.minibatch}, {a.iterations} iterations ({steps:,} plant steps), {a.threads} torch threads")

    results, per_iter = {}, {}
    for name in ("ppo", "ppo-rajs"):
        cfg = preset(name, num_envs=a.num_envs, rollout_steps=a.rollout_steps, update_epochs=a.epochs,
                     minibatch_size=a.minibatch, torch_threads=a.threads, target_kl=1e9)  # no early stop: equal work
        tr = Trainer(cfg)
        tr.iterate()                                          # warm-up (and the guide fleet's first fill)
        s0, roll, upd = tr.global_step, 0.0, 0.0
        t0 = time.perf_counter()
        for _ in range(a.iterations):
            m = tr.iterate()
            roll += m["time/rollout_s"]
            upd += m["time/update_s"]
        wall = time.perf_counter() - t0
        results[name] = (tr.global_step - s0) / wall
        per_iter[name] = (roll / a.iterations, upd / a.iterations, tr)
        print(f"rajs {name:<9} {results[name]:>10,.0f} plant steps/s  (per iteration: sampling "
              f"{roll / a.iterations:.3f} s = {100 * roll / wall:.0f} %, update {upd / a.iterations:.3f} s = "
              f"{100 * upd / wall:.0f} %; {(tr.global_step - s0) / a.iterations:,.0f} plant steps)", flush=True)

    ensure_sb3()
    from stable_baselines3 import PPO
    env = make_sb3_vecenv(a.num_envs, PlantConfig().replace(termination={"early_termination": True}))
    model = PPO("MlpPolicy", env, n_steps=a.rollout_steps, batch_size=a.minibatch, n_epochs=a.epochs,
                learning_rate=3e-4, gamma=0.995, gae_lambda=0.97, ent_coef=0.0, device="cpu", verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.Tanh), seed=0)
    model.learn(total_timesteps=a.num_envs * a.rollout_steps)          # warm-up iteration
    sb3_train = [0.0]
    sb3_update = model.train

    def timed_train() -> None:                        # SB3's update, timed apart from its rollouts
        t = time.perf_counter()
        sb3_update()
        sb3_train[0] += time.perf_counter() - t

    model.train = timed_train
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    sb3_wall = time.perf_counter() - t0
    sb3 = steps / sb3_wall
    sb3_roll = sb3_wall - sb3_train[0]
    print(f"SB3 PPO         {sb3:>10,.0f} plant steps/s  (per iteration: sampling {sb3_roll / a.iterations:.3f} s = "
          f"{100 * sb3_roll / sb3_wall:.0f} %, update {sb3_train[0] / a.iterations:.3f} s = "
          f"{100 * sb3_train[0] / sb3_wall:.0f} %)")
    for name, sps in results.items():
        print(f"ratio rajs {name} / SB3: {sps / sb3:.2f}x")

    # What equal work allows at most: the update's network passes alone (forward + backward of both
    # networks on every minibatch: the matmul work any PPO implementation pays for these epochs and
    # minibatches in float32) plus our own sampling time. If this ceiling is below a goal, no faster
    # update code reaches it at equal work; only less work (epochs, minibatches) or other hardware can.
    roll_it, _, tr = per_iter["ppo"]
    floor_it = network_pass_floor(tr, a.num_envs * a.rollout_steps, a.epochs, a.minibatch)
    sb3_it = sb3_wall / a.iterations
    floor_bf16 = network_pass_floor(tr, a.num_envs * a.rollout_steps, a.epochs, a.minibatch, bfloat16=True)
    print(f"floor: the update's forward + backward passes alone take {floor_it:.3f} s per iteration in float32 "
          f"({floor_bf16:.3f} s under bfloat16 autocast; SB3's whole update {sb3_train[0] / a.iterations:.3f} s, "
          f"ours {per_iter['ppo'][1]:.3f} s)")
    print(f"ceiling at equal work in float32: SB3's {sb3_it:.3f} s per iteration / (our sampling {roll_it:.3f} s "
          f"+ that floor) = {sb3_it / (roll_it + floor_it):.2f}x; with no sampling at all "
          f"{sb3_it / floor_it:.2f}x; bfloat16 floor with our sampling {sb3_it / (roll_it + floor_bf16):.2f}x")
    if a.profile:
        profile_update(tr)


def network_pass_floor(tr, samples: int, epochs: int, minibatch: int, repeats: int = 3,
                       bfloat16: bool = False) -> float:
    """Seconds per iteration of the update's network passes alone: epochs × round(samples / minibatch)
    (the minibatch count of Trainer.update) forward + backward passes of the trainer's actor and critic on
    minibatch rows (a sum as the loss, no optimizer), best of `repeats`; with bfloat16, the passes run
    under torch.autocast (bfloat16 matmuls, float32 parameters)."""
    import torch

    agent = tr.agent
    x = torch.randn(minibatch, tr.obs_dim)
    xc = torch.randn(minibatch, tr.obs_dim + tr.critic_extra)
    n = epochs * max(1, round(samples / minibatch))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bfloat16, cache_enabled=False):
                loss = agent.actor_mean(x).float().sum() + agent.value(xc).float().sum()
            agent.zero_grad(set_to_none=True)
            loss.backward()
        best = min(best, time.perf_counter() - t)
    agent.zero_grad(set_to_none=True)
    return best


def profile_update(tr) -> None:
    """torch.profiler's table of one update of the trainer on a fresh rollout (--profile)."""
    import torch

    buf, _ = tr.rollout()
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        tr.update(buf)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))


if __name__ == "__main__":
    main()
