"""The SoyBot-like differential-drive robot: its spec and its generated URDF.

A portal (straddle) frame 1.2 m wide, 1.9 m long and 2.0 m tall straddles the followed
row; its two legs stand outside the wheels and the cross beam is high above the plants
(plants are visual-only anyway, they never collide). Two front drive wheels of 0.40 m
diameter and two rear castors of 0.20 m diameter (modelled as frictionless spheres).

Frames (``shared/MATH.md``): the URDF base link ``axle`` has its origin at the midpoint of
the drive axle, ON THE GROUND, x forward, y left, z up; its inertial frame is at the link
origin, so PyBullet's base position is exactly the robot pose point. The heavy chassis is
a fixed child link whose centre of mass lies behind and above the axle.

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

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not math.isfinite(value):
                raise ValueError(f"RobotSpec.{name} must be finite, got {value!r}")
            if name not in ("castor_x", "com_x") and value <= 0:
                raise ValueError(f"RobotSpec.{name} must be > 0, got {value!r}")
        if self.track + self.wheel_width > self.width:
            raise ValueError(f"RobotSpec.track {self.track} + wheel_width must fit inside "
                             f"the body width {self.width}")
        if not (-self.length + self.front_overhang < self.castor_x < 0):
            raise ValueError(f"RobotSpec.castor_x must lie under the body behind the axle, "
                             f"got {self.castor_x!r}")

    @property
    def wheel_mass(self) -> float:
        """Mass of one drive wheel (kg)."""
        return 0.06 * self.mass

    @property
    def chassis_mass(self) -> float:
        """Mass of the chassis link (kg): the total less wheels, castors and axle."""
        return self.mass - 2 * self.wheel_mass - 2.0 - 10.0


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
    <origin xyz="0 {y:.6g} {r:.6g}"/><axis xyz="0 1 0"/>
    <limit effort="{spec.torque_limit:.6g}" velocity="{spec.wheel_speed_limit:.6g}"/>
  </joint>"""

    def castor(name: str, y: float) -> str:
        rc = spec.castor_radius
        return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/>
      <inertia ixx="0.004" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><sphere radius="{rc:.6g}"/></geometry><material name="dark"/></visual>
    <collision><geometry><sphere radius="{rc:.6g}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="fixed">
    <parent link="axle"/><child link="{name}"/>
    <origin xyz="{spec.castor_x:.6g} {y:.6g} {rc:.6g}"/>
  </joint>"""

    return f"""<?xml version="1.0"?>
<!-- Generated by crowrow_env.robot.urdf_string; SoyBot-like portal robot. -->
<robot name="soybot">
  <material name="frame"><color rgba="0.85 0.55 0.1 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <link name="axle">
    <inertial><origin xyz="0 0 0"/><mass value="10.0"/>
      <inertia ixx="0.5" iyy="0.5" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {r:.6g}" rpy="1.5707963 0 0"/>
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
  </joint>{wheel("left_wheel", d / 2)}{wheel("right_wheel", -d / 2)}{castor(
        "left_castor", d / 2)}{castor("right_castor", -d / 2)}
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


#: Link indices in the loaded body (URDF order).
LINK_CHASSIS, LINK_LEFT_WHEEL, LINK_RIGHT_WHEEL, LINK_LEFT_CASTOR, LINK_RIGHT_CASTOR = range(5)
