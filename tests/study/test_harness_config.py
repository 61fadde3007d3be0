"""HarnessConfig holds the scenario's and the robot's records, not copies of their fields."""

from __future__ import annotations

import pytest

from crowrow_env.scenario import Scenario, load_scenario
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.study.harness import HarnessConfig


def test_defaults_are_the_default_scenario_and_robot_spec() -> None:
    cfg = HarnessConfig()
    assert cfg.scenario == Scenario() and cfg.robot == RobotSpec()
    assert (cfg.lag, cfg.start_pose) == (0.0, (0.0, 1.0, 0.0))


def test_from_scenario_holds_the_scenario_and_the_robot() -> None:
    sc = load_scenario("paper")
    spec = RobotSpec(wheel_speed_limit=12.0, track=0.8)
    cfg = HarnessConfig.from_scenario("paper", spec)
    assert cfg.scenario == sc and cfg.robot is spec
    assert cfg.lag == pytest.approx(0.5 * sum(sc.lag))
    assert cfg.start_pose == (sc.start.x, sc.start.y, sc.start.theta)
    over = HarnessConfig.from_scenario(sc, lag=0.1, start_pose=(0, 1, 0), duration=5.0,
                                       noise={"mode": "isotropic"})
    assert (over.lag, over.scenario.duration, over.start_pose) == (0.1, 5.0, (0, 1, 0))
    assert over.scenario.noise.mode == "isotropic" and over.scenario.noise.px == sc.noise.px
    assert over.robot == RobotSpec()


def test_a_scenario_override_is_checked_by_the_scenario() -> None:
    with pytest.raises(ValueError, match="unknown scenario key 'wheel_speed_limit'"):
        HarnessConfig.from_scenario("paper", wheel_speed_limit=3.0)
    with pytest.raises(ValueError, match="scenario key 'v_d'"):
        HarnessConfig.from_scenario(Scenario(), v_d=0.0)


@pytest.mark.parametrize(("field", "value"), [("lag", -0.1), ("lag", float("nan")),
                                              ("start_pose", (0.0, 1.0)),
                                              ("scenario", "paper")])
def test_bad_values_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"HarnessConfig.{field}"):
        HarnessConfig(**{field: value})
