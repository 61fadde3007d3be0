"""``obs_type="field_features_rear"``: the whole-field observation and a rear camera.
The front camera's episode is the one ``field_features`` gives, bit for bit; the rear
camera sees the row behind (a lateral offset puts the row on the other side of its
image, a heading turns the line alike in both); it sees nothing before the field;
PyBullet and perception run."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the ids)

NO_NOISE = {"noise": {"px": 0.0, "rad": 0.0}, "miscalibration": 0.0}


def _env(obs_type: str, dynamics: str = "kinematic", source: str = "geometry",
         **over: object) -> gym.Env:
    return gym.make("crowrow_env:CropRow-Field-Features-v1", obs_type=obs_type,
                    dynamics=dynamics, feature_source=source,
                    scenario_overrides=dict(over) or None)


@pytest.mark.parametrize("dynamics", ["kinematic", "pybullet"])
def test_the_front_camera_episode_is_field_features_bit_for_bit(dynamics: str) -> None:
    a, b = _env("field_features", dynamics), _env("field_features_rear", dynamics)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    assert b.observation_space.shape == (11,) and b.observation_space.contains(ob)
    assert np.array_equal(oa, ob[:7])
    action = np.array([0.2], np.float32)
    for _ in range(120):
        oa, ra, ta, _, ia = a.step(action)
        ob, rb, tb, _, ib = b.step(action)
        assert np.array_equal(oa, ob[:7]) and ra == rb and ta == tb
        assert ia["pose"] == ib["pose"]
        assert b.observation_space.contains(ob)


def _rear(pose: tuple[float, float, float]) -> np.ndarray:
    env = _env("field_features_rear", **NO_NOISE)
    obs, _ = env.reset(seed=0, options={"start_pose": pose})
    return obs


def test_the_rear_camera_sees_the_row_behind_mirrored() -> None:
    x0 = 10.0  # mid-row: the row lies ahead and behind
    on = _rear((x0, 0.0, 0.0))
    assert on[3] == 1.0 and on[10] == 1.0  # both cameras see it
    np.testing.assert_allclose(on[7:10], on[0:3], atol=1e-3)  # on the line: the same view
    left = _rear((x0, 0.1, 0.0))  # 10 cm to the left of the row
    front, rear = left[0:3], left[7:10]
    assert abs(front[0]) > 5.0  # the front camera sees the row off-centre (x_v: px from
    # the image's centre column) and the rear camera on the other side, by as much
    assert rear[0] == pytest.approx(-front[0], abs=1e-3)
    turned = _rear((x0, 0.0, 0.1))  # heading 0.1 rad to the left: both images see the
    # line turned alike (the rear camera's axis is turned by pi, and so is a line)
    assert turned[9] == pytest.approx(turned[2], abs=1e-3) and abs(turned[2]) > 0.01


def test_before_the_field_the_rear_camera_sees_nothing() -> None:
    obs = _rear((-3.0, 0.0, 0.0))  # in the headland, facing the first row
    assert obs[3] == 1.0 and obs[10] == 0.0


def test_perception_runs_on_the_rear_image() -> None:
    env = _env("field_features_rear", "pybullet", "perception")
    obs, _ = env.reset(seed=1, options={"start_pose": (10.0, 0.0, 0.0)})
    seen = []
    for _ in range(40):
        obs, *_ = env.step(np.zeros(1, np.float32))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        seen.append(obs[10])
    assert max(seen) == 1.0  # the rear detector found the row behind
