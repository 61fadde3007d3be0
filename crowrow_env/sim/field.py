"""The crop field: row centre-lines (the ground truth), plants, weeds and terrain.

Geometry conventions (``docs/math.md``): world frame x forward along the field, y left,
z up. The followed row has index ``f`` (``FieldConfig.followed``: the middle row
``n_rows // 2`` by default, or the field's left or right edge row); its centre-line
starts at the world origin heading along +x. Row ``j`` is the parallel curve offset by
``(j - f) * row_spacing`` to the LEFT (+y for a straight row), so row 0 is the
rightmost one.

Row spacing and wheel track. The paper drives the SoyBot "over a single crop row ...
keeping its wheels in the midpoint between two adjacent rows". With the wheel track ``d``
equal to the row spacing, each drive wheel runs at ``d / 2`` from the followed row, in the
middle of the furrow between it and its neighbour. The default is 0.75 m (30-inch rows,
common for soybean and cotton), so ``RobotSpec.track`` is 0.75 m and the wheels run
0.375 m from the followed row, inside the robot's 1.2 m overall width.

Queries:

* :meth:`Field.track` gives the signed cross-track distance (positive when the point is
  LEFT of the row), the heading of the row tangent and the arc length ``s`` of the
  followed row's centre-line. Straight and arc rows use closed forms; sinusoidal rows a
  local search on the dense polyline.
* :meth:`Field.row_line` gives the straight line that best represents the row as seen
  from a pose (fed to ``CameraModel.line_features`` for ground-truth features).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from crowrow_env.sim.field_config import (
    FOLLOWED,
    MAX_CURVATURE,
    POLYLINE_STEP,
    FieldConfig,
    Shape,
)
from crowrow_env.sim.terrain import Terrain, generate_terrain

__all__ = ["FOLLOWED", "MAX_CURVATURE", "POLYLINE_STEP", "Field", "FieldConfig", "Plants",
           "Shape", "generate_field"]


@dataclass
class Plants:
    """Plant (or weed) arrays of equal length; ``row`` is -1 for weeds. A plant sits at
    ``c(s) + lateral * n(s)`` where c is the followed row's centre-line, n its left
    normal and ``s`` its arc length (so ``lateral`` is the row offset plus jitter)."""

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]
    radius: NDArray[np.float64]
    height: NDArray[np.float64]
    row: NDArray[np.int64]
    s: NDArray[np.float64]
    lateral: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def xy(self) -> NDArray[np.float64]:
        """(N, 2) positions."""
        return np.stack([self.x, self.y], axis=1)


@dataclass
class Field:
    """A generated field. ``centerlines[j]`` is the (M, 2) dense polyline of row j,
    sampled at the followed row's arc lengths ``s_samples``; ``row_offsets[j]`` its
    offset to the left of the followed row."""

    cfg: FieldConfig
    s_samples: NDArray[np.float64]
    centerlines: list[NDArray[np.float64]]
    headings: NDArray[np.float64]
    row_offsets: NDArray[np.float64]
    plants: Plants
    weeds: Plants
    terrain: Terrain
    _hint: int = field(default=0, repr=False)
    _lx: list[float] | None = field(default=None, repr=False)
    _ly: list[float] | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ basics
    @property
    def row_length(self) -> float:
        """Arc length of the followed row (m)."""
        return self.cfg.row_length

    @property
    def followed_row(self) -> int:
        """Index of the followed row (``FieldConfig.followed``)."""
        return self.cfg.followed_index

    def end_of_row(self, s: float) -> bool:
        """Whether arc length ``s`` is at or past the end of the followed row."""
        return s >= self.cfg.row_length

    def height_at(self, x: float, y: float) -> float:
        """Terrain height (bilinear in the heightmap)."""
        return self.terrain.height_at(x, y)

    def _offset(self, row: int | None) -> float:
        return 0.0 if row is None else float(self.row_offsets[row])

    # ------------------------------------------------------------------ track
    def track(self, xy: ArrayLike, row: int | None = None) -> tuple[float, float, float]:
        """(cross-track signed m, heading of the row tangent rad, arc length s) of point
        ``xy`` relative to row ``row`` (default the followed row). Cross-track is positive
        LEFT of the row; ``s`` is the followed row's arc length and extends linearly
        before the start and past the end."""
        x = float(xy[0])  # type: ignore[index]  # ArrayLike admits scalars; xy is 2-D
        y = float(xy[1])  # type: ignore[index]  # as above
        off = 0.0 if row is None else float(self.row_offsets[row])
        shape = self.cfg.shape
        if shape == "straight":
            return y - off, 0.0, x
        if shape == "arc":
            k = self.cfg.curvature
            if k == 0.0:
                return y - off, 0.0, x
            R = 1.0 / k  # signed; centre at (0, R)
            dx, dy = x, y - R
            r = math.hypot(dx, dy)
            # angle along the arc from the start, in the travel direction
            phi = math.atan2(dx, -dy) if k > 0 else math.atan2(dx, dy)
            if phi < -math.pi / 2:  # unwrap: the arc turns by at most 1.25 pi
                phi += 2 * math.pi
            ct = (abs(R) - r) if k > 0 else (r - abs(R))
            return ct - off, phi if k > 0 else -phi, phi * abs(R)
        ct, head, s, self._hint = self.project(x, y, self._hint)
        return ct - off, head, s

    def project(self, x: float, y: float, hint: int = 0) -> tuple[float, float, float, int]:
        """(cross-track, heading, s, new hint) of (x, y) on the followed row, for callers
        that track several points (each keeps its own ``hint``). Straight and arc rows
        use :meth:`track`'s closed forms; sinusoids a local polyline search near
        ``hint``."""
        if self.cfg.shape != "sinusoid":
            ct, head, s = self.track((x, y))
            return ct, head, s, hint
        if self._lx is None:
            line = self.centerlines[self.followed_row]
            self._lx, self._ly = line[:, 0].tolist(), line[:, 1].tolist()
            self._s_list = self.s_samples.tolist()
        lx, ly = self._lx, self._ly
        n = len(lx)
        i = min(max(hint, 0), n - 1)
        d = (lx[i] - x) ** 2 + (ly[i] - y) ** 2
        if d > 1.0:  # more than 1 m from the hint: global search
            line = self.centerlines[self.followed_row]
            i = int(np.argmin((line[:, 0] - x) ** 2 + (line[:, 1] - y) ** 2))
        else:  # walk downhill along the polyline
            while i + 1 < n and (lx[i + 1] - x) ** 2 + (ly[i + 1] - y) ** 2 < d:
                i += 1
                d = (lx[i] - x) ** 2 + (ly[i] - y) ** 2
            while i > 0 and (lx[i - 1] - x) ** 2 + (ly[i - 1] - y) ** 2 < d:
                i -= 1
                d = (lx[i] - x) ** 2 + (ly[i] - y) ** 2
        # best of the two segments around sample i
        best = None
        for a in (i - 1, i):
            if a < 0 or a >= n - 1:
                continue
            ax, ay, bx, by = lx[a], ly[a], lx[a + 1], ly[a + 1]
            ex, ey = bx - ax, by - ay
            L2 = ex * ex + ey * ey
            t = ((x - ax) * ex + (y - ay) * ey) / L2
            if 0 < a < n - 2 or (a == 0 and t > 0) or (a == n - 2 and t < 1):
                t = min(max(t, 0.0), 1.0)
            px, py = ax + t * ex, ay + t * ey
            d = (x - px) ** 2 + (y - py) ** 2
            if best is None or d < best[0]:
                L = math.sqrt(L2)
                cross = (ex * (y - ay) - ey * (x - ax)) / L
                best = (d, cross, math.atan2(ey, ex), self._s_list[a] + t * L)
        assert best is not None
        return float(best[1]), float(best[2]), float(best[3]), i

    # ------------------------------------------------------------------ row line
    def row_line(
        self,
        pose: ArrayLike,
        near: float = 0.4,
        far: float = 5.5,
        row: int | None = None,
        t_x: float = 0.16,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(point_xy, unit direction_xy) of the straight line best representing row
        ``row`` seen from ``pose`` = (x, y, theta): the row itself if straight, else the
        least-squares line through centre-line samples between ``near`` and ``far``
        metres ahead of the camera ground footprint (``t_x`` ahead of the axle). The
        direction points along increasing arc length."""
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])  # type: ignore[index]  # ArrayLike: a 3-vector
        off = self._offset(row)
        if self.cfg.shape == "straight" or (self.cfg.shape == "arc" and self.cfg.curvature == 0):
            return np.array([x, off]), np.array([1.0, 0.0])
        c, s_ = math.cos(th), math.sin(th)
        cx, cy = x + t_x * c, y + t_x * s_
        _, head, s0 = self.track((cx, cy))
        line = self.centerlines[self.followed_row if row is None else row]
        i0 = int(np.searchsorted(self.s_samples, s0 - 1.0))
        i1 = int(np.searchsorted(self.s_samples, s0 + far * 1.5 + 1.0))
        pts = line[i0:i1]
        ahead = (pts[:, 0] - cx) * c + (pts[:, 1] - cy) * s_
        sel = pts[(ahead >= near) & (ahead <= far)]
        if sel.shape[0] < 2:  # nothing in view (past the end): the local tangent
            ct, head, _ = self.track((cx, cy), row)
            nx, ny = -math.sin(head), math.cos(head)
            return np.array([cx - ct * nx, cy - ct * ny]), np.array(
                [math.cos(head), math.sin(head)])
        mean = sel.mean(axis=0)
        _, _, vt = np.linalg.svd(sel - mean, full_matrices=False)
        d = vt[0]
        if d @ (sel[-1] - sel[0]) < 0:
            d = -d
        return mean, d / np.linalg.norm(d)


# ---------------------------------------------------------------------- generation
def _centerline(cfg: FieldConfig, s: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Followed-row points (M, 2) and headings (M,) at arc lengths ``s``."""
    if cfg.shape == "straight" or (cfg.shape == "arc" and cfg.curvature == 0):
        return np.stack([s, np.zeros_like(s)], axis=1), np.zeros_like(s)
    if cfg.shape == "arc":
        k = cfg.curvature
        h = k * s
        return np.stack([np.sin(h) / k, (1 - np.cos(h)) / k], axis=1), h
    # sinusoid: integrate arc length over a fine x grid, then resample at s
    A, k = cfg.sine_amplitude, 2 * np.pi / cfg.sine_wavelength
    xs = np.linspace(0.0, cfg.row_length * 1.0 + 1.0, int(cfg.row_length / 0.005) + 200)
    dydx = A * k * np.cos(k * xs)
    ds = np.sqrt(1 + dydx ** 2)
    sx = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(xs))])
    x = np.interp(s, sx, xs)
    return np.stack([x, A * np.sin(k * x)], axis=1), np.arctan(A * k * np.cos(k * x))


def _plants_on_rows(
    cfg: FieldConfig, offsets: NDArray, rng: np.random.Generator
) -> Plants:
    """Plants along every row, parameterised by the followed row's arc length."""
    xs, ys, ss, rows, lats = [], [], [], [], []
    n_max = int(cfg.row_length / (cfg.plant_spacing * (1 - cfg.plant_spacing_jitter))) + 2
    for j, off in enumerate(offsets):
        gaps = cfg.plant_spacing * (1 + rng.uniform(-1, 1, n_max) * cfg.plant_spacing_jitter)
        s = rng.uniform(0, cfg.plant_spacing) + np.concatenate([[0.0], np.cumsum(gaps[:-1])])
        s = s[s <= cfg.row_length]
        keep = rng.random(s.shape[0]) >= cfg.gap_prob
        lat = rng.normal(0.0, cfg.lateral_jitter, s.shape[0]) if cfg.lateral_jitter > 0 else (
            np.zeros(s.shape[0]))
        s, lat = s[keep], lat[keep]
        pts, head = _centerline(cfg, s)
        n = off + lat
        xs.append(pts[:, 0] - n * np.sin(head))
        ys.append(pts[:, 1] + n * np.cos(head))
        ss.append(s)
        lats.append(n)
        rows.append(np.full(s.shape[0], j, dtype=np.int64))
    x, y, s = np.concatenate(xs), np.concatenate(ys), np.concatenate(ss)
    k = 1 + rng.uniform(-1, 1, x.shape[0]) * cfg.size_variation
    return Plants(x, y, np.zeros_like(x), cfg.plant_size * k, cfg.plant_height * k,
                  np.concatenate(rows), s, np.concatenate(lats))


def _weeds(cfg: FieldConfig, offsets: NDArray, rng: np.random.Generator) -> Plants:
    """Weeds uniformly over the band of the rows (one spacing either side)."""
    lo, hi = offsets.min() - cfg.row_spacing / 2, offsets.max() + cfg.row_spacing / 2
    n = int(rng.poisson(cfg.weed_density * cfg.row_length * (hi - lo)))
    s = rng.uniform(0, cfg.row_length, n)
    lat = rng.uniform(lo, hi, n)
    pts, head = _centerline(cfg, s)
    x, y = pts[:, 0] - lat * np.sin(head), pts[:, 1] + lat * np.cos(head)
    k = 1 + rng.uniform(-1, 1, n) * cfg.size_variation
    r = cfg.weed_size * k
    return Plants(x, y, np.zeros(n), r, r, np.full(n, -1, dtype=np.int64), s, lat)


def generate_field(cfg: FieldConfig, rng: np.random.Generator) -> Field:
    """Generate a field from ``cfg``, deterministic for a seeded ``rng``."""
    offsets = (np.arange(cfg.n_rows) - cfg.followed_index) * cfg.row_spacing
    m = int(math.ceil(cfg.row_length / POLYLINE_STEP)) + 1
    s = np.linspace(0.0, cfg.row_length, m)
    base, head = _centerline(cfg, s)
    normal = np.stack([-np.sin(head), np.cos(head)], axis=1)
    lines = [base + off * normal for off in offsets]
    plants = _plants_on_rows(cfg, offsets, rng)
    weeds = _weeds(cfg, offsets, rng)
    allpts = np.concatenate(lines)
    half = np.abs(offsets).max() + cfg.row_spacing
    lo = allpts.min(axis=0) - cfg.margin - half
    hi = allpts.max(axis=0) + cfg.margin + half
    terrain = generate_terrain(lo, hi, cfg.terrain_roughness, cfg.terrain_wavelength, rng)
    plants.z = terrain.heights_at(plants.x, plants.y)
    weeds.z = terrain.heights_at(weeds.x, weeds.y)
    return Field(cfg, s, lines, head, offsets.astype(float), plants, weeds, terrain)
