"""False rows in noise: how many noise images the row detector calls valid.

A frame with no row-like structure must give ``valid = False``. For each image size
and noise kind, ``--n`` images are drawn and each is given to a fresh
:class:`~crowrow_env.vision.perception.RowDetector` (searching: no track), and, with
``--tracking``, also to a detector whose track was seeded on a plausible row (the
tracking RoI around a line from the bottom centre to the image centre). Noise kinds:

* ``uniform``: each channel uniform in 0..255;
* ``gaussian``: each channel N(128, 50^2), clipped;
* ``green``: uniform noise tinted green (R, B x 0.7, G x 1.3, clipped).

    python experiments/noise_rows.py --n 1000
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
from numpy.typing import NDArray

from crowrow_env.vision.camera import CameraModel, LineFeatures  # noqa: E402
from crowrow_env.vision.perception import RowDetector  # noqa: E402

SIZES = ((64, 48), (80, 60), (120, 90), (160, 120), (320, 240), (640, 480))
KINDS = ("uniform", "gaussian", "green")


def noise_image(kind: str, W: int, H: int, rng: np.random.Generator) -> NDArray[np.uint8]:
    """One HxWx3 uint8 noise image of ``kind`` (module docstring)."""
    if kind == "uniform":
        return rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    if kind == "gaussian":
        return np.clip(rng.normal(128.0, 50.0, (H, W, 3)), 0, 255).astype(np.uint8)
    if kind == "green":
        img = rng.integers(0, 256, (H, W, 3)).astype(np.float64) * np.array([0.7, 1.3, 0.7])
        return np.clip(img, 0, 255).astype(np.uint8)
    raise ValueError(f"noise kind {kind!r} is not one of {list(KINDS)}")


def count_valid(W: int, H: int, kind: str, n: int, seed: int, tracking: bool) -> int:
    """Valid detections among ``n`` noise images of ``kind`` at W x H."""
    cam = CameraModel().with_resolution(W, H)
    det = RowDetector(camera=cam)
    rng = np.random.default_rng(seed)
    prior = LineFeatures(0.0, H / 2.0, 0.0, "bottom", True)
    valid = 0
    for _ in range(n):
        det.reset()
        if tracking:
            det.seed_track(prior)
        valid += det.detect(noise_image(kind, W, H, rng)).valid
    return valid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000, help="images per size and kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tracking", action="store_true",
                    help="also count with the track seeded (RoI on a plausible row)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    modes = [("search", False)] + ([("track", True)] if args.tracking else [])
    t0 = time.perf_counter()
    print(f"Valid detections in {args.n} noise images per size and kind "
          f"(seed {args.seed}):\n")
    print("| size | mode | " + " | ".join(KINDS) + " |")
    print("|---|---|" + "---|" * len(KINDS))
    for W, H in SIZES:
        for mode, tracking in modes:
            counts = [count_valid(W, H, k, args.n, args.seed + i, tracking)
                      for i, k in enumerate(KINDS)]
            print(f"| {W}x{H} | {mode} | " + " | ".join(str(c) for c in counts) + " |",
                  flush=True)
    print(f"\nwall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
