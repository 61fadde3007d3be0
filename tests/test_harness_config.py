"""HarnessConfig takes its settings from the scenario and the robot spec, not copies."""

from __future__ import annotations

import pytest

from crowrow_env.scenario import Scenario, load_scenario
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.study.harness import HarnessConfig


def test_defaults_are_the_scenario_and_robot_spec_defaults() -> None:
    cfg, sc, spec = HarnessConfig(), Scenario(), RobotSpec()
    assert cfg.wheel_speed_max == spec.wheel_speed_limit
    assert (cfg.wheel_radius, cfg.track) == (spec.wheel_radius, spec.track)
    assert (cfg.v_d, cfg.duration, cfg.control_dt, cfg.camera_hz) == (
        sc.v_d, sc.duration, sc.control_dt, sc.rates.camera_hz)


def test_from_scenario_reads_the_scenario_and_the_robot() -> None:
    sc = load_scenario("paper")
    spec = RobotSpec(wheel_speed_limit=12.0, track=0.8)
    cfg = HarnessConfig.from_scenario("paper", spec)
    assert cfg.v_d == sc.v_d and cfg.duration == sc.duration
    assert cfg.control_dt == pytest.approx(1.0 / sc.rates.control_hz)
    assert cfg.camera_hz == sc.rates.camera_hz
    assert (cfg.noise_px, cfg.noise_rad) == (sc.noise.px, sc.noise.rad)
    assert cfg.lag == pytest.approx(0.5 * sum(sc.lag))
    assert cfg.start_pose == (sc.start.x, sc.start.y, sc.start.theta)
    assert (cfg.wheel_speed_max, cfg.track) == (12.0, 0.8)
    over = HarnessConfig.from_scenario(sc, lag=0.1, duration=5.0, start_pose=(0, 1, 0))
    assert (over.lag, over.duration, over.start_pose) == (0.1, 5.0, (0, 1, 0))
    assert over.wheel_speed_max == RobotSpec().wheel_speed_limit
    with pytest.raises(ValueError, match="unknown HarnessConfig fields"):
        HarnessConfig.from_scenario(sc, wheel_speed_limit=3.0)


@pytest.mark.parametrize(("field", "value"), [("v_d", 0.0), ("duration", float("nan")),
                                              ("lag", -0.1), ("noise_px", -1.0),
                                              ("wheel_speed_max", 0.0)])
def test_bad_values_name_the_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"HarnessConfig.{field}"):
        HarnessConfig(**{field: value})
