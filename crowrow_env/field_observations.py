"""The observation types of the whole-field task (:mod:`crowrow_env.field_task`): what a
real robot has besides the camera, registered in
:data:`~crowrow_env.observations.OBS_TYPES`.

* ``field_features``: Box float32 (x_v, y_v, theta_v, valid, odo_distance, odo_heading,
  row_end): the line features of the ``features`` type, the wheel odometry over the last
  control step (the distance driven, m, and the heading change, rad, from the measured
  wheel speeds: v h and omega h; one decision without an action repeat), and the row-end
  flag (1.0 when the end of the followed row is seen). The flag is computed by the
  perception from the image for the image feature sources (``perception``,
  ``tracked``: :class:`~crowrow_env.vision.row_end.RowEndDetector` on the detector's RoI
  and vegetation mask), and geometrically for ``geometry`` (the row's far end in the
  nominal camera's view, :meth:`~crowrow_env.field_task.FieldTask.row_end_in_view`);
  like the features it changes only at camera frames.
* ``field_rgb``: Dict ``{"rgb": image, "odometry": (odo_distance, odo_heading)}``: a
  learned policy infers the row end from the image.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from crowrow_env.observations import ObservationType
from crowrow_env.sim.kinematics import wheels_to_unicycle

#: The odometry entries' bounds: metres and radians over one control step.
ODOMETRY_BOUND = (1.0, math.pi)


def _odometry_space() -> spaces.Box:
    d, a = ODOMETRY_BOUND
    return spaces.Box(np.array([-d, -a], np.float32), np.array([d, a], np.float32))


class _Odometry(ObservationType):
    """The wheel odometry of the last control step, read from the env's plant."""

    def odometry(self) -> tuple[float, float]:
        env = self.env
        _, (wl, wr), _ = env.plant.state()
        v, omega = wheels_to_unicycle(wl, wr, env.robot_spec.wheel_radius,
                                      env.robot_spec.track)
        return v * env.dt, omega * env.dt


class FieldFeaturesObservation(_Odometry):
    name = "field_features"

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        from crowrow_env.vision.row_end import RowEndDetector

        self.row_end_detector = RowEndDetector()
        self._frame: NDArray[np.float32] | None = None
        self._flag = 0.0

    def space(self) -> spaces.Box:
        f, o = self._features_space(), _odometry_space()
        return spaces.Box(np.concatenate([f.low, o.low, [0.0]]).astype(np.float32),
                          np.concatenate([f.high, o.high, [1.0]]).astype(np.float32))

    def _row_end(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> float:
        """The flag, recomputed when a new frame came (the env builds a new features
        array at each frame)."""
        env = self.env
        if env.t == 0.0 and features is not self._frame:  # a new episode
            self.row_end_detector.reset()
        if features is not self._frame:
            self._frame = features
            if env.sensor.needs_image:
                dbg = env.sensor.detector.debug
                flag = self.row_end_detector.update(image, dbg.roi, dbg.mask)
            else:
                probe = getattr(env.task, "row_end_in_view", None)
                flag = bool(probe(env.plant.pose(), env.camera.t_x)) if probe else False
            self._flag = 1.0 if flag else 0.0
        return self._flag

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        d, a = self.odometry()
        return np.array([*features.tolist(), d, a, self._row_end(features, image)],
                        np.float32)


class FieldRGBObservation(_Odometry):
    name = "field_rgb"
    needs_image = True

    def space(self) -> spaces.Dict:
        return spaces.Dict({"rgb": self._image_space(), "odometry": _odometry_space()})

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        return {"rgb": image.copy(), "odometry": np.array(self.odometry(), np.float32)}


FIELD_OBS_TYPES: dict[str, type[ObservationType]] = {
    c.name: c for c in (FieldFeaturesObservation, FieldRGBObservation)}
