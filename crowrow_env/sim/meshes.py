"""Geometry and textures the renderer draws: the low-poly bush meshes (levels of detail)
and the tiling soil texture (split out of :mod:`crowrow_env.vision.render`)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.sim.field import Plants


def soil_texture(app: Any, size: int = 512) -> NDArray[np.uint8]:
    """A seamlessly tiling (size x size x 3) RGB soil texture: three octaves of white
    noise, Gaussian-blurred (sigma 1, 4 and 16 texels, weights 0.5, 0.8, 1) on a wrapped
    canvas, summed, normalised and mapped around ``app.soil_rgb`` with relative amplitude
    ``app.soil_contrast``.

    The canvas is the tile padded by the kernel's radius on each side (``np.pad`` with
    ``wrap``; OpenCV's float kernel has 2 * round(4 sigma) + 1 taps), which gives the same
    values as blurring a 3 x 3 tiling at ~1/5 of the pixels."""
    rng = np.random.default_rng(app.texture_seed)
    tex = np.zeros((size, size), np.float32)
    for sigma, w in ((1.0, 0.5), (4.0, 0.8), (16.0, 1.0)):
        n = rng.standard_normal((size, size)).astype(np.float32)
        # blur on a wrapped canvas so the tile stays seamless
        r = (int(round(sigma * 8 + 1)) | 1) // 2
        big = cv2.GaussianBlur(np.pad(n, r, mode="wrap"), (0, 0), sigma)
        n = big[r:r + size, r:r + size]
        tex += w * n / max(float(n.std()), 1e-6)
    tex /= float(tex.std()) + 1e-6
    base = np.asarray(app.soil_rgb, np.float32)
    img = base[None, None, :] * (1.0 + app.soil_contrast * 0.5 * tex[..., None])
    return np.clip(img, 0, 255).astype(np.uint8)


def _bush_template(k: int = 6, two_rings: bool = True) -> tuple[NDArray, NDArray]:
    """Unit bush: a centre-bottom vertex, one or two rings of k and a top vertex; no
    underside (never seen from above). (k=6, two rings): 24 triangles; (4, one): 8."""
    ang = np.arange(k) * 2 * np.pi / k
    levels = ((0.45, 1.0), (0.8, 0.65)) if two_rings else ((0.5, 1.0),)
    rings = [np.stack([rf * np.cos(ang + zf), rf * np.sin(ang + zf), np.full(k, zf)], axis=1)
             for zf, rf in levels]
    v = np.concatenate([[[0.0, 0.0, 0.02]], *rings, [[0.0, 0.0, 1.0]]])
    top = len(v) - 1
    tri = []
    for j in range(k):
        j1 = (j + 1) % k
        tri += [(0, 1 + j1, 1 + j)]  # lower cone, seen from low cameras
        if two_rings:
            tri += [(1 + j, 1 + j1, 1 + k + j1), (1 + j, 1 + k + j1, 1 + k + j)]
        last = 1 + (k if two_rings else 0)
        tri += [(last + j, last + j1, top)]
    return v, np.array(tri, dtype=np.int64)


#: Bush meshes by level of detail: "high" for images wider than 200 px, else "low".
BUSHES = {"high": _bush_template(6, True), "low": _bush_template(5, False)}


def plant_mesh(pl: Plants, idx: NDArray[np.int64], seed: int,
                detail: str = "high") -> tuple[list, list, list]:
    """(vertices, indices, normals) of low-poly bushes, one per plant in ``idx``."""
    bush_v, bush_t = BUSHES[detail]
    if len(idx) == 0:
        return [], [], []
    rng = np.random.default_rng(seed)
    a0 = rng.uniform(0, 2 * np.pi, len(idx))
    ca, sa = np.cos(a0)[:, None], np.sin(a0)[:, None]
    bx, by, bz = bush_v[None, :, 0], bush_v[None, :, 1], bush_v[None, :, 2]
    r, h = pl.radius[idx, None], pl.height[idx, None]
    v = np.stack([pl.x[idx, None] + r * (ca * bx - sa * by),
                  pl.y[idx, None] + r * (sa * bx + ca * by),
                  pl.z[idx, None] + h * bz], axis=2)  # (n, nv, 3)
    centre = np.stack([pl.x[idx], pl.y[idx], pl.z[idx] + 0.5 * pl.height[idx]], axis=1)
    nrm = v - centre[:, None, :]
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True) + 1e-9
    nv = bush_v.shape[0]
    ind = (bush_t[None] + nv * np.arange(len(idx))[:, None, None]).reshape(-1)
    return v.reshape(-1, 3).tolist(), ind.tolist(), nrm.reshape(-1, 3).tolist()
