"""Camera perception: the followed crop row's line features (x_v, y_v, theta_v) from RGB.

Pipeline (per frame), see :class:`RowDetector`:

1. downsample to a working width (``work_width``, INTER_AREA) and segment vegetation
   with Excess Green + guarded Otsu + morphology (:mod:`crowrow_env.vision.segmentation`);
2. candidate points: the midpoint of every run of plant pixels on sampled scanlines
   (one point per plant/row crossing of a scanline, works for separate blobs and for
   merged rows alike; a run cut by the left/right border, whose visible midpoint is
   biased inward, gives an interval for its plant's centre), optionally mapped from the
   plants' height down to their ground base through the camera's ground/plane homology
   (``plant_height``);
3. region of interest: a band around the previously detected line whose half-width is
   a fixed ground width (``track_halfwidth_m``), i.e. a trapezoid narrowing with depth;
   when there is no track (first frame, after ``max_lost`` misses) a Hough transform
   (cv2.HoughLinesPointSet) over all points proposes lines and the one whose ground line
   passes nearest the robot (the followed row) seeds the band;
4. RANSAC (depth-aware inlier tolerance, the seeding line as one hypothesis), then
   least-squares refinement of the inliers (cv2.fitLine, Huber);
5. confidence = scanline coverage of the visible line x inlier weight fraction;
   ``valid`` needs enough inliers, extent along the line and confidence;
6. features with the border logic of :class:`crowrow_env.vision.camera.CameraModel`.

Pixel convention: F_v as in ``docs/math.md``, pixel column ``i`` has its centre at
``u = i + 0.5 - W/2`` (row ``j`` at ``v = j + 0.5 - H/2``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import (
    INVALID,
    CameraModel,
    LineFeatures,
    border_crossings,
    features_from_crossings,
)
from crowrow_env.vision.segmentation import Segmenter

Line = tuple[NDArray[np.float64], NDArray[np.float64]]  # (point, unit direction), F_v px


def _crossings(p: NDArray, d: NDArray, hw: float, hh: float) -> list[tuple[str, float, float]]:
    """Crossings of the image line p + t d with the borders of [-hw, hw] x [-hh, hh]."""
    a, b = -d[1], d[0]
    return border_crossings(a, b, -(a * p[0] + b * p[1]), hw, hh)


def features_from_image_line(
    point: NDArray[np.float64], direction: NDArray[np.float64], W: int, H: int
) -> LineFeatures:
    """Features (x_v, y_v, theta_v) of an image line (F_v px), with CameraModel's border
    logic (:func:`crowrow_env.vision.camera.features_from_crossings`)."""
    p, d = np.asarray(point, float), np.asarray(direction, float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(d))) or np.hypot(*d) < 1e-12:
        return INVALID
    f = features_from_crossings(_crossings(p, d / np.hypot(*d), W / 2.0, H / 2.0))
    return LineFeatures(float(f.x_v), float(f.y_v), float(f.theta_v), f.border, f.valid)


_NO_POINTS = np.zeros((0, 2))
_NO_POINTS.setflags(write=False)


@dataclass
class DetectionDebug:
    """What the last :meth:`RowDetector.detect` saw, for drawing and diagnostics (F_v px).

    ``roi`` (the RoI polygon) is computed on first access: only drawing needs it."""

    mode: str = "none"  # "search" (Hough seeded) or "track" (RoI around the last line)
    points: NDArray[np.float64] = field(default_factory=lambda: _NO_POINTS)
    inliers: NDArray[np.float64] = field(default_factory=lambda: _NO_POINTS)
    line: Line | None = None
    confidence: float = 0.0
    coverage: float = 0.0
    inlier_fraction: float = 0.0
    mask: NDArray[np.uint8] | None = None  # working-resolution vegetation mask
    roi_of: Callable[[], NDArray[np.float64]] | None = field(default=None, repr=False)

    @property
    def roi(self) -> NDArray[np.float64]:
        """The RoI polygon (4 x 2, F_v px) around the prior line; empty if none."""
        return _NO_POINTS if self.roi_of is None else self.roi_of()


@dataclass
class RowDetector:
    """Stateful detector of the followed row; one per episode, :meth:`reset` between.

    Attributes:
        camera: the (nominal) camera; rescaled to each image's size.
        segmenter: vegetation segmentation.
        work_width: images wider than this are downsampled by an integer factor.
        scan_rows: at most this many scanlines are sampled.
        plant_height: effective height (m) of the plant pixels above their ground base
            (about half the plant height; 0.15 suits
            the default field's 0.3 m plants); run midpoints are mapped down to the
            ground with it, removing the outward bias of off-centre rows (0 disables).
        track_halfwidth_m: ground half-width of the tracking RoI band (neighbours are
            one row spacing, 0.75 m, away).
        max_search_offset_m: farthest the seeding Hough line's ground line may pass from
            the robot (cross-track), else nothing is detected.
        inlier_tol_m, min_tol_px: RANSAC tolerance, a ground width (m) and a floor (px).
        min_confidence, min_inliers, min_extent: validity gates (extent along the line
            as a fraction of the image height). The confidence is scanline coverage x
            inlier fraction, and a sparse row's gaps lower its coverage: 0.18 keeps
            the ``paper`` and ``sparse`` rows (0.35 lost the ``sparse`` row in closed loop
            and 5% of the ``paper`` frames; ``benchmarks/perception_accuracy.py``).
        max_lost: consecutive misses before the RoI widens back to a search.
        cut_centre_m, plant_radius: a run cut by the image's left/right border (a row
            at the image edge) has its visible midpoint biased inward; its plant's centre
            is taken in the interval from the inner edge + ``cut_centre_m`` (at least the
            visible midpoint) to the inner edge + ``plant_radius`` (ground widths, m), and
            fitted as the interval's point nearest the current line (censored points,
            starting from the tracked line: the row cannot jump).
        refine_iters: least-squares refinements (re-projecting censored points and
            re-selecting inliers each time).
    """

    camera: CameraModel = field(default_factory=CameraModel)
    segmenter: Segmenter = field(default_factory=Segmenter)
    work_width: int = 320
    scan_rows: int = 120
    plant_height: float = 0.15
    track_halfwidth_m: float = 0.3
    max_search_offset_m: float = 0.5
    inlier_tol_m: float = 0.06
    min_tol_px: float = 1.0
    ransac_iters: int = 48
    min_confidence: float = 0.18
    min_inliers: int = 6
    min_extent: float = 0.25
    max_lost: int = 3
    plant_radius: float = 0.2
    cut_centre_m: float = 0.11
    refine_iters: int = 4
    seed: int = 0

    def __post_init__(self) -> None:
        self._cams: dict[tuple[int, int], CameraModel] = {}
        self._hs: dict[tuple[int, float], tuple[NDArray, NDArray, NDArray]] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the track (new episode)."""
        self._line: Line | None = None
        self._lost = 0
        self._rng = np.random.default_rng(self.seed)
        self.debug = DetectionDebug()

    def seed_track(self, features: LineFeatures) -> None:
        """Start tracking around a known line (assumption A2: the RoI of the row to be
        followed is given at the start), e.g. the operator's initial row; ``features``
        are in this image's F_v pixels. Invalid features leave the detector searching."""
        if features.valid:
            d = np.array([math.sin(features.theta_v), -math.cos(features.theta_v)])
            self._line = (np.array([features.x_v, features.y_v]), d)
            self._lost = 0

    # ------------------------------------------------------------------ geometry
    def _cam(self, W: int, H: int) -> CameraModel:
        cam = self._cams.get((W, H))
        if cam is None:
            cam = self.camera if (self.camera.W, self.camera.H) == (W, H) else (
                self.camera.with_resolution(W, H))
            self._cams[(W, H)] = cam
        return cam

    def _homographies(self, cam: CameraModel) -> tuple[NDArray, NDArray, NDArray]:
        """(image -> ground z=0, ground z=0 -> image, image at ``plant_height`` -> image
        of the ground base): 3x3 maps of F_v pixels and robot-frame ground (x, y), from
        Eq. (3) with the plane z = const; cached per camera."""
        key = (id(cam), self.plant_height)
        hs = self._hs.get(key)
        if hs is None:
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
            hs = (to_plane(0.0), proj, proj @ to_plane(self.plant_height))
            self._hs[key] = hs
        return hs

    @staticmethod
    def _apply(Hm: NDArray, uv: NDArray) -> NDArray:
        """Apply a 3x3 homography to (N, 2) points; NaN where the scale is not > 0
        (behind the camera / above the horizon for image -> plane maps)."""
        q = uv @ Hm[:, :2].T + Hm[:, 2]
        s = q[:, 2:]
        ok = s > 1e-12
        if ok.all():  # the usual case: no masking (and no error-state switching) needed
            return q[:, :2] / s
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(ok, q[:, :2] / s, np.nan)

    @staticmethod
    def _px_per_m(cam: CameraModel, v: NDArray) -> NDArray:
        """Pixels per metre of lateral ground width at image ordinate v (F_v px)."""
        inv_z = (np.sin(cam.psi) + (v - cam.y_v0) / cam.fy * np.cos(cam.psi)) / cam.t_z
        return cam.fx * np.maximum(inv_z, 1e-3)

    @staticmethod
    def _to_plane(cam: CameraModel, uv: NDArray, z: float) -> NDArray:
        """Robot-frame points at height z seen at pixels uv (N, 2); NaN above horizon."""
        rays = np.stack(
            [(uv[:, 0] - cam.x_v0) / cam.fx, (uv[:, 1] - cam.y_v0) / cam.fy,
             np.ones(len(uv))], axis=1) @ cam.R_cr  # camera ray -> robot frame (R^T r)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (z - cam.t_z) / rays[:, 2]
        lam = np.where(lam > 0, lam, np.nan)
        return cam.t_cr[None] + lam[:, None] * rays

    def _height_correct(self, cam: CameraModel, uv: NDArray) -> NDArray:
        """Map pixels of points at ``plant_height`` to the pixels of their ground base
        (a homology: image -> plane z = h -> straight down -> image)."""
        if self.plant_height <= 0 or len(uv) == 0:
            return uv
        out = self._apply(self._homographies(cam)[2], uv)
        return np.where(np.isfinite(out), out, uv)

    def _cross_track(self, cam: CameraModel, p: NDArray, d: NDArray) -> NDArray:
        """Distances (m) from the robot origin to the ground lines imaged as p + t d (K)."""
        g = self._to_plane(cam, np.vstack([p, p + 50.0 * d]), 0.0)[:, :2]
        g0, e = g[: len(p)], g[len(p):] - g[: len(p)]
        n = np.hypot(e[:, 0], e[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.abs(e[:, 0] * g0[:, 1] - e[:, 1] * g0[:, 0]) / n
        return np.where(np.isfinite(off) & (n > 1e-9), off, np.inf)

    def _roi_polygon(self, cam: CameraModel, line: Line, half_m: float) -> NDArray:
        p, d = line
        cr = _crossings(p, d, cam.W / 2 + 1, cam.H / 2 + 1)
        if len(cr) < 2:
            return np.zeros((0, 2))
        a, b = np.array(cr[0][1:]), np.array(cr[-1][1:])
        n = np.array([-d[1], d[0]])
        wa, wb = (self._px_per_m(cam, np.array([a[1], b[1]])) * half_m)
        return np.array([a + wa * n, b + wb * n, b - wb * n, a - wa * n])

    # ------------------------------------------------------------------ stages
    def _points(self, rgb: NDArray[np.uint8], cam: CameraModel
                ) -> tuple[NDArray, NDArray, NDArray]:
        """Run points (F_v px, N x 2), weights (metric width, capped at 1) and, for runs
        cut by the left/right border, the far end of their centre's interval (N x 2; equal
        to the point for whole runs): the visible midpoint of a cut run is biased inward,
        its plant's centre lies between it and the inner edge + ``plant_radius``."""
        H, W = rgb.shape[:2]
        f = max(1, W // self.work_width)
        work = rgb if f == 1 else cv2.resize(
            rgb, (max(1, W // f), max(1, H // f)), interpolation=cv2.INTER_AREA)
        mask = self.segmenter.segment(work)
        self.debug.mask = mask
        Hw, Ww = mask.shape
        sx, sy = W / Ww, H / Hw
        step = max(1, Hw // self.scan_rows)
        self._scale, self._row_pitch = sx, step * sy
        rows = np.arange(step // 2, Hw, step)
        # runs of plant pixels: the scanlines, zero-padded at both ends, laid end to end;
        # value changes alternate run start, run end (never across two scanlines)
        m = np.zeros((len(rows), Ww + 2), np.uint8)
        m[:, 1:-1] = mask[rows]
        flat = m.reshape(-1)
        rs, col = np.divmod(np.flatnonzero(flat[1:] != flat[:-1]), Ww + 2)
        rs, cs, ce = rs[0::2], col[0::2], col[1::2]
        u = (cs + ce) * 0.5 * sx - W / 2.0
        v = (rows[rs] + 0.5) * sy - H / 2.0
        width = (ce - cs) * sx
        ppm = self._px_per_m(cam, v)
        # runs cut by the left/right border: the plant's centre is estimated at the inner
        # edge + cut_centre_m (at least the visible midpoint) and may lie up to the inner
        # edge + plant_radius (the far end of its interval)
        cut_r, cut_l = (ce >= Ww) & (cs > 0), (cs <= 0) & (ce < Ww)
        inner_r, inner_l = cs * sx - W / 2.0, ce * sx - W / 2.0
        u = np.where(cut_r, np.maximum(u, inner_r + self.cut_centre_m * ppm), u)
        u = np.where(cut_l, np.minimum(u, inner_l - self.cut_centre_m * ppm), u)
        far = np.where(cut_r, np.maximum(u, inner_r + self.plant_radius * ppm), u)
        far = np.where(cut_l, np.minimum(u, inner_l - self.plant_radius * ppm), far)
        keep = width <= 0.6 * ppm + 2 * sx  # wider runs are merged clutter, not one row
        uv = np.stack([u, v], axis=1)[keep]
        uv_far = np.stack([far, v], axis=1)[keep]
        w = np.minimum(width[keep] / (0.1 * ppm[keep]), 1.0)
        # a cut run weighs as a whole plant's run would (its visible width understates it)
        cut = (cut_r | cut_l)[keep]
        w[cut] = 1.0
        both = self._height_correct(cam, np.concatenate([uv, uv_far]))
        return both[: len(uv)], w, both[len(uv):]

    @staticmethod
    def _seg_project(a: NDArray, b: NDArray, line: Line) -> tuple[NDArray, NDArray]:
        """Points of the segments a-b (N x 2) nearest the line, and their distances."""
        p, d = line
        n0, n1 = -float(d[1]), float(d[0])
        c = float(p[0]) * n0 + float(p[1]) * n1
        sa = a[:, 0] * n0 + a[:, 1] * n1 - c
        sb = b[:, 0] * n0 + b[:, 1] * n1 - c
        cross = sa * sb <= 0
        aa, ab = np.abs(sa), np.abs(sb)
        diff = sa - sb
        diff[diff == 0] = 1.0
        # crossing: sa / (sa - sb), in [0, 1] as sa, sb have opposite signs; else the
        # nearer end (finite inputs: uv are finite, lines are checked finite)
        t = np.where(cross, sa / diff, aa > ab)
        q = a + t[:, None] * (b - a)
        return q, np.where(cross, 0.0, np.minimum(aa, ab))

    def _hough_seed(self, cam: CameraModel, uv: NDArray, scale: float) -> Line | None:
        """The Hough line (over all points) whose ground line passes nearest the robot."""
        if len(uv) < self.min_inliers:
            return None
        pts = (uv / scale).astype(np.float32).reshape(-1, 1, 2)
        diag = float(np.hypot(cam.W, cam.H) / scale)
        thr = max(self.min_inliers - 1, int(0.1 * self.scan_rows))
        rho_step = max(1.0, cam.W / scale / 80.0)
        lines = cv2.HoughLinesPointSet(pts, 12, thr, -diag, diag, rho_step,
                                       0.0, np.pi, np.pi / 180)
        if lines is None or len(lines) == 0:
            return None
        lines = lines.reshape(-1, 3)
        lines = lines[lines[:, 0] >= 0.4 * lines[0, 0]]
        n = np.stack([np.cos(lines[:, 2]), np.sin(lines[:, 2])], axis=1)
        p, d = lines[:, 1:2] * n * scale, np.stack([-n[:, 1], n[:, 0]], axis=1)
        off = self._cross_track(cam, p, d)
        k = int(np.argmin(off))
        return (p[k], d[k]) if off[k] < self.max_search_offset_m else None

    def _ground_weights(self, cam: CameraModel, uv: NDArray) -> tuple[NDArray, NDArray]:
        """Ground points (N, 2) of ``uv`` and the ground depth (m) one scanline pitch
        covers at each: weighting the fit by it samples the row uniformly along its
        length (as the plants are) instead of uniformly in image rows, which would
        over-weight the few nearest plants. Weight 0 where the ray misses the ground."""
        G = self._homographies(cam)[0]
        n = len(uv)
        both = np.empty((2 * n, 2))
        both[:n] = uv
        both[n:, 0] = uv[:, 0]
        both[n:, 1] = uv[:, 1] + self._row_pitch
        g = self._apply(G, both)
        g0, g1 = g[:n], g[n:]
        dx = np.hypot(g1[:, 0] - g0[:, 0], g1[:, 1] - g0[:, 1])
        ok = np.isfinite(dx)
        return np.where(ok[:, None], g0, 0.0), np.where(ok, dx, 0.0)

    def _ground_fit(self, cam: CameraModel, g: NDArray, w: NDArray) -> Line | None:
        """Weighted total-least-squares line of ground points ``g`` (the plants' bases
        in the nominal camera's plane z = 0, Eq. (3) inverted), imaged back: an image
        line, as the ground-to-image map is a homography. None if degenerate."""
        sw = float(w.sum())
        if np.count_nonzero(w) < 2 or sw <= 0:
            return None
        w = w / sw
        m = w @ g
        q = g - m
        qx, qy = q[:, 0], q[:, 1]
        wx, wy = w * qx, w * qy
        cxx, cxy, cyy = float(wx @ qx), float(wx @ qy), float(wy @ qy)
        # principal eigenvector of the 2x2 covariance, closed form (the line's direction;
        # its sign is irrelevant)
        half = 0.5 * (cxx - cyy)
        lam = 0.5 * (cxx + cyy) + math.hypot(half, cxy)
        if abs(cxy) > 1e-300 or cxx != cyy:
            ex, ey = (lam - cyy, cxy) if cxx >= cyy else (cxy, lam - cxx)
        else:
            ex, ey = 1.0, 0.0
        en = math.hypot(ex, ey)
        if not en > 0:
            return None
        im = self._apply(self._homographies(cam)[1],
                         np.array([[m[0], m[1]], [m[0] + ex / en, m[1] + ey / en]]))
        d = im[1] - im[0]
        n = float(np.hypot(*d))
        return (im[0], d / n) if n > 1e-9 and np.all(np.isfinite(im)) else None

    def _ransac(self, uv: NDArray, uv_far: NDArray, w: NDArray, tol: NDArray,
                prior: Line | None) -> NDArray:
        """Inlier mask of the best line among RANSAC samples and ``prior`` (distance of a
        censored point: to its interval uv-uv_far)."""
        N = len(uv)
        i = self._rng.integers(0, N, self.ransac_iters)
        j = self._rng.integers(0, N, self.ransac_iters)
        ok = i != j
        i, j = i[ok], j[ok]
        k = int(prior is not None)
        p0, d = np.empty((len(i) + k, 2)), np.empty((len(i) + k, 2))
        p0[k:] = uv[i]
        np.subtract(uv[j], p0[k:], out=d[k:])
        if prior is not None:
            p0[0], d[0] = prior
        nrm = np.hypot(d[:, 0], d[:, 1])
        good = nrm > 1e-9
        p0, d = p0[good], d[good] / nrm[good, None]
        if len(p0) == 0:
            return np.zeros(N, bool)
        n = np.empty_like(d)
        n[:, 0], n[:, 1] = -d[:, 1], d[:, 0]
        off = np.einsum("ij,ij->i", p0, n)[:, None]
        sa = n @ uv.T - off  # (hypotheses, points) signed distances
        sb = n @ uv_far.T - off
        dist = np.where(sa * sb <= 0, 0.0, np.minimum(np.abs(sa), np.abs(sb)))
        inl = dist <= tol[None]
        return inl[int(np.argmax(inl @ w))]

    # ------------------------------------------------------------------ main entry
    def detect(self, rgb: NDArray[np.uint8]) -> LineFeatures:
        """Features of the followed row in an HxWx3 uint8 RGB image (``valid=False`` when
        no row is found). Raises ValueError only for a wrong type, dtype or shape."""
        if not isinstance(rgb, np.ndarray):
            raise ValueError(f"detect expects a numpy array, got {type(rgb).__name__}")
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] not in (3, 4):
            raise ValueError(f"detect expects an HxWx3 uint8 image, got {rgb.dtype} "
                             f"array of shape {rgb.shape}")
        self.debug = DetectionDebug()
        H, W = rgb.shape[:2]
        if H < 2 or W < 2:
            return self._miss()
        cam = self._cam(W, H)
        uv, w, uv_far = self._points(np.ascontiguousarray(rgb[..., :3]), cam)
        self.debug.points = uv
        prior, mode = self._line, "track"
        if prior is None:
            mode = "search"
            prior = self._hough_seed(cam, uv, self._scale)
        self.debug.mode = mode
        if prior is None:
            return self._miss()
        self.debug.roi_of = lambda: self._roi_polygon(cam, prior, self.track_halfwidth_m)
        ppm = self._px_per_m(cam, uv[:, 1])
        _, d_prior = self._seg_project(uv, uv_far, prior)
        in_roi = d_prior <= self.track_halfwidth_m * ppm
        uv_r, w_r, far_r = uv[in_roi], w[in_roi], uv_far[in_roi]
        if len(uv_r) < self.min_inliers:
            return self._miss()
        tol = np.maximum(self.inlier_tol_m * ppm[in_roi], self.min_tol_px * W / 320.0)
        inl = self._ransac(uv_r, far_r, w_r, tol, prior)
        # censored points start at their interval's point nearest the prior (continuity)
        q_r, _ = self._seg_project(uv_r, far_r, prior)
        line: Line | None = None
        for _ in range(max(1, self.refine_iters)):  # refine, re-project, re-select
            if np.count_nonzero(inl) < self.min_inliers:
                return self._miss()
            g_r, gw = self._ground_weights(cam, q_r[inl])
            line = self._ground_fit(cam, g_r, gw)
            if line is None:
                return self._miss()
            q_new, dist = self._seg_project(uv_r, far_r, line)
            inl_new = dist <= tol
            # converged: the next fit would see the very same points (an exact shortcut)
            same = np.array_equal(inl_new, inl) and np.array_equal(q_new[inl], q_r[inl])
            q_r, inl = q_new, inl_new
            if same:
                break
        assert line is not None
        uv_r = q_r
        self.debug.line, self.debug.inliers = line, uv_r[inl]
        feats = features_from_image_line(line[0], line[1], W, H)
        if not feats.valid or np.count_nonzero(inl) < self.min_inliers:
            return self._miss()
        # confidence: scanline coverage of the visible segment x inlier fraction
        t = (uv_r[inl] - line[0]) @ line[1]
        extent = float(t.max() - t.min())
        seg = _crossings(line[0], line[1], W / 2.0, H / 2.0)
        span_v = abs(seg[0][2] - seg[-1][2]) if len(seg) >= 2 else 0.0
        n_rows = len(set(np.round(uv_r[inl, 1], 3).tolist()))
        coverage = min(1.0, n_rows / max(1.0, span_v / self._row_pitch))
        frac = float(w_r[inl].sum() / max(w_r.sum(), 1e-9))
        conf = coverage * frac
        self.debug.coverage, self.debug.inlier_fraction = coverage, frac
        self.debug.confidence = float(conf)
        if conf < self.min_confidence or extent < self.min_extent * H:
            return self._miss()
        self._line, self._lost = line, 0
        return feats

    def _miss(self) -> LineFeatures:
        self._lost += 1
        if self._lost > self.max_lost:
            self._line = None
        return INVALID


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
