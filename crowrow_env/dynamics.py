"""The env's two plants behind one interface: PyBullet physics, or the kinematic model.

Both take wheel-speed commands once per control step, pass them through the
unmodeled actuator dynamics D(s) = 1/(lambda s + 1) (discretised exactly at the
control rate) and the wheel-speed limit, and advance one control step.

* ``"pybullet"``: the lagged commands drive the wheel motors (velocity control with a
  torque limit) for ``physics_hz / control_hz`` physics steps on the terrain.
* ``"kinematic"``: the unicycle of Eq. (1), integrated exactly, on flat ground; crop
  damage is counted geometrically by the same rule (wheel contact vs plant radius).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from crowrow_env.camera import CameraModel
from crowrow_env.field import Field
from crowrow_env.kinematics import FirstOrderLag, KinematicRobot
from crowrow_env.robot import RobotSpec


class PyBulletDynamics:
    """The PyBullet world (terrain, robot, wheel motors) stepped at the control rate."""

    def __init__(self, field: Field, spec: RobotSpec, physics_hz: int, control_hz: int,
                 lag: float) -> None:
        from crowrow_env.world import World  # PyBullet is loaded only when used

        self.world = World(field, spec, physics_hz=physics_hz)
        self.substeps = physics_hz // control_hz
        self.lag = FirstOrderLag(lag, 1.0 / control_hz)
        self.spec = spec

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        self.world.reset(pose)
        self.lag.reset(np.asarray(wheel_speeds, float))
        # start rolling: the paper's robot is already at v_d when the experiment starts
        x, y, th = pose
        v = 0.5 * self.spec.wheel_radius * (wheel_speeds[0] + wheel_speeds[1])
        import pybullet as p

        from crowrow_env.world import WHEEL_JOINTS

        p.resetBaseVelocity(self.world.robot_id, [v * math.cos(th), v * math.sin(th), 0.0],
                            [0.0, 0.0, 0.0], physicsClientId=self.world.client_id)
        for j, w in zip(WHEEL_JOINTS, wheel_speeds):
            p.resetJointState(self.world.robot_id, j, 0.0, w,
                              physicsClientId=self.world.client_id)

    def step(self, omega_L: float, omega_R: float) -> None:
        wl, wr = self.lag.step(np.array([omega_L, omega_R]))
        world = self.world
        world.apply_wheel_speeds(wl, wr)
        for _ in range(self.substeps):
            world.step()

    def pose(self) -> tuple[float, float, float]:
        return self.world.pose()

    def wheel_speeds(self) -> tuple[float, float]:
        """Measured wheel speeds (only the joint states: this runs every control step)."""
        import pybullet as p

        from crowrow_env.world import WHEEL_JOINTS

        js = p.getJointStates(self.world.robot_id, WHEEL_JOINTS,
                              physicsClientId=self.world.client_id)
        return js[0][1], js[1][1]

    def camera_pose(self, camera: CameraModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.world.camera_pose_world(camera)

    @property
    def plants_damaged(self) -> int:
        return self.world.plants_damaged

    @property
    def damaged(self) -> NDArray[np.bool_]:
        return self.world.damaged

    def tipped_over(self) -> bool:
        return self.world.tipped_over()

    def close(self) -> None:
        self.world.close()


class KinematicDynamics:
    """The core harness's plant: exact unicycle, lagged and saturated wheel speeds."""

    def __init__(self, field: Field, spec: RobotSpec, control_hz: int, lag: float) -> None:
        self.field = field
        self.spec = spec
        self.robot = KinematicRobot(spec.wheel_radius, spec.track, spec.wheel_speed_limit,
                                    lag, 1.0 / control_hz)
        pl = field.plants
        self._plants = np.stack([pl.x, pl.y], axis=1) if len(pl) else np.zeros((0, 2))
        self._radius = (pl.radius + 0.5 * spec.wheel_width) if len(pl) else np.zeros(0)
        self.damaged = np.zeros(len(pl), bool)
        self._n_damaged = 0
        self._order = np.argsort(self._plants[:, 0]) if len(pl) else np.zeros(0, int)
        self._xs = self._plants[self._order, 0] if len(pl) else np.zeros(0)
        self._steps = 0

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        self.robot.reset(pose, wheel_speeds)
        self.damaged[:] = False
        self._n_damaged = 0
        self._steps = 0

    def step(self, omega_L: float, omega_R: float) -> None:
        self.robot.step(omega_L, omega_R)
        self._steps += 1
        if self._steps % 2 == 0:  # every 20 ms, as the PyBullet world
            self._check_damage()

    def _check_damage(self) -> None:
        if not len(self._xs):
            return
        x, y, th = self.robot.pose
        c, s = math.cos(th), math.sin(th)
        d2 = 0.5 * self.spec.track
        for a, b in ((0.0, d2), (0.0, -d2), (self.spec.castor_x, d2), (self.spec.castor_x, -d2)):
            wx, wy = x + c * a - s * b, y + s * a + c * b
            lo, hi = np.searchsorted(self._xs, (wx - 0.2, wx + 0.2))
            if hi <= lo:
                continue
            idx = self._order[lo:hi]
            d = np.hypot(self._plants[idx, 0] - wx, self._plants[idx, 1] - wy)
            hit = idx[(d <= self._radius[idx]) & ~self.damaged[idx]]
            if hit.size:
                self.damaged[hit] = True
                self._n_damaged += int(hit.size)

    def pose(self) -> tuple[float, float, float]:
        x, y, th = self.robot.pose
        return float(x), float(y), float(th)

    def wheel_speeds(self) -> tuple[float, float]:
        return float(self.robot.wheel_speeds[0]), float(self.robot.wheel_speeds[1])

    def camera_pose(self, camera: CameraModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, y, th = self.robot.pose
        c, s = math.cos(th), math.sin(th)
        R_wr = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.array([x, y, 0.0]) + R_wr @ camera.t_cr, camera.R_cr @ R_wr.T

    @property
    def plants_damaged(self) -> int:
        return self._n_damaged

    def tipped_over(self) -> bool:
        return False

    def close(self) -> None:
        pass
