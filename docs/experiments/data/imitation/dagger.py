"""One DAgger round (experiments 17 and 27): fly n training-seed starts, a share p_guide by the braking guide and
the rest by the trainer's current actor (mean action, incremental), and label every state with the guide's
increment y* = clip((g − a)/k, −1, 1), the guide told the applied command each step."""
import numpy as np
import torch

from sim.core import RocketCore
from train.curriculum import make_guide, redraw_wind
from train.features import FeatureState
from train.ppo import TRAIN_SEED_OFFSET


def dagger_round(tr, n: int, first_id: int, p_guide: float, rng: np.random.Generator,
                 X: list, Y: list) -> int:
    """Append the round's inputs and labels to X and Y (float32, flying steps only); return its plant steps."""
    cfg, plant = tr.cfg, tr.plant
    k = cfg.network.action_k
    core = RocketCore(plant, n)
    core.reset(TRAIN_SEED_OFFSET + 5000, np.arange(first_id, first_id + n))
    redraw_wind(core, np.arange(n), cfg, plant, rng)
    guide = make_guide(cfg, plant, None, n); guide.reset(None)
    feats = FeatureState(cfg.network.features, n, plant.timing.control_period_s)
    by_guide = rng.uniform(size=n) < p_guide
    steps = 0
    while True:
        obs = core.observation(); run = ~core.done
        if not run.any():
            return steps
        x = np.concatenate([obs, core.applied, feats.step(obs).astype(np.float64)], axis=1)
        guide.handover(None, core.applied)
        g = guide.act(obs)
        y = np.clip((g - core.applied) / k, -1, 1)
        X.append(x[run].astype(np.float32)); Y.append(y[run].astype(np.float32))
        with torch.inference_mode():
            xn = np.clip((x - tr.obs_rms.mean) / tr.obs_rms.std, -cfg.network.obs_clip, cfg.network.obs_clip)
            mu = tr.agent.actor_mean(torch.as_tensor(xn, dtype=torch.float32)).double().numpy()
        cmd = np.where(by_guide[:, None], g, np.clip(core.applied + k * np.clip(mu, -1, 1), -1, 1))
        core.step(cmd); steps += int(run.sum())
