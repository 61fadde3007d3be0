"""``agents.pipeline:PerceptionRIBVS``: the project's perception on the rgb image feeding
rIBVS, the analytic entry of the leaderboard's pixels track."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the env ids)
from agents.pipeline import PerceptionRIBVS, rescale_features
from crowrow_env.study.evaluation import evaluate
from crowrow_env.vision.camera import INVALID, LineFeatures
from crowrow_env.vision.perception import RowDetector


def test_perception_ribvs_follows_nominal_on_pixels() -> None:
    (res,) = evaluate("agents.pipeline:PerceptionRIBVS", seeds=[1_000_000], env_kwargs={
        "scenario": "nominal", "scenario_overrides": {"duration": 12.0}, "obs_type": "rgb",
        "image_size": (160, 120)})
    m = res.metrics
    assert not res.terminated and res.steps == 1200
    assert m["is_success"] == 1.0  # reached the row; RMS cross-track < 0.1 m over 10 s
    assert m["rms_cross_track"] < 0.08 and m["max_abs_cross_track"] < 0.25


def test_detector_runs_once_per_camera_frame_and_in_the_feature_frame(monkeypatch) -> None:  # noqa: ANN001
    env = gym.make("crowrow_env:CropRow-v0", scenario="nominal", obs_type="rgb",
                   image_size=(160, 120))
    try:
        obs, _ = env.reset(seed=1_000_000)
        pol = PerceptionRIBVS.from_env(env.unwrapped)
        assert pol.image_size == (160, 120) and pol.state(0).detector.camera.W == 160
        assert pol.controller.camera == env.unwrapped.nominal_camera
        calls = []
        detect = RowDetector.detect
        monkeypatch.setattr(RowDetector, "detect",
                            lambda self, img: calls.append(1) or detect(self, img))
        start = np.array([True])
        for _ in range(30):  # 0.3 s at 100 Hz: the 30 Hz camera gives 9 or 10 frames
            action, _ = pol.predict(obs, None, start, True)
            start = np.array([False])
            obs, *_ = env.step(action)
        assert 9 <= len(calls) <= 10
        assert pol.features.valid  # the nominal start sees the row
        assert abs(pol.features.y_v) <= 240 and abs(pol.features.x_v) <= 320  # 640x480 px
        with pytest.raises(ValueError, match="160x120|120x160"):
            pol.predict(np.zeros((10, 10, 3), np.uint8))
    finally:
        env.close()


def test_from_env_needs_rgb_and_rescale_keeps_invalid() -> None:
    env = gym.make("crowrow_env:CropRow-v0", scenario="nominal", dynamics="kinematic")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="obs_type='rgb'"):
            PerceptionRIBVS.from_env(env.unwrapped)
    finally:
        env.close()
    assert rescale_features(INVALID, 4.0, 4.0) is INVALID
    f = rescale_features(LineFeatures(10.0, 60.0, 0.1, "bottom", True), 4.0, 4.0)
    assert (f.x_v, f.y_v, f.theta_v) == pytest.approx((40.0, 240.0, 0.1))
