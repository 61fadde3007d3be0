"""A speed-aware rIBVS: the row primitive regulates a point of the row a speed-scheduled
distance ahead, instead of P on the bottom row.

Why the laws lose the row at speed. In the row primitive, |J_omega| is dominated by its
pixel component, so omega = -J_omega^+ (Lambda e + J_v v_d) mostly enforces
x_v' = -lambda_x x_v: it steers the line's crossing with the bottom row, a ground point
L_0 ~ 0.56 m ahead of the axle, to the image centre. Keeping a point L ahead on the row
is pure pursuit, whose heading converges with time constant L / v: 0.37 s at 1.5 m/s,
0.22 s at 2.5 m/s, against an actuator lag lambda of 0.1-0.5 s. The gains were tuned
at 1.5 m/s; at 2.5 m/s the loop runs through the lag into a growing oscillation.

The schedule. :class:`SpeedAwareRIBVS` regulates the line's point on the image row y*
that sees the ground L(v_d) = max(L_0, v_d T_a) ahead of the axle (on the NOMINAL
camera's ground plane), so the pursuit time constant stays T_a. The error is
(x*, theta_v); x* is the line's abscissa on that image row, and its Jacobian row is the
exact sliding-point row of docs/math.md (P slides along the line on a fixed image row), so
the row primitive's equilibrium (x_v = 0, theta_v = 0) is unchanged. The column
primitive is rIBVS's. The approach bound and the lost-row search are on by default
(``approach_max = 0.5`` rad, ``lost_row = "search"``), so this is the strongest analytic
entry; pass ``approach_max=None, lost_row="decay"`` for the schedule alone.
"""

from __future__ import annotations

import math
from typing import Any

from baselines.ribvs import RIBVS
from crowrow_env.vision.camera import CameraModel


def image_row_for_distance(distance: float, cam: CameraModel) -> float:
    """y_v (px) of the image row that sees the ground ``distance`` m ahead of the axle
    (on the camera's ground plane; docs/math.md's 1/Z = (sin psi + Y cos psi) / t_z)."""
    F = distance - cam.t_x
    s, c, tz = math.sin(cam.psi), math.cos(cam.psi), cam.t_z
    Y = (tz * c - F * s) / (F * c + tz * s)
    return cam.y_v0 + cam.fy * Y


class SpeedAwareRIBVS(RIBVS):
    """rIBVS whose row primitive looks ``v_d * lookahead_time`` ahead (see the module).

    Args (beyond :class:`~baselines.ribvs.RIBVS`):
        lookahead_time: T_a (s), the pursuit time constant L / v_d kept at every speed.
        approach_max, lost_row: as for every controller, on by default here.
    """

    def __init__(self, *args: Any, lookahead_time: float = 0.45,
                 approach_max: float | None = 0.5, lost_row: str = "search",
                 **kwargs: Any) -> None:
        super().__init__(*args, approach_max=approach_max, lost_row=lost_row,
                         **kwargs)
        if not (lookahead_time > 0 and math.isfinite(lookahead_time)):
            raise ValueError(f"lookahead_time must be finite and > 0, got {lookahead_time!r}")
        self.lookahead_time = float(lookahead_time)

    @property
    def y_star(self) -> float:
        """The image row (px) of the regulated point, from the current camera and v_d
        (both re-read from a bound env at every episode start): never below the bottom
        row, and at least a quarter of the image below the top."""
        cam = self.camera
        y = image_row_for_distance(self.v_d * self.lookahead_time, cam)
        return float(min(cam.H / 2.0, max(y, -cam.H / 4.0)))

    def row_point(self, x_v: float, y_v: float, theta_v: float) -> tuple[float, float]:
        """The line's point on the image row ``y_star``, moved from P along the line."""
        y_star = self.y_star
        return x_v + (y_v - y_star) * math.tan(theta_v), y_star
