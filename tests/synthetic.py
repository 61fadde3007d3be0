"""Synthetic camera frames of a row-crop field, for the perception tests and benchmark.

The followed row is the world line y = 0 (direction +x); neighbouring rows lie at
y = k * spacing. Plants are clusters of spheres standing on the ground (so their image
lies above their ground base, as with real plants), drawn as the filled convex hull of
the projected sphere points, with :class:`crowrow_env.vision.camera.CameraModel`. The ground
truth is ``CameraModel.line_features`` of the row centre-line on the ground.

Pixel convention (shared with :mod:`crowrow_env.vision.perception`): pixel column ``i`` covers
F_v ``u`` in ``[i - W/2, i + 1 - W/2]``, i.e. its centre is at ``u = i + 0.5 - W/2``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import CameraModel, LineFeatures

_SHIFT = 4  # sub-pixel bits for cv2 drawing

SOILS = np.array(
    [[120, 90, 65], [150, 112, 82], [100, 82, 70], [160, 135, 105], [140, 85, 60], [90, 80, 75]],
    dtype=float,
)


def _sphere_dirs(n: int = 24) -> NDArray[np.float64]:
    """Quasi-uniform unit vectors (Fibonacci sphere)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    a = np.pi * (1 + 5**0.5) * k
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)


_DIRS = _sphere_dirs()


@dataclass
class FieldSpec:
    """Randomisable description of the synthetic field and its look."""

    row_spacing: float = 0.75
    plant_spacing: float = 0.12
    plant_radius: float = 0.06
    lateral_jitter: float = 0.015
    followed_row: bool = True
    neighbour_rows: tuple[int, ...] = (-3, -2, -1, 1, 2, 3)
    weeds_per_m2: float = 0.3
    gaps: list[tuple[float, float]] = field(default_factory=list)  # world x intervals
    row_end: float | None = None  # world x after which the rows stop
    soil_rgb: tuple[float, float, float] = (120.0, 90.0, 65.0)
    plant_rgb: tuple[float, float, float] = (70.0, 150.0, 45.0)
    brightness: float = 1.0
    noise_sigma: float = 5.0


def random_spec(rng: np.random.Generator, **overrides: object) -> FieldSpec:
    """A field with random soil, plant colour, brightness, sizes and weeds."""
    soil = SOILS[rng.integers(len(SOILS))] * rng.uniform(0.85, 1.15, 3)
    if rng.random() < 0.25:  # yellowish / pale plants
        plant = np.array([rng.uniform(110, 150), rng.uniform(150, 190), rng.uniform(30, 70)])
    else:
        plant = np.array([rng.uniform(40, 110), rng.uniform(110, 200), rng.uniform(20, 80)])
    spec = FieldSpec(
        plant_spacing=float(rng.uniform(0.08, 0.2)),
        plant_radius=float(rng.uniform(0.04, 0.08)),
        weeds_per_m2=float(rng.uniform(0.0, 0.6)),
        soil_rgb=tuple(soil),
        plant_rgb=tuple(plant),
        brightness=float(rng.uniform(0.35, 1.5)),
        noise_sigma=float(rng.uniform(2.0, 8.0)),
    )
    for k, v in overrides.items():
        setattr(spec, k, v)
    return spec


def _soil(cam: CameraModel, spec: FieldSpec, rng: np.random.Generator) -> NDArray[np.float32]:
    H, W = cam.H, cam.W
    low = rng.normal(0, 1, (max(2, H // 16), max(2, W // 16), 1)).astype(np.float32)
    low = cv2.resize(low, (W, H), interpolation=cv2.INTER_CUBIC).reshape(H, W, 1)
    img = np.asarray(spec.soil_rgb, np.float32)[None, None] * (1 + 0.12 * low)
    return img


def _spheres(
    cam: CameraModel, pose: tuple[float, float, float], spec: FieldSpec, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Sphere centres (N, 3), radii (N,) and colour factors (N, 3) of visible plants."""
    x, y, th = pose
    reach = 7.0
    xs0, xs1 = x - 2.0, x + reach
    rows = ([0] if spec.followed_row else []) + list(spec.neighbour_rows)
    centres, radii, colours = [], [], []
    for k in rows:
        n = int((xs1 - xs0) / spec.plant_spacing) + 1
        px = xs0 - (xs0 % spec.plant_spacing) + spec.plant_spacing * np.arange(n)
        px = px + rng.uniform(-0.3, 0.3, n) * spec.plant_spacing
        keep = np.ones(n, bool)
        for a, b in spec.gaps:
            keep &= ~((px >= a) & (px <= b))
        if spec.row_end is not None:
            keep &= px <= spec.row_end
        px = px[keep]
        py = k * spec.row_spacing + rng.normal(0, spec.lateral_jitter, px.size)
        for i in range(px.size):
            r0 = spec.plant_radius * rng.uniform(0.7, 1.2)
            m = int(rng.integers(1, 4))
            off = rng.normal(0, 0.4 * r0, (m, 2))
            off[0] = 0
            rr = r0 * rng.uniform(0.6, 1.0, m)
            rr[0] = r0
            for j in range(m):
                centres.append((px[i] + off[j, 0], py[i] + off[j, 1], rr[j] * 0.9))
                radii.append(rr[j])
                colours.append(rng.uniform(0.8, 1.2, 3))
    # weeds: small spheres at random ground points in front of the robot
    area = reach * 6.0
    n_w = rng.poisson(spec.weeds_per_m2 * area)
    fwd = rng.uniform(0.3, reach, n_w)
    lat = rng.uniform(-3.0, 3.0, n_w)
    for f, lt in zip(fwd, lat, strict=True):
        wx = x + f * np.cos(th) - lt * np.sin(th)
        wy = y + f * np.sin(th) + lt * np.cos(th)
        r = rng.uniform(0.015, 0.04)
        centres.append((wx, wy, r * 0.9))
        radii.append(r)
        colours.append(rng.uniform(0.7, 1.3, 3))
    return np.array(centres).reshape(-1, 3), np.array(radii), np.array(colours).reshape(-1, 3)


def render_synthetic(
    cam: CameraModel,
    pose: tuple[float, float, float],
    rng: np.random.Generator,
    spec: FieldSpec | None = None,
) -> tuple[NDArray[np.uint8], LineFeatures]:
    """Draw an RGB uint8 frame of the field seen from ``pose`` and its ground truth."""
    spec = spec if spec is not None else random_spec(rng)
    img = _soil(cam, spec, rng)
    centres, radii, colours = _spheres(cam, pose, spec, rng)
    if len(radii):
        pts = centres[:, None, :] + radii[:, None, None] * _DIRS[None]
        uv = cam.project(pts.reshape(-1, 3), pose).reshape(len(radii), len(_DIRS), 2)
        ok = np.all(np.isfinite(uv), axis=(1, 2))
        ok &= np.any((np.abs(uv[..., 0]) < cam.W / 2 + 5) & (np.abs(uv[..., 1]) < cam.H / 2 + 5), 1)
        pc = cam.world_to_camera(centres, pose)
        order = np.argsort(-pc[:, 2])  # far first, so near plants are drawn over them
        base = np.asarray(spec.plant_rgb, float)
        for i in order:
            if not ok[i]:
                continue
            q = uv[i] + np.array([cam.W / 2 - 0.5, cam.H / 2 - 0.5])
            hull = cv2.convexHull(np.round(q * (1 << _SHIFT)).astype(np.int32))
            colour = tuple(float(c) for c in base * colours[i])
            cv2.fillConvexPoly(img, hull, colour, lineType=cv2.LINE_AA, shift=_SHIFT)
    img = img * spec.brightness + rng.normal(0, spec.noise_sigma, img.shape)
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    truth = cam.line_features(pose, (0.0, 0.0), (1.0, 0.0))
    return rgb, truth


def random_pose(rng: np.random.Generator, cross: float = 0.3, heading: float = 0.3) -> tuple:
    """A pose near the followed row: cross-track within +-cross m, heading +-heading rad."""
    return (float(rng.uniform(0, 50)), float(rng.uniform(-cross, cross)),
            float(rng.uniform(-heading, heading)))
