"""The renderer's ground, not rasterised: a tiling soil texture mapped onto the plane
z = 0 by the exact ground-to-image homography ``K [r1 r2 t]`` (Eq. (3) with z = 0), and
the sky where a pixel's ray misses the ground or meets it beyond the far plane."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from crowrow_env.vision.appearance import Appearance
from crowrow_env.vision.camera import CameraModel


def texel_homography(centre: ArrayLike, R_cw: ArrayLike, K: NDArray[np.float64],
                     texture_res: float, origin: tuple[float, float] = (0.0, 0.0)
                     ) -> NDArray[np.float64]:
    """3x3 map from soil-texture texel (col, row) to image pixel (col, row) for the
    plane z = 0 (pixel centres at integer coordinates), for a camera with intrinsics
    ``K`` at ``centre`` with rotation ``R_cw`` (world -> camera); texel (0, 0) lies at
    ground point ``origin``, a texel is ``texture_res`` metres."""
    R = np.asarray(R_cw, dtype=float)
    t = -R @ np.asarray(centre, dtype=float)
    K = K.copy()
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    H_img_ground = K @ np.stack([R[:, 0], R[:, 1], t], axis=1)
    res = texture_res
    G = np.array([[res, 0.0, origin[0]], [0.0, res, origin[1]], [0.0, 0.0, 1.0]])
    return H_img_ground @ G


def composite_ground(big_texture: NDArray[np.uint8], period_texels: int, app: Appearance,
                     c: NDArray[np.float64], R: NDArray[np.float64], cam: CameraModel,
                     K_inv: NDArray[np.float64], far: float) -> NDArray[np.uint8]:
    """The ground (and sky) image at ``cam``'s resolution for the camera at ``c`` with
    rotation ``R``: ``big_texture`` (a whole number of ``period_texels`` periods of the
    soil texture) anchored on the view's ground centre and warped onto the image."""
    res = app.texture_res
    period = period_texels * res
    half = 0.5 * big_texture.shape[0] * res
    # anchor the big texture (a whole number of periods) on the view's ground centre
    ax, ay = c[0] + 2.5 * R[2, 0], c[1] + 2.5 * R[2, 1]
    origin = (period * round(ax / period) - half, period * round(ay / period) - half)
    Hm = texel_homography(c, R, cam.K, res, origin)
    img = cv2.warpPerspective(big_texture, Hm, (cam.W, cam.H),
                              flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT,
                              borderValue=tuple(int(v) for v in app.soil_rgb))
    # world-z of the pixel rays: linear in (col, row); sky where it is not < 0
    a = R[:, 2] @ K_inv  # dz = a . (col + 0.5, row + 0.5, 1)
    corners = np.array([[0.5, 0.5, 1], [cam.W - 0.5, 0.5, 1], [0.5, cam.H - 0.5, 1],
                        [cam.W - 0.5, cam.H - 0.5, 1]]) @ a
    if np.all(corners < -c[2] / far):
        return img
    u = np.arange(cam.W) + 0.5
    v = np.arange(cam.H) + 0.5
    thr = -c[2] / far
    # dz is monotonic along a row (float rounding is monotonic), so a row holds sky
    # iff one of its end pixels does: evaluate the full rows only where needed
    ends = a[0] * u[[0, -1]][None, :] + a[1] * v[:, None] + a[2]
    rows = np.flatnonzero((ends > thr).any(axis=1))
    if len(rows) == 0:
        return img
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    dz = a[0] * u[None, :] + a[1] * v[r0:r1, None] + a[2]
    # far ground (beyond the far plane) is also hidden as sky
    img[r0:r1][dz > thr] = app.sky_rgb
    return img
