"""Drawing the perception's view: the RoI, the RANSAC inliers, the measured and the true
row line on a camera frame (F_v pixel inputs, ``docs/math.md``)."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import LineFeatures


def _to_cv(pts: NDArray, W: int, H: int) -> NDArray[np.int32]:
    """F_v px -> cv2 drawing coordinates (4 fractional bits)."""
    q = np.asarray(pts, float).reshape(-1, 2) + np.array([W / 2 - 0.5, H / 2 - 0.5])
    return np.round(q * 16).astype(np.int32)


def _draw_features(img: NDArray, f: LineFeatures, colour: tuple, th: int) -> None:
    H, W = img.shape[:2]
    if not f.valid:
        return
    p = np.array([f.x_v, f.y_v])
    d = np.array([np.sin(f.theta_v), -np.cos(f.theta_v)])
    a, b = _to_cv(np.stack([p, p + 2 * (W + H) * d]), W, H)
    cv2.line(img, tuple(int(c) for c in a), tuple(int(c) for c in b), colour, th,
             cv2.LINE_AA, shift=4)
    cv2.circle(img, tuple(int(c) for c in a), 16 * (3 * th + 2), colour, -1, cv2.LINE_AA,
               shift=4)


def draw_overlay(
    rgb: NDArray[np.uint8],
    features_measured: LineFeatures,
    features_true: LineFeatures | None = None,
    roi: NDArray[np.float64] | None = None,
    inliers: NDArray[np.float64] | None = None,
    thickness: int | None = None,
) -> NDArray[np.uint8]:
    """A copy of ``rgb`` with the RoI (yellow), RANSAC inliers (magenta), the measured
    line and P (red) and, if given, the true line and P (cyan). Inputs are in F_v px."""
    if not isinstance(rgb, np.ndarray) or rgb.dtype != np.uint8 or rgb.ndim != 3:
        raise ValueError("draw_overlay expects an HxWx3 uint8 image")
    img = np.ascontiguousarray(rgb[..., :3]).copy()
    H, W = img.shape[:2]
    th = thickness if thickness is not None else max(1, int(round(W / 320)))
    if roi is not None and len(roi) >= 3:
        cv2.polylines(img, [_to_cv(roi, W, H)], True, (255, 220, 0), th, cv2.LINE_AA, shift=4)
    if inliers is not None:
        for q in _to_cv(inliers, W, H):
            cv2.circle(img, (int(q[0]), int(q[1])), 16 * th, (255, 0, 255), -1, shift=4)
    if features_true is not None:
        _draw_features(img, features_true, (0, 255, 255), th)
    _draw_features(img, features_measured, (255, 0, 0), th)
    return img
