"""The PyBullet physics world: terrain, robot, wheel control and crop-damage counting.

Each :class:`World` owns its own ``p.connect(p.DIRECT)`` client (several may coexist;
every call passes ``physicsClientId``). The physics client holds only the terrain and the
robot: plants are visual-only and live in the renderer's client
(:mod:`crowrow_env.vision.render`); crop damage is counted geometrically.

Physics rate: 200 Hz by default, an integer multiple of the 100 Hz control rate.

Robot (:mod:`crowrow_env.sim.robot`): the castors ride on a rocking rear axle (a passive
revolute joint about the robot's x axis, :attr:`World.pivot_joint`) and every wheel
contact is a compliant spring-damper, so all four wheels stay loaded on rough ground
(:meth:`World.wheel_loads`). The terrain heightfield uses Bullet's internal-edge
correction, and only penetrating points of the compliant contacts are solved
(``contactProcessingThreshold`` 0), which keeps the solver to the real contacts.

Ground under the robot only (``terrain_window``): Bullet builds a heightfield at about
4-5 us per grid cell (its internal-edge map is most of it), so a 100 m rough row costs
~0.35 s. With a window, the heightfield covers only the ground the robot's wheels and
castors can touch in the next ``terrain_window`` metres of travel along its heading (plus
a margin); when the contact footprint comes within :data:`WINDOW_KEEP` of the window's
edge, the window is rebuilt around the robot (the same heights, cropped on the same
grid). :meth:`World.reset` empties the client and rebuilds the window (at the start
pose) and the robot, so the physics state after a reset depends only on the field and
the pose, not on earlier episodes. PyBullet keeps a removed heightfield allocated
(about 1 MB for a window) until ``resetSimulation``: the rebuilds of one episode are
freed at the next reset.

Crop damage: every ``damage_every`` physics steps the wheel contacts are swept by
:class:`~crowrow_env.sim.damage.DamageCounter` (the rule both dynamics share).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from crowrow_env.sim.bullet import BulletClient, p
from crowrow_env.sim.damage import DamageCounter
from crowrow_env.sim.field import Field
from crowrow_env.sim.ground_body import (
    HEIGHTFIELD_FLAGS,
    corridor_cells,
    footprint_corners,
    ground_body,
    window_span,
)
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.sim.robot_body import WHEEL_JOINTS, load_robot, quaternion_yaw, tilted

__all__ = ["HEIGHTFIELD_FLAGS", "WHEEL_JOINTS", "WINDOW_KEEP", "WINDOW_PAD", "RobotState",
           "World"]

#: Terrain window margins (m): a window is built with the contact footprint this far
#: inside its edges, and rebuilt once the footprint comes within ``WINDOW_KEEP`` of them
#: (checked every damage sweep, 20 ms: at the 3 m/s top speed the robot moves 6 cm).
WINDOW_PAD, WINDOW_KEEP = 0.5, 0.2


def _check_corridor(corridor: float | None) -> None:
    if corridor is not None and not (corridor > 0):
        raise ValueError(f"terrain_corridor must be > 0 or None, got {corridor!r}")


@dataclass(frozen=True)
class RobotState:
    """Full measured state: base position (axle midpoint, ground level, m), roll-pitch-
    yaw (rad), world linear (m/s) and angular (rad/s) velocity, wheel speeds (rad/s)."""

    position: tuple[float, float, float]
    rpy: tuple[float, float, float]
    linear_velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]
    wheel_speeds: tuple[float, float]


class World(BulletClient):
    """Terrain + robot in a private PyBullet DIRECT client.

    Args:
        field: the generated field (terrain heightmap, plants).
        robot_spec: robot geometry and limits.
        physics_hz: physics rate (>= 200 Hz).
        seed: reserved for physics randomisation; the world itself is deterministic.
        damage_every: physics steps between crop-damage checks (swept segments, so
            exact at any rate); default ``physics_hz // 50`` (every 20 ms).
        terrain_corridor: if given, the physics heightfield covers only the bounding box
            of the followed row's centre-line widened by this many metres (the same
            heights, cropped on the grid), instead of the whole field's terrain. The
            robot must stay inside it: beyond its edge there is no ground. The env
            passes one wider than its termination band plus the robot's size.
        terrain_window: if given (m), the heightfield covers only the ground the robot
            can touch in the next ``terrain_window`` metres along its heading, inside
            the corridor (or the whole terrain), and follows the robot (see the module
            docstring and :meth:`follow`). A ``paper`` reset then builds ~1,900 cells
            instead of the corridor's ~86,000 (``benchmarks/perf/bench_reset.py``).

    One world serves many episodes: :meth:`set_field` swaps in a new field, and
    :meth:`reset` puts the robot at its start.
    """

    def __init__(
        self,
        field: Field,
        robot_spec: RobotSpec | None = None,
        physics_hz: int = 200,
        seed: int | None = None,
        damage_every: int | None = None,
        terrain_corridor: float | None = None,
        terrain_window: float | None = None,
    ) -> None:
        if physics_hz < 200:
            raise ValueError(f"physics_hz must be >= 200, got {physics_hz!r}")
        if damage_every is None:
            damage_every = max(1, int(physics_hz) // 50)
        if damage_every < 1:
            raise ValueError(f"damage_every must be >= 1, got {damage_every!r}")
        self.spec = robot_spec or RobotSpec()
        self.physics_hz = int(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.seed = seed
        self.damage_every = int(damage_every)
        _check_corridor(terrain_corridor)
        if terrain_window is not None and not (terrain_window > 0):
            raise ValueError(f"terrain_window must be > 0 or None, got {terrain_window!r}")
        self.terrain_window = terrain_window
        cid = self._connect()
        # this client never renders (the renderer has its own): drop the built-in
        # TinyRenderer plugin, which would mesh every collision shape (0.25 s for the
        # terrain) as a visual shape
        plugin = p.loadPlugin("tinyRendererPlugin", physicsClientId=cid)
        if plugin >= 0:
            p.unloadPlugin(plugin, physicsClientId=cid)
        sp = self.spec
        self._forces = [sp.torque_limit] * 2
        self._wmax = sp.wheel_speed_limit
        d2 = sp.track / 2
        cx = sp.castor_x
        self._contacts = ((0.0, d2), (0.0, -d2), (cx, d2), (cx, -d2))
        self._z_clear = 0.0 if sp.tyre_stiffness > 0 else 0.003
        # the ground contact footprint in the robot frame: wheels (at the axle, radius r,
        # width w) and castors (at castor_x, their radius), as a box (x0, x1, y_half)
        yh = d2 + 0.5 * sp.wheel_width
        self._foot = (min(cx - sp.castor_radius, -sp.wheel_radius),
                      max(sp.wheel_radius, cx + sp.castor_radius), yh)
        self.terrain_id = self.robot_id = -1
        #: (x0, x1, y0, y1) of the physics ground (m); the window's, or the whole grid's
        self.ground_box: tuple[float, float, float, float] = (-math.inf, math.inf,
                                                             -math.inf, math.inf)
        self._keep = self.ground_box
        #: heightfield (re)builds since construction (windows included)
        self.terrain_builds = 0
        self.set_field(field, terrain_corridor)

    # ------------------------------------------------------------------ setup
    def set_field(self, field: Field, terrain_corridor: float | None = None) -> None:
        """Use ``field`` from now on (a new episode's). Without a :attr:`terrain_window`:
        rebuild the client's contents as a new :class:`World` does (ground, then robot)
        and :meth:`reset` the robot at the origin. With one: only the field changes
        here; call :meth:`reset` next, which rebuilds them at the robot's start."""
        _check_corridor(terrain_corridor)
        self.field = field
        self.terrain_corridor = terrain_corridor
        self._setup_damage()
        self._n_steps = 0
        if self.terrain_window is not None and self.robot_id >= 0:
            return  # the next reset builds the ground and the robot
        if self.terrain_window is None:
            self._clear()
            self.terrain_id = self._make_terrain(*self._terrain_window())
            self._load_robot()
        self.reset((0.0, 0.0, 0.0))

    def _clear(self) -> None:
        """Empty the client (``resetSimulation``: it also frees the heightfields, which
        ``removeBody`` leaves allocated, about 1 MB each) and set the gravity and the
        engine parameters again: the client is then as a new one."""
        cid = self._cid
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSolverIterations=10,
                                    deterministicOverlappingPairs=1, physicsClientId=cid)
        self.terrain_id = self.robot_id = -1

    def _load_robot(self) -> None:
        body = load_robot(self._cid, self.spec)
        self.robot_id, self.links = body.robot_id, body.links
        self.castor_links, self.pivot_joint = body.castor_links, body.pivot_joint
        self._load_links = (*WHEEL_JOINTS, *self.castor_links)

    def _make_terrain(self, i0: int, i1: int, j0: int, j1: int) -> int:
        """The ground body on grid cells i0..i1 x j0..j1 (:func:`ground_body`); sets
        :attr:`ground_box`."""
        self.terrain_builds += 1
        body, self.ground_box = ground_body(self._cid, self.field.terrain, i0, i1, j0, j1)
        return body

    def _terrain_window(self) -> tuple[int, int, int, int]:
        """Grid index bounds of the physics heightfield (:func:`corridor_cells`)."""
        return corridor_cells(self.field, self.terrain_corridor)

    def _footprint(self, x: float, y: float, th: float, ahead: float = 0.0
                   ) -> tuple[list[float], list[float]]:
        return footprint_corners(self._foot, x, y, th, ahead)

    def _build_window(self, x: float, y: float, th: float) -> None:
        """(Re)build the :attr:`terrain_window` heightfield for the robot at (x, y, th)."""
        assert self.terrain_window is not None
        t = self.field.terrain
        a0, a1, b0, b1 = self._terrain_window()
        xs, ys = self._footprint(x, y, th, self.terrain_window)
        i0, i1 = window_span(min(xs), max(xs), t.x0, t.res, a0, a1, WINDOW_PAD)
        j0, j1 = window_span(min(ys), max(ys), t.y0, t.res, b0, b1, WINDOW_PAD)
        cid = self._cid
        if self.terrain_id >= 0:  # a rebuild during the episode (its shape stays
            p.removeBody(self.terrain_id, physicsClientId=cid)  # allocated until reset)
        self.terrain_id = self._make_terrain(i0, i1, j0, j1)
        if t.flat:
            self._keep = self.ground_box
            return
        gx0, gx1, gy0, gy1 = self.ground_box
        # where the grid (or corridor) ends, the window's edge is the ground's edge: no
        # rebuild can extend it, so it does not ask for one
        self._keep = (gx0 + WINDOW_KEEP if i0 > a0 else -math.inf,
                      gx1 - WINDOW_KEEP if i1 < a1 else math.inf,
                      gy0 + WINDOW_KEEP if j0 > b0 else -math.inf,
                      gy1 - WINDOW_KEEP if j1 < b1 else math.inf)

    def follow(self, x: float, y: float, th: float) -> bool:
        """With a :attr:`terrain_window`: rebuild the window around planar pose (x, y,
        th) if the contact footprint there comes within ``WINDOW_KEEP`` of its edge;
        returns whether it did. A no-op (False) without a window."""
        if self.terrain_window is None:
            return False
        kx0, kx1, ky0, ky1 = self._keep
        xs, ys = self._footprint(x, y, th)
        if min(xs) >= kx0 and max(xs) <= kx1 and min(ys) >= ky0 and max(ys) <= ky1:
            return False
        self._build_window(x, y, th)
        return True

    def _setup_damage(self) -> None:
        self._damage = DamageCounter(self.field, self.spec.track, self.spec.castor_x,
                                     self.spec.wheel_width)

    # ------------------------------------------------------------------ control
    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
              settle_steps: int = 0) -> None:
        """Place the robot at ``pose`` = (x, y, theta) on the terrain (roll and pitch
        fitted to the terrain under the wheels), at rest; clear crop damage. With a
        :attr:`terrain_window`, the client is emptied and the ground (around ``pose``)
        and the robot rebuilt: nothing survives from before the reset."""
        x, y, th = (float(v) for v in pose)
        c, s = math.cos(th), math.sin(th)
        hs = [self.field.height_at(x + c * a - s * b, y + s * a + c * b)
              for a, b in self._contacts]
        d = self.spec.track
        # the URDF puts the loaded wheels on the base plane (robot.static_deflections):
        # compliant contacts start at their static deflection, rigid ones 3 mm clear
        z = 0.5 * (hs[0] + hs[1]) + self._z_clear
        # roll about +x raises the left (+y) side; pitch about +y raises the rear
        roll = math.atan2(hs[0] - hs[1], d)
        pitch = math.atan2(0.5 * (hs[2] + hs[3] - hs[0] - hs[1]), -self.spec.castor_x)
        orn = p.getQuaternionFromEuler([roll, pitch, th])
        if self.terrain_window is not None:  # a new client's contents, at the start
            self._clear()
            self._build_window(x, y, th)
            self._load_robot()
        cid, rid = self._cid, self.robot_id
        p.resetBasePositionAndOrientation(rid, [x, y, z], orn, physicsClientId=cid)
        p.resetBaseVelocity(rid, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        for j in WHEEL_JOINTS:
            p.resetJointState(rid, j, 0.0, 0.0, physicsClientId=cid)
        if self.pivot_joint is not None:
            # the rear beam follows the ground under the castors, within its limits
            lim = self.spec.pivot_limit
            a = math.atan2(hs[2] - hs[3], d) - roll
            p.resetJointState(rid, self.pivot_joint, min(max(a, -lim), lim), 0.0,
                              physicsClientId=cid)
        self.apply_wheel_speeds(0.0, 0.0)
        self._damage.reset(x, y, th)
        for _ in range(settle_steps):
            self.step()

    def apply_wheel_speeds(self, omega_L: float, omega_R: float) -> None:
        """Command wheel speeds (rad/s, clipped to the limit) in velocity control with the
        torque limit; they hold until the next call."""
        m = self._wmax
        wl = m if omega_L > m else (-m if omega_L < -m else omega_L)
        wr = m if omega_R > m else (-m if omega_R < -m else omega_R)
        p.setJointMotorControlArray(self.robot_id, WHEEL_JOINTS, p.VELOCITY_CONTROL,
                                    targetVelocities=(wl, wr), forces=self._forces,
                                    physicsClientId=self._cid)

    def step(self, n: int = 1, check_damage: bool = True) -> None:
        """``n`` physics steps (``1 / physics_hz`` s each), with the crop-damage check
        every ``damage_every`` physics steps. ``check_damage=False`` leaves the check to
        the caller (:class:`~crowrow_env.dynamics.PyBulletDynamics` runs it on the pose
        it reads anyway, saving a query)."""
        cid = self._cid
        for _ in range(n):
            p.stepSimulation(physicsClientId=cid)
        before, self._n_steps = self._n_steps, self._n_steps + n
        if check_damage and before // self.damage_every != self._n_steps // self.damage_every:
            self._check_damage()

    def check_damage_at(self, x: float, y: float, th: float) -> int:
        """Sweep the wheel contacts to planar pose (x, y, th) (the robot's current pose);
        returns the number of plants newly damaged."""
        return self._damage.check(x, y, th)

    # ------------------------------------------------------------------ state
    def pose(self) -> tuple[float, float, float]:
        """(x, y, theta) of the axle midpoint."""
        pos, q = p.getBasePositionAndOrientation(self.robot_id, physicsClientId=self._cid)
        return pos[0], pos[1], quaternion_yaw(q)

    def base_state(self, tilt_limit: float = math.radians(45)) -> tuple[
        tuple[float, float, float], tuple[float, float, float, float],
        tuple[tuple[float, float, float], tuple[float, float], bool]
    ]:
        """(base position, base quaternion (x, y, z, w), :meth:`planar_state`) from one
        base query and one joint query: the env's per-step read."""
        cid, rid = self._cid, self.robot_id
        pos, q = p.getBasePositionAndOrientation(rid, physicsClientId=cid)
        (_, wl, _, _), (_, wr, _, _) = p.getJointStates(rid, WHEEL_JOINTS, physicsClientId=cid)
        return pos, q, ((pos[0], pos[1], quaternion_yaw(q)), (wl, wr), tilted(q, tilt_limit))

    def planar_state(self, tilt_limit: float = math.radians(45)
                     ) -> tuple[tuple[float, float, float], tuple[float, float], bool]:
        """(:meth:`pose`, wheel speeds (omega_L, omega_R), :meth:`tipped_over`)."""
        return self.base_state(tilt_limit)[2]

    def full_state(self) -> RobotState:
        """The full measured state (see :class:`RobotState`)."""
        cid, rid = self._cid, self.robot_id
        pos, q = p.getBasePositionAndOrientation(rid, physicsClientId=cid)
        lin, ang = p.getBaseVelocity(rid, physicsClientId=cid)
        js = p.getJointStates(rid, WHEEL_JOINTS, physicsClientId=cid)
        rpy = p.getEulerFromQuaternion(q)
        return RobotState(tuple(pos), tuple(rpy), tuple(lin), tuple(ang),  # type: ignore[arg-type]  # pybullet is untyped: 3-tuples
                          (js[0][1], js[1][1]))

    def wheel_loads(self) -> tuple[float, float, float, float]:
        """Normal forces (N) of the terrain on the left and right drive wheels and the
        left and right castors, from the last physics step's contacts."""
        cid, rid, tid = self._cid, self.robot_id, self.terrain_id
        return tuple(  # type: ignore[return-value]  # a 4-link generator: 4 floats
            sum(c[9] for c in p.getContactPoints(rid, tid, link, -1, physicsClientId=cid))
            for link in self._load_links)

    def pivot_angle(self) -> float:
        """Roll of the rear axle relative to the chassis (rad; 0 without the pivot)."""
        if self.pivot_joint is None:
            return 0.0
        return p.getJointState(self.robot_id, self.pivot_joint, physicsClientId=self._cid)[0]

    def base_pose_3d(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(position (3,), rotation world-from-robot (3, 3)) of the base frame."""
        pos, q = p.getBasePositionAndOrientation(self.robot_id, physicsClientId=self._cid)
        R = np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3)
        return np.array(pos), R

    def base_position_orientation(
        self,
    ) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """PyBullet's (position, quaternion (x, y, z, w)) of the base, as plain floats
        (:func:`crowrow_env.vision.camera.camera_pose_from_base` takes them)."""
        return p.getBasePositionAndOrientation(self.robot_id, physicsClientId=self._cid)

    def tipped_over(self, limit: float = math.radians(45)) -> bool:
        """Whether |roll| or |pitch| exceeds ``limit``."""
        _, q = p.getBasePositionAndOrientation(self.robot_id, physicsClientId=self._cid)
        return tilted(q, limit)


    # ------------------------------------------------------------------ damage
    @property
    def plants_damaged(self) -> int:
        """Number of distinct plants run over since the last reset."""
        return self._damage.count

    @property
    def damaged(self) -> NDArray[np.bool_]:
        """Per-plant flags: run over since the last reset."""
        return self._damage.damaged

    def _check_damage(self) -> None:
        pose = self.pose()
        self._damage.check(*pose)
        self.follow(*pose)
