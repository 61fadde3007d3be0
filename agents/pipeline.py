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
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import RIBVS
from baselines.controller import Memory
from baselines.predictor import EnvHandle, Predictor, as_handle
from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures, rescale_features
from crowrow_env.vision.perception import RowDetector

__all__ = ["PerceptionRIBVS", "rescale_features"]


@dataclass
class Track:
    """One env's state: its detector (whose region of interest tracks the row), the last
    image and its features, and rIBVS's memory."""

    detector: RowDetector
    memory: Memory = field(default_factory=Memory)
    last_image: NDArray[np.uint8] | None = None
    features: LineFeatures = INVALID


class PerceptionRIBVS(Predictor[Track]):
    """RowDetector on the rgb observation -> features in the nominal camera's pixels ->
    rIBVS; an SB3 ``PolicyPredictor`` on :class:`~baselines.predictor.Predictor`'s rule
    (one :class:`Track` per batch index, fresh where ``episode_start`` is true).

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
        super().__init__()
        W, H = (int(v) for v in image_size)
        if W < 8 or H < 8:
            raise ValueError(f"image_size must be at least 8x8 px, got {image_size!r}")
        if not (plant_height >= 0 and math.isfinite(plant_height)):
            raise ValueError(f"plant_height must be finite and >= 0 (m), got {plant_height!r}")
        self.image_size = (W, H)
        self.plant_height = float(plant_height)
        self.controller = RIBVS(camera=camera, dt=dt, v_d=v_d, **ribvs_kwargs)

    @property
    def camera(self) -> CameraModel:
        """The nominal camera the detector and rIBVS believe in (this episode's)."""
        return self.controller.camera

    @classmethod
    def from_env(cls, env: object, **kwargs: Any) -> PerceptionRIBVS:
        """Build from an env's fair handle (or an env, whose handle is taken; see
        :func:`~baselines.predictor.as_handle`) whose observations are rgb images: its
        nominal camera, image size, control period, v_d and the crops' nominal height.
        The nominal camera, dt and v_d are re-read at every episode start, as the
        baselines do; ``kwargs`` override any argument (and are kept fixed)."""
        handle = as_handle(env)
        W, H = handle.image_size
        space = handle.observation_space
        if getattr(space, "shape", None) != (H, W, 3) or getattr(space, "dtype", None) != np.uint8:
            raise ValueError(f"PerceptionRIBVS needs an env with obs_type='rgb' (HxWx3 uint8 "
                             f"images), got the observation space {space}")
        base: dict[str, Any] = {"camera": handle.nominal_camera, "image_size": (W, H),
                                "dt": handle.dt, "v_d": handle.v_d,
                                "plant_height": handle.plant_height}
        pol = cls(**{**base, **kwargs})
        pol.controller._fixed = frozenset(kwargs)  # kept fixed on sync, as from_env's
        pol.bind(handle)
        return pol

    def sync(self, handle: EnvHandle) -> None:
        """Re-read the nominal camera, dt and v_d (those not overridden) into rIBVS."""
        self.controller.sync(handle)

    # ------------------------------------------------------------------ one env
    @property
    def features(self) -> LineFeatures:
        """Batch index 0's last features (in the nominal camera's pixels)."""
        return self._states[0].features if self._states else INVALID

    def new_state(self) -> Track:
        W, H = self.image_size
        return Track(RowDetector(camera=self.camera.with_resolution(W, H),
                                 plant_height=0.5 * self.plant_height))

    def split(self, observation: Any) -> tuple[list[Any], bool]:
        """One HxWx3 uint8 image, or a batch (n, H, W, 3)."""
        img = np.asarray(observation)
        W, H = self.image_size
        if img.dtype == np.uint8 and img.shape == (H, W, 3):
            return [img], True
        if img.dtype == np.uint8 and img.ndim == 4 and img.shape[1:] == (H, W, 3):
            return list(img), False
        raise ValueError(f"observation must be a {H}x{W}x3 uint8 image (or a batch of "
                         f"them), got {img.dtype} array of shape {img.shape}")

    def act(self, observation: Any, state: Track, deterministic: bool) -> NDArray[Any]:
        """Detect on a new frame (the env holds each camera frame for several steps, and
        the detector is stateful), then one rIBVS step on the features."""
        img: NDArray[np.uint8] = observation
        if state.last_image is None or not np.array_equal(img, state.last_image):
            cam, (W, H) = self.camera, self.image_size
            state.features = rescale_features(state.detector.detect(img), cam.W / W,
                                              cam.H / H)
            state.last_image = img.copy()
        obs = state.features.as_observation().astype(float)
        return np.array([self.controller.step(obs, state.memory)], dtype=np.float32)
