"""The physics ground of :class:`~crowrow_env.sim.world.World`: a plane for flat terrain,
else a heightfield on a block of the terrain grid (the whole grid, or the corridor around
the followed row), with Bullet's internal-edge contact correction."""

from __future__ import annotations

import math

from crowrow_env.sim.bullet import p
from crowrow_env.sim.field import Field
from crowrow_env.sim.terrain import Terrain

#: Heightfield flags: internal-edge contact correction (no spurious sideways normals where
#: a wheel crosses a triangle edge; without it the robot drifts sideways on rough ground).
HEIGHTFIELD_FLAGS = p.GEOM_CONCAVE_INTERNAL_EDGE


def ground_body(cid: int, t: Terrain, i0: int, i1: int, j0: int, j1: int
                ) -> tuple[int, tuple[float, float, float, float]]:
    """The ground body in client ``cid``: a plane for flat terrain, else the heightfield
    on grid cells i0..i1 x j0..j1 (inclusive); with its (x0, x1, y0, y1) box (m)."""
    if t.flat:
        box = (-math.inf, math.inf, -math.inf, math.inf)
        shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        body = p.createMultiBody(0, shape, physicsClientId=cid)
    else:
        h = t.heights[i0:i1 + 1, j0:j1 + 1]
        nx, ny = h.shape
        data = h.T.reshape(-1).tolist()  # index i + j * nx, i along x
        shape = p.createCollisionShape(
            p.GEOM_HEIGHTFIELD, meshScale=[t.res, t.res, 1.0], heightfieldData=data,
            flags=HEIGHTFIELD_FLAGS,
            numHeightfieldRows=nx, numHeightfieldColumns=ny, physicsClientId=cid)
        x0, x1 = t.x0 + i0 * t.res, t.x0 + i1 * t.res
        y0, y1 = t.y0 + j0 * t.res, t.y0 + j1 * t.res
        box = (x0, x1, y0, y1)
        # Bullet centres a heightfield on its bounding box, heights included.
        centre = [(x0 + x1) / 2, (y0 + y1) / 2, (float(h.min()) + float(h.max())) / 2]
        body = p.createMultiBody(0, shape, basePosition=centre, physicsClientId=cid)
    p.changeDynamics(body, -1, lateralFriction=1.0, physicsClientId=cid)
    return body, box


def corridor_cells(field: Field, corridor: float | None) -> tuple[int, int, int, int]:
    """Grid index bounds (i0, i1, j0, j1), inclusive, of the physics heightfield:
    the whole terrain, or the box around the followed row widened by ``corridor`` m."""
    t = field.terrain
    nx, ny = t.shape
    if corridor is None:
        return 0, nx - 1, 0, ny - 1
    line = field.centerlines[field.followed_row]
    lo = line.min(axis=0) - corridor
    hi = line.max(axis=0) + corridor
    i0 = max(0, int(math.floor((lo[0] - t.x0) / t.res)))
    i1 = min(nx - 1, int(math.ceil((hi[0] - t.x0) / t.res)))
    j0 = max(0, int(math.floor((lo[1] - t.y0) / t.res)))
    j1 = min(ny - 1, int(math.ceil((hi[1] - t.y0) / t.res)))
    return i0, i1, j0, j1


def footprint_corners(foot: tuple[float, float, float], x: float, y: float, th: float,
                      ahead: float = 0.0) -> tuple[list[float], list[float]]:
    """World x and y of the corners of the contact footprint ``foot`` (the robot-frame box
    x0, x1, y_half) at pose (x, y, th), and of the same box moved ``ahead`` metres along
    the heading."""
    c, s = math.cos(th), math.sin(th)
    fx0, fx1, yh = foot
    xs, ys = [], []
    for fx in ((fx0, fx1) if ahead == 0.0 else (fx0, fx1, fx0 + ahead, fx1 + ahead)):
        for fy in (-yh, yh):
            xs.append(x + c * fx - s * fy)
            ys.append(y + s * fx + c * fy)
    return xs, ys


def window_span(lo: float, hi: float, o: float, r: float, m0: int, m1: int, pad: float
                ) -> tuple[int, int]:
    """Grid cells [k0, k1] of resolution ``r`` from origin ``o`` that cover [lo, hi] with
    ``pad`` metres to spare, inside the cells m0..m1 (at least two cells)."""
    k0 = min(max(int(math.floor((lo - pad - o) / r)), m0), m1 - 1)
    k1 = max(min(int(math.ceil((hi + pad - o) / r)), m1), k0 + 1)
    return k0, k1
