"""The env as a learning problem: fair miscalibration, the train/test split at every
reset, the reset ``info`` and the success rule."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from crowrow_env.scenario import ScenarioError, load_scenario
from crowrow_env.vision.camera import CameraModel

CAMERA = {"miscalibrate": "camera"}
DRAWN = ("f", "alpha_x", "alpha_y", "t_x", "t_z", "psi")


def _env(**kw):  # noqa: ANN003, ANN202
    kw.setdefault("dynamics", "kinematic")
    return gym.make("crowrow_env:CropRow-v0", **kw).unwrapped


# ------------------------------------------------------------------ miscalibration
def test_miscalibrate_key_is_validated_and_defaults_to_belief() -> None:
    assert load_scenario("paper").miscalibrate == "belief"
    assert load_scenario("paper", CAMERA).miscalibrate == "camera"
    with pytest.raises(ScenarioError, match=r"miscalibrate.*'belief', 'camera'"):
        load_scenario("paper", {"miscalibrate": "both"})


def test_camera_mode_draws_the_true_camera_and_believes_the_nominal() -> None:
    env = _env(scenario="paper", scenario_overrides=CAMERA)
    belief = _env(scenario="paper")
    nominal = CameraModel()
    seen = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        _, binfo = belief.reset(seed=seed)
        assert env.nominal_camera == nominal
        assert info["nominal_camera"] == dataclasses.asdict(nominal)
        assert info["true_camera"] == dataclasses.asdict(env.camera)
        cam = env.camera
        # every drawn parameter within +-20% of the nominal, the rest (principal point,
        # image size: the feature pixel convention) kept
        for name in DRAWN:
            k = getattr(cam, name) / getattr(nominal, name)
            assert 0.8 <= k <= 1.2 and k != 1.0, name
        assert (cam.x_v0, cam.y_v0, cam.W, cam.H) == (0.0, 0.0, 640, 480)
        # the same stream as the belief draw: the same factors, the roles swapped
        assert cam == belief.nominal_camera and belief.camera == nominal
        seen.append(cam)
    assert len(set(seen)) == len(seen)  # a new camera each episode
    # a seeded reset gives the same camera again
    env.reset(seed=2)
    assert env.camera == seen[2]
    env.close()
    belief.close()


def test_camera_mode_features_and_images_come_from_the_true_camera() -> None:
    # a frame at every step (camera_hz = control_hz), no noise: the measured features
    # are the true camera's exact projection at the step's pose
    over = {**CAMERA, "miscalibration": 0.2, "noise": {"px": 0, "rad": 0},
            "rates": {"camera_hz": 100.0}}
    env = _env(scenario="nominal", scenario_overrides=over)
    env.reset(seed=3)
    nominal = CameraModel()
    assert env.camera != nominal
    max_gap = 0.0
    for k in range(60):
        _, _, term, trunc, info = env.step(np.array([0.3 * np.sin(0.1 * k)], np.float32))
        assert info["features_true"][3] == 1.0  # the row in view
        pose = info["pose"]
        p, d = env.field.row_line(pose, t_x=env.camera.t_x)
        want = env.camera.line_features(pose, p, d).as_observation()
        np.testing.assert_allclose(info["features_true"], want, atol=1e-3)
        np.testing.assert_allclose(info["features_measured"], want, atol=1e-3)  # no noise
        pn, dn = env.field.row_line(pose, t_x=nominal.t_x)
        other = nominal.line_features(pose, pn, dn).as_observation()
        max_gap = max(max_gap, float(np.max(np.abs(other[:2] - want[:2]))))
        assert not (term or trunc)
    assert max_gap > 5.0  # the nominal camera would have seen the row elsewhere (px)
    env.close()
    rgb = _env(scenario="paper", scenario_overrides={**CAMERA, "duration": 0.1},
               obs_type="rgb", image_size=(80, 60))
    rgb.reset(seed=3)
    assert rgb._renderer.camera == rgb.camera.with_resolution(80, 60)
    assert rgb.camera != nominal
    rgb.close()


def test_belief_mode_keeps_the_true_camera_nominal() -> None:
    env = _env(scenario="paper")
    _, info = env.reset(seed=5)
    assert env.camera == CameraModel() and env.nominal_camera != CameraModel()
    assert info["true_camera"] == dataclasses.asdict(CameraModel())
    env.close()
