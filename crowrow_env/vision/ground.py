"""The camera's ground geometry for the perception: maps between F_v pixels and the
robot-frame ground plane (Eq. (3) with the plane z = const), the lateral pixels per metre
at an image row, and the weighted total-least-squares line of ground points."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import CameraModel


def ground_homographies(cam: CameraModel, plant_height: float
                        ) -> tuple[NDArray, NDArray, NDArray]:
    """(image -> ground z=0, ground z=0 -> image, image at ``plant_height`` -> image
    of the ground base): 3x3 maps of F_v pixels and robot-frame ground (x, y), from
    Eq. (3) with the plane z = const."""
    Kinv = np.linalg.inv(np.array([[cam.fx, 0.0, cam.x_v0], [0.0, cam.fy, cam.y_v0],
                                   [0.0, 0.0, 1.0]]))
    M = cam.R_cr.T @ Kinv  # F_v pixel -> robot-frame ray
    t = cam.t_cr

    def to_plane(z: float) -> NDArray:  # r_z (p_xy, 1) = r_z t_xy + (z - t_z) r_xy
        # scaled by sign(z - t_z), so that points in front (lambda > 0) get a
        # positive homogeneous scale
        return np.sign(z - t[2]) * np.stack([t[0] * M[2] + (z - t[2]) * M[0],
                                             t[1] * M[2] + (z - t[2]) * M[1], M[2]])

    K = np.linalg.inv(Kinv)
    proj = K @ np.stack([cam.R_cr[:, 0], cam.R_cr[:, 1], -cam.R_cr @ t], axis=1)
    return to_plane(0.0), proj, proj @ to_plane(plant_height)


def apply_homography(Hm: NDArray, uv: NDArray) -> NDArray:
    """Apply a 3x3 homography to (N, 2) points; NaN where the scale is not > 0
    (behind the camera / above the horizon for image -> plane maps)."""
    q = uv @ Hm[:, :2].T + Hm[:, 2]
    s = q[:, 2:]
    ok = s > 1e-12
    if ok.all():  # the usual case: no masking (and no error-state switching) needed
        return q[:, :2] / s
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, q[:, :2] / s, np.nan)


def px_per_m(cam: CameraModel, v: NDArray) -> NDArray:
    """Pixels per metre of lateral ground width at image ordinate v (F_v px)."""
    inv_z = (np.sin(cam.psi) + (v - cam.y_v0) / cam.fy * np.cos(cam.psi)) / cam.t_z
    return cam.fx * np.maximum(inv_z, 1e-3)


def to_plane(cam: CameraModel, uv: NDArray, z: float) -> NDArray:
    """Robot-frame points at height z seen at pixels uv (N, 2); NaN above horizon."""
    rays = np.stack(
        [(uv[:, 0] - cam.x_v0) / cam.fx, (uv[:, 1] - cam.y_v0) / cam.fy,
         np.ones(len(uv))], axis=1) @ cam.R_cr  # camera ray -> robot frame (R^T r)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (z - cam.t_z) / rays[:, 2]
    lam = np.where(lam > 0, lam, np.nan)
    return cam.t_cr[None] + lam[:, None] * rays


def ground_offsets(cam: CameraModel, p: NDArray, d: NDArray) -> NDArray:
    """Distances (m) from the robot origin to the ground lines imaged as p + t d (K)."""
    g = to_plane(cam, np.vstack([p, p + 50.0 * d]), 0.0)[:, :2]
    g0, e = g[: len(p)], g[len(p):] - g[: len(p)]
    n = np.hypot(e[:, 0], e[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.abs(e[:, 0] * g0[:, 1] - e[:, 1] * g0[:, 0]) / n
    return np.where(np.isfinite(off) & (n > 1e-9), off, np.inf)


def principal_line(g: NDArray, w: NDArray) -> tuple[NDArray, float, float] | None:
    """Weighted total-least-squares line of points ``g`` (N, 2) with weights ``w``: its
    weighted mean and unit direction (ex, ey) (the principal eigenvector of the 2x2
    covariance, closed form; its sign is irrelevant). None if degenerate."""
    sw = float(w.sum())
    if np.count_nonzero(w) < 2 or sw <= 0:
        return None
    w = w / sw
    m = w @ g
    q = g - m
    qx, qy = q[:, 0], q[:, 1]
    wx, wy = w * qx, w * qy
    cxx, cxy, cyy = float(wx @ qx), float(wx @ qy), float(wy @ qy)
    half = 0.5 * (cxx - cyy)
    lam = 0.5 * (cxx + cyy) + math.hypot(half, cxy)
    if abs(cxy) > 1e-300 or cxx != cyy:
        ex, ey = (lam - cyy, cxy) if cxx >= cyy else (cxy, lam - cxx)
    else:
        ex, ey = 1.0, 0.0
    en = math.hypot(ex, ey)
    if not en > 0:
        return None
    return m, ex / en, ey / en
