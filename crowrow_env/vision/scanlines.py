"""The perception's candidate points: runs of plant pixels on sampled scanlines of the
vegetation mask, one point per plant/row crossing of a scanline (step 2 of
:class:`~crowrow_env.vision.perception.RowDetector`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import CameraModel
from crowrow_env.vision.ground import px_per_m


def plant_runs(mask: NDArray[np.uint8], W: int, H: int, cam: CameraModel, scan_rows: int,
               cut_centre_m: float, plant_radius: float
               ) -> tuple[NDArray, NDArray, NDArray, float, float]:
    """Run points (F_v px of a W x H image, N x 2) of the working-resolution ``mask``,
    their weights (metric width, capped at 1) and, for runs cut by the left/right border,
    the far end of their centre's interval (N x 2; equal to the point for whole runs),
    with the mask's horizontal scale and the scanline pitch (image px). The visible
    midpoint of a cut run is biased inward: its plant's centre is estimated at the inner
    edge + ``cut_centre_m`` and lies between that and the inner edge + ``plant_radius``
    (ground widths, m)."""
    Hw, Ww = mask.shape
    sx, sy = W / Ww, H / Hw
    step = max(1, Hw // scan_rows)
    rows = np.arange(step // 2, Hw, step)
    # runs of plant pixels: the scanlines, zero-padded at both ends, laid end to end;
    # value changes alternate run start, run end (never across two scanlines)
    m = np.zeros((len(rows), Ww + 2), np.uint8)
    m[:, 1:-1] = mask[rows]
    flat = m.reshape(-1)
    rs, col = np.divmod(np.flatnonzero(flat[1:] != flat[:-1]), Ww + 2)
    rs, cs, ce = rs[0::2], col[0::2], col[1::2]
    u = (cs + ce) * 0.5 * sx - W / 2.0
    v = (rows[rs] + 0.5) * sy - H / 2.0
    width = (ce - cs) * sx
    ppm = px_per_m(cam, v)
    # runs cut by the left/right border: the plant's centre is estimated at the inner
    # edge + cut_centre_m (at least the visible midpoint) and may lie up to the inner
    # edge + plant_radius (the far end of its interval)
    cut_r, cut_l = (ce >= Ww) & (cs > 0), (cs <= 0) & (ce < Ww)
    inner_r, inner_l = cs * sx - W / 2.0, ce * sx - W / 2.0
    u = np.where(cut_r, np.maximum(u, inner_r + cut_centre_m * ppm), u)
    u = np.where(cut_l, np.minimum(u, inner_l - cut_centre_m * ppm), u)
    far = np.where(cut_r, np.maximum(u, inner_r + plant_radius * ppm), u)
    far = np.where(cut_l, np.minimum(u, inner_l - plant_radius * ppm), far)
    keep = width <= 0.6 * ppm + 2 * sx  # wider runs are merged clutter, not one row
    uv = np.stack([u, v], axis=1)[keep]
    uv_far = np.stack([far, v], axis=1)[keep]
    w = np.minimum(width[keep] / (0.1 * ppm[keep]), 1.0)
    # a cut run weighs as a whole plant's run would (its visible width understates it)
    cut = (cut_r | cut_l)[keep]
    w[cut] = 1.0
    return uv, w, uv_far, sx, step * sy
