"""Tracking the followed row over frames: a Kalman filter on its ground line, predicted
from odometry, updated by the per-frame detection.

State. The row's line in the robot's ground frame (x forward, y left, ``docs/math.md``), as seen
through the NOMINAL camera (the one the controller believes in): the points q with
n . q = d, n = (-sin phi, cos phi), i.e. a line of heading ``phi`` (rad, from the robot's
x axis, |phi| < pi / 2) at signed distance ``d`` (m, positive to the left) from the
robot's origin. Covariance P (2 x 2).

Prediction (odometry). Between two frames the robot moves by (t_x, t_y) and turns by
dtheta (in the frame of the previous pose), integrated from the applied forward speed v
and yaw rate omega of Eq. (1), which a real robot knows from its wheel speeds
(:meth:`RowTracker.odometry`, once per control step). A fixed line seen from the new pose
is phi' = phi - dtheta, d' = d - n . t (exact for a straight row and a true camera
model); the process noise grows with the distance travelled (``q_offset``,
``q_heading``: the row's own waviness and curvature) and with the predicted change of
the line itself (``q_motion`` times the lateral shift n . t, ``q_turn`` times the turn
dtheta). The second part is the model's own error: the ground frame is the one of the
nominal camera, which may be miscalibrated (20% per parameter on ``paper``), so a
rigid motion of the robot is not a rigid motion of the line in that frame, and a
skid-steered robot's wheel odometry slips in turns. Both errors scale with the change
predicted, so while the robot follows the row (the line barely moves) the filter
smooths over many frames, and while it reaches the row or turns (the line moves fast)
it follows the measurements.

Measurement. The per-frame fit of :class:`~crowrow_env.vision.perception.RowDetector`,
whose RoI is placed on the predicted line: its image line mapped to the ground through
the nominal camera's homography (Eq. (3) with z = 0), (d_m, phi_m), noise
``sigma_offset`` and ``sigma_heading``. The update is gated: an innovation whose squared
Mahalanobis distance exceeds ``gate_chi2`` (chi-square, 2 dof) is rejected as an outlier
(a weed clump, a neighbour row, a miscalibrated frame); after ``reacquire_after``
consecutive rejections the filter restarts from the measurement.

Weaving. While the robot weaves (swings its yaw rate back and forth, as a row loop near
its stability limit does after reaching the row), the odometry predicts a large motion of
the line, and that prediction is off by a fraction of the motion (the miscalibrated
nominal camera, wheel slip). A filter that smooths it then lags the row, and in closed
loop that lag can sustain the weave (rIBVS on Table I's seed 1,000,003,
``docs/perception_tracking.md``). The tracker therefore watches the robot's weave level
rho, the running RMS of the odometry's yaw rate over about ``weave_tau`` s, and hands over
to the measurement as rho rises from ``weave_lo`` to ``weave_hi``: the prior covariance is
inflated by 1 / (1 - w)^2, w = (rho - weave_lo) / (weave_hi - weave_lo) in [0, 0.99], so
above ``weave_hi`` the gain is within 0.2% of 1 and the tracker reports the per-frame fit.
While the robot follows the row (rho a few hundredths of a rad/s) w = 0.

Misses and loss. Without an accepted measurement the filter predicts (coasts) through
missed frames and gaps for at most ``max_coast_m`` metres of travel, and its line is
reported while it stays in the image. When the predicted line leaves the image the row is
out of view: the tracker reports no row, the detector searches the whole image, and only
a detection that passes the gate against the coasted line (with the motion model's own
covariance, without the weaving hand-over) brings the track back; a neighbour row that
comes into view is rejected, however often it is seen. After ``max_coast_m`` of travel
without an accepted measurement the track is lost: the filter resets and the next
detection, of whichever row, starts a new track.

Output: the same :class:`~crowrow_env.vision.camera.LineFeatures` as the detector, the
filtered ground line imaged by the nominal camera, with the same border logic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import INVALID, LineFeatures
from crowrow_env.vision.ground import apply_homography
from crowrow_env.vision.image_line import features_from_image_line
from crowrow_env.vision.perception import DetectionDebug, RowDetector


def _wrap_half(a: float) -> float:
    """``a`` wrapped to [-pi/2, pi/2): line headings are defined modulo pi."""
    return (a + 0.5 * math.pi) % math.pi - 0.5 * math.pi


@dataclass
class RowTracker:
    """Kalman filter on the followed row's ground line (module docstring); one per
    episode, :meth:`reset` between. Call :meth:`odometry` at every control step and
    :meth:`track` at every camera frame.

    Attributes:
        detector: the per-frame detector (its ``camera`` is the nominal camera).
        sigma_offset: lateral noise (m) of a per-frame fit at the centroid of its
            inliers, larger than one frame's scatter because consecutive frames see
            mostly the same plants (their errors are correlated); the heading noise
            follows from the inliers' extent (:meth:`_measurement`).
        sigma_heading: floor of the heading noise (rad).
        min_extent_m: floor of the inliers' ground extent in the heading noise (m).
        q_offset, q_heading: process noise variance per metre travelled (m^2/m, rad^2/m).
        q_turn: process noise of the heading, as a fraction of the predicted turn
            (odometry yaw error, wheel slip, a miscalibrated camera): variance
            (q_turn * dtheta)^2 (rad^2).
        q_motion: process noise of the offset, as a fraction of the predicted lateral
            shift n . t of the line (a miscalibrated camera, wheel slip): variance
            (q_motion * n . t)^2 (m^2).
        gate_chi2: squared Mahalanobis distance above which a measurement is an outlier
            (13.8: 99.9% of chi-square with 2 dof).
        reacquire_after: consecutive rejected measurements after which the filter
            restarts from the latest one.
        max_coast_m: travel without an accepted measurement after which the track is lost.
        weave_tau: time constant (s) of the running RMS yaw rate of the odometry, the
            robot's weave level rho (rad/s).
        weave_lo, weave_hi: rho (rad/s) from which the filter starts handing over to the
            measurement, and at which it takes the measurement as it is (gain 1): the
            prior covariance is inflated by 1 / (1 - w)^2, w = (rho - weave_lo) /
            (weave_hi - weave_lo) clipped to [0, 0.99] (module docstring).
    """

    detector: RowDetector = field(default_factory=RowDetector)
    sigma_offset: float = 0.04
    sigma_heading: float = 0.002
    q_offset: float = 2.5e-5
    q_heading: float = 2.5e-5
    q_turn: float = 1.0
    q_motion: float = 1.0
    gate_chi2: float = 13.8
    reacquire_after: int = 5
    max_coast_m: float = 1.0
    min_extent_m: float = 0.5
    weave_tau: float = 1.0
    weave_lo: float = 0.3
    weave_hi: float = 0.5

    def __post_init__(self) -> None:
        for name in ("sigma_offset", "sigma_heading", "gate_chi2", "max_coast_m",
                     "min_extent_m", "weave_tau", "weave_hi"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"RowTracker.{name} must be finite and > 0, got {v!r}")
        for name in ("q_offset", "q_heading", "q_turn", "q_motion"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"RowTracker.{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.weave_lo) and 0.0 <= self.weave_lo < self.weave_hi):
            raise ValueError(f"RowTracker.weave_lo must be finite, >= 0 and < weave_hi "
                             f"({self.weave_hi!r}), got {self.weave_lo!r}")
        if self.reacquire_after < 1:
            raise ValueError(f"RowTracker.reacquire_after must be >= 1, "
                             f"got {self.reacquire_after!r}")
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the track and the odometry (new episode)."""
        self._lose()
        self._odo = [0.0, 0.0, 0.0]  # (t_x, t_y, dtheta) since the last frame
        self._weave2 = 0.0  # running mean square of the odometry's yaw rate (rad^2/s^2)
        self._coast = 0.0
        self.accepted = False  # whether the last frame's measurement updated the filter

    @property
    def debug(self) -> DetectionDebug:
        """The detector's debug record of the last frame (RoI, inliers, ...)."""
        return self.detector.debug

    def seed_track(self, features: LineFeatures) -> None:
        """Place the detector's first RoI on a known line (assumption A2), in this
        image's F_v pixels; the filter starts at the first accepted detection."""
        self.detector.seed_track(features)

    def odometry(self, v: float, omega: float, dt: float) -> None:
        """Integrate one control step of the applied (v [m/s], omega [rad/s]) over
        ``dt`` s (Eq. (1), midpoint heading) into the motion since the last frame."""
        o = self._odo
        a = o[2] + 0.5 * omega * dt
        o[0] += v * dt * math.cos(a)
        o[1] += v * dt * math.sin(a)
        o[2] += omega * dt
        self._weave2 += (1.0 - math.exp(-dt / self.weave_tau)) * (omega * omega - self._weave2)

    @property
    def weave(self) -> float:
        """The robot's weave level rho (rad/s): the running RMS of the odometry's yaw rate
        over about ``weave_tau`` s."""
        return math.sqrt(self._weave2)

    def handover(self) -> float:
        """w in [0, 1]: how far the filter hands over to the measurement at this weave
        level (0: the filter as designed, 1: the measurement as it is)."""
        w = (self.weave - self.weave_lo) / (self.weave_hi - self.weave_lo)
        return min(max(w, 0.0), 1.0)

    # ------------------------------------------------------------------ geometry
    def _homographies(self, W: int, H: int) -> tuple[NDArray, NDArray]:
        det = self.detector
        hs = det._homographies(det._cam(W, H))
        return hs[0], hs[1]

    def _measurement(self, line: tuple[NDArray, NDArray], inliers: NDArray, W: int, H: int
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(d, phi) of the ground line imaged as ``line`` (F_v px) and its covariance;
        None if the line does not reach the ground plane in front of the camera.

        The fit's errors are independent at the centroid of its inlier ground points:
        lateral ``sigma_offset`` and heading ``sigma_offset * sqrt(12) / L`` (L the
        inliers' ground extent along the line: a line through points spread uniformly
        over L); moved to the robot's origin, s_c metres back along the line, the offset
        error picks up -s_c times the heading error."""
        G, _ = self._homographies(W, H)
        p, u = line
        g = apply_homography(G, np.vstack([p, p + 20.0 * u, inliers]))
        if not np.all(np.isfinite(g[:2])):
            return None
        e = g[1] - g[0]
        phi = _wrap_half(math.atan2(e[1], e[0]))
        c, s = math.cos(phi), math.sin(phi)
        d = -s * g[0, 0] + c * g[0, 1]
        gi = g[2:][np.all(np.isfinite(g[2:]), axis=1)]
        if len(gi) < 2:
            return None
        t = gi @ np.array([c, s])  # along-line coordinates (m) of the inliers
        L = max(float(t.max() - t.min()), self.min_extent_m)
        s_c = float(t.mean())
        J = np.array([[1.0, -s_c], [0.0, 1.0]])
        sig_h = max(self.sigma_offset * math.sqrt(12.0) / L, self.sigma_heading)
        Rc = np.diag([self.sigma_offset ** 2, sig_h ** 2])
        return np.array([d, phi]), J @ Rc @ J.T

    def features(self, W: int, H: int) -> LineFeatures:
        """The filter's line in a W x H image of the nominal camera (INVALID if none or
        out of view)."""
        if self.x is None:
            return INVALID
        d, phi = self.x
        c, s = math.cos(phi), math.sin(phi)
        q0 = np.array([-s * d + 2.0 * c, c * d + 2.0 * s])  # points 2 m and 4 m ahead
        q = np.array([q0, q0 + 2.0 * np.array([c, s])])
        _, proj = self._homographies(W, H)
        im = apply_homography(proj, q)
        if not np.all(np.isfinite(im)):
            return INVALID
        dv = im[1] - im[0]
        n = float(np.hypot(*dv))
        if not n > 1e-9:
            return INVALID
        return features_from_image_line(im[0], dv / n, W, H)

    # ------------------------------------------------------------------ filter
    def _predict(self) -> None:
        tx, ty, dth = self._odo
        self._odo = [0.0, 0.0, 0.0]
        dist = math.hypot(tx, ty)
        self._coast += dist
        if self.x is None:
            return
        d, phi = self.x
        c, s = math.cos(phi), math.sin(phi)
        dd = s * tx - c * ty  # the line's predicted lateral motion
        self.x = np.array([d + dd, _wrap_half(phi - dth)])
        F = np.array([[1.0, c * tx + s * ty], [0.0, 1.0]])
        Q = np.diag([self.q_offset * dist + (self.q_motion * dd) ** 2,
                     self.q_heading * dist + (self.q_turn * dth) ** 2])
        self._Pm = F @ self._Pm @ F.T + Q
        if self.out_of_view:  # gate re-acquisitions against the motion model alone
            self.P = self._Pm.copy()
            return
        self.P = F @ self.P @ F.T + Q
        w = min(self.handover(), 0.99)  # 0.99: P x 1e4, a gain within 0.2% of 1
        if w > 0.0:  # weaving: the motion model's error grows, trust the measurement
            self.P = self.P / (1.0 - w) ** 2

    def _update(self, z: NDArray[np.float64], R: NDArray[np.float64]) -> bool:
        """Gated Kalman update with measurement z = (d, phi) of covariance R; whether
        it was accepted."""
        if self.x is None:
            self.x, self.P, self._Pm = z.copy(), R.copy(), R.copy()
            return True
        r = np.array([z[0] - self.x[0], _wrap_half(z[1] - self.x[1])])
        S = self.P + R
        Sinv = np.linalg.inv(S)
        if float(r @ Sinv @ r) > self.gate_chi2:
            if self.out_of_view:  # another row, not the followed one coming back
                return False
            self._rejected += 1
            if self._rejected >= self.reacquire_after:  # the filter, not the row, is off
                self.x, self.P, self._Pm = z.copy(), R.copy(), R.copy()
                self._rejected = 0
                return True
            return False
        K = self.P @ Sinv
        x = self.x + K @ r
        self.x = np.array([x[0], _wrap_half(x[1])])
        IK = np.eye(2) - K
        self.P = IK @ self.P @ IK.T + K @ R @ K.T  # Joseph form
        self._Pm = self.P.copy()
        self._rejected = 0
        return True

    def track(self, rgb: NDArray[np.uint8]) -> LineFeatures:
        """Features of the followed row in this frame (HxWx3 uint8), filtered: predict
        from odometry, detect in the RoI around the prediction, gate, update."""
        if not isinstance(rgb, np.ndarray) or rgb.ndim != 3:
            raise ValueError("track expects an HxWx3 uint8 image")
        H, W = rgb.shape[:2]
        self._predict()
        if self.x is not None:
            pred = self.features(W, H)
            if pred.valid:
                self.detector.seed_track(pred)
        meas = self.detector.detect(rgb)
        self.accepted = False
        if meas.valid and self.detector.debug.line is not None:
            zr = self._measurement(self.detector.debug.line, self.detector.debug.inliers,
                                   W, H)
            if zr is not None and self._update(*zr):
                self.accepted = True
                self._coast = 0.0
                self.out_of_view = False
        if self.x is None:
            return INVALID
        if self._coast > self.max_coast_m:
            self._lose()
            return INVALID
        out = self.features(W, H)
        if not out.valid and not self.out_of_view:  # the row has left the image
            self.out_of_view = True
            self.P = self._Pm.copy()
            self.detector.reset()  # search the whole image for the row coming back
        return INVALID if self.out_of_view else out

    def _lose(self) -> None:
        """A true loss: forget the filter and let the detector search."""
        self.x: NDArray[np.float64] | None = None  # (d, phi)
        self.P = np.zeros((2, 2))
        self._Pm = np.zeros((2, 2))  # P of the motion model alone (no weaving hand-over)
        self.out_of_view = False  # the predicted line has left the image (no row reported)
        self._rejected = 0
        self.detector.reset()
