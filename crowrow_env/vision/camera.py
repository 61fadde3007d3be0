"""The pin-hole camera of the SoyBot and the line features of a ground line.

Conventions (``docs/math.md``):

* robot frame: x forward, y left, z up, origin at the drive-axle midpoint on the ground;
* camera frame: z the optical axis, x image-right (the robot's -y), y image-down; the
  camera sits ``t_x`` ahead of the axle at height ``t_z`` and is tilted down by ``psi``;
* image frame F_v: pixels with the origin at the image centre, x_v right, y_v down;
* P is the crossing of the row line with the image border nearest the robot: the bottom
  row if the line crosses it inside the image (row primitive), else the lowest crossing
  of a side column (column primitive);
* theta_v is the angle from image-up (-y_v) to the line's direction pointing from P into
  the image, positive when the far end leans right, in (-pi, pi], in PIXEL coordinates.

The paper's Eq. (2) (selection matrix S), Eq. (3) (projection) and Eq. (5) (the
adjoint A_cr and T_cr = A_cr S) are implemented here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

Border = Literal["bottom", "left", "right", "none"]
#: A small vector of floats (a pose (x, y, theta), a point, a direction): a sequence or
#: an array; the per-frame code reads it as plain floats.
Vec = Sequence[float] | NDArray[np.floating[Any]]
#: A 3x3 matrix as nested sequences (the fast path) or an array.
Mat3 = Sequence[Sequence[float]] | NDArray[np.floating[Any]]

#: Selection matrix S of Eq. (2): V_r = S u, u = (v, omega).
SELECTION_S: NDArray[np.float64] = np.array(
    [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
)


def skew(t: ArrayLike) -> NDArray[np.float64]:
    """The skew-symmetric matrix [t]x with [t]x a = t x a."""
    x, y, z = np.asarray(t, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` made read-only (cached extrinsics are shared by every caller)."""
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class LineFeatures:
    """Line features s = (x_v, y_v, theta_v) of the row line, with the border P lies on.

    ``valid`` is False when the line does not cross the visible image; the numbers are
    then meaningless (zeros).
    """

    x_v: float
    y_v: float
    theta_v: float
    border: Border
    valid: bool

    @property
    def primitive(self) -> str:
        """``"row"`` when P is on the bottom row, ``"column"`` on a side column."""
        return "row" if self.border == "bottom" else "column"

    def as_observation(self) -> NDArray[np.float32]:
        """The env's feature vector (x_v, y_v, theta_v, valid) as float32."""
        if not self.valid:
            return np.zeros(4, dtype=np.float32)
        return np.array([self.x_v, self.y_v, self.theta_v, 1.0], dtype=np.float32)


INVALID = LineFeatures(0.0, 0.0, 0.0, "none", False)


def rescale_features(f: LineFeatures, sx: float, sy: float) -> LineFeatures:
    """``f`` in an image scaled by (sx, sy) (px per px): P scales, theta_v (rad) follows
    the pixel aspect ratio; invalid features stay invalid (the same object)."""
    if not f.valid:
        return f
    th = math.atan2(math.sin(f.theta_v) * sx, math.cos(f.theta_v) * sy)
    return LineFeatures(f.x_v * sx, f.y_v * sy, th, f.border, True)

Crossing = tuple[str, float, float]


def border_crossings(a: float, b: float, k: float, hw: float, hh: float) -> list[Crossing]:
    """Crossings (border, x_v, y_v) of the image line a x + b y + k = 0 (F_v px) with
    the borders of [-hw, hw] x [-hh, hh]."""
    out: list[Crossing] = []
    if abs(a) > 1e-15:  # horizontal borders y = +-hh
        for border, yb in (("bottom", hh), ("top", -hh)):
            xb = -(b * yb + k) / a
            if -hw <= xb <= hw:
                out.append((border, xb, yb))
    if abs(b) > 1e-15:  # vertical borders x = +-hw
        for border, xb in (("right", hw), ("left", -hw)):
            yb = -(a * xb + k) / b
            if -hh <= yb <= hh:
                out.append((border, xb, yb))
    return out


def features_from_crossings(visible: list[Crossing]) -> LineFeatures:
    """P and theta_v (``docs/math.md``) from the visible border crossings of the row line: P on
    the bottom row if crossed, else the lowest side-column crossing; theta_v the angle
    from image-up to the direction from P to the farthest other crossing. (Plain loops:
    this runs at every camera frame; ties go to the first crossing.)"""
    if len(visible) < 2:
        return INVALID
    P = None
    for cr in visible:
        if cr[0] == "bottom":
            P = cr
            break
    else:
        for cr in visible:
            if cr[0] in ("left", "right") and (P is None or cr[2] > P[2]):
                P = cr
        if P is None:
            return INVALID
    _, px, py = P
    Q, best = None, -1.0
    for cr in visible:
        dx, dy = cr[1] - px, cr[2] - py
        if (cr[1], cr[2]) != (px, py) and dx * dx + dy * dy > best:
            Q, best = cr, dx * dx + dy * dy
    if Q is None:
        return INVALID
    theta_v = math.atan2(Q[1] - px, -(Q[2] - py))
    if theta_v <= -math.pi:
        theta_v += 2 * math.pi
    return LineFeatures(px, py, theta_v, cast(Border, P[0]), True)


def _floats3(v: Vec) -> tuple[float, float, float] | list[float]:
    """A 3-vector as plain floats (``tolist`` for an array: the fast path)."""
    if type(v) is np.ndarray:
        floats: list[float] = v.tolist()
        return floats
    return float(v[0]), float(v[1]), float(v[2])


@dataclass(frozen=True)
class CameraModel:
    """The robot-mounted pin-hole camera; defaults are the paper's camera (Sec. VI).

    Attributes:
        f: focal length in mm.
        alpha_x, alpha_y: scale factors in px/mm, so f_x = f alpha_x (Eq. 3).
        x_v0, y_v0: principal point in F_v (px from the image centre).
        W, H: image size in px.
        t_x: camera offset ahead of the drive axle (m).
        t_z: camera height above the ground (m).
        psi: downward tilt (rad).
    """

    f: float = 8.0
    alpha_x: float = 69.4
    alpha_y: float = 52.1
    x_v0: float = 0.0
    y_v0: float = 0.0
    W: int = 640
    H: int = 480
    t_x: float = 0.16
    t_z: float = 1.4
    psi: float = float(np.pi / 4)

    def __post_init__(self) -> None:
        for name in ("f", "alpha_x", "alpha_y", "t_z"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"CameraModel.{name} must be finite and > 0, got {value!r}")
        if not (0.0 < self.psi < np.pi / 2):
            raise ValueError(f"CameraModel.psi must lie in (0, pi/2), got {self.psi!r}")
        if self.W <= 0 or self.H <= 0:
            raise ValueError(f"CameraModel image size must be positive, got {self.W}x{self.H}")

    # ------------------------------------------------------------------ intrinsics
    @property
    def fx(self) -> float:
        """Focal length in x pixels, f alpha_x."""
        return self.f * self.alpha_x

    @property
    def fy(self) -> float:
        """Focal length in y pixels, f alpha_y."""
        return self.f * self.alpha_y

    @property
    def K(self) -> NDArray[np.float64]:
        """OpenCV intrinsic matrix, in pixel coordinates with the origin at the top-left."""
        return np.array(
            [
                [self.fx, 0.0, self.W / 2 + self.x_v0],
                [0.0, self.fy, self.H / 2 + self.y_v0],
                [0.0, 0.0, 1.0],
            ]
        )

    def with_resolution(self, W: int, H: int) -> CameraModel:
        """The same camera (same fields of view) rendered at another resolution."""
        sx, sy = W / self.W, H / self.H
        return dataclasses.replace(
            self,
            W=int(W),
            H=int(H),
            alpha_x=self.alpha_x * sx,
            alpha_y=self.alpha_y * sy,
            x_v0=self.x_v0 * sx,
            y_v0=self.y_v0 * sy,
        )

    # ------------------------------------------------------------------ extrinsics
    @cached_property
    def R_cr(self) -> NDArray[np.float64]:
        """Rotation taking robot-frame vectors to camera-frame vectors (rows: camera axes).

        Equal to the paper's R_x(psi) R_y(pi/2) R_x(-pi/2) composition for the
        conventions above (camera x = robot -y, camera z tilted down by psi).
        """
        s, c = np.sin(self.psi), np.cos(self.psi)
        return _frozen(np.array([[0.0, -1.0, 0.0], [-s, 0.0, -c], [c, 0.0, -s]]))

    @cached_property
    def R_cr_rows(self) -> tuple[tuple[float, float, float], ...]:
        """:attr:`R_cr` as a tuple of rows of plain floats (for the per-frame float math
        of the env's camera pose)."""
        return tuple((float(r[0]), float(r[1]), float(r[2])) for r in self.R_cr)

    @cached_property
    def t_cr(self) -> NDArray[np.float64]:
        """Position of the camera optical centre in the robot frame (m), read-only."""
        return _frozen(np.array([self.t_x, 0.0, self.t_z]))

    @cached_property
    def A_cr(self) -> NDArray[np.float64]:
        """The 6x6 twist transform of Eq. (5): V_c = A_cr V_r (camera-frame twist)."""
        R = self.R_cr
        A = np.zeros((6, 6))
        A[:3, :3] = R
        A[3:, 3:] = R
        # The camera centre c moves at v_r + w_r x c = v_r - [c]x w_r (robot frame).
        A[:3, 3:] = -R @ skew(self.t_cr)
        return _frozen(A)

    @cached_property
    def T_cr(self) -> NDArray[np.float64]:
        """T_cr = A_cr S (Eqs. 2, 5): camera twist per unit (v, omega), 6x2, read-only."""
        return _frozen(self.A_cr @ SELECTION_S)

    def flat_pose(self, pose: Vec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(centre (3,), R_cw (3, 3)) of the mounted camera for the flat, level robot pose
        (x, y, theta): the pose :meth:`project` and :meth:`line_features` assume, in the
        form :meth:`line_features_3d` and the renderer take."""
        x, y, th = (float(v) for v in pose)
        c, s = math.cos(th), math.sin(th)
        R_wr = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.array([x, y, 0.0]) + R_wr @ self.t_cr, self.R_cr @ R_wr.T

    # ------------------------------------------------------------------ projection
    def world_to_camera(self, points_world: ArrayLike, pose: Vec) -> NDArray[np.float64]:
        """World points (N, 3) to camera-frame coordinates for robot pose (x, y, theta)."""
        pts = np.atleast_2d(np.asarray(points_world, dtype=float))
        x, y, th = (float(v) for v in pose)
        c, s = np.cos(th), np.sin(th)
        dx, dy, dz = pts[:, 0] - x, pts[:, 1] - y, pts[:, 2]
        robot = np.stack([c * dx + s * dy, -s * dx + c * dy, dz], axis=1)
        out: NDArray[np.float64] = (robot - self.t_cr) @ self.R_cr.T
        return out

    def project(self, points_world: ArrayLike, pose: Vec) -> NDArray[np.float64]:
        """Project world points to F_v pixels (origin at the centre), Eq. (3).

        Points at or behind the camera plane give NaN.
        """
        pc = self.world_to_camera(points_world, pose)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(z > 1e-9, self.fx * pc[:, 0] / z + self.x_v0, np.nan)
            v = np.where(z > 1e-9, self.fy * pc[:, 1] / z + self.y_v0, np.nan)
        return np.stack([u, v], axis=1)

    # ------------------------------------------------------------------ features
    def line_features(
        self, pose: Vec, line_point: Vec, line_direction: Vec
    ) -> LineFeatures:
        """Features s = (x_v, y_v, theta_v) of the straight ground line through
        ``line_point`` with ``line_direction`` (world frame, z ignored), seen from
        ``pose``. Returns :data:`INVALID` when the line is not in view.
        """
        x, y, th = (float(v) for v in pose)
        px, py = float(line_point[0]), float(line_point[1])
        dx, dy = float(line_direction[0]), float(line_direction[1])
        nd = math.hypot(dx, dy)
        if not (nd > 0 and math.isfinite(nd) and math.isfinite(px) and math.isfinite(py)):
            return INVALID
        c, s = math.cos(th), math.sin(th)
        # the point and the direction in the robot frame, then in the camera frame
        rx, ry = c * (px - x) + s * (py - y) - self.t_x, -s * (px - x) + c * (py - y)
        rz = -self.t_z
        ux, uy = (c * dx + s * dy) / nd, (-s * dx + c * dy) / nd
        sp, cp = math.sin(self.psi), math.cos(self.psi)
        pc0 = (-ry, -sp * rx - cp * rz, cp * rx - sp * rz)
        dc = (-uy, -sp * ux, cp * ux)
        return self._features_from_camera_line(pc0, dc)

    def line_features_3d(
        self, centre: Vec, R_cw: Mat3, line_point: Vec, line_direction: Vec,
    ) -> LineFeatures:
        """Features of the 3-D line through ``line_point`` along ``line_direction``
        (world frame) for a camera at ``centre`` with rotation ``R_cw`` (world -> camera,
        rows are the camera axes): the camera's full 3-D pose, e.g. tilted by rough
        terrain, instead of the flat robot pose of :meth:`line_features`."""
        # plain floats: ~3x faster than 3x3 numpy here (lists pass as they are)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (
            R_cw if type(R_cw) is list else np.asarray(R_cw, dtype=float).tolist())
        cx, cy, cz = _floats3(centre)
        qx, qy, qz = _floats3(line_point)
        ux, uy, uz = _floats3(line_direction)
        qx, qy, qz = qx - cx, qy - cy, qz - cz
        pc0 = (r00 * qx + r01 * qy + r02 * qz, r10 * qx + r11 * qy + r12 * qz,
               r20 * qx + r21 * qy + r22 * qz)
        dc = (r00 * ux + r01 * uy + r02 * uz, r10 * ux + r11 * uy + r12 * uz,
              r20 * ux + r21 * uy + r22 * uz)
        return self._features_from_camera_line(pc0, dc)

    def _features_from_camera_line(
        self, pc0: tuple[float, float, float], dc: tuple[float, float, float]
    ) -> LineFeatures:
        """Features of the visible part of the 3-D line pc0 + l dc (camera frame)."""
        p0x, p0y, p0z = pc0
        dx, dy, dz = dc
        # normal of the plane through the centre and the line: n = pc0 x dc
        nx, ny, nz = p0y * dz - p0z * dy, p0z * dx - p0x * dz, p0x * dy - p0y * dx
        # pixel (u, v) lies on the image line iff a u + b v + k = 0
        fx, fy, x0, y0 = self.fx, self.fy, self.x_v0, self.y_v0
        a, b = nx / fx, ny / fy
        k = nz - nx * x0 / fx - ny * y0 / fy
        if abs(a) < 1e-15 and abs(b) < 1e-15:
            return INVALID
        crossings = border_crossings(a, b, k, self.W / 2.0, self.H / 2.0)
        # keep the crossings whose ray meets the line in front of the camera:
        # pc0 + l dc = q ray  =>  q = (pc0 x dc).(ray x dc) / |ray x dc|^2 > 0
        visible = []
        for cr in crossings:
            rx_, ry_ = (cr[1] - x0) / fx, (cr[2] - y0) / fy
            cx, cy, cz = ry_ * dz - dy, dx - rx_ * dz, rx_ * dy - ry_ * dx
            if nx * cx + ny * cy + nz * cz > 1e-12 * (cx * cx + cy * cy + cz * cz):
                visible.append(cr)
        return features_from_crossings(visible)

    # ------------------------------------------------------------------ uncertainty
    def miscalibrated(self, p: float, rng: np.random.Generator) -> CameraModel:
        """A copy with each of f, alpha_x, alpha_y, t_x, t_z, psi scaled by a factor
        drawn uniformly in [1 - p, 1 + p] (p = 0.2 in the paper) from ``rng``."""
        if not (0.0 <= p < 1.0):
            raise ValueError(f"miscalibration p must lie in [0, 1), got {p!r}")
        names = ("f", "alpha_x", "alpha_y", "t_x", "t_z", "psi")
        factors = rng.uniform(1.0 - p, 1.0 + p, size=len(names))
        changes: dict[str, Any] = {n: float(getattr(self, n) * k)
                                   for n, k in zip(names, factors)}
        changes["psi"] = float(np.clip(changes["psi"], 1e-3, np.pi / 2 - 1e-3))
        return dataclasses.replace(self, **changes)

    def depth_inverse(self, Y: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """1/Z = (sin psi + Y cos psi) / t_z of the ground point seen at normalized image
        ordinate Y (``docs/math.md``)."""
        inverse: float | NDArray[np.float64] = (np.sin(self.psi) + Y * np.cos(self.psi)) \
            / self.t_z
        return inverse

def camera_pose_from_base(
    pos: tuple[float, float, float], q: tuple[float, float, float, float],
    cam: CameraModel,
) -> tuple[list[float], list[list[float]]]:
    """(centre [3], R_cw [3][3]) of ``cam`` on a base at ``pos`` with orientation ``q``
    (x, y, z, w), the camera at ``t_cr = (t_x, 0, t_z)`` in the base frame, as plain
    float lists (~3x faster than numpy at this size: the env runs it at every frame;
    :meth:`CameraModel.line_features_3d` takes them as they are)."""
    qx, qy, qz, qw = q
    # R_wb (world from base), row-major, of the unit quaternion
    a, b, c = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)
    d, e, f = 2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)
    g, h, i = 2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)
    tx, tz = cam.t_x, cam.t_z
    centre = [pos[0] + a * tx + c * tz, pos[1] + d * tx + f * tz, pos[2] + g * tx + i * tz]
    # R_cw = R_cr R_wb^T: entry (k, m) is row k of R_cr dotted with row m of R_wb
    R_cw = [[k0 * a + k1 * b + k2 * c, k0 * d + k1 * e + k2 * f, k0 * g + k1 * h + k2 * i]
            for k0, k1, k2 in cam.R_cr_rows]
    return centre, R_cw
