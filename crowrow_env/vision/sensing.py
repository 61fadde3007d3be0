"""The geometric feature sensor: true features of the row line, sampled at the camera
rate, held between frames (sample-and-hold) and corrupted by measurement noise.

Noise models (``mode``), both turning theta_v by N(0, sigma_rad):

* ``"along_border"`` (the default): a detector that fits a line and intersects it with
  the border reports P exactly on its border, so the noise moves P *along* its border
  (x_v on the bottom row, y_v on a side column) by N(0, sigma_px); P is then kept inside
  the border segment.
* ``"isotropic"``: a detector that reports P at the lowest detected plant, or rounded,
  puts it off its border: x_v and y_v each move by N(0, sigma_px), and P is then kept
  inside the image, so a P on the bottom row moves into the image half the time.
"""

from __future__ import annotations

import math

import numpy as np

from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures

#: The feature-noise models (see the module docstring).
NOISE_MODES = ("along_border", "isotropic")


def noisy_features(
    f: LineFeatures, camera: CameraModel, sigma_px: float, sigma_rad: float,
    rng: np.random.Generator, mode: str = "along_border",
) -> LineFeatures:
    """``f`` with the noise model ``mode`` above (px and rad standard deviations);
    invalid features pass through unchanged. An unknown ``mode`` raises ValueError."""
    if mode not in NOISE_MODES:
        raise ValueError(f"noise mode must be one of {list(NOISE_MODES)}, got {mode!r}")
    if not f.valid or (sigma_px <= 0 and sigma_rad <= 0):
        return f
    n_px = rng.normal(0.0, sigma_px) if sigma_px > 0 else 0.0
    n_rad = rng.normal(0.0, sigma_rad) if sigma_rad > 0 else 0.0
    hw, hh = camera.W / 2.0, camera.H / 2.0
    x_v, y_v = f.x_v, f.y_v
    if mode == "isotropic":
        n_px2 = rng.normal(0.0, sigma_px) if sigma_px > 0 else 0.0
        x_v = min(max(x_v + n_px, -hw), hw)
        y_v = min(max(y_v + n_px2, -hh), hh)
    elif f.border == "bottom":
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
