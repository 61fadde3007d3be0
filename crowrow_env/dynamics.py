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
from crowrow_env.damage import DamageCounter
from crowrow_env.field import Field
from crowrow_env.kinematics import FirstOrderLag, KinematicRobot
from crowrow_env.robot import RobotSpec


class PyBulletDynamics:
    """The PyBullet world (terrain, robot, wheel motors) stepped at the control rate."""

    def __init__(self, field: Field, spec: RobotSpec, physics_hz: int, control_hz: int,
                 lag: float) -> None:
        import pybullet  # loaded only when used

        from crowrow_env.world import WHEEL_JOINTS, World

        self.world = World(field, spec, physics_hz=physics_hz)
        self.substeps = physics_hz // control_hz
        self.lag = FirstOrderLag(lag, 1.0 / control_hz)
        self.spec = spec
        self._p, self._joints = pybullet, WHEEL_JOINTS
        self._cid, self._rid = self.world.client_id, self.world.robot_id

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
        wl, wr = self.lag.step2(omega_L, omega_R)
        world = self.world
        world.apply_wheel_speeds(wl, wr)
        for _ in range(self.substeps):
            world.step()

    def pose(self) -> tuple[float, float, float]:
        return self.world.pose()

    def state(self, tilt_limit: float = math.radians(45)
              ) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """(pose (x, y, theta), wheel speeds, tipped over) from one base query and one
        joint query: the env's per-step read (tipped over as :meth:`World.tipped_over`)."""
        p, cid, rid = self._p, self._cid, self._rid
        pos, (qx, qy, qz, qw) = p.getBasePositionAndOrientation(rid, physicsClientId=cid)
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))
        (_, wl, _, _), (_, wr, _, _) = p.getJointStates(rid, self._joints, physicsClientId=cid)
        return (pos[0], pos[1], yaw), (wl, wr), abs(roll) > tilt_limit or abs(pitch) > tilt_limit

    def wheel_speeds(self) -> tuple[float, float]:
        """Measured wheel speeds (only the joint states: this runs every control step)."""
        import pybullet as p

        from crowrow_env.world import WHEEL_JOINTS

        js = p.getJointStates(self.world.robot_id, WHEEL_JOINTS,
                              physicsClientId=self.world.client_id)
        return js[0][1], js[1][1]

    def camera_pose(self, camera: CameraModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(centre, R_cw) of the camera from the full 3-D base pose, as
        :meth:`World.camera_pose_world` (plain-float arithmetic: it runs at 30 Hz)."""
        p = self._p
        pos, q = p.getBasePositionAndOrientation(self._rid, physicsClientId=self._cid)
        a, b, c, d, e, f, g, h, i = p.getMatrixFromQuaternion(q)  # R_wb, row-major
        tx, _, tz = camera.t_x, 0.0, camera.t_z  # t_cr = (t_x, 0, t_z)
        centre = [pos[0] + a * tx + c * tz, pos[1] + d * tx + f * tz, pos[2] + g * tx + i * tz]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = camera.R_cr.tolist()
        # R_cw = R_cr R_wb^T: entry (k, m) is row k of R_cr dotted with row m of R_wb
        rows = [(r00, r01, r02), (r10, r11, r12), (r20, r21, r22)]
        R_cw = [[k0 * a + k1 * b + k2 * c, k0 * d + k1 * e + k2 * f, k0 * g + k1 * h + k2 * i]
                for k0, k1, k2 in rows]
        return np.array(centre), np.array(R_cw)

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
        self._damage = DamageCounter(field, spec.track, spec.castor_x, spec.wheel_width)
        self._steps = 0

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        self.robot.reset(pose, wheel_speeds)
        self._damage.reset(*self.robot.xyth)
        self._steps = 0

    def step(self, omega_L: float, omega_R: float) -> None:
        self.robot.step(omega_L, omega_R)
        self._steps += 1
        if self._steps % 2 == 0:  # every 20 ms, as the PyBullet world
            self._damage.check(*self.robot.xyth)

    def pose(self) -> tuple[float, float, float]:
        return self.robot.xyth  # type: ignore[return-value]

    def state(self) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """(pose, wheel speeds, tipped over): never tipped on flat ground."""
        return self.robot.xyth, self.robot.wheels, False  # type: ignore[return-value]

    def wheel_speeds(self) -> tuple[float, float]:
        return self.robot.wheels

    def camera_pose(self, camera: CameraModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, y, th = self.robot.xyth
        c, s = math.cos(th), math.sin(th)
        R_wr = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.array([x, y, 0.0]) + R_wr @ camera.t_cr, camera.R_cr @ R_wr.T

    @property
    def plants_damaged(self) -> int:
        return self._damage.count

    @property
    def damaged(self) -> NDArray[np.bool_]:
        return self._damage.damaged

    def tipped_over(self) -> bool:
        return False

    def close(self) -> None:
        pass
