"""Choosing between the column and row primitives from the measured point P.

P lies on the bottom row (row primitive, Sec. IV-B) or on a side column (column
primitive, Sec. IV-A). At the bottom corners both are nearly true at once, and noise
would make a naive rule chatter. The rule here has hysteresis:

* in column mode, switch to row once P is on the bottom row, or on a side column
  within ``enter_px`` of the bottom corner: the column law drives y_v to H/2 only
  asymptotically, and with pixel-weighted errors it can otherwise settle at the
  corner, parallel to the row, without ever crossing onto the bottom row;
* in row mode, switch back to column only once P is on a side column at least
  ``exit_px`` (> ``enter_px``) above the corner.

While P sits inside the band on a side column in row mode, the row law acts with P
clamped to the corner, where both descriptions agree.
"""

from __future__ import annotations

from typing import Literal

Mode = Literal["row", "column"]

#: A measured coordinate within this distance (px) of a border is on that border.
ON_BORDER_TOL = 1.0


def measured_border(x_v: float, y_v: float, W: int, H: int) -> Mode:
    """Which primitive the measured P belongs to (bottom row -> ``"row"``)."""
    if abs(y_v - H / 2.0) <= ON_BORDER_TOL and abs(x_v) <= W / 2.0 + ON_BORDER_TOL:
        return "row"
    return "column"


def next_mode(
    mode: Mode | None, x_v: float, y_v: float, W: int, H: int,
    enter_px: float = 4.0, exit_px: float = 16.0,
) -> Mode:
    """The primitive for this frame, given the previous ``mode`` (None after a reset)."""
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
