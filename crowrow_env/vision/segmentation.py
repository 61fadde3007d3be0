"""Vegetation segmentation: Excess Green on chromatic coordinates + guarded Otsu.

ExG = 2g - r - b with r = R/(R+G+B), g = G/(R+G+B), b = B/(R+G+B), i.e. 3g - 1, which is
invariant to the light's intensity. Otsu's threshold separates plants from soil; since
Otsu splits any histogram, a frame with no vegetation is recognised by a threshold
floor (``min_threshold``), a minimum separation of the two classes' means
(``min_separation``) and Otsu's effectiveness on the 3x3-smoothed ExG, the
between-class share of its variance, eta = sigma_B^2 / sigma_T^2
(``min_effectiveness``). Plants on soil give a bimodal histogram (eta 0.90 to 0.97 on
rendered fields at 64x48 to 320x240, 0.76 or more on the hardest synthetic test frames
at 84x84); Otsu's split of a single mode (noise, bare soil) gives at most about 0.64 for
a Gaussian and 0.75 for a uniform distribution (0.64 to 0.68 measured on noise images).
Morphological opening removes speckle, closing fills leaves. ExG is symmetric in R and
B, so RGB and BGR images give the same mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

#: ExG at the centre of each of the 256 histogram bins of :meth:`Segmenter.threshold`.
_BIN_CENTRES = np.arange(256) / 85.0 - 1.0
_BIN_CENTRES.setflags(write=False)


@dataclass(frozen=True)
class Segmenter:
    """ExG + Otsu vegetation segmenter.

    Attributes:
        min_threshold: ExG floor for the threshold (soil is about -0.1..0.05, plants
            0.25..0.7).
        min_separation: minimum difference of the plant and soil class mean ExG; below
            it the frame is taken to have no vegetation (empty mask).
        min_effectiveness: the least Otsu effectiveness eta (module docstring) of a frame
            with vegetation.
        min_intensity: R+G+B is floored at this value in the ExG denominator, so the
            chromaticity of very dark (noise-dominated) pixels is damped towards 0.
        min_fraction: an image with fewer plant pixels than this fraction has none.
        min_mean: an image whose mean grey level is below this is too dark to see
            anything (sensor noise only): empty mask.
        open_px, close_px: morphology kernel sizes at a 320 px wide image; they scale
            with the width (rounded down to odd; below 3 disables).
    """

    min_threshold: float = 0.15
    min_separation: float = 0.15
    min_effectiveness: float = 0.7
    min_intensity: float = 90.0
    min_fraction: float = 2e-4
    min_mean: float = 15.0
    open_px: float = 3.0
    close_px: float = 3.0

    def excess_green(self, rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
        """The ExG image (float32, in [-1, 2]) of an HxWx3 uint8 image."""
        r, g, b = cv2.split(np.ascontiguousarray(rgb[..., :3]))
        f32 = cv2.CV_32F  # cv2's per-channel arithmetic is ~5x faster than numpy here
        s = cv2.add(cv2.add(r, g, dtype=f32), b, dtype=f32)
        num = cv2.subtract(cv2.add(g, g, dtype=f32), cv2.add(r, b, dtype=f32))
        return cv2.divide(num, cv2.max(s, float(self.min_intensity)))

    def threshold(self, exg: NDArray[np.float32]) -> tuple[float, bool]:
        """Otsu threshold of ``exg`` and whether the image holds vegetation (the class
        means come from the same 256-bin histogram Otsu uses)."""
        # bin k holds ExG in [(k - 0.5) / 85 - 1, (k + 0.5) / 85 - 1) (rounded, saturated;
        # ExG >= -1 so the absolute value convertScaleAbs takes is a no-op)
        q = cv2.convertScaleAbs(exg, alpha=85.0, beta=85.0)
        t_q, _ = cv2.threshold(q, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        t = max((float(t_q) + 0.5) / 85.0 - 1.0, self.min_threshold)
        hist = cv2.calcHist([q], [0], None, [256], [0, 256]).ravel()
        centres = _BIN_CENTRES
        fg = centres > t
        n_fg = float(hist[fg].sum())
        if n_fg < max(1, self.min_fraction * exg.size) or n_fg >= exg.size:
            return t, False
        sep = float(hist[fg] @ centres[fg]) / n_fg - float(hist[~fg] @ centres[~fg]) / (
            exg.size - n_fg)
        return t, sep >= self.min_separation

    @staticmethod
    def effectiveness(exg: NDArray[np.float32]) -> float:
        """Otsu's effectiveness eta = sigma_B^2 / sigma_T^2 in [0, 1] of ``exg``'s
        256-bin histogram (the bins of :meth:`threshold`): near 1 for two well separated
        modes, at most about 0.64 (Gaussian) to 0.75 (uniform) for one mode."""
        q = cv2.convertScaleAbs(exg, alpha=85.0, beta=85.0)
        t_q, _ = cv2.threshold(q, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        hist = cv2.calcHist([q], [0], None, [256], [0, 256]).ravel()
        k = np.arange(256.0)
        n = float(hist.sum())
        fg = k > t_q
        n_fg = float(hist[fg].sum())
        if n <= 0 or n_fg <= 0 or n_fg >= n:
            return 0.0
        mean = float(hist @ k) / n
        var_t = float(hist @ (k - mean) ** 2) / n
        m_fg = float(hist[fg] @ k[fg]) / n_fg
        m_bg = float(hist[~fg] @ k[~fg]) / (n - n_fg)
        w = n_fg / n
        return w * (1.0 - w) * (m_fg - m_bg) ** 2 / var_t if var_t > 0 else 0.0

    def segment(self, rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """Binary vegetation mask (uint8, 1 = plant) of an HxWx3 uint8 image."""
        if rgb.size == 0:
            return np.zeros(rgb.shape[:2], np.uint8)
        # the exact mean (integer sums are exact in float64), ~15x faster than ndarray.mean
        sums = cv2.sumElems(rgb) if rgb.ndim == 3 and rgb.shape[2] <= 4 else (float(rgb.sum()),)
        if sum(sums) / rgb.size < self.min_mean:
            return np.zeros(rgb.shape[:2], np.uint8)
        exg = self.excess_green(rgb)
        smooth = cv2.blur(exg, (3, 3))  # sensor noise averaged out
        if min(exg.shape) >= 100:  # ... before thresholding (small images keep detail)
            exg = smooth
        t, has_plants = self.threshold(exg)
        # bimodality of the smoothed ExG: averaging leaves noise unimodal but sharpens
        # the plant and soil modes of a field
        if not has_plants or self.effectiveness(smooth) < self.min_effectiveness:
            return np.zeros(exg.shape, np.uint8)
        mask = (exg > t).astype(np.uint8)
        scale = rgb.shape[1] / 320.0
        for size, op in ((self.open_px, cv2.MORPH_OPEN), (self.close_px, cv2.MORPH_CLOSE)):
            k = int(round(size * scale))
            k -= 1 - k % 2  # odd sizes only: even kernels shift the mask by half a pixel
            if k >= 3 and min(mask.shape) >= k:
                kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
                mask = cv2.morphologyEx(mask, op, kernel)
        return mask
