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
* ``field_features_rear``: ``field_features`` and then the line features of a second,
  rear camera (x_v, y_v, theta_v, valid; 11 entries), as in Ahmadi et al. 2020's front
  and back cameras: the front camera's model mounted the other way round, ``t_x``
  behind the drive axle at the same height and tilt, looking back
  (:meth:`~crowrow_env.dynamics.PyBulletDynamics.camera_pose` with ``facing_back``). It
  sees the target row's line (:meth:`~crowrow_env.field_task.FieldTask.row_line` from
  the pose turned by pi) and is measured by a second instance of the env's feature
  source at the same camera frames: for ``geometry`` the true features plus the
  scenario's noise from its own stream (seeded by the episode's seed, so the front
  camera's episode is the one ``field_features`` gives); for ``perception`` and
  ``tracked`` its own detector on its own rendered image, seeded with the first frame in
  which the rear camera sees the row (for ``tracked`` predicted by the odometry as the
  rear camera moves: -v, omega). The rear camera is a copy of the front one, its
  miscalibration included: the episode's true camera model, mounted the other way
  round, believed to be the nominal one.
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


class RearFieldFeaturesObservation(FieldFeaturesObservation):
    name = "field_features_rear"

    #: The salt of the rear camera's noise stream (beside the episode's seed).
    NOISE_SALT = 0x2EA2

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        from crowrow_env.vision.sensing import FEATURE_SOURCES

        self.rear_sensor = FEATURE_SOURCES[env.feature_source](env.scenario, env.image_size)
        self._rear_frame: NDArray[np.float32] | None = None
        self._rear = np.zeros(4, np.float32)
        self._rear_started = False

    def space(self) -> spaces.Box:
        base, f = super().space(), self._features_space()
        return spaces.Box(np.concatenate([base.low, f.low]).astype(np.float32),
                          np.concatenate([base.high, f.high]).astype(np.float32))

    def rear_features(self, features: NDArray[np.float32]) -> NDArray[np.float32]:
        """The rear camera's measured features of the current frame (recomputed when a
        new frame came, like the front camera's)."""
        from crowrow_env.vision.camera import INVALID

        env = self.env
        if features is self._rear_frame:
            return self._rear
        self._rear_frame = features
        first = env.t == 0.0
        cam = env.camera  # the true front camera's model, mounted the other way round
        if first:
            seed = int(getattr(env, "episode_seed", 0) or 0)
            self.rear_sensor.new_episode(cam, env.nominal_camera, np.random.default_rng(
                [seed, self.NOISE_SALT]))
        x, y, th = env.plant.pose()
        line = env.task.row_line((x, y, th + math.pi), cam.t_x)
        centre, R_cw = env.plant.camera_pose(cam, as_arrays=False, facing_back=True)
        true = INVALID if line is None else cam.line_features_3d(centre, R_cw, *line)
        image = None
        if self.rear_sensor.needs_image:
            image = env._renderer.render(centre, R_cw)
            if not self._rear_started and not true.valid:
                self._rear = INVALID.as_observation()  # no row behind yet to seed on
                return self._rear
        meas = self.rear_sensor.measure(true, image, first or not self._rear_started)
        self._rear_started = True
        self._rear = meas.as_observation()
        return self._rear

    def observe(self, features: NDArray[np.float32], image: NDArray[np.uint8]) -> Any:
        env = self.env
        if env.t == 0.0:
            self._rear_started = False
            self._rear_frame = None
        elif self.rear_sensor.uses_odometry and self._rear_started:
            v, omega = env.odometry  # the rear camera moves back as the robot drives on
            self.rear_sensor.odometry(-v, omega, env.dt)
        front = super().observe(features, image)
        return np.concatenate([front, self.rear_features(features)]).astype(np.float32)


FIELD_OBS_TYPES: dict[str, type[ObservationType]] = {
    c.name: c for c in (FieldFeaturesObservation, FieldRGBObservation,
                        RearFieldFeaturesObservation)}
