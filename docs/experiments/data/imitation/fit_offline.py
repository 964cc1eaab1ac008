"""How well can the actor copy the guide from its own inputs? Fits a checkpoint's imitation buffer offline
(experiment 24).

    python docs/experiments/data/imitation/fit_offline.py RUN/checkpoint.pt [LR]

Reads the run's imitation buffer (fleet.imitation.x, .y: the input the policy would see flying the guide's
flight from its start, and the increment y* = clip((g − a)/k) that gives the guide's command), normalizes x
with the run's input normalizer as the trainer does, and fits the actor's mean network to y* by Adam (LR,
default 3e-4, minibatch 1,024, 4,000 steps, no gradient clipping) on 80 % of the rows, reporting
mean‖μ(x) − y*‖² (the trainer's losses/imitation) on the other 20 %, twice: from the checkpoint's actor
and from a fresh one (PyTorch's default init). Prints the targets' variance (the loss of a constant)."""
import sys

import torch
import torch.nn as nn

torch.manual_seed(0)
torch.set_num_threads(2)
ck = torch.load(sys.argv[1], weights_only=False, map_location="cpu")
lr = float(sys.argv[2]) if len(sys.argv) > 2 else 3e-4
a = ck["arrays"]
n = int(a["fleet.imitation.cursor"][1])
x, y = a["fleet.imitation.x"][:n].float(), a["fleet.imitation.y"][:n].float()
m, v = a["trainer.obs_rms.mean"].float(), a["trainer.obs_rms.var"].float()
xn = ((x - m) / torch.sqrt(v + 1e-8)).clamp(-10, 10)
perm = torch.randperm(n)
train, held = perm[: int(0.8 * n)], perm[int(0.8 * n):]
hidden = ck["agent"]["actor_mean.0.weight"].shape[0]


def actor() -> nn.Module:
    return nn.Sequential(nn.Linear(xn.shape[1], hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                         nn.Linear(hidden, y.shape[1]))


def loss(net, idx) -> float:
    with torch.no_grad():
        return (net(xn[idx]) - y[idx]).pow(2).sum(-1).mean().item()


checkpoint_actor = actor()
checkpoint_actor.load_state_dict({k[len("actor_mean."):]: t for k, t in ck["agent"].items()
                                  if k.startswith("actor_mean.")})
print(f"{n} rows; variance of y* per channel {[round(t, 4) for t in y.var(0).tolist()]}, "
      f"sum {y.var(0).sum().item():.4f} (the loss of the best constant)")
for name, net in (("checkpoint actor", checkpoint_actor), ("fresh actor", actor())):
    print(f"{name}: held-out loss {loss(net, held):.4f} before")
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    for it in range(1, 4001):
        j = train[torch.randint(train.numel(), (1024,))]
        step_loss = (net(xn[j]) - y[j]).pow(2).sum(-1).mean()
        opt.zero_grad()
        step_loss.backward()
        opt.step()
        if it in (250, 1000, 2000, 4000):
            print(f"  {it} steps: train {loss(net, train):.4f}, held out {loss(net, held):.4f}")
