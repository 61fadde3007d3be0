"""The geometric feature sensor: true features of the row line, sampled at the camera
rate, held between frames (sample-and-hold) and corrupted by measurement noise.

Noise model. A real detector returns a line, and P is its border crossing, so P always
lies exactly on a border. The noise therefore moves P *along* its border (x_v on the
bottom row, y_v on a side column) by N(0, sigma_px) and turns theta_v by
N(0, sigma_rad); P is then kept inside the border segment.
"""

from __future__ import annotations

import math

import numpy as np

from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures


def noisy_features(
    f: LineFeatures, camera: CameraModel, sigma_px: float, sigma_rad: float,
    rng: np.random.Generator,
) -> LineFeatures:
    """``f`` with the noise model above (invalid features pass through unchanged)."""
    if not f.valid or (sigma_px <= 0 and sigma_rad <= 0):
        return f
    n_px = rng.normal(0.0, sigma_px) if sigma_px > 0 else 0.0
    n_rad = rng.normal(0.0, sigma_rad) if sigma_rad > 0 else 0.0
    hw, hh = camera.W / 2.0, camera.H / 2.0
    x_v, y_v = f.x_v, f.y_v
    if f.border == "bottom":
        x_v = min(max(x_v + n_px, -hw), hw)
    else:
        y_v = min(max(y_v + n_px, -hh), hh)
    th = f.theta_v + n_rad
    th = math.atan2(math.sin(th), math.cos(th))
    if th <= -math.pi:
        th += 2 * math.pi
    return LineFeatures(x_v, y_v, th, f.border, True)


class SampleAndHold:
    """Decides when a camera frame is taken: at t = k / rate_hz, with the control loop
    running at ``control_dt``; the latest frame is held until the next one."""

    def __init__(self, rate_hz: float, control_dt: float) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"camera rate must be finite and > 0, got {rate_hz!r}")
        self.period = 1.0 / rate_hz
        self.control_dt = control_dt
        self.reset()

    def reset(self) -> None:
        self._next_t = 0.0
        self.held: LineFeatures = INVALID

    def due(self, t: float) -> bool:
        """Whether a new frame is taken at control time ``t`` (call once per step)."""
        if t + 1e-9 >= self._next_t:
            while self._next_t <= t + 1e-9:
                self._next_t += self.period
            return True
        return False
