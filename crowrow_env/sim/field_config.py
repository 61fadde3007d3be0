"""The parameters of a generated crop field (:class:`FieldConfig`), validated: rows, their
spacing and shape, the plants' spacing, gaps and sizes, the weeds and the terrain; lengths
in metres (:mod:`crowrow_env.sim.field` builds the field from them)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

Shape = Literal["straight", "arc", "sinusoid"]

#: Largest curvature of the followed row (1/m): radius 4 m.
MAX_CURVATURE = 0.25
#: The allowed values of ``FieldConfig.followed``.
FOLLOWED = ("middle", "left", "right")
#: Dense centre-line sampling step (m).
POLYLINE_STEP = 0.05


@dataclass(frozen=True)
class FieldConfig:
    """Parameters of a generated field; lengths in metres.

    Attributes:
        n_rows: number of parallel rows (odd is natural: the followed row is the middle).
        followed: which row is followed: ``"middle"`` (index ``n_rows // 2``), ``"left"``
            (the leftmost, ``n_rows - 1``: the other rows lie to its right, so a robot
            starting on its left starts outside the field, as in the paper's Sec. VI)
            or ``"right"`` (index 0).
        row_spacing: distance between adjacent rows; equal to the wheel track.
        row_length: arc length of the followed row.
        shape: ``"straight"``, ``"arc"`` (constant curvature) or ``"sinusoid"``
            (y = A sin(2 pi x / wavelength)).
        curvature: arc curvature (1/m), positive turns left.
        sine_amplitude, sine_wavelength: the sinusoid; its curvature A (2 pi / L)^2 must
            stay below :data:`MAX_CURVATURE`.
        plant_spacing: mean distance between plants along a row.
        plant_spacing_jitter: each gap is ``plant_spacing * (1 + U(-j, j))``, j in [0, 1).
        gap_prob: chance that a plant is missing.
        lateral_jitter: std of the plant's offset normal to its row.
        plant_size: mean canopy radius of a plant.
        plant_height: mean plant height.
        size_variation: radius and height are scaled by ``1 + U(-v, v)``, v in [0, 1).
        weed_density: weeds per m^2 over the field (0 = none).
        weed_size: mean weed radius.
        terrain_roughness: peak amplitude of the terrain relief (0 = flat).
        terrain_wavelength: dominant wavelength of the relief.
        margin: terrain margin around the rows.
    """

    n_rows: int = 5
    followed: str = "middle"
    row_spacing: float = 0.75
    row_length: float = 100.0
    shape: Shape = "straight"
    curvature: float = 0.02
    sine_amplitude: float = 1.0
    sine_wavelength: float = 30.0
    plant_spacing: float = 0.25
    plant_spacing_jitter: float = 0.2
    gap_prob: float = 0.05
    lateral_jitter: float = 0.02
    plant_size: float = 0.12
    plant_height: float = 0.3
    size_variation: float = 0.3
    weed_density: float = 0.0
    weed_size: float = 0.05
    terrain_roughness: float = 0.0
    terrain_wavelength: float = 3.0
    margin: float = 6.0

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> None:
            raise ValueError(f"FieldConfig.{name} {why}, got {getattr(self, name)!r}")

        if int(self.n_rows) != self.n_rows or self.n_rows < 1:
            bad("n_rows", "must be an integer >= 1")
        if self.followed not in FOLLOWED:
            bad("followed", f"must be one of {list(FOLLOWED)}")
        for name in ("row_spacing", "row_length", "plant_spacing", "plant_size",
                     "plant_height", "weed_size", "terrain_wavelength", "sine_wavelength"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                bad(name, "must be finite and > 0")
        for name in ("lateral_jitter", "weed_density", "terrain_roughness", "margin",
                     "sine_amplitude"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                bad(name, "must be finite and >= 0")
        for name in ("plant_spacing_jitter", "size_variation", "gap_prob"):
            v = getattr(self, name)
            if not (0.0 <= v < 1.0):
                bad(name, "must lie in [0, 1)")
        if self.shape not in ("straight", "arc", "sinusoid"):
            bad("shape", "must be 'straight', 'arc' or 'sinusoid'")
        if not math.isfinite(self.curvature) or abs(self.curvature) > MAX_CURVATURE:
            bad("curvature", f"must satisfy |curvature| <= {MAX_CURVATURE}")
        if self.shape == "arc" and abs(self.curvature) * self.row_length > 1.25 * math.pi:
            bad("curvature", "times row_length must not exceed 1.25 pi (the arc would "
                "close on itself)")
        k_max = self.max_curvature
        if self.shape == "sinusoid" and k_max > MAX_CURVATURE:
            bad("sine_amplitude", f"gives a max curvature {k_max:.3f} > {MAX_CURVATURE} 1/m "
                "(A (2 pi / wavelength)^2)")
        half_width = max(self.followed_index, self.n_rows - 1 - self.followed_index) * (
            self.row_spacing)
        if k_max * half_width >= 0.8:
            bad("row_spacing", f"puts the outer rows {half_width} m off a row of curvature "
                f"{k_max:.3f} 1/m: offset curves would fold")

    @property
    def followed_index(self) -> int:
        """Index of the followed row (see ``followed``)."""
        return {"middle": self.n_rows // 2, "left": self.n_rows - 1, "right": 0}[self.followed]

    @property
    def max_curvature(self) -> float:
        """Largest |curvature| of the followed row (1/m)."""
        if self.shape == "arc":
            return abs(self.curvature)
        if self.shape == "sinusoid":
            return self.sine_amplitude * (2 * math.pi / self.sine_wavelength) ** 2
        return 0.0
