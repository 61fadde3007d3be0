"""Choosing between the column and row primitives from the measured point P.

P on its border. The primitives need P on a border: on the bottom row (row primitive,
Sec. IV-B) or on a side column (column primitive, Sec. IV-A). A detector may report P a
few pixels off its border (at the lowest detected plant, or rounded), so P is first
moved along the measured line, the line through P at angle theta_v, to that line's
crossing with the image border nearest the robot (:func:`border_point`): its bottom-row
crossing if it has one inside the image, else its lowest side-column crossing. This is
the definition of P (``docs/math.md``) applied to the measured line, so a P already on
its border is unchanged, and the point is a continuous function of (x_v, y_v, theta_v):
at a bottom corner both crossings coincide.

The switch itself has hysteresis, because at the bottom corners both primitives are
nearly true at once and noise would make a naive rule chatter:

* in column mode, switch to row once P is on the bottom row, or on a side column
  within ``enter_px`` of the bottom corner: the column law drives y_v to H/2 only
  asymptotically, and with pixel-weighted errors it can otherwise settle at the
  corner, parallel to the row, without ever crossing onto the bottom row;
* in row mode, switch back to column only once P is on a side column at least
  ``exit_px`` (> ``enter_px``) above the corner.

While P sits inside the band on a side column in row mode, the row law acts with P
clamped to the corner, where both descriptions agree (:func:`clamp_to_mode`), so omega
stays continuous there too. The only jumps of omega are the two switches themselves.
"""

from __future__ import annotations

import math
from typing import Literal

from crowrow_env.vision.camera import border_crossings

Mode = Literal["row", "column"]

#: A coordinate within this distance (px) of a border is on that border.
ON_BORDER_TOL = 1.0


def border_point(x_v: float, y_v: float, theta_v: float, W: int, H: int) -> tuple[float, float]:
    """P moved along the measured line to its border crossing nearest the robot (px).

    The line passes through (x_v, y_v) with direction (sin theta_v, -cos theta_v) in
    F_v. P is first kept inside the image [-W/2, W/2] x [-H/2, H/2]; the result is the
    line's bottom-row crossing if it lies inside the bottom row, else its lowest
    side-column crossing. A P already on that border is returned unchanged.
    """
    hw, hh = W / 2.0, H / 2.0
    x = min(max(x_v, -hw), hw)
    y = min(max(y_v, -hh), hh)
    a, b = math.cos(theta_v), math.sin(theta_v)  # the line's normal
    crossings = border_crossings(a, b, -(a * x + b * y), hw, hh)
    best: tuple[float, float] | None = None
    for border, xb, yb in crossings:
        if border == "bottom":
            return xb, yb
        if border in ("left", "right") and (best is None or yb > best[1]):
            best = (xb, yb)
    if best is not None:
        return best
    return x, y  # a horizontal line through a top-row P: no lower crossing


def measured_border(x_v: float, y_v: float, W: int, H: int) -> Mode:
    """Which primitive a P on a border belongs to (bottom row -> ``"row"``)."""
    if abs(y_v - H / 2.0) <= ON_BORDER_TOL and abs(x_v) <= W / 2.0 + ON_BORDER_TOL:
        return "row"
    return "column"


def next_mode(
    mode: Mode | None, x_v: float, y_v: float, W: int, H: int,
    enter_px: float = 4.0, exit_px: float = 16.0,
) -> Mode:
    """The primitive for this frame for a P on its border (see :func:`border_point`),
    given the previous ``mode`` (None after a reset)."""
    border = measured_border(x_v, y_v, W, H)
    if border == "row":
        return "row"
    near_corner = y_v >= H / 2.0 - (exit_px if mode == "row" else enter_px)
    return "row" if near_corner else "column"


def clamp_to_mode(mode: Mode, x_v: float, y_v: float, W: int, H: int) -> tuple[float, float]:
    """P expressed on the border of ``mode``: a side-column P is moved to the nearest
    bottom corner when the row primitive acts on it (inside the hysteresis band)."""
    if mode == "row" and measured_border(x_v, y_v, W, H) == "column":
        return (W / 2.0 if x_v >= 0 else -W / 2.0), H / 2.0
    return x_v, y_v
