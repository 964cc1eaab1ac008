"""bench/bench_train.py: the equal-work floor times as many network passes as the update makes, and leaves
no gradient behind."""
from __future__ import annotations

import math

from tests.bench_helpers import bench_module
from train.config import preset
from train.ppo import Trainer


def test_network_pass_floor_counts_one_pass_per_minibatch_step():
    mod = bench_module("bench_train")
    tr = Trainer(preset("ppo", num_envs=16, rollout_steps=4, hidden=(8, 8), torch_threads=1))
    calls = {"actor": 0, "critic": 0}
    tr.agent.actor_mean.register_forward_hook(lambda *_: calls.__setitem__("actor", calls["actor"] + 1))
    tr.agent.critic.register_forward_hook(lambda *_: calls.__setitem__("critic", calls["critic"] + 1))
    t = mod.network_pass_floor(tr, samples=72, epochs=3, minibatch=16, repeats=2)
    assert math.isfinite(t) and t > 0
    # epochs × minibatches × repeats, minibatches = round(72 / 16) = 4 as in Trainer.update (not ceil's 5)
    assert calls == {"actor": 3 * 4 * 2, "critic": 3 * 4 * 2}
    assert all(p.grad is None for p in tr.agent.parameters())
    calls.update(actor=0, critic=0)
    assert mod.network_pass_floor(tr, samples=72, epochs=1, minibatch=16, repeats=1, bfloat16=True) > 0
    assert calls == {"actor": 4, "critic": 4} and all(p.grad is None for p in tr.agent.parameters())
