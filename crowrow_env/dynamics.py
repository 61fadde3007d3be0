"""The env's plants behind one interface (:class:`Dynamics`): PyBullet physics, or the
kinematic model, chosen by the env's ``dynamics`` keyword from :data:`DYNAMICS`.

Both take wheel-speed commands once per control step, pass them through the
unmodeled actuator dynamics D(s) = 1/(lambda s + 1) (discretised exactly at the
control rate) and the wheel-speed limit, and advance one control step.

* ``"pybullet"``: the lagged commands drive the wheel motors (velocity control with a
  torque limit) for ``physics_hz / control_hz`` physics steps on the terrain. One world
  serves every episode of an env (:meth:`PyBulletDynamics.new_episode` builds it on the
  first and reuses it after), and its ground is a :data:`TERRAIN_WINDOW` window that
  follows the robot (:class:`~crowrow_env.sim.world.World`): a reset builds a few
  thousand heightfield cells, not the whole row's.
* ``"kinematic"``: the unicycle of Eq. (1), integrated exactly, on flat ground; crop
  damage is counted geometrically by the same rule (wheel contact vs plant radius).

A plant is built once per env as ``Class(spec, physics_hz, control_hz)`` and told of
each episode by :meth:`Dynamics.new_episode`; a new plant is one class and one entry of
:data:`DYNAMICS`.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from crowrow_env.sim.damage import DamageCounter
from crowrow_env.sim.field import Field
from crowrow_env.sim.kinematics import FirstOrderLag, KinematicRobot
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.vision.camera import CameraModel, camera_pose_from_base

#: Metres of travel along the heading that the physics ground window covers ahead of
#: the robot's contact footprint (``World(terrain_window=...)``): at 1.5 m/s the window
#: is rebuilt about every 2.2 s (``benchmarks/perf/bench_reset.py`` times one).
TERRAIN_WINDOW = 3.0

#: (pose (x, y, theta), wheel speeds (omega_L, omega_R) rad/s, tipped over)
State = tuple[tuple[float, float, float], tuple[float, float], bool]


@runtime_checkable
class Dynamics(Protocol):
    """What the env asks of a plant (module docstring)."""

    def __init__(self, spec: RobotSpec, physics_hz: int, control_hz: int) -> None: ...

    def new_episode(self, field: Field, lag: float, pose: tuple[float, float, float],
                    wheel_speeds: tuple[float, float],
                    terrain_corridor: float | None = None) -> None:
        """Start an episode on ``field`` with actuator lag ``lag`` (s), the robot at
        ``pose`` with its wheels at ``wheel_speeds`` (rad/s). ``terrain_corridor``: the
        metres beside the followed row that the ground must cover (a physics world's
        terrain; None: the whole field)."""
        ...

    def step(self, omega_L: float, omega_R: float) -> State:
        """One control step of wheel-speed commands (rad/s); :meth:`state` after it."""
        ...

    def pose(self) -> tuple[float, float, float]: ...

    def state(self) -> State: ...

    def camera_pose(self, camera: CameraModel, as_arrays: bool = True,
                    facing_back: bool = False) -> tuple[Any, Any]:
        """(centre (3,), R_cw (3, 3)) of ``camera`` on the robot as it is now;
        ``facing_back``: mounted the other way round (on the base turned by pi about its
        vertical axis: ``camera.t_x`` behind the drive axle, looking back)."""
        ...

    @property
    def plants_damaged(self) -> int: ...

    @property
    def damaged(self) -> NDArray[np.bool_]: ...

    def close(self) -> None:
        """Release what the plant holds (a physics world); it may not be used after."""
        ...


class PyBulletDynamics:
    """The PyBullet world (terrain, robot, wheel motors) stepped at the control rate.

    One control step is one motor command, ``physics_hz / control_hz`` physics steps and
    ONE state read (base pose and wheel joints), kept for :meth:`state`,
    :meth:`camera_pose` and the crop-damage sweep (every 20 ms, on the pose just read):
    the PyBullet queries an env step needs, and no more."""

    def __init__(self, spec: RobotSpec, physics_hz: int, control_hz: int,
                 tilt_limit: float = math.radians(45),
                 terrain_window: float | None = TERRAIN_WINDOW) -> None:
        self._camera_pose_from_base = camera_pose_from_base
        self.world: Any = None  # a World, built by the first new_episode
        self._state: State
        self.physics_hz = physics_hz
        self.substeps = physics_hz // control_hz
        self._control_dt = 1.0 / control_hz
        self.spec = spec
        self.tilt_limit = tilt_limit
        self.terrain_window = terrain_window

    def new_episode(self, field: Field, lag: float, pose: tuple[float, float, float],
                    wheel_speeds: tuple[float, float],
                    terrain_corridor: float | None = None) -> None:
        """Build the world on the first episode and reuse it after (``World.set_field``):
        the episode is the one a new world gives, bit for bit
        (``tests/task/test_reset_reuse.py``)."""
        if self.world is None:
            from crowrow_env.sim.world import World  # PyBullet is loaded only when used

            self.world = World(field, self.spec, physics_hz=self.physics_hz,
                               terrain_corridor=terrain_corridor,
                               terrain_window=self.terrain_window)
            #: control steps between damage sweeps: the world's 20 ms at the control rate
            self.damage_every = max(1, round(self.world.damage_every / self.substeps))
        else:
            self.world.set_field(field, terrain_corridor)
        self.lag = FirstOrderLag(lag, self._control_dt)
        self.reset(pose, wheel_speeds)

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        self.world.reset(pose)
        self.lag.reset(np.asarray(wheel_speeds, float))
        # start rolling: the paper's robot is already at v_d when the experiment starts
        x, y, th = pose
        v = 0.5 * self.spec.wheel_radius * (wheel_speeds[0] + wheel_speeds[1])
        from crowrow_env.sim.bullet import p
        from crowrow_env.sim.world import WHEEL_JOINTS

        p.resetBaseVelocity(self.world.robot_id, [v * math.cos(th), v * math.sin(th), 0.0],
                            [0.0, 0.0, 0.0], physicsClientId=self.world.client_id)
        for j, w in zip(WHEEL_JOINTS, wheel_speeds):
            p.resetJointState(self.world.robot_id, j, 0.0, w,
                              physicsClientId=self.world.client_id)
        self._steps = 0
        self._read()

    def step(self, omega_L: float, omega_R: float
             ) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """One control step; returns :meth:`state` after it."""
        wl, wr = self.lag.step2(omega_L, omega_R)
        world = self.world
        world.apply_wheel_speeds(wl, wr)
        world.step(self.substeps, check_damage=False)
        state = self._read()
        self._steps += 1
        if self._steps % self.damage_every == 0:
            world.check_damage_at(*state[0])
            world.follow(*state[0])  # the ground window, on the same 20 ms cadence
        return state

    def _read(self) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """Read the state once (:meth:`World.base_state`); returns :meth:`state`."""
        pos, q, state = self.world.base_state(self.tilt_limit)
        read: tuple[tuple[float, float, float], tuple[float, float], bool] = state
        self._pos, self._q, self._state = pos, q, read
        return read

    def pose(self) -> tuple[float, float, float]:
        return self._state[0]

    def state(self) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """(pose, wheel speeds, tipped over) as read after the last step."""
        return self._state

    def camera_pose(self, camera: CameraModel, as_arrays: bool = True,
                    facing_back: bool = False) -> tuple[Any, Any]:
        """(centre (3,), R_cw (3, 3)) of the camera on the full 3-D base pose read after
        the last step; ``as_arrays=False`` gives plain float lists (the env's per-frame
        path); ``facing_back``: on the base turned by pi about its own z axis
        (q * (0, 0, 1, 0) = (q_y, -q_x, q_w, -q_z))."""
        q = self._q
        if facing_back:
            q = (q[1], -q[0], q[3], -q[2])
        centre, R_cw = self._camera_pose_from_base(self._pos, q, camera)
        return (np.array(centre), np.array(R_cw)) if as_arrays else (centre, R_cw)

    @property
    def plants_damaged(self) -> int:
        n: int = self.world.plants_damaged
        return n

    @property
    def damaged(self) -> NDArray[np.bool_]:
        d: NDArray[np.bool_] = self.world.damaged
        return d

    def close(self) -> None:
        if self.world is not None:
            self.world.close()
            self.world = None


class KinematicDynamics:
    """The core harness's plant: exact unicycle, lagged and saturated wheel speeds."""

    def __init__(self, spec: RobotSpec, physics_hz: int, control_hz: int) -> None:
        self.spec = spec
        self.control_hz = control_hz  # physics_hz: unused, the model is exact per step

    def new_episode(self, field: Field, lag: float, pose: tuple[float, float, float],
                    wheel_speeds: tuple[float, float],
                    terrain_corridor: float | None = None) -> None:
        """A fresh robot and damage count on ``field`` (flat: ``terrain_corridor`` unused)."""
        spec = self.spec
        self.field = field
        self.robot = KinematicRobot(spec.wheel_radius, spec.track, spec.wheel_speed_limit,
                                    lag, 1.0 / self.control_hz)
        self._damage = DamageCounter(field, spec.track, spec.castor_x, spec.wheel_width)
        self.reset(pose, wheel_speeds)

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        self.robot.reset(pose, wheel_speeds)
        self._damage.reset(*self.robot.xyth)
        self._steps = 0

    def step(self, omega_L: float, omega_R: float
             ) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """One control step; returns :meth:`state` after it."""
        self.robot.step(omega_L, omega_R)
        self._steps += 1
        if self._steps % 2 == 0:  # every 20 ms, as the PyBullet world
            self._damage.check(*self.robot.xyth)
        return self.state()

    def pose(self) -> tuple[float, float, float]:
        return self.robot.xyth

    def state(self) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """(pose, wheel speeds, tipped over): never tipped on flat ground."""
        return self.robot.xyth, self.robot.wheels, False

    def camera_pose(self, camera: CameraModel, as_arrays: bool = True,
                    facing_back: bool = False) -> tuple[Any, Any]:
        """(centre (3,), R_cw (3, 3)) of the camera on the flat robot pose (arrays either
        way); ``facing_back``: on the pose turned by pi."""
        x, y, th = self.robot.xyth
        return camera.flat_pose((x, y, th + math.pi) if facing_back else (x, y, th))

    @property
    def plants_damaged(self) -> int:
        return self._damage.count

    @property
    def damaged(self) -> NDArray[np.bool_]:
        return self._damage.damaged

    def close(self) -> None:
        pass


#: The plants by the env's ``dynamics`` keyword.
DYNAMICS: dict[str, type[Dynamics]] = {"pybullet": PyBulletDynamics,
                                       "kinematic": KinematicDynamics}
