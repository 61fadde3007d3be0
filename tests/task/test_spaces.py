"""The env's axes as registries: action types, observation types, feature sources."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import pytest
from gymnasium import spaces

from crowrow_env.actions import ACTION_TYPES, ActionType, OmegaAction
from crowrow_env.dynamics import DYNAMICS, Dynamics, KinematicDynamics, PyBulletDynamics
from crowrow_env.env import CropRowEnv
from crowrow_env.observations import OBS_TYPES, FeaturesObservation
from crowrow_env.sim.kinematics import unicycle_to_wheels
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.vision.sensing import FEATURE_SOURCES

SPEC = RobotSpec()


def test_registries_are_keyed_by_the_keyword_values() -> None:
    assert list(ACTION_TYPES) == ["omega", "unicycle", "wheels"]
    assert list(OBS_TYPES) == ["features", "rgb", "dict", "field_features", "field_rgb",
                               "field_features_rear"]
    assert list(FEATURE_SOURCES) == ["geometry", "perception", "tracked"]
    assert list(DYNAMICS) == ["pybullet", "kinematic"]
    for registry in (ACTION_TYPES, OBS_TYPES, FEATURE_SOURCES):
        assert all(cls.name == key for key, cls in registry.items())
    assert {k: c.needs_image for k, c in FEATURE_SOURCES.items()} == {
        "geometry": False, "perception": True, "tracked": True}
    assert {k: c.needs_image for k, c in OBS_TYPES.items()} == {
        "features": False, "rgb": True, "dict": True, "field_features": False,
        "field_rgb": True, "field_features_rear": False}
    assert [k for k, c in FEATURE_SOURCES.items() if c.uses_odometry] == ["tracked"]
    members = [m for m in dir(Dynamics) if not m.startswith("_")]
    assert {"new_episode", "step", "state", "camera_pose", "plants_damaged", "close"} <= set(
        members)
    for cls in (KinematicDynamics, PyBulletDynamics):
        assert all(hasattr(cls, m) for m in members), cls


def test_a_plant_serves_every_episode_of_an_env() -> None:
    from crowrow_env.episode import draw_episode
    from crowrow_env.scenario import load_scenario

    sc = load_scenario("paper")
    plant = KinematicDynamics(SPEC, 200, 100)
    runs = []
    for seed in (1, 2, 1):
        ep = draw_episode(sc, np.random.default_rng(seed))
        plant.new_episode(ep.field, ep.lag, ep.start, (7.5, 7.5))
        assert isinstance(plant, Dynamics)
        runs.append([plant.step(7.0, 8.0) for _ in range(100)])
    assert runs[0] == runs[2] != runs[1]


def _choices(parser: argparse.ArgumentParser, command: str, flag: str) -> list[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    act = next(a for a in sub.choices[command]._actions if flag in a.option_strings)
    return list(act.choices)


def test_the_cli_choices_come_from_the_registries() -> None:
    from crowrow_env.study.cli import build_parser

    parser = build_parser()
    assert _choices(parser, "reproduce", "--feature-source") == list(FEATURE_SOURCES)
    assert _choices(parser, "reproduce", "--dynamics") == list(DYNAMICS)


@pytest.mark.parametrize(("name", "action", "wheels", "clipped"), [
    ("omega", [0.5], unicycle_to_wheels(1.5, 0.5, SPEC.wheel_radius, SPEC.track), False),
    ("omega", [9.0], unicycle_to_wheels(1.5, 1.5, SPEC.wheel_radius, SPEC.track), True),
    ("unicycle", [1.0, -0.2], unicycle_to_wheels(1.0, -0.2, SPEC.wheel_radius, SPEC.track),
     False),
    ("unicycle", [3.0, 1.5], unicycle_to_wheels(3.0, 1.5, SPEC.wheel_radius, SPEC.track),
     True),  # inside the Box, but past the wheels' 15 rad/s: saturated by the robot
    ("wheels", [3.0, -4.0], (3.0, -4.0), False),
    ("wheels", [30.0, 0.0], (15.0, 0.0), True),
])
def test_action_types_map_to_wheel_speeds(name: str, action: list, wheels: tuple,
                                          clipped: bool) -> None:
    act = ACTION_TYPES[name](SPEC, 1.5, 1.5, 3.0)
    wl, wr, was_clipped = act.to_wheels(np.array(action, np.float32))
    assert (wl, wr) == pytest.approx(wheels, rel=1e-6) and was_clipped is clipped
    assert act.space.contains(np.clip(np.array(action, np.float32), act.space.low,
                                      act.space.high))


@pytest.mark.parametrize("bad", [[np.nan], "0.1", [1 + 2j], [[0.1, 0.2]], [0.1, 0.2]])
def test_action_types_reject_bad_actions(bad: Any) -> None:
    act = OmegaAction(SPEC, 1.5, 1.5, 3.0)
    with pytest.raises(ValueError, match="action must"):
        act.to_wheels(bad)


class Reverse(ActionType):
    """[v] m/s backwards along the heading, omega = 0: a new action type is one class."""

    name = "reverse"

    def _bounds(self) -> tuple[list[float], list[float]]:
        return [0.0], [1.0]

    def _wheels(self, a: list[float]) -> tuple[float, float]:
        return unicycle_to_wheels(-a[0], 0.0, self._r, self._d)


class FeaturesAndOdometry(FeaturesObservation):
    """Features plus (v, omega) as applied: a new observation type is one class."""

    name = "odometry"

    def space(self) -> spaces.Box:
        f = self._features_space()
        return spaces.Box(np.r_[f.low, -10.0, -10.0].astype(np.float32),
                          np.r_[f.high, 10.0, 10.0].astype(np.float32))

    def observe(self, features: np.ndarray, image: np.ndarray) -> Any:
        v, omega = self.env.odometry
        return np.r_[features, v, omega].astype(np.float32)


def test_new_axis_types_are_one_class_each(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(ACTION_TYPES, "reverse", Reverse)
    monkeypatch.setitem(OBS_TYPES, "odometry", FeaturesAndOdometry)
    env = CropRowEnv(scenario="nominal", dynamics="kinematic", action_type="reverse",
                     obs_type="odometry", scenario_overrides={"lag": [0.0, 0.0]})
    obs, info = env.reset(seed=0)
    assert obs.shape == (6,) and env.observation_space.contains(obs)
    x0 = info["pose"][0]
    for _ in range(50):
        obs, _, _, _, info = env.step(np.array([1.0], np.float32))
    assert env.observation_space.contains(obs)
    assert info["pose"][0] < x0 and info["v"] == pytest.approx(-1.0)
    assert obs[4] == np.float32(info["v"]) and obs[5] == np.float32(info["omega"])
    env.close()


@pytest.mark.parametrize("obs_type", list(OBS_TYPES))
def test_observation_types_match_their_spaces(obs_type: str) -> None:
    env = CropRowEnv(scenario="nominal", dynamics="kinematic", obs_type=obs_type,
                     image_size=(32, 24))
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    first = obs["features"] if obs_type == "dict" else obs
    first = first["rgb"] if isinstance(first, dict) else first
    first[...] = 0  # the env hands out copies
    obs2, *_ = env.step(np.zeros(1, np.float32))
    assert env.observation_space.contains(obs2)
    env.close()
