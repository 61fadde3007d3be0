"""The SoyBot-like differential-drive robot: its spec and its generated URDF.

A portal (straddle) frame 1.2 m wide, 1.9 m long and 2.0 m tall straddles the followed
row; its two legs stand outside the wheels and the cross beam is high above the plants
(plants are visual-only anyway, they never collide). Two front drive wheels of 0.40 m
diameter and two rear castors of 0.20 m diameter (modelled as frictionless spheres).

Frames (``docs/math.md``): the URDF base link ``axle`` has its origin at the midpoint of
the drive axle, ON THE GROUND, x forward, y left, z up; its inertial frame is at the link
origin, so PyBullet's base position is exactly the robot pose point. The heavy chassis is
a fixed child link whose centre of mass lies behind and above the axle.

Suspension: a rocking (pivoting) rear axle. A rigid chassis on four wheels stands on
only three of them on uneven ground; on the paper's rough field the rigid robot rocked
between its diagonals, so a drive wheel was often unloaded and the yaw went out of
control. With ``rear_pivot`` (the default) the two castors sit on a beam (link
``rear_axle``) joined to the base by a passive revolute joint ``rear_pivot_joint`` about
the robot's x axis, through the castor centres at x = ``castor_x``: the beam rolls
relative to the chassis (within +- ``pivot_limit``, with ``pivot_friction`` of Coulomb
friction and optional ``pivot_damping``), so the support is statically determinate and
all four wheels stay loaded (the front wheels set the chassis roll, the beam follows
the ground under the castors). ``rear_pivot=False`` gives the old rigid chassis.

Contacts are compliant: each tyre and castor contact is a spring-damper
(``tyre_stiffness`` / ``tyre_damping``, ``castor_stiffness`` / ``castor_damping``; Bullet's
contact stiffness and damping, an implicit spring). Rigid sphere contacts on a
heightfield chattered (a wheel at 1.5 m/s left the ground in ~35% of the physics steps
even on a 3 um relief); compliant ones keep >99% contact. The wheel and castor centres
are mounted at their LOADED height above the base (:meth:`RobotSpec.static_deflections`)
so that on flat ground the base origin stands on the ground and the chassis is level;
the rolling radius stays ``wheel_radius``. On a heightfield a tyre touches 3 to 4
triangles, each a contact of that stiffness, so the robot rides ~5 mm higher there.

Link indices (URDF order, :data:`LINK_CHASSIS` ...): chassis 0, left wheel 1, right
wheel 2, rear axle 3, left castor 4, right castor 5 (without the pivot: castors 3, 4).

Wheel track. ``track`` (d) defaults to 0.75 m = the default ``FieldConfig.row_spacing``:
each wheel runs d / 2 = 0.375 m from the followed row, in the middle of the furrow
between it and its neighbour (the paper's "wheels in the midpoint between two adjacent
rows"). Keep ``track == row_spacing`` when changing either.

Wheel collision shapes are spheres of the wheel radius (smooth, robust contacts on a
heightfield); the visuals are cylinders of ``wheel_width``.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

ASSETS = Path(__file__).resolve().parent / "assets"

#: Mass of each castor and of the drive-axle base link (kg).
CASTOR_MASS, AXLE_MASS = 1.0, 10.0


@dataclass(frozen=True)
class RobotSpec:
    """Geometry, mass and actuator limits of the robot (SI units).

    Attributes:
        wheel_radius: drive wheel radius r (0.20 m: 0.40 m diameter).
        track: drive wheel track d (centre to centre), = row spacing.
        wheel_width: drive wheel width (used for crop damage too).
        castor_radius: rear castor radius (0.10 m).
        castor_x: castor position along x (behind the axle, < 0).
        length, width, height: overall body size (1.9, 1.2, 2.0 m).
        front_overhang: body extent ahead of the axle.
        mass: total mass (kg).
        com_x, com_z: chassis centre of mass (relative to the axle on the ground); the
            motors, gearboxes and batteries sit near the drive axle, so the centre of
            mass is well ahead of the frame centre (-0.25 m): with it at the frame
            centre (-0.55 m) the drive wheels carried 64% of the weight and the yaw
            inertia about the axle was ~74 kg m^2, so yaw reversals were traction-limited
            (~0.7 s for -1 -> +1 rad/s) and the servo loops limit-cycled.
        torque_limit: max wheel torque (N m) in velocity control.
        wheel_speed_limit: max |wheel speed| (rad/s).
        wheel_friction: wheel/ground lateral friction coefficient.
        rear_pivot: mount the castors on a rocking rear axle (a beam pivoting about the
            robot's x axis) instead of rigidly on the chassis; see the module docstring.
        pivot_limit: the rocking axle's joint limit, +- rad (0.14 rad = 8 deg; the
            paper and rough scenarios need up to ~3 and ~5 deg).
        pivot_friction: Coulomb friction of the pivot (N m; 0 = free).
        pivot_damping: viscous damping of the pivot (N m s / rad, Bullet joint damping).
        axle_beam_mass: mass of the rocking beam (kg, taken from the chassis).
        tyre_stiffness, tyre_damping: vertical contact stiffness (N/m) and damping
            (N s/m) of each drive tyre (a compliant pneumatic tyre; 0 = Bullet's rigid
            contact). Default: 5 cm-class deflection budget, ~10 mm static deflection
            under the ~470 N wheel load, damping ratio ~0.6.
        castor_stiffness, castor_damping: the same for each castor (~1 mm static
            deflection, damping ratio ~0.5).
    """

    wheel_radius: float = 0.2
    track: float = 0.75
    wheel_width: float = 0.1
    castor_radius: float = 0.1
    castor_x: float = -1.4
    length: float = 1.9
    width: float = 1.2
    height: float = 2.0
    front_overhang: float = 0.35
    mass: float = 120.0
    com_x: float = -0.25
    com_z: float = 0.8
    torque_limit: float = 100.0
    wheel_speed_limit: float = 15.0
    wheel_friction: float = 1.0
    rear_pivot: bool = True
    pivot_limit: float = 0.14
    pivot_friction: float = 2.0
    pivot_damping: float = 0.0
    axle_beam_mass: float = 3.0
    tyre_stiffness: float = 5.0e4
    tyre_damping: float = 2.0e3
    castor_stiffness: float = 1.0e5
    castor_damping: float = 1.0e3

    def __post_init__(self) -> None:
        signed = ("castor_x", "com_x")
        non_negative = ("pivot_friction", "pivot_damping", "tyre_stiffness", "tyre_damping",
                        "castor_stiffness", "castor_damping")
        for name, value in asdict(self).items():
            if name == "rear_pivot":
                if not isinstance(value, bool):
                    raise ValueError(f"RobotSpec.rear_pivot must be a bool, got {value!r}")
                continue
            if not math.isfinite(value):
                raise ValueError(f"RobotSpec.{name} must be finite, got {value!r}")
            if name in signed:
                continue
            if name in non_negative:
                if value < 0:
                    raise ValueError(f"RobotSpec.{name} must be >= 0, got {value!r}")
            elif value <= 0:
                raise ValueError(f"RobotSpec.{name} must be > 0, got {value!r}")
        for k, c in (("tyre_stiffness", "tyre_damping"),
                     ("castor_stiffness", "castor_damping")):
            if (getattr(self, k) > 0) != (getattr(self, c) > 0):
                raise ValueError(f"RobotSpec.{k} and {c} must be both > 0 (a compliant "
                                 f"contact) or both 0 (rigid)")
        if self.track + self.wheel_width > self.width:
            raise ValueError(f"RobotSpec.track {self.track} + wheel_width must fit inside "
                             f"the body width {self.width}")
        if not (-self.length + self.front_overhang < self.castor_x < 0):
            raise ValueError(f"RobotSpec.castor_x must lie under the body behind the axle, "
                             f"got {self.castor_x!r}")
        if self.rear_pivot and self.axle_beam_mass >= self.mass / 4:
            raise ValueError(f"RobotSpec.axle_beam_mass must be < mass / 4, got "
                             f"{self.axle_beam_mass!r}")

    @property
    def wheel_mass(self) -> float:
        """Mass of one drive wheel (kg)."""
        return 0.06 * self.mass

    @property
    def chassis_mass(self) -> float:
        """Mass of the chassis link (kg): the total less wheels, castors and axle."""
        beam = self.axle_beam_mass if self.rear_pivot else 0.0
        return self.mass - 2 * self.wheel_mass - 2 * CASTOR_MASS - AXLE_MASS - beam

    def static_loads(self, g: float = 9.81) -> tuple[float, float]:
        """(per drive tyre, per castor) vertical load (N) standing on flat ground."""
        beam = self.axle_beam_mass if self.rear_pivot else 0.0
        rear = beam + 2 * CASTOR_MASS
        x_c = (self.chassis_mass * self.com_x + rear * self.castor_x) / self.mass
        front = self.mass * g * (x_c - self.castor_x) / -self.castor_x
        return 0.5 * front, 0.5 * (self.mass * g - front)

    def static_deflections(self) -> tuple[float, float]:
        """(tyre, castor) static contact deflection (m) on flat ground (0 if rigid).

        The URDF mounts the wheel centres at their LOADED radius above the base frame
        (``wheel_radius - tyre deflection``, likewise the castors), so that standing on
        flat ground the base origin lies on the ground and the chassis is level. The
        rolling radius stays ``wheel_radius`` (Bullet's contact point is on the sphere)."""
        f_t, f_c = self.static_loads()
        d_t = f_t / self.tyre_stiffness if self.tyre_stiffness > 0 else 0.0
        d_c = f_c / self.castor_stiffness if self.castor_stiffness > 0 else 0.0
        return d_t, d_c


def _box_inertia(m: float, a: float, b: float, c: float) -> str:
    return (f'<inertia ixx="{m * (b * b + c * c) / 12:.6g}" iyy="{m * (a * a + c * c) / 12:.6g}"'
            f' izz="{m * (a * a + b * b) / 12:.6g}" ixy="0" ixz="0" iyz="0"/>')


def _box(xyz: tuple[float, float, float], size: tuple[float, float, float], mat: str,
         collision: bool) -> str:
    o = f'<origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}" rpy="0 0 0"/>'
    g = f'<geometry><box size="{size[0]:.6g} {size[1]:.6g} {size[2]:.6g}"/></geometry>'
    out = f'<visual>{o}{g}<material name="{mat}"/></visual>'
    if collision:
        out += f"<collision>{o}{g}</collision>"
    return out


def urdf_string(spec: RobotSpec) -> str:
    """The robot's URDF for ``spec``."""
    r, d, w = spec.wheel_radius, spec.track, spec.wheel_width
    dt, dc = spec.static_deflections()
    zw = r - dt  # loaded radius: wheel centre height above the base frame
    x_front = spec.front_overhang
    x_back = x_front - spec.length
    xc = 0.5 * (x_front + x_back)
    leg_y = 0.5 * spec.width - 0.05
    top_t = 0.25
    parts = [
        # cross beam / top body (collides: it hits the ground if the robot tips over)
        _box((xc, 0, spec.height - top_t / 2), (spec.length, spec.width, top_t), "frame", True),
        # legs outside the wheels, high clearance in the middle
        _box((xc, leg_y, (spec.height + 0.45) / 2), (spec.length, 0.1, spec.height - 0.45),
             "frame", True),
        _box((xc, -leg_y, (spec.height + 0.45) / 2), (spec.length, 0.1, spec.height - 0.45),
             "frame", True),
        # motor boxes above the wheels
        _box((0, d / 2, 2 * r + 0.1), (0.3, w, 0.2), "dark", False),
        _box((0, -d / 2, 2 * r + 0.1), (0.3, w, 0.2), "dark", False),
    ]
    mc = spec.chassis_mass
    wm = spec.wheel_mass
    iw = 0.5 * wm * r * r
    ia = wm * (3 * r * r + w * w) / 12

    def wheel(name: str, y: float) -> str:
        return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 0"/><mass value="{wm:.6g}"/>
      <inertia ixx="{ia:.6g}" iyy="{iw:.6g}" izz="{ia:.6g}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="{r:.6g}" length="{w:.6g}"/></geometry>
      <material name="dark"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="{r:.6g}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="continuous">
    <parent link="axle"/><child link="{name}"/>
    <origin xyz="0 {y:.6g} {zw:.6g}"/><axis xyz="0 1 0"/>
    <limit effort="{spec.torque_limit:.6g}" velocity="{spec.wheel_speed_limit:.6g}"/>
  </joint>"""

    rc = spec.castor_radius
    zc = rc - dc  # loaded castor centre height
    pivot = spec.rear_pivot
    castor_parent = "rear_axle" if pivot else "axle"
    # castor centres relative to their parent: the beam's pivot lies on the line through
    # both castor centres, (castor_x, 0, castor_radius) in the base frame
    cx0, cz0 = (0.0, 0.0) if pivot else (spec.castor_x, zc)

    def castor(name: str, y: float) -> str:
        return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 0"/><mass value="{CASTOR_MASS:.6g}"/>
      <inertia ixx="0.004" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="{rc:.6g}"/></geometry><material name="dark"/></visual>
    <collision><geometry><sphere radius="{rc:.6g}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="fixed">
    <parent link="{castor_parent}"/><child link="{name}"/>
    <origin xyz="{cx0:.6g} {y:.6g} {cz0:.6g}"/>
  </joint>"""

    def rear_axle() -> str:
        if not pivot:
            return ""
        mb, lim = spec.axle_beam_mass, spec.pivot_limit
        size = (0.08, d, 0.06)
        return f"""
  <link name="rear_axle">
    <inertial><origin xyz="0 0 0"/><mass value="{mb:.6g}"/>
      {_box_inertia(mb, *size)}</inertial>
    {_box((0, 0, 0), size, "dark", False)}
  </link>
  <joint name="rear_pivot_joint" type="revolute">
    <parent link="axle"/><child link="rear_axle"/>
    <origin xyz="{spec.castor_x:.6g} 0 {zc:.6g}"/><axis xyz="1 0 0"/>
    <limit lower="{-lim:.6g}" upper="{lim:.6g}" effort="0" velocity="10"/>
    <dynamics damping="{spec.pivot_damping:.6g}" friction="{spec.pivot_friction:.6g}"/>
  </joint>"""

    return f"""<?xml version="1.0"?>
<!-- Generated by crowrow_env.sim.robot.urdf_string; SoyBot-like portal robot.
     {"Rocking rear axle: castors on link rear_axle, revolute about x (rear_pivot_joint)."
      if pivot else "Castors rigid on the chassis."}
     Wheel and castor centres at their loaded height (static contact deflection
     {dt * 1000:.1f} mm / {dc * 1000:.1f} mm); crowrow_env.sim.world.World sets the contact
     stiffness and damping and the pivot friction. -->
<robot name="soybot">
  <material name="frame"><color rgba="0.85 0.55 0.1 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <link name="axle">
    <inertial><origin xyz="0 0 0"/><mass value="{AXLE_MASS:.6g}"/>
      <inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {zw:.6g}" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.03" length="{d:.6g}"/></geometry>
      <material name="dark"/></visual>
  </link>
  <link name="chassis">
    <inertial><origin xyz="{spec.com_x:.6g} 0 {spec.com_z:.6g}"/><mass value="{mc:.6g}"/>
      {_box_inertia(mc, spec.length, spec.width, spec.height)}</inertial>
    {"".join(parts)}
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="axle"/><child link="chassis"/><origin xyz="0 0 0"/>
  </joint>{wheel("left_wheel", d / 2)}{wheel("right_wheel", -d / 2)}{rear_axle()}{
        castor("left_castor", d / 2)}{castor("right_castor", -d / 2)}
</robot>
"""


def urdf_path(spec: RobotSpec) -> str:
    """Path of a URDF file for ``spec``: the shipped asset for the default spec, else a
    generated file cached in the temp directory."""
    text = urdf_string(spec)
    shipped = ASSETS / "soybot.urdf"
    if shipped.is_file() and shipped.read_text() == text:
        return str(shipped)
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / "crowrow_urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"soybot_{digest}.urdf"
    if not path.is_file():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return str(path)


#: Link (= joint) indices in the loaded body for the default spec (URDF order). The drive
#: wheels are 1 and 2 for every spec; without the rear pivot the castors are 3 and 4 and
#: there is no ``rear_axle`` (``World`` looks the links up by name).
(LINK_CHASSIS, LINK_LEFT_WHEEL, LINK_RIGHT_WHEEL, LINK_REAR_AXLE, LINK_LEFT_CASTOR,
 LINK_RIGHT_CASTOR) = range(6)
