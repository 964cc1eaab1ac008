"""The optional robustness features: each changes the flights, each stays deterministic."""

import numpy as np
import pytest

from sim.config import PlantConfig
from sim.evaluate import baseline_factory, run_episodes

OPTIONS = {
    "turbulence": {"wind": {"turbulence": True}},
    "shear": {"wind": {"shear": True}},
    "dispersions": {"dispersion": {"thrust_rel": 0.02, "isp_rel": 0.01, "drag_rel": 0.1, "cp_offset_m": 0.5}},
    "initial_mass": {"dispersion": {"initial_mass_kg": 300.0}},
    "sensor_noise": {"dispersion": {"sensor_noise": True}},
    "delay": {"dispersion": {"computation_delay": True}},
    "control_period": {"timing": {"control_period_s": 0.05}},
}


@pytest.fixture(scope="module")
def reference():
    return run_episodes(PlantConfig(), baseline_factory, 6, seed=8)["terminal_obs"]


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_option_changes_flights_and_is_deterministic(name, reference):
    cfg = PlantConfig().replace(**OPTIONS[name])
    a = run_episodes(cfg, baseline_factory, 6, seed=8)
    b = run_episodes(cfg, baseline_factory, 6, seed=8)
    np.testing.assert_array_equal(a["terminal_obs"], b["terminal_obs"])
    assert not np.allclose(a["terminal_obs"], reference, atol=1e-6)
    assert a["landed"].mean() >= 0.5         # still a landing problem, not a broken plant


def test_options_are_off_by_default():
    cfg = PlantConfig()
    assert not (cfg.wind.turbulence or cfg.wind.shear or cfg.dispersion.sensor_noise
                or cfg.dispersion.computation_delay or cfg.termination.early_termination)
    assert cfg.dispersion.thrust_rel == cfg.dispersion.isp_rel == cfg.dispersion.drag_rel == 0.0


def test_shear_share_flies_the_shear_in_the_drawn_episodes_only():
    # wind.shear_share: each episode draws whether it flies the log-law shear; the ones that do fly exactly
    # what a plant with wind.shear flies, the others exactly the plant without it
    n, seed = 24, 8
    share = PlantConfig().replace(wind={"shear_share": 0.5})
    a = run_episodes(share, baseline_factory, n, seed=seed)
    b = run_episodes(share, baseline_factory, n, seed=seed)
    np.testing.assert_array_equal(a["terminal_obs"], b["terminal_obs"])           # deterministic
    sheared = run_episodes(PlantConfig().replace(wind={"shear": True}), baseline_factory, n, seed=seed)
    calm = run_episodes(PlantConfig(), baseline_factory, n, seed=seed)
    from sim.core import RocketCore
    core = RocketCore(share, n)
    core.reset(seed, np.arange(n))
    on = core.p.shear_on > 0
    assert 0 < on.sum() < n                                                         # both kinds drawn
    np.testing.assert_array_equal(a["terminal_obs"][on], sheared["terminal_obs"][on])
    np.testing.assert_array_equal(a["terminal_obs"][~on], calm["terminal_obs"][~on])
    assert not np.allclose(sheared["terminal_obs"][on], calm["terminal_obs"][on])
    # a snapshot from before the field existed restores as "no shear"
    snap = core.snapshot(np.arange(n))
    del snap["p.shear_on"]
    core.restore(np.arange(n), snap)
    assert not core.p.shear_on.any()
    with pytest.raises(ValueError, match="wind.shear_share"):
        PlantConfig().replace(wind={"shear_share": 1.5})
    with pytest.raises(ValueError, match="wind.shear_share"):
        PlantConfig().replace(wind={"shear": True, "shear_share": 0.5})
