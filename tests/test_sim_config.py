"""Configuration validation names the field."""

import pytest

from sim.config import ConfigError, EngineConfig, InitialStateConfig, PlantConfig, TimingConfig, WindConfig


@pytest.mark.parametrize("make, field", [
    (lambda: InitialStateConfig(mass_kg=(-5.0, 1.0)), "initial.mass_kg"),
    (lambda: EngineConfig(throttle_floor=1.2), "engine.throttle_floor"),
    (lambda: WindConfig(speed_min_mps=10.0, speed_max_mps=5.0), "wind.speed_max_mps"),
    (lambda: TimingConfig(max_substep_s=0.05), "timing.max_substep_s"),
    (lambda: EngineConfig(isp_s=float("nan")), "engine.isp_s"),
    (lambda: PlantConfig().replace(vehicle={"dry_mass_kg": 39000.0}), "vehicle.dry_mass_kg"),
    (lambda: PlantConfig().replace(wind={"speed_max_mps": -1.0}), "wind.speed_max_mps"),
    (lambda: InitialStateConfig(x_m=5.0), "initial.x_m"),
    (lambda: EngineConfig(isp_s="300"), "engine.isp_s"),
    (lambda: WindConfig(enabled=1), "wind.enabled"),
    (lambda: PlantConfig().replace(dispersion={"isp_rel": 0.4}), "dispersion.isp_rel"),
])
def test_nonsense_values_raise_naming_the_field(make, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        make()


def test_round_trip_and_unknown_fields():
    cfg = PlantConfig().replace(wind={"enabled": False}, timing={"control_period_s": 0.05})
    assert PlantConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match="unknown field"):
        PlantConfig.from_dict({"wind": {"gusts": 3}})
    with pytest.raises(ConfigError, match="unknown section"):
        PlantConfig.from_dict({"weather": {}})
    with pytest.raises(ConfigError, match="actuator: must be a table of that section's fields"):
        PlantConfig().replace(actuator=0.7)
    assert cfg.timing.substeps == 5


def test_defaults_are_table_one():
    cfg = PlantConfig()
    assert cfg.initial.x_m == (50.0, 500.0) and cfg.initial.vy_mps == (-300.0, 50.0)
    assert cfg.terminal.x_m == 5.0 and cfg.terminal.vy_min_mps == -1.0 and cfg.terminal.pitch_rate_dps == 1.5
    assert cfg.wind.speed_max_mps == 15.0 and cfg.wind.enabled
    assert cfg.reward.p == 0.1 and cfg.reward.b == 3.5
