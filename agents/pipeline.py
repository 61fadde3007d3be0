"""Analytic pipelines on pixels: the project's perception feeding an analytic law.

:class:`PerceptionRIBVS` (spec ``agents.pipeline:PerceptionRIBVS``) is the analytic entry
of the leaderboard's *pixels* track. On the env's rgb observation (``obs_type="rgb"``)
it runs :class:`~crowrow_env.vision.perception.RowDetector` on each new camera frame
and feeds the detected line features to :class:`~baselines.RIBVS` (Eqs. 13-19).

What it knows, as the baselines do: the env's NOMINAL camera (what the operator believes
the mounting and intrinsics to be; with ``miscalibrate: camera`` the true camera differs
from it by up to 20%), the control period, v_d and the crops' nominal height (for the
detector's plant-height correction, as the env's own perception uses). It gets no
ground truth: the detector is not seeded with the true row (the env's perception is,
under assumption A2); its first frames search the image (Hough) for the row nearest the
robot.

Frames. The env holds each camera frame for several control steps (30 Hz against
100 Hz); the detector is stateful (its region of interest tracks the row), so it runs
only when the image changes, and the last features are repeated in between.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import RIBVS
from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures
from crowrow_env.vision.perception import RowDetector


def rescale_features(f: LineFeatures, sx: float, sy: float) -> LineFeatures:
    """``f`` in an image scaled by (sx, sy) (px per px): P scales, theta_v (rad) follows
    the pixel aspect ratio; invalid features stay invalid."""
    if not f.valid:
        return f
    th = math.atan2(math.sin(f.theta_v) * sx, math.cos(f.theta_v) * sy)
    return LineFeatures(f.x_v * sx, f.y_v * sy, th, f.border, True)


class PerceptionRIBVS:
    """RowDetector on the rgb observation -> features in the nominal camera's pixels ->
    rIBVS; an SB3-style ``predict`` policy for one env.

    Args:
        camera: the nominal camera the controller and the detector believe in; its
            (W, H) is the feature frame (640x480 for the env's camera).
        image_size: (W, H) of the rgb observations (px).
        dt, v_d: the control period (s) and desired speed (m/s), for rIBVS.
        plant_height: the crops' height (m); the detector maps plant pixels down to
            their ground base from half of it.
        **ribvs_kwargs: passed to :class:`~baselines.RIBVS`.
    """

    def __init__(self, camera: CameraModel | None = None,
                 image_size: tuple[int, int] = (160, 120), dt: float = 0.01,
                 v_d: float = 1.5, plant_height: float = 0.3, **ribvs_kwargs: Any) -> None:
        self.camera = camera if camera is not None else CameraModel()
        W, H = (int(v) for v in image_size)
        if W < 8 or H < 8:
            raise ValueError(f"image_size must be at least 8x8 px, got {image_size!r}")
        if not (plant_height >= 0 and math.isfinite(plant_height)):
            raise ValueError(f"plant_height must be finite and >= 0 (m), got {plant_height!r}")
        self.image_size = (W, H)
        self.detector = RowDetector(camera=self.camera.with_resolution(W, H),
                                    plant_height=0.5 * float(plant_height))
        self.controller = RIBVS(camera=self.camera, dt=dt, v_d=v_d, **ribvs_kwargs)
        self._sx, self._sy = self.camera.W / W, self.camera.H / H
        self._last_image: NDArray[np.uint8] | None = None
        self.features: LineFeatures = INVALID

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> PerceptionRIBVS:
        """Build for a :class:`~crowrow_env.env.CropRowEnv` with ``obs_type="rgb"`` (after
        its reset): its nominal camera, image size, control period, v_d and plant height."""
        if getattr(env, "obs_type", None) != "rgb":
            raise ValueError("PerceptionRIBVS needs an env with obs_type='rgb', got "
                             f"obs_type={getattr(env, 'obs_type', None)!r}")
        base = {"camera": env.nominal_camera, "image_size": env.image_size, "dt": env.dt,
                "v_d": env.scenario.v_d, "plant_height": env.scenario.field.plant_height}
        return cls(**{**base, **kwargs})

    def reset(self) -> None:
        """Forget the track and the controller's memory (a new episode)."""
        self.detector.reset()
        self.controller.reset()
        self._last_image = None
        self.features = INVALID

    def predict(self, observation: NDArray[np.uint8], state: Any = None,
                episode_start: NDArray[np.bool_] | None = None,
                deterministic: bool = False) -> tuple[NDArray[np.float32], None]:
        """SB3 ``PolicyPredictor.predict`` on one HxWx3 uint8 image -> ``[omega]`` (rad/s)."""
        img = np.asarray(observation)
        W, H = self.image_size
        if img.shape != (H, W, 3) or img.dtype != np.uint8:
            raise ValueError(f"observation must be a {H}x{W}x3 uint8 image, got "
                             f"{img.dtype} array of shape {img.shape}")
        start = episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])
        if start:
            self.reset()
        if self._last_image is None or not np.array_equal(img, self._last_image):
            self.features = rescale_features(self.detector.detect(img), self._sx, self._sy)
            self._last_image = img.copy()
        action, _ = self.controller.predict(self.features.as_observation(), None,
                                            np.array([start]), deterministic)
        return action, None
