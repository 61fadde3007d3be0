"""A whole field: rows that end, a headland at each end, and gaps in the rows.

:func:`generate_field` (:mod:`crowrow_env.sim.field`) draws ``n_rows`` rows of
``row_length`` metres: plants for arc lengths s in [0, row_length], so the rows already
end. :func:`generate_layout_field` adds what a field that the robot must cover needs:

* **Headlands.** A strip of bare soil ``headland`` metres wide at each end of the rows
  (x in [-headland, 0] and [row_length, row_length + headland] for straight rows), with
  weeds drawn at the field's ``weed_density`` over the rows' lateral band (the band the
  rows' own weeds cover: the outer rows plus half a spacing), and the field's terrain
  relief (the terrain covers the headlands when ``margin >= headland``, which is
  checked). The renderer draws the field's plants and weeds, so the camera sees the
  plants stop at the row end and the soil (and weeds) of the headland beyond it.
* **Gaps.** With ``gap_length > 0``, every row loses its plants over gaps of
  ``gap_length`` metres whose starts follow a Poisson process of mean spacing
  ``gap_spacing`` along the row (the first gap at least ``gap_length`` from either row
  end, so a row always starts and ends with plants), as in the LiDAR study's hardest
  fields (1 m gaps).
* **The outer boundary** (:class:`Boundary`): the rows' bounding box grown by
  ``headland`` on every side (the rows' ends and their outer flanks), the area the
  robot must stay in.

Randomness. The base field is drawn first, from the same generator and with the same
draws as :func:`generate_field` makes for the same ``FieldConfig``; the headland weeds
and then the gaps are drawn after it. So the same seed gives the same plants in a field
with and without gaps (minus the gaps' plants), for paired comparisons, and a layout
leaves the rows' plants of :func:`generate_field` unchanged.

Only straight rows are laid out (``shape: straight``): a headland along a curved row's
end has no single direction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from crowrow_env.sim.field import Field, FieldConfig, Plants, generate_field


@dataclass(frozen=True)
class FieldLayout:
    """The headlands and gaps of a field (metres).

    Attributes:
        headland: width of the headland at each end of the rows (and the boundary's
            margin beside the outer rows), > 0.
        gap_length: length of each gap in a row (0: no gaps).
        gap_spacing: mean distance between the starts of consecutive gaps along a row.
    """

    headland: float = 6.0
    gap_length: float = 0.0
    gap_spacing: float = 10.0

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> None:
            raise ValueError(f"FieldLayout.{name} {why}, got {getattr(self, name)!r}")

        if not (math.isfinite(self.headland) and self.headland > 0):
            bad("headland", "must be finite and > 0")
        if not (math.isfinite(self.gap_length) and self.gap_length >= 0):
            bad("gap_length", "must be finite and >= 0")
        if not (math.isfinite(self.gap_spacing) and self.gap_spacing > self.gap_length):
            bad("gap_spacing", "must be finite and > gap_length")


@dataclass(frozen=True)
class Boundary:
    """The field's outer boundary, an axis-aligned rectangle (m)."""

    x0: float
    x1: float
    y0: float
    y1: float

    def contains(self, x: float, y: float) -> bool:
        """Whether (x, y) lies inside (edges included)."""
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    def outside_by(self, x: float, y: float) -> float:
        """How far (m) (x, y) lies outside the rectangle (0 inside), the larger of the
        two axes' excesses."""
        return max(self.x0 - x, x - self.x1, self.y0 - y, y - self.y1, 0.0)


def check_layout(cfg: FieldConfig, layout: FieldLayout) -> None:
    """ValueError (naming the key) if ``layout`` cannot be laid out on ``cfg``."""
    if cfg.shape != "straight":
        raise ValueError(f"FieldConfig.shape must be 'straight' for a field with "
                         f"headlands, got {cfg.shape!r}")
    if cfg.margin < layout.headland:
        raise ValueError(f"FieldConfig.margin must be >= the headland ({layout.headland} m: "
                         f"the terrain must cover it), got {cfg.margin!r}")
    if layout.gap_length > 0 and cfg.row_length < 3 * layout.gap_length:
        raise ValueError(f"FieldConfig.row_length must be >= 3 gap lengths "
                         f"({3 * layout.gap_length} m), got {cfg.row_length!r}")


def boundary(field: Field, layout: FieldLayout) -> Boundary:
    """The outer boundary of ``field`` laid out with ``layout`` (module docstring)."""
    off = field.row_offsets
    h = layout.headland
    return Boundary(-h, field.row_length + h, float(off.min()) - h, float(off.max()) + h)


def _take(pl: Plants, keep: NDArray[np.bool_]) -> Plants:
    return Plants(pl.x[keep], pl.y[keep], pl.z[keep], pl.radius[keep], pl.height[keep],
                  pl.row[keep], pl.s[keep], pl.lateral[keep])


def _concat(a: Plants, b: Plants) -> Plants:
    return Plants(*(np.concatenate([getattr(a, k), getattr(b, k)]) for k in (
        "x", "y", "z", "radius", "height", "row", "s", "lateral")))


def draw_gaps(row_length: float, layout: FieldLayout, n_rows: int,
              rng: np.random.Generator) -> list[NDArray[np.float64]]:
    """Per row, the (k, 2) array of gaps [start, end] (m of arc length): starts of a
    Poisson process of mean spacing ``gap_spacing``, kept where the whole gap lies at
    least ``gap_length`` from either row end (no random numbers drawn without gaps)."""
    L, g = row_length, layout.gap_length
    if g <= 0:
        return [np.zeros((0, 2)) for _ in range(n_rows)]
    n_max = int(L / layout.gap_spacing * 2 + 10)
    out = []
    for _ in range(n_rows):
        starts = np.cumsum(rng.exponential(layout.gap_spacing, n_max))
        starts = starts[(starts >= g) & (starts + g <= L - g)]
        out.append(np.stack([starts, starts + g], axis=1))
    return out


def _headland_weeds(cfg: FieldConfig, field: Field, layout: FieldLayout,
                    rng: np.random.Generator) -> Plants:
    """Weeds at ``weed_density`` over both headlands, across the rows' weed band."""
    off = field.row_offsets
    lo, hi = off.min() - cfg.row_spacing / 2, off.max() + cfg.row_spacing / 2
    h, L = layout.headland, cfg.row_length
    n = int(rng.poisson(cfg.weed_density * 2 * h * (hi - lo)))
    u = rng.uniform(0, 2 * h, n)
    s = np.where(u < h, -u, L + (u - h))  # before the start, past the end
    lat = rng.uniform(lo, hi, n)
    k = 1 + rng.uniform(-1, 1, n) * cfg.size_variation
    r = cfg.weed_size * k
    z = field.terrain.heights_at(s, lat)
    return Plants(s.copy(), lat.copy(), z, r, r, np.full(n, -1, dtype=np.int64), s, lat)


def generate_layout_field(cfg: FieldConfig, layout: FieldLayout,
                          rng: np.random.Generator) -> tuple[Field, list[NDArray[np.float64]]]:
    """The field of ``cfg`` with the headlands and gaps of ``layout`` (module docstring),
    deterministic for a seeded ``rng``; also the per-row gaps (:func:`draw_gaps`)."""
    check_layout(cfg, layout)
    field = generate_field(cfg, rng)
    if cfg.weed_density > 0:
        field.weeds = _concat(field.weeds, _headland_weeds(cfg, field, layout, rng))
    gaps = draw_gaps(cfg.row_length, layout, cfg.n_rows, rng)
    if layout.gap_length > 0:
        pl = field.plants
        keep = np.ones(len(pl), dtype=bool)
        for j, g in enumerate(gaps):
            if len(g) == 0:
                continue
            on = pl.row == j
            i = np.searchsorted(g[:, 0], pl.s, side="right") - 1
            inside = (i >= 0) & (pl.s < g[np.maximum(i, 0), 1])
            keep &= ~(on & inside)
        field.plants = _take(pl, keep)
    return field, gaps
