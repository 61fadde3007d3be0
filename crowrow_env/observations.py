"""Observation types: the env's ``obs_type`` axis, one class each, in :data:`OBS_TYPES`.

An observation type is built with the env (``ObservationType(env)``), knows its space
(:meth:`ObservationType.space`) and whether it needs a rendered image, and builds each
observation from the current frame's measured features and image
(:meth:`ObservationType.observe`, a fresh array every call); a type that needs more
(wheel odometry over the last decision, say) reads it from the env it was built with.

* ``features``: Box float32 (x_v, y_v, theta_v, valid), in pixels of the 640x480 camera
  and radians; (0, 0, 0, 0) for an invalid frame, where only ``valid`` tells it from a
  robot on the row.
* ``rgb``: Box uint8 (H, W, 3), the camera image at the env's ``image_size``.
* ``dict``: both, keys ``"features"`` and ``"rgb"``.

A new observation type is one subclass and one entry of :data:`OBS_TYPES`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray


def feature_space(W: int, H: int) -> spaces.Box:
    """The features' Box for a W x H feature frame: P within 4 image sides of the
    centre (a border point outside the image is clamped to its border long before),
    theta_v in [-pi, pi], valid in [0, 1]."""
    big = 4.0 * max(W, H)
    return spaces.Box(np.array([-big, -big, -math.pi, 0.0], np.float32),
                      np.array([big, big, math.pi, 1.0], np.float32))


class ObservationType:
    """The base of the observation types (module docstring).

    Args:
        env: the env (its ``camera`` gives the feature frame, ``image_size`` the image).
    """

    name: ClassVar[str]
    needs_image: ClassVar[bool] = False

    def __init__(self, env: Any) -> None:
        self.env = env

    def space(self) -> spaces.Space[Any]:
        raise NotImplementedError

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        """The observation of the current frame (copies: the env keeps its own)."""
        raise NotImplementedError

    def _features_space(self) -> spaces.Box:
        return feature_space(self.env.camera.W, self.env.camera.H)

    def _image_space(self) -> spaces.Box:
        W, H = self.env.image_size
        return spaces.Box(0, 255, (H, W, 3), np.uint8)


class FeaturesObservation(ObservationType):
    name = "features"

    def space(self) -> spaces.Box:
        return self._features_space()

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        return features.copy()


class RGBObservation(ObservationType):
    name = "rgb"
    needs_image = True

    def space(self) -> spaces.Box:
        return self._image_space()

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        return image.copy()


class DictObservation(ObservationType):
    name = "dict"
    needs_image = True

    def space(self) -> spaces.Dict:
        return spaces.Dict({"features": self._features_space(), "rgb": self._image_space()})

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        return {"features": features.copy(), "rgb": image.copy()}


#: The observation types by the env's ``obs_type`` keyword.
OBS_TYPES: dict[str, type[ObservationType]] = {
    c.name: c for c in (FeaturesObservation, RGBObservation, DictObservation)}

from crowrow_env.field_observations import FIELD_OBS_TYPES  # noqa: E402 (the base first)

OBS_TYPES.update(FIELD_OBS_TYPES)
