"""Terrain heightmaps: smooth random relief on a regular grid, bilinear look-ups.

The relief is white noise low-pass filtered with a Gaussian whose width follows the
requested wavelength, rescaled so that its peak |height| equals the roughness amplitude.
Heights are then shifted so that the origin (the start of the followed row) is at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass
class Terrain:
    """A heightmap ``heights[i, j]`` at x = x0 + i * res, y = y0 + j * res (m)."""

    x0: float
    y0: float
    res: float
    heights: NDArray[np.float64]
    _flat: tuple[object, bool] | None = field(default=None, init=False, repr=False,
                                              compare=False)

    @property
    def flat(self) -> bool:
        """Whether all heights are zero (cached per ``heights`` array: assign a new array
        to change them, rather than editing it in place)."""
        h = self.heights
        if self._flat is None or self._flat[0] is not h:
            self._flat = (h, not np.any(h))
        return self._flat[1]

    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny) grid size."""
        return self.heights.shape  # type: ignore[return-value]  # a 2-D grid

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) covered by the grid."""
        nx, ny = self.shape
        return self.x0, self.x0 + (nx - 1) * self.res, self.y0, self.y0 + (ny - 1) * self.res

    def height_at(self, x: float, y: float) -> float:
        """Bilinear height at (x, y), clamped to the grid."""
        if self.flat:
            return 0.0
        nx, ny = self.heights.shape
        fx = min(max((x - self.x0) / self.res, 0.0), nx - 1.000001)
        fy = min(max((y - self.y0) / self.res, 0.0), ny - 1.000001)
        i, j = int(fx), int(fy)
        tx, ty = fx - i, fy - j
        h = self.heights
        return float((h[i, j] * (1 - tx) + h[i + 1, j] * tx) * (1 - ty)
                     + (h[i, j + 1] * (1 - tx) + h[i + 1, j + 1] * tx) * ty)

    def heights_at(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Vectorised :meth:`height_at`."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if self.flat:
            return np.zeros(np.broadcast(x, y).shape)
        nx, ny = self.heights.shape
        fx = np.clip((x - self.x0) / self.res, 0.0, nx - 1.000001)
        fy = np.clip((y - self.y0) / self.res, 0.0, ny - 1.000001)
        i, j = fx.astype(int), fy.astype(int)
        tx, ty = fx - i, fy - j
        h = self.heights
        return ((h[i, j] * (1 - tx) + h[i + 1, j] * tx) * (1 - ty)
                + (h[i, j + 1] * (1 - tx) + h[i + 1, j + 1] * tx) * ty)


def generate_terrain(
    lo: ArrayLike,
    hi: ArrayLike,
    roughness: float,
    wavelength: float,
    rng: np.random.Generator,
    res: float | None = None,
) -> Terrain:
    """A terrain covering the box ``lo``..``hi`` (x, y). ``roughness`` is the peak height
    amplitude (m); 0 gives a flat grid (no random numbers drawn)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if res is None:
        res = float(min(0.1, wavelength / 8))
    nx = int(math.ceil((hi[0] - lo[0]) / res)) + 1
    ny = int(math.ceil((hi[1] - lo[1]) / res)) + 1
    if roughness <= 0:
        return Terrain(float(lo[0]), float(lo[1]), res, np.zeros((nx, ny)))
    noise = rng.standard_normal((nx, ny)).astype(np.float32)
    sigma = wavelength / (2 * math.pi) / res  # Gaussian width (cells) for this wavelength
    h32 = cv2.GaussianBlur(noise, (0, 0), sigmaX=sigma, sigmaY=sigma,
                           borderType=cv2.BORDER_REFLECT)
    peak = max(float(h32.max()), -float(h32.min()))  # = max |h|, without a copy
    h = h32.astype(np.float64)
    h *= roughness / max(peak, 1e-12)
    h -= Terrain(float(lo[0]), float(lo[1]), res, h).height_at(0.0, 0.0)  # in place
    return Terrain(float(lo[0]), float(lo[1]), res, h)
