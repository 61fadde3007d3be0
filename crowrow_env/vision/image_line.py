"""Image lines in F_v pixels: a line as (point, unit direction), its crossings with the
image border, its features (x_v, y_v, theta_v) by the camera model's border logic, and
the nearest points of segments to it (the perception's censored points)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import (
    INVALID,
    LineFeatures,
    border_crossings,
    features_from_crossings,
)

Line = tuple[NDArray[np.float64], NDArray[np.float64]]  # (point, unit direction), F_v px


def line_crossings(p: NDArray, d: NDArray, hw: float, hh: float
                   ) -> list[tuple[str, float, float]]:
    """Crossings of the image line p + t d with the borders of [-hw, hw] x [-hh, hh]."""
    a, b = -d[1], d[0]
    return border_crossings(a, b, -(a * p[0] + b * p[1]), hw, hh)


def features_from_image_line(
    point: NDArray[np.float64], direction: NDArray[np.float64], W: int, H: int
) -> LineFeatures:
    """Features (x_v, y_v, theta_v) of an image line (F_v px), with CameraModel's border
    logic (:func:`crowrow_env.vision.camera.features_from_crossings`)."""
    p, d = np.asarray(point, float), np.asarray(direction, float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(d))) or np.hypot(*d) < 1e-12:
        return INVALID
    f = features_from_crossings(line_crossings(p, d / np.hypot(*d), W / 2.0, H / 2.0))
    return LineFeatures(float(f.x_v), float(f.y_v), float(f.theta_v), f.border, f.valid)


def segments_to_line(a: NDArray, b: NDArray, line: Line) -> tuple[NDArray, NDArray]:
    """Points of the segments a-b (N x 2) nearest the line, and their distances."""
    p, d = line
    n0, n1 = -float(d[1]), float(d[0])
    c = float(p[0]) * n0 + float(p[1]) * n1
    sa = a[:, 0] * n0 + a[:, 1] * n1 - c
    sb = b[:, 0] * n0 + b[:, 1] * n1 - c
    cross = sa * sb <= 0
    aa, ab = np.abs(sa), np.abs(sb)
    diff = sa - sb
    diff[diff == 0] = 1.0
    # crossing: sa / (sa - sb), in [0, 1] as sa, sb have opposite signs; else the
    # nearer end (finite inputs: uv are finite, lines are checked finite)
    t = np.where(cross, sa / diff, aa > ab)
    q = a + t[:, None] * (b - a)
    return q, np.where(cross, 0.0, np.minimum(aa, ab))
