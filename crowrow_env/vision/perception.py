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
   ``valid`` needs enough inliers, extent along the line and confidence, an inlier
   majority of the RoI's points (``min_inlier_fraction``) and a line that unstructured
   points would not give (``max_nfa``, :func:`log_nfa`): noise is never a row;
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

from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures
from crowrow_env.vision.ground import (
    apply_homography,
    ground_homographies,
    ground_offsets,
    principal_line,
    px_per_m,
)
from crowrow_env.vision.image_line import (
    Line,
    features_from_image_line,
    line_crossings,
    segments_to_line,
)
from crowrow_env.vision.overlay import draw_overlay
from crowrow_env.vision.scanlines import plant_runs
from crowrow_env.vision.segmentation import Segmenter
from crowrow_env.vision.significance import log_nfa

__all__ = ["DetectionDebug", "Line", "RowDetector", "draw_overlay",
           "features_from_image_line", "log_nfa"]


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
    log_nfa: float = 0.0  # ln of the expected number of lines this good in noise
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
            and 5% of the ``paper`` frames; ``experiments/perception_accuracy.py``).
        max_lost: consecutive misses before the RoI widens back to a search.
        cut_centre_m, plant_radius: a run cut by the image's left/right border (a row
            at the image edge) has its visible midpoint biased inward; its plant's centre
            is taken in the interval from the inner edge + ``cut_centre_m`` (at least the
            visible midpoint) to the inner edge + ``plant_radius`` (ground widths, m), and
            fitted as the interval's point nearest the current line (censored points,
            starting from the tracked line: the row cannot jump).
        refine_iters: least-squares refinements (re-projecting censored points and
            re-selecting inliers each time).
        max_nfa: significance gate (a contrario): the expected number of lines at least
            as well supported, among the ``ransac_iters + 1`` hypotheses tried, if the
            RoI's points were unstructured (each point independently uniform across the
            band, so an inlier with probability p = tolerance / RoI half-width, about
            0.2); the detection is valid only below it (:func:`log_nfa`). Noise images
            put about p of their many points near any line, a row puts most of its
            points on it.
        min_inlier_fraction: the line's inliers must hold at least this fraction of the
            RoI points' weight: a row is the majority of what lies in its band (0.64 or
            more on ``sparse`` and 0.77 on ``paper`` frames, at 64x48 to 640x480), while
            the best line through noise holds about 0.3 (``experiments/noise_rows.py``).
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
    max_nfa: float = 1e-3
    min_inlier_fraction: float = 0.5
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
        """:func:`~crowrow_env.vision.ground.ground_homographies` of ``cam`` at
        ``plant_height``, cached per camera."""
        key = (id(cam), self.plant_height)
        hs = self._hs.get(key)
        if hs is None:
            hs = self._hs[key] = ground_homographies(cam, self.plant_height)
        return hs

    def _height_correct(self, cam: CameraModel, uv: NDArray) -> NDArray:
        """Map pixels of points at ``plant_height`` to the pixels of their ground base
        (a homology: image -> plane z = h -> straight down -> image)."""
        if self.plant_height <= 0 or len(uv) == 0:
            return uv
        out = apply_homography(self._homographies(cam)[2], uv)
        return np.where(np.isfinite(out), out, uv)

    def _roi_polygon(self, cam: CameraModel, line: Line, half_m: float) -> NDArray:
        p, d = line
        cr = line_crossings(p, d, cam.W / 2 + 1, cam.H / 2 + 1)
        if len(cr) < 2:
            return np.zeros((0, 2))
        a, b = np.array(cr[0][1:]), np.array(cr[-1][1:])
        n = np.array([-d[1], d[0]])
        wa, wb = (px_per_m(cam, np.array([a[1], b[1]])) * half_m)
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
        uv, w, uv_far, self._scale, self._row_pitch = plant_runs(
            mask, W, H, cam, self.scan_rows, self.cut_centre_m, self.plant_radius)
        both = self._height_correct(cam, np.concatenate([uv, uv_far]))
        return both[: len(uv)], w, both[len(uv):]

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
        off = ground_offsets(cam, p, d)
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
        g = apply_homography(G, both)
        g0, g1 = g[:n], g[n:]
        dx = np.hypot(g1[:, 0] - g0[:, 0], g1[:, 1] - g0[:, 1])
        ok = np.isfinite(dx)
        return np.where(ok[:, None], g0, 0.0), np.where(ok, dx, 0.0)

    def _ground_fit(self, cam: CameraModel, g: NDArray, w: NDArray) -> Line | None:
        """Weighted total-least-squares line of ground points ``g`` (the plants' bases
        in the nominal camera's plane z = 0, Eq. (3) inverted), imaged back: an image
        line, as the ground-to-image map is a homography. None if degenerate."""
        fit = principal_line(g, w)
        if fit is None:
            return None
        m, ex, ey = fit
        im = apply_homography(self._homographies(cam)[1],
                         np.array([[m[0], m[1]], [m[0] + ex, m[1] + ey]]))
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
        ppm = px_per_m(cam, uv[:, 1])
        _, d_prior = segments_to_line(uv, uv_far, prior)
        in_roi = d_prior <= self.track_halfwidth_m * ppm
        uv_r, w_r, far_r = uv[in_roi], w[in_roi], uv_far[in_roi]
        if len(uv_r) < self.min_inliers:
            return self._miss()
        tol = np.maximum(self.inlier_tol_m * ppm[in_roi], self.min_tol_px * W / 320.0)
        inl = self._ransac(uv_r, far_r, w_r, tol, prior)
        # censored points start at their interval's point nearest the prior (continuity)
        q_r, _ = segments_to_line(uv_r, far_r, prior)
        line: Line | None = None
        for _ in range(max(1, self.refine_iters)):  # refine, re-project, re-select
            if np.count_nonzero(inl) < self.min_inliers:
                return self._miss()
            g_r, gw = self._ground_weights(cam, q_r[inl])
            line = self._ground_fit(cam, g_r, gw)
            if line is None:
                return self._miss()
            q_new, dist = segments_to_line(uv_r, far_r, line)
            inl_new = dist <= tol
            # converged: the next fit would see the very same points (an exact shortcut)
            same = np.array_equal(inl_new, inl) and np.array_equal(q_new[inl], q_r[inl])
            q_r, inl = q_new, inl_new
            if same:
                break
        assert line is not None
        uv_r_raw, uv_r = uv_r, q_r
        self.debug.line, self.debug.inliers = line, uv_r[inl]
        feats = features_from_image_line(line[0], line[1], W, H)
        if not feats.valid or np.count_nonzero(inl) < self.min_inliers:
            return self._miss()
        # confidence: scanline coverage of the visible segment x inlier fraction
        t = (uv_r[inl] - line[0]) @ line[1]
        extent = float(t.max() - t.min())
        seg = line_crossings(line[0], line[1], W / 2.0, H / 2.0)
        span_v = abs(seg[0][2] - seg[-1][2]) if len(seg) >= 2 else 0.0
        n_rows = len(set(np.round(uv_r[inl, 1], 3).tolist()))
        coverage = min(1.0, n_rows / max(1.0, span_v / self._row_pitch))
        frac = float(w_r[inl].sum() / max(w_r.sum(), 1e-9))
        conf = coverage * frac
        self.debug.coverage, self.debug.inlier_fraction = coverage, frac
        self.debug.confidence = float(conf)
        # significance against unstructured points: chance of an inlier per RoI point
        # (a censored point's interval widens its band)
        hw_r = self.track_halfwidth_m * ppm[in_roi]
        span = np.hypot(*(far_r - uv_r_raw).T)
        p_in = np.minimum(1.0, (2.0 * tol + span) / (2.0 * hw_r))
        lnfa = log_nfa(len(uv_r), int(np.count_nonzero(inl)), float(p_in.mean()),
                       self.ransac_iters + 1)
        self.debug.log_nfa = lnfa
        if (conf < self.min_confidence or extent < self.min_extent * H
                or frac < self.min_inlier_fraction or lnfa > math.log(self.max_nfa)):
            return self._miss()
        self._line, self._lost = line, 0
        return feats

    def _miss(self) -> LineFeatures:
        self._lost += 1
        if self._lost > self.max_lost:
            self._line = None
        return INVALID
