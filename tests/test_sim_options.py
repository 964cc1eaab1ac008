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
