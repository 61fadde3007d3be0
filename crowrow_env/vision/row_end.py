"""Seeing the row end: the plants stop in the far part of the region of interest.

While a row is followed, the RoI of :class:`~crowrow_env.vision.perception.RowDetector`
(a band around the row's image line, from the bottom border to its far crossing) is
full of plant pixels along its whole length. As the row's end comes into view, the far
part of the band empties while the near part stays full. :class:`RowEndDetector` reads
the vegetation mask (:class:`~crowrow_env.vision.segmentation.Segmenter`) inside the
band's far part (the ``far`` share of its length, measured from its far end) and its
near part, and compares the two densities (the share of plant pixels):

* the row end is seen once far / near < ``on_ratio`` (0.25);
* it is no longer seen once far / near > ``off_ratio`` (0.5): the hysteresis keeps a
  gap in the row (a 1 m gap empties only part of the far band) or a noisy frame from
  toggling the flag;
* a frame without a RoI (no row detected), or whose near part holds almost no plants
  (density < ``min_density``), keeps the last state, except that plants in the far
  part with none near (a row's start ahead, seen from the headland) clear the flag.

The ratio does not depend on the plants' size or the image's scale. A gap as long as the
far band (several metres) looks like a row end: the controller then drives on by
odometry and sees the row again (docs/field.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.segmentation import Segmenter


def band_densities(mask: NDArray[np.uint8], roi: NDArray[np.float64], far: float,
                   image_size: tuple[int, int]) -> tuple[float, float]:
    """(far, near) plant-pixel densities of the RoI polygon ``roi`` (4 x 2, F_v px of
    an image ``image_size`` = (W, H); corners a+, b+, b-, a-, a and b its two ends, the
    lower one in the image taken as the near end), on
    ``mask`` (H' x W', nonzero = plant, at any resolution). NaN for a part outside the
    image."""
    W, H = image_size
    h, w = mask.shape[:2]
    scale = np.array([w / W, h / H])
    q = (np.asarray(roi, float) + np.array([W / 2 - 0.5, H / 2 - 0.5])) * scale
    a_p, b_p, b_m, a_m = q
    if a_p[1] + a_m[1] < b_p[1] + b_m[1]:  # the near end is the lower one in the image
        a_p, b_p, b_m, a_m = b_m, a_m, a_p, b_p
    c_p, c_m = b_p + (a_p - b_p) * far, b_m + (a_m - b_m) * far  # the split of the band
    out = []
    for poly in (np.array([c_p, b_p, b_m, c_m]), np.array([a_p, c_p, c_m, a_m])):
        region = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(region, np.round(poly * 16).astype(np.int32), 1, shift=4)
        n = int(region.sum())
        out.append(float(np.count_nonzero(mask[region > 0])) / n if n else float("nan"))
    return out[0], out[1]


@dataclass
class RowEndDetector:
    """The row-end flag from the image (module docstring); one per episode.

    Attributes:
        far: the far part's share of the band's length.
        on_ratio, off_ratio: far / near density thresholds of the hysteresis.
        min_density: a near density below this has no row in it.
        segmenter: the vegetation segmenter (used where the detector kept no mask).
    """

    far: float = 0.4
    on_ratio: float = 0.25
    off_ratio: float = 0.5
    min_density: float = 0.02
    segmenter: Segmenter = field(default_factory=Segmenter)
    row_end: bool = False
    ratio: float = float("nan")

    def reset(self) -> None:
        self.row_end, self.ratio = False, float("nan")

    def update(self, image: NDArray[np.uint8], roi: NDArray[np.float64],
               mask: NDArray[np.uint8] | None = None) -> bool:
        """The flag after one frame ``image`` with the detector's RoI ``roi`` (F_v px;
        empty: no row detected) and, where the detector kept it, its vegetation
        ``mask``."""
        if roi is None or len(roi) < 4:
            return self.row_end
        if mask is None:
            mask = self.segmenter.segment(image)
        H, W = image.shape[:2]
        far_d, near_d = band_densities(mask, roi, self.far, (W, H))
        if not (np.isfinite(near_d) and np.isfinite(far_d)):
            return self.row_end
        if near_d < self.min_density:  # nothing near: a row start ahead, or no row
            if far_d >= self.min_density:
                self.row_end = False
            return self.row_end
        self.ratio = far_d / near_d
        if self.row_end and self.ratio > self.off_ratio:
            self.row_end = False
        elif not self.row_end and self.ratio < self.on_ratio:
            self.row_end = True
        return self.row_end
