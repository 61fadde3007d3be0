"""A top-down (bird's-eye) view of a field and a trajectory, drawn with OpenCV (split out
of :mod:`crowrow_env.vision.render`, which re-exports :func:`top_down`)."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from crowrow_env.sim.field import Field


def top_down(
    field: Field,
    trajectory: ArrayLike | None = None,
    W: int = 400,
    H: int = 600,
    window: tuple[float, float, float, float] | None = None,
    damaged: NDArray[np.bool_] | None = None,
) -> NDArray[np.uint8]:
    """An HxWx3 uint8 top-down view: soil, row centre-lines, plants (damaged ones red),
    weeds and the (N, 2+) ``trajectory``. The field's x axis points UP in the image.
    ``window`` = (x_min, x_max, y_min, y_max) defaults to the rows' bounding box."""
    if window is None:
        pts = np.concatenate(field.centerlines)
        pad = field.cfg.row_spacing
        window = (pts[:, 0].min() - 1, pts[:, 0].max() + 1, pts[:, 1].min() - pad,
                  pts[:, 1].max() + pad)
    x0, x1, y0, y1 = window
    scale = min(H / (x1 - x0), W / (y1 - y0))

    def px(xy: NDArray[np.float64]) -> NDArray[np.int32]:
        col = W / 2 - (xy[:, 1] - (y0 + y1) / 2) * scale  # +y (left) is image-left
        row = H - (xy[:, 0] - x0) * scale
        return np.stack([col, row], axis=1).round().astype(np.int32)

    img = np.full((H, W, 3), (120, 92, 66), np.uint8)
    for line in field.centerlines:
        cv2.polylines(img, [px(line)], False, (150, 120, 90), 1, cv2.LINE_AA)
    for pl, colour in ((field.weeds, (110, 160, 60)), (field.plants, (40, 170, 40))):
        if len(pl) == 0:
            continue
        c = px(pl.xy)
        r = np.maximum((pl.radius * scale).round().astype(int), 1)
        ok = (c[:, 0] >= -5) & (c[:, 0] < W + 5) & (c[:, 1] >= -5) & (c[:, 1] < H + 5)
        for i in np.flatnonzero(ok):
            col = colour
            if damaged is not None and pl is field.plants and damaged[i]:
                col = (220, 30, 30)
            cv2.circle(img, (int(c[i, 0]), int(c[i, 1])), int(r[i]), col, -1)
    if trajectory is not None:
        tr = np.asarray(trajectory, dtype=float)
        if tr.ndim == 2 and tr.shape[0] >= 2:
            cv2.polylines(img, [px(tr[:, :2])], False, (255, 230, 0), 2, cv2.LINE_AA)
        if tr.ndim == 2 and tr.shape[0] >= 1:
            cv2.circle(img, tuple(int(v) for v in px(tr[-1:, :2])[0]), 4, (255, 255, 255), -1)
    return img
