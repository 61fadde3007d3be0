"""View culling for the renderer: the field's plants and weeds grouped into chunks (one row
by ``chunk_length`` metres of arc length each) with xy bounding boxes, the camera's ground
footprint, and the chunks that footprint meets. Pure geometry, no PyBullet: the
:class:`~crowrow_env.vision.render.Renderer` draws only the chunks this returns."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.sim.field import Field, Plants
from crowrow_env.vision.camera import CameraModel


class ChunkGrid:
    """The (row, arc-length bin) chunks of ``field``'s plants and weeds.

    Attributes:
        n_bins: arc-length bins per row.
        chunk_of: per kind (``"plants"``, ``"weeds"``), each item's chunk index
            (row * n_bins + bin).
        box: (n_chunks, 4) xy bounding boxes (xmin, ymin, xmax, ymax); inf for empty ones.
        z_top: the highest plant or weed top (m).
    """

    def __init__(self, field: Field, chunk_length: float) -> None:
        n_bins = int(math.ceil(field.row_length / chunk_length)) + 1
        self.n_bins = n_bins
        self.chunk_of: dict[str, NDArray[np.int64]] = {}
        for kind in ("plants", "weeds"):
            pl: Plants = getattr(field, kind)
            row = np.rint(pl.lateral / field.cfg.row_spacing).astype(int) + field.followed_row
            row = np.clip(row, 0, field.cfg.n_rows - 1)
            b = np.clip((pl.s // chunk_length).astype(int), 0, n_bins - 1)
            self.chunk_of[kind] = row * n_bins + b
        n = field.cfg.n_rows * n_bins
        box = np.empty((n, 4))
        box[:, :2], box[:, 2:] = np.inf, -np.inf  # xmin, ymin, xmax, ymax
        for kind in ("plants", "weeds"):
            pl = getattr(field, kind)
            ch = self.chunk_of[kind]
            np.minimum.at(box[:, 0], ch, pl.x - pl.radius)
            np.minimum.at(box[:, 1], ch, pl.y - pl.radius)
            np.maximum.at(box[:, 2], ch, pl.x + pl.radius)
            np.maximum.at(box[:, 3], ch, pl.y + pl.radius)
        self.box = box
        self.nonempty = np.isfinite(box[:, 0])
        fin = np.where(self.nonempty[:, None], box, 0.0)  # empty chunks: never drawn
        self.mid = 0.5 * (fin[:, :2] + fin[:, 2:])
        self.half = 0.5 * (fin[:, 2:] - fin[:, :2])
        tops = [getattr(field, k).z + getattr(field, k).height for k in ("plants", "weeds")]
        self.z_top = float(max([t.max() for t in tops if len(t)] + [0.0]))
        self._fp_cam: CameraModel | None = None
        self._fp_rays_cam = np.zeros((4, 3))

    def footprint(self, cam: CameraModel, centre: NDArray[np.float64], R: NDArray[np.float64],
                  max_range: float) -> NDArray:
        """(9, 2) points whose convex hull contains every ground point between z = 0 and
        the highest plant top that the camera ``cam`` at ``centre`` with rotation ``R``
        (world -> camera) sees, cut at ``max_range``: the corner rays' crossings of both
        planes, and the camera's own ground point.

        Plain-float arithmetic on the four rays (numpy's per-call overhead dominated the
        vectorised form on arrays this small)."""
        if self._fp_cam is not cam:  # corner pixels through K^-1, cached
            px = np.array([[0, 0, 1], [cam.W, 0, 1], [cam.W, cam.H, 1], [0, cam.H, 1]], float)
            self._fp_cam, self._fp_rays_cam = cam, px @ np.linalg.inv(cam.K).T
        cx, cy, cz = (float(v) for v in centre[:3])
        z_top = self.z_top
        pts = []
        for rx, ry, rz in (self._fp_rays_cam @ R).tolist():  # world directions (R^T r)
            t_max = max_range / max(math.hypot(rx, ry), 1e-9)
            if rz < -1e-9:
                t0, t1 = min(-cz / rz, t_max), min((z_top - cz) / rz, t_max)
            else:
                t0 = t1 = t_max
            pts += [(cx + t0 * rx, cy + t0 * ry), (cx + t1 * rx, cy + t1 * ry)]
        pts.append((cx, cy))
        return np.array(pts)

    def visible(self, pts: NDArray) -> set[int]:
        """The non-empty chunks whose bounding box meets the convex hull of the footprint
        ``pts`` (separating-axis test: the boxes' axes, then the hull's edge normals)."""
        box = self.box
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        idx = np.flatnonzero(self.nonempty & (box[:, 0] <= hi[0]) & (box[:, 2] >= lo[0])
                             & (box[:, 1] <= hi[1]) & (box[:, 3] >= lo[1]))
        if len(idx):
            # counter-clockwise (cv2's convention: x right, y up), so (e_y, -e_x) points out
            hull = cv2.convexHull(pts.astype(np.float32), clockwise=False).reshape(-1, 2)
            if len(hull) >= 3:
                h = hull.tolist()
                nrm = [(y1 - y0, x0 - x1) for (x0, y0), (x1, y1) in zip(h, h[1:] + h[:1])]
                off = [nx * x0 + ny * y0 for (nx, ny), (x0, y0) in zip(nrm, h)]
                N = np.array(nrm)
                # a box lies outside edge k iff its nearest corner does: centre . n_k -
                # half-size . |n_k| > offset_k
                side = (self.mid[idx] @ N.T - self.half[idx] @ np.abs(N).T
                        - np.array(off))
                idx = idx[(side <= 0).all(axis=1)]
        return set(idx.tolist())
