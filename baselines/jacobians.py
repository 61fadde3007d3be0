"""Interaction-matrix rows and the image Jacobians J_v, J_omega (Eqs. 4-8, 10, 11).

Everything here is what a controller *believes*: it is evaluated at the measured
features with the nominal (possibly miscalibrated) :class:`~crowrow_env.vision.camera.CameraModel`.

The rows follow ``docs/math.md``. P is re-defined in every frame as a border
crossing, so it slides along the line; the exact rate of its free coordinate is

* row primitive (P on the bottom row):    X' = (L_X + tan(Theta) L_Y) V_c
* column primitive (P on a side column):  Y' = (L_Y + cot(Theta) L_X) V_c

The paper (after Cherubini et al.) uses the plain point rows L_X (row) and L_Y
(column), which are exact only at Theta = 0; they are available as ``rows="classic"``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import CameraModel

Rows = Literal["exact", "classic"]
Primitive = Literal["row", "column"]


def normalized_angle(theta_v: float, camera: CameraModel) -> float:
    """Theta, the line angle in normalized coordinates: tan(Theta) = (f_y/f_x) tan(theta_v)."""
    return float(np.arctan2(camera.fy * np.sin(theta_v), camera.fx * np.cos(theta_v)))


def point_rows(X: float, Y: float, inv_z: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """L_X and L_Y, the interaction rows of a fixed 3-D point at depth 1/inv_z."""
    L_X = np.array([-inv_z, 0.0, X * inv_z, X * Y, -(1.0 + X * X), Y])
    L_Y = np.array([0.0, -inv_z, Y * inv_z, 1.0 + Y * Y, -X * Y, -X])
    return L_X, L_Y


def angle_row(X: float, Y: float, Theta: float, camera: CameraModel) -> NDArray[np.float64]:
    """L_Theta for a line on the ground plane (ViSP's vpFeatureLine with A=0,
    B=cos(psi), C=sin(psi), D=-t_z)."""
    c, s = np.cos(Theta), np.sin(Theta)
    r = X * c + Y * s
    k = np.cos(camera.psi) / camera.t_z
    return np.array([k * c * c, k * c * s, -k * c * r, -r * c, -r * s, -1.0])


def interaction_rows(
    features: NDArray[np.floating] | tuple[float, float, float],
    primitive: Primitive,
    camera: CameraModel,
    rows: Rows = "exact",
) -> NDArray[np.float64]:
    """The 2x6 pixel interaction matrix [L_P; L_theta_v] of the primitive's errors.

    ``features`` is (x_v, y_v, theta_v) in F_v pixels and radians. The result maps the
    camera twist V_c (camera frame) to (x_v', theta_v') for the row primitive or
    (y_v', theta_v') for the column primitive.
    """
    x_v, y_v, theta_v = (float(features[0]), float(features[1]), float(features[2]))
    X = (x_v - camera.x_v0) / camera.fx
    Y = (y_v - camera.y_v0) / camera.fy
    inv_z = float(camera.depth_inverse(Y))
    Theta = normalized_angle(theta_v, camera)
    L_X, L_Y = point_rows(X, Y, inv_z)
    if primitive == "row":
        L_P = L_X if rows == "classic" else L_X + np.tan(Theta) * L_Y
        L_P = camera.fx * L_P
    elif primitive == "column":
        if rows == "classic":
            L_P = L_Y
        else:
            s = np.sin(Theta)
            cot = np.cos(Theta) / s if abs(s) > 1e-9 else np.sign(s or 1.0) * 1e9
            L_P = L_Y + cot * L_X
        L_P = camera.fy * L_P
    else:
        raise ValueError(f"primitive must be 'row' or 'column', got {primitive!r}")
    if rows not in ("exact", "classic"):
        raise ValueError(f"rows must be 'exact' or 'classic', got {rows!r}")
    c, s = np.cos(Theta), np.sin(Theta)
    dtheta_v = camera.fx * camera.fy / ((camera.fx * s) ** 2 + (camera.fy * c) ** 2)
    L_th = dtheta_v * angle_row(X, Y, Theta, camera)
    return np.stack([L_P, L_th])


def image_jacobians(
    features: NDArray[np.floating] | tuple[float, float, float],
    primitive: Primitive,
    camera: CameraModel,
    rows: Rows = "exact",
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """J_v and J_omega (each shape (2,)) of Eqs. (8) and (11): e' = J_v v + J_omega omega."""
    L = interaction_rows(features, primitive, camera, rows)
    T = camera.T_cr
    return L @ T[:, 0], L @ T[:, 1]
