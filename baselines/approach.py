"""The row on the ground as the controller believes it, and a bound on the approach.

:func:`ground_line` back-projects the measured image line (P, theta_v) onto the ground
plane with the NOMINAL camera (docs/math.md: 1/Z = (sin psi + Y cos psi) / t_z; a point
Z (X, Y, 1) of the camera frame lies Z (cos psi - Y sin psi) ahead of the camera's
ground foot and Z X to the right). It returns the row's direction in the robot frame
and its lateral offset at the axle.

The approach bound (``approach_max`` of the controllers) acts in the column primitive,
while the robot reaches the row. The approach angle alpha is the robot's heading
toward the row (alpha > 0: closing in). With s = +1 for a row on the robot's right and
-1 on its left, alpha' = -s omega on a straight row, and the bound

    -s omega <= k_alpha (alpha_max - alpha)

keeps alpha near alpha_max: below it the column law may still turn toward the row, but
ever less as alpha nears alpha_max, and beyond it the robot turns away at k_alpha per
rad of excess. The row then enters the bottom row at a heading the row law can absorb.
"""

from __future__ import annotations

import math

from crowrow_env.vision.camera import CameraModel

#: How far along the image line (px) the second back-projected point is taken.
_SECOND_POINT_PX = 100.0


def ground_point(x_v: float, y_v: float, cam: CameraModel) -> tuple[float, float] | None:
    """(forward, left) of the ground point seen at (x_v, y_v), from the robot axle (m)."""
    X = (x_v - cam.x_v0) / cam.fx
    Y = (y_v - cam.y_v0) / cam.fy
    s, c = math.sin(cam.psi), math.cos(cam.psi)
    den = s + Y * c
    if den <= 1e-6:  # at or above the horizon
        return None
    Z = cam.t_z / den
    return cam.t_x + Z * (c - Y * s), -Z * X


def ground_line(x_v: float, y_v: float, theta_v: float,
                cam: CameraModel) -> tuple[float, float] | None:
    """(phi, lateral) of the measured line on the ground: phi (rad) the angle of the
    row's far direction in the robot frame (counter-clockwise from forward), lateral
    (m, + left) the row's offset at the axle along the robot's y axis. None when the
    line cannot be back-projected (above the horizon, or parallel to the robot's y)."""
    p = ground_point(x_v, y_v, cam)
    q = ground_point(x_v + _SECOND_POINT_PX * math.sin(theta_v),
                y_v - _SECOND_POINT_PX * math.cos(theta_v), cam)
    if p is None or q is None:
        return None
    dx, dy = q[0] - p[0], q[1] - p[1]
    if abs(dx) < 1e-9:
        return None
    phi = math.atan2(dy, dx)
    if dx < 0:  # the far direction of a row seen ahead points forward
        phi = math.atan2(-dy, -dx)
    lateral = p[1] - p[0] * dy / dx
    return phi, lateral


def approach_angle(x_v: float, y_v: float, theta_v: float,
                   cam: CameraModel) -> tuple[float, float] | None:
    """(alpha, s): the approach angle alpha (rad, > 0 closing in on the row) and the
    row's side s (+1 right, -1 left), or None (see :func:`ground_line`)."""
    g = ground_line(x_v, y_v, theta_v, cam)
    if g is None:
        return None
    phi, lateral = g
    s = 1.0 if lateral < 0 else -1.0
    # the robot's heading relative to the row is -phi; toward a row on the right is
    # a negative heading, so alpha = -s * (-phi) = s * phi
    return s * phi, s


def bound_approach(omega: float, alpha: float, s: float, alpha_max: float,
                   k_alpha: float) -> float:
    """``omega`` limited so that -s omega <= k_alpha (alpha_max - alpha)."""
    limit = k_alpha * (alpha_max - alpha)
    if -s * omega > limit:
        return -s * limit
    return omega
