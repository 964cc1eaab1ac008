"""The DAgger copy of a guide (train/imitate.py): its labels reproduce the guide's commands through the policy's
action mode, the network it fits moves towards them, its flights are the policy's own, and its schedule is
validated field by field. (The stage inside a recipe, its resume and its provenance: tests/test_recipe.py.)"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from train import imitate
from train.config import preset
from train.curriculum import guide_targets
from train.imitate import ImitateConfig, ImitateConfigError
from train.ppo import Trainer

TINY = dict(num_envs=16, hidden=(16, 16), torch_threads=1, fleet_envs=8, guide="braking",
            features=("position_integral",))


@pytest.fixture(scope="module")
def trainer() -> Trainer:
    return Trainer(preset("ppo-rajs", **TINY))


def test_the_targets_give_the_guide_command_through_the_action_mode() -> None:
    a = np.array([[0.0, 0.5, -0.2, -1.0]])
    g = np.array([[0.2, 0.9, -0.2, 1.0]])
    # incremental, k = 0.4: (g − a)/k = [0.5, 1.0, 0, 5] -> clipped to [0.5, 1.0, 0, 1]
    np.testing.assert_allclose(guide_targets(g, a, True, 0.4), [[0.5, 1.0, 0.0, 1.0]])
    # the increment reproduces g wherever it is within one step's reach
    y = guide_targets(g, a, True, 0.4)
    assert np.clip(a + 0.4 * y, -1, 1)[0, :3] == pytest.approx(g[0, :3])
    assert guide_targets(np.array([[1.5, -2.0, 0.3, 0.0]]), a, False, 0.4).tolist() == [[1.0, -1.0, 0.3, 0.0]]


def test_guide_flown_starts_are_labelled_with_the_guides_own_commands(trainer) -> None:
    rng = np.random.default_rng(0)
    x, y, steps = imitate.collect(trainer, 1, imitate.FIRST_EPISODE, 1.0, rng)     # one flight: row t is step t
    assert x.shape == (steps, trainer.obs_dim) and y.shape == (steps, 4) and x.dtype == np.float32
    assert steps > 100                                  # a whole flight, tens of seconds at 10 Hz
    # the inputs' command columns are the command flown: a step's command is the previous command plus k
    # times the label wherever the label was not clipped (a guide-flown start flies g itself)
    cmd, k = x[:, 13:17].astype(np.float64), trainer.cfg.network.action_k
    nxt = np.clip(cmd[:-1] + k * y[:-1], -1, 1)
    inside = (np.abs(y[:-1]) < 1 - 1e-6).all(axis=1)
    assert inside.mean() > 0.5
    np.testing.assert_allclose(cmd[1:][inside], nxt[inside], atol=1e-5)


def test_network_flown_starts_fly_the_networks_clipped_increment(trainer) -> None:
    rng = np.random.default_rng(1)
    x, y, steps = imitate.collect(trainer, 1, imitate.FIRST_EPISODE + 10, 0.0, rng)
    cmd, k = x[:, 13:17].astype(np.float64), trainer.cfg.network.action_k
    with torch.inference_mode():
        mu = trainer.agent.actor_mean(torch.as_tensor(trainer._normalize(x.astype(np.float64)), dtype=torch.float32)).double().numpy()
    nxt = np.clip(cmd[:-1] + k * np.clip(mu[:-1], -1, 1), -1, 1)
    assert steps > 10
    np.testing.assert_allclose(cmd[1:], nxt, atol=1e-4)


def test_the_fit_moves_the_network_towards_the_guides_labels() -> None:
    tr = Trainer(preset("ppo-rajs", **TINY))
    x, y, _ = imitate.collect(tr, 4, imitate.FIRST_EPISODE, 1.0, np.random.default_rng(2))

    def loss() -> float:
        with torch.no_grad():
            mu = tr.agent.actor_mean(torch.as_tensor(tr._normalize(x), dtype=torch.float32))
            return float(((mu - torch.as_tensor(y)) ** 2).sum(-1).mean())

    before = loss()
    opt = torch.optim.Adam(tr.agent.actor_mean.parameters(), lr=1e-2)
    last = imitate.fit(tr, opt, x, y, 40, 128, torch.Generator().manual_seed(0))
    assert loss() < 0.75 * before and last < 0.8 * before


@pytest.mark.parametrize("field,value", [("rounds", 0), ("starts_per_round", 1.5), ("guide_share_decay", 1.2),
                                         ("learning_rate", 0.0), ("late_from_round", -1), ("epochs", True)])
def test_a_bad_schedule_value_names_its_field(field, value) -> None:
    with pytest.raises(ImitateConfigError, match=f"imitate.{field}"):
        ImitateConfig(**{field: value})
    with pytest.raises(ImitateConfigError, match="imitate.rondus"):
        ImitateConfig.from_dict({"rondus": 3})
    assert [ImitateConfig(guide_share_decay=0.5).guide_share(r) for r in range(3)] == [1.0, 0.5, 0.25]


@pytest.mark.parametrize("kw,field", [(dict(action_mode="residual"), "network.action_mode"),
                                      (dict(guide="baseline"), "curriculum.guide")])
def test_runs_the_copy_cannot_be_made_for_are_refused(kw, field) -> None:
    tr = Trainer(preset("ppo-rajs", **{**TINY, **kw}))
    with pytest.raises(ValueError, match=field):
        imitate.check_trainer(tr)


def test_a_copy_with_the_guide_state_input_sees_the_labelling_guide_s_state() -> None:
    """On a guide-flown start, the guide_state columns are the flying guide's own state: a guide replayed on
    the recorded observations and commands has the same tilt commands and mass estimate, step for step."""
    from sim.guide import BrakingGuide
    tr = Trainer(preset("ppo-rajs", **{**TINY, "features": ("guide_state",)}))
    x, y, steps = imitate.collect(tr, 1, imitate.FIRST_EPISODE, 1.0, np.random.default_rng(0))
    assert x.shape[1] == 13 + 4 + 7 and steps > 100
    g = BrakingGuide(tr.plant, 1)
    tilt, share = [], []
    dry, m0 = tr.plant.vehicle.dry_mass_kg, tr.plant.initial.mass_kg[0]
    for row in x.astype(np.float64):
        g.last_action = row[None, 13:17].copy()
        g.act(row[None, :13])
        tilt.append(g.tilt_x[0] / 0.5)
        share.append((g.mass_kg[0] - dry) / (m0 - dry))
    np.testing.assert_allclose(x[:, 20], tilt, atol=1e-4)
    np.testing.assert_allclose(x[:, 22], share, atol=1e-4)
    assert np.ptp(x[:, 20]) > 0.05 and share[-1] < 0.5


def test_a_guide_variant_is_flown_modelled_and_recorded_by_the_run(tmp_path) -> None:
    """curriculum.guide = "braking-gate2": the fleet flies that variant, the guide_state input models it, the
    policy file records its gains, and a warm start into a run of the default guide is refused naming it."""
    from sim.guide import variant_gains
    from train import checkpoint as ckpt
    gate2 = variant_gains("braking-gate2")
    tr = Trainer(preset("ppo-rajs", **{**TINY, "guide": "braking-gate2", "features": ("guide_state",)}))
    assert tr.cfg.guide_gains == gate2 and tr.fleet.guide.gains == gate2
    assert tr.features.guide_model.h_gate == np.float32(2.0) and tr.features.guide_model.v_gate == np.float32(1.0)
    assert tr.policy().spec.guide_state_guide() == gate2
    ckpt.save(tr, tmp_path / "gate2.pt")
    default = preset("ppo-rajs", **{**TINY, "features": ("guide_state",)})
    assert default.guide_gains != gate2
    with pytest.raises(ckpt.CheckpointError, match="gate2.pt: its guide_state input models the guide of "
                                                   "curriculum.guide = 'braking-gate2'"):
        ckpt.check_warm_start(default, tmp_path / "gate2.pt")
    ckpt.check_warm_start(tr.cfg, tmp_path / "gate2.pt")          # the same variant: accepted
