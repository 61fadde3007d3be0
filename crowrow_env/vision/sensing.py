"""Sensing: the feature sources (the env's ``feature_source`` axis, one class each, in
:data:`FEATURE_SOURCES`), the camera clock (sample-and-hold) and the feature noise.

A feature source turns a camera frame into the measured line features, in the pixels of
the 640x480 feature frame, once per frame:

* ``geometry`` (:class:`GeometryFeatures`): the true features (the exact projection of
  the row line by the true camera at its actual 3-D pose) plus the scenario's noise
  (:func:`noisy_features`); needs no image.
* ``perception`` (:class:`PerceptionFeatures`):
  :class:`~crowrow_env.vision.perception.RowDetector` on the rendered image, frame by
  frame, with the believed camera for its ground fit.
* ``tracked`` (:class:`TrackedFeatures`): that detector inside
  :class:`~crowrow_env.vision.tracking.RowTracker`, a Kalman filter on the row's ground
  line predicted from the wheel odometry (v, omega) between frames.

Each knows whether it needs an image (``needs_image``) and whether it reads the wheel
odometry (``uses_odometry``). A new source is one subclass of :class:`FeatureSource` and
one entry of :data:`FEATURE_SOURCES`; it reads what it needs from the scenario record it
is given (``scenario.noise``, ``scenario.field``), so a new scenario parameter reaches it
without the env passing it on.

Noise models (``mode``), both turning theta_v by N(0, sigma_rad):

* ``"along_border"`` (the default): a detector that fits a line and intersects it with
  the border reports P exactly on its border, so the noise moves P *along* its border
  (x_v on the bottom row, y_v on a side column) by N(0, sigma_px); P is then kept inside
  the border segment.
* ``"isotropic"``: a detector that reports P at the lowest detected plant, or rounded,
  puts it off its border: x_v and y_v each move by N(0, sigma_px), and P is then kept
  inside the image, so a P on the bottom row moves into the image half the time.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures, rescale_features

#: The feature-noise models (see the module docstring).
NOISE_MODES = ("along_border", "isotropic")


def noisy_features(
    f: LineFeatures, camera: CameraModel, sigma_px: float, sigma_rad: float,
    rng: np.random.Generator, mode: str = "along_border",
) -> LineFeatures:
    """``f`` with the noise model ``mode`` above (px and rad standard deviations);
    invalid features pass through unchanged. An unknown ``mode`` raises ValueError."""
    if mode not in NOISE_MODES:
        raise ValueError(f"noise mode must be one of {list(NOISE_MODES)}, got {mode!r}")
    if not f.valid or (sigma_px <= 0 and sigma_rad <= 0):
        return f
    n_px = rng.normal(0.0, sigma_px) if sigma_px > 0 else 0.0
    n_rad = rng.normal(0.0, sigma_rad) if sigma_rad > 0 else 0.0
    hw, hh = camera.W / 2.0, camera.H / 2.0
    x_v, y_v = f.x_v, f.y_v
    if mode == "isotropic":
        n_px2 = rng.normal(0.0, sigma_px) if sigma_px > 0 else 0.0
        x_v = min(max(x_v + n_px, -hw), hw)
        y_v = min(max(y_v + n_px2, -hh), hh)
    elif f.border == "bottom":
        x_v = min(max(x_v + n_px, -hw), hw)
    else:
        y_v = min(max(y_v + n_px, -hh), hh)
    th = f.theta_v + n_rad
    th = math.atan2(math.sin(th), math.cos(th))
    if th <= -math.pi:
        th += 2 * math.pi
    return LineFeatures(x_v, y_v, th, f.border, True)


def apply_noise(f: LineFeatures, camera: CameraModel, noise: Any,
                rng: np.random.Generator) -> LineFeatures:
    """``f`` with the scenario's feature noise: ``noise`` is its ``Noise`` record (``px``,
    ``rad``, ``mode``; :func:`noisy_features`). Every reader of the record goes through
    here, so a new noise parameter is read in one place."""
    return noisy_features(f, camera, noise.px, noise.rad, rng, noise.mode)


class SampleAndHold:
    """Decides when a camera frame is taken: at t = k / rate_hz, with the control loop
    running at ``control_dt``; the latest frame is held until the next one."""

    def __init__(self, rate_hz: float, control_dt: float) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"camera rate must be finite and > 0, got {rate_hz!r}")
        self.period = 1.0 / rate_hz
        self.control_dt = control_dt
        self.reset()

    def reset(self) -> None:
        self._next_t = 0.0
        self.held: LineFeatures = INVALID

    def due(self, t: float) -> bool:
        """Whether a new frame is taken at control time ``t`` (call once per step)."""
        if t + 1e-9 >= self._next_t:
            while self._next_t <= t + 1e-9:
                self._next_t += self.period
            return True
        return False


class FeatureSource:
    """The base of the feature sources (module docstring).

    Args:
        scenario: the scenario record (a :class:`~crowrow_env.scenario.Scenario`); a
            source reads its ``noise`` and ``field`` records.
        image_size: (W, H) of the rendered image the source is given (pixels).

    Attributes:
        detector: the image detector (None for ``geometry``); ``debug.roi`` where it has
            one is drawn by the env's ``render``.
    """

    name: ClassVar[str]
    needs_image: ClassVar[bool] = False
    uses_odometry: ClassVar[bool] = False

    def __init__(self, scenario: Any, image_size: tuple[int, int]) -> None:
        self.scenario = scenario
        self.image_size = image_size
        self.detector: Any = None
        self.camera = self.nominal_camera = CameraModel()

    def new_episode(self, camera: CameraModel, nominal_camera: CameraModel,
                    noise: np.random.Generator) -> None:
        """Start an episode: the true ``camera`` (its 640x480 pixels are the feature
        frame), the believed ``nominal_camera`` and the feature-noise stream."""
        self.camera, self.nominal_camera, self.noise = camera, nominal_camera, noise

    def measure(self, true: LineFeatures, image: NDArray[np.uint8] | None,
                first: bool) -> LineFeatures:
        """The measured features of a frame whose true features are ``true`` and image
        ``image`` (None where the source needs none); ``first``: the episode's first."""
        raise NotImplementedError

    def odometry(self, v: float, omega: float, dt: float) -> None:
        """The applied (v m/s, omega rad/s) over the last control step of ``dt`` s."""

    def to_image(self, f: LineFeatures) -> LineFeatures:
        """Features in the 640x480 feature frame, converted to image pixels."""
        W, H = self.image_size
        return rescale_features(f, W / self.camera.W, H / self.camera.H)


class GeometryFeatures(FeatureSource):
    """The true features plus the scenario's noise (``scenario.noise``)."""

    name = "geometry"

    def measure(self, true: LineFeatures, image: NDArray[np.uint8] | None,
                first: bool) -> LineFeatures:
        return apply_noise(true, self.camera, self.scenario.noise, self.noise)


class PerceptionFeatures(FeatureSource):
    """:class:`~crowrow_env.vision.perception.RowDetector` on each frame's image; its RoI
    starts on the row to be followed (assumption A2: seeded with the first frame's true
    features)."""

    name = "perception"
    needs_image = True

    def new_episode(self, camera: CameraModel, nominal_camera: CameraModel,
                    noise: np.random.Generator) -> None:
        from crowrow_env.vision.perception import RowDetector  # OpenCV only when used

        super().new_episode(camera, nominal_camera, noise)
        W, H = self.image_size
        self.detector = RowDetector(camera=nominal_camera.with_resolution(W, H),
                                    plant_height=0.5 * self.scenario.field.plant_height)

    def _detect(self, image: NDArray[np.uint8]) -> LineFeatures:
        f: LineFeatures = self.detector.detect(image)
        return f

    def measure(self, true: LineFeatures, image: NDArray[np.uint8] | None,
                first: bool) -> LineFeatures:
        assert image is not None
        if first:
            self.detector.seed_track(self.to_image(true))
        W, H = self.image_size
        return rescale_features(self._detect(image), self.camera.W / W, self.camera.H / H)


class TrackedFeatures(PerceptionFeatures):
    """The detector inside :class:`~crowrow_env.vision.tracking.RowTracker`, predicted by
    the wheel odometry between frames."""

    name = "tracked"
    uses_odometry = True

    def new_episode(self, camera: CameraModel, nominal_camera: CameraModel,
                    noise: np.random.Generator) -> None:
        from crowrow_env.vision.tracking import RowTracker

        super().new_episode(camera, nominal_camera, noise)
        self.detector = RowTracker(detector=self.detector)

    def _detect(self, image: NDArray[np.uint8]) -> LineFeatures:
        f: LineFeatures = self.detector.track(image)
        return f

    def odometry(self, v: float, omega: float, dt: float) -> None:
        self.detector.odometry(v, omega, dt)


#: The feature sources by the env's ``feature_source`` keyword.
FEATURE_SOURCES: dict[str, type[FeatureSource]] = {
    c.name: c for c in (GeometryFeatures, PerceptionFeatures, TrackedFeatures)}
