"""Loading the SoyBot's URDF (:mod:`crowrow_env.sim.robot`) into a PyBullet client with
its contact dynamics: wheel friction and compliant tyres, frictionless castors on a rocking
rear axle with Coulomb friction and viscous damping."""

from __future__ import annotations

import math
from dataclasses import dataclass

from crowrow_env.sim.bullet import p
from crowrow_env.sim.robot import LINK_LEFT_WHEEL, LINK_RIGHT_WHEEL, RobotSpec, urdf_path

WHEEL_JOINTS = (LINK_LEFT_WHEEL, LINK_RIGHT_WHEEL)


@dataclass(frozen=True)
class RobotBody:
    """A loaded robot: its body id, its joints by link name, the castor joints and the
    rear axle's pivot joint (None for a rigid chassis)."""

    robot_id: int
    links: dict[str, int]
    castor_links: tuple[int, int]
    pivot_joint: int | None


def load_robot(cid: int, spec: RobotSpec) -> RobotBody:
    """Load the robot of ``spec`` at the origin of client ``cid``."""
    sp = spec
    rid = p.loadURDF(urdf_path(sp), [0, 0, 0], flags=p.URDF_USE_INERTIA_FROM_FILE,
                     physicsClientId=cid)
    for j in WHEEL_JOINTS:
        p.changeDynamics(rid, j, lateralFriction=sp.wheel_friction,
                         rollingFriction=0.0, spinningFriction=0.0, physicsClientId=cid)
        if sp.tyre_stiffness > 0:  # compliant tyre: spring-damper contact
            p.changeDynamics(rid, j, contactStiffness=sp.tyre_stiffness,
                             contactDamping=sp.tyre_damping,
                             contactProcessingThreshold=0.0, physicsClientId=cid)
    links = {
        p.getJointInfo(rid, j, physicsClientId=cid)[12].decode(): j
        for j in range(p.getNumJoints(rid, physicsClientId=cid))}
    if (links["left_wheel"], links["right_wheel"]) != WHEEL_JOINTS:
        raise RuntimeError(f"URDF link order changed: wheels at {links}")
    castor_links = (links["left_castor"], links["right_castor"])
    for j in castor_links:  # castors: frictionless balls
        p.changeDynamics(rid, j, lateralFriction=0.0, rollingFriction=0.0,
                         spinningFriction=0.0, physicsClientId=cid)
        if sp.castor_stiffness > 0:
            p.changeDynamics(rid, j, contactStiffness=sp.castor_stiffness,
                             contactDamping=sp.castor_damping,
                             contactProcessingThreshold=0.0, physicsClientId=cid)
    pivot_joint: int | None = links.get("rear_axle")  # the rocking rear axle
    if pivot_joint is not None:
        pj = pivot_joint
        # passive joint: the default velocity motor becomes Coulomb friction of
        # ``pivot_friction`` N m (0: free); viscous damping via Bullet's joint damping
        p.setJointMotorControl2(rid, pj, p.VELOCITY_CONTROL, targetVelocity=0.0,
                                force=sp.pivot_friction, physicsClientId=cid)
        p.changeDynamics(rid, pj, jointDamping=sp.pivot_damping,
                         physicsClientId=cid)
    return RobotBody(rid, links, castor_links, pivot_joint)


def quaternion_yaw(q: tuple[float, float, float, float]) -> float:
    """Yaw (rad) of the quaternion (x, y, z, w)."""
    qx, qy, qz, qw = q
    return math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


def tilted(q: tuple[float, float, float, float], limit: float) -> bool:
    """Whether |roll| or |pitch| of the quaternion (x, y, z, w) exceeds ``limit``."""
    qx, qy, qz, qw = q
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))
    return abs(roll) > limit or abs(pitch) > limit
