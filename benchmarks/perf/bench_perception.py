"""Per-frame time and accuracy of crowrow_env.vision.perception on synthetic frames.

Run: ``.venv/bin/python benchmarks/perf/bench_perception.py [--n 200]`` (one core,
cv2.setNumThreads(1)). "search" is a first frame (Hough seeding), "track" a frame with
the RoI around the previous line (the steady state in an episode), "tracked" a frame
through :class:`~crowrow_env.vision.tracking.RowTracker` (prediction, detection in the
predicted RoI, gated Kalman update; the frame repeated, so the update is accepted).
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from crowrow_env.vision.camera import CameraModel  # noqa: E402
from crowrow_env.vision.perception import RowDetector  # noqa: E402
from crowrow_env.vision.tracking import RowTracker  # noqa: E402
from tests.synthetic import random_pose, render_synthetic  # noqa: E402


def bench(W: int, H: int, n: int, plant_height: float) -> dict[str, float]:
    """Timing (ms) and accuracy over ``n`` random poses at W x H."""
    cam = CameraModel().with_resolution(W, H)
    rng = np.random.default_rng(0)
    frames = [render_synthetic(cam, random_pose(rng), rng) for _ in range(n)]
    det = RowDetector(camera=cam, plant_height=plant_height)
    trk = RowTracker(detector=RowDetector(camera=cam, plant_height=plant_height))
    t_search, t_track, t_tracked, errs, hits = [], [], [], [], 0
    for img, truth in frames:
        det.reset()
        t0 = time.perf_counter()
        f = det.detect(img)
        t_search.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        det.detect(img)
        t_track.append(time.perf_counter() - t0)
        trk.reset()
        trk.track(img)
        trk.odometry(1.5, 0.0, 1e-3)
        t0 = time.perf_counter()
        trk.track(img)
        t_tracked.append(time.perf_counter() - t0)
        if f.valid and truth.valid:
            hits += 1
            errs.append([abs(f.x_v - truth.x_v), abs(f.y_v - truth.y_v),
                         abs(f.theta_v - truth.theta_v)])
    e = np.array(errs).reshape(-1, 3)
    med, p95 = np.median(e, 0), np.percentile(e, 95, 0)
    return {"search_ms": 1e3 * float(np.median(t_search)),
            "track_ms": 1e3 * float(np.median(t_track)),
            "tracked_ms": 1e3 * float(np.median(t_tracked)),
            "rate": hits / max(1, sum(t.valid for _, t in frames)),
            "x_med": med[0], "x_p95": p95[0], "y_med": med[1], "y_p95": p95[1],
            "th_med": med[2], "th_p95": p95[2]}


def main() -> None:
    """Print the timing / accuracy table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--plant-height", type=float, default=0.04,
                    help="RowDetector.plant_height (0.04 m suits the synthetic plants)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    print("| size    | search ms | track ms | tracked ms | det rate | |x_v| med/p95 px "
          "| |y_v| med/p95 px "
          "| |theta_v| med/p95 rad |")
    print("|---|---|---|---|---|---|---|---|")
    for W, H in ((640, 480), (160, 120), (84, 84)):
        r = bench(W, H, args.n, args.plant_height)
        print(f"| {W}x{H} | {r['search_ms']:.2f} | {r['track_ms']:.2f} "
              f"| {r['tracked_ms']:.2f} | {r['rate']:.3f} "
              f"| {r['x_med']:.2f} / {r['x_p95']:.2f} | {r['y_med']:.2f} / {r['y_p95']:.2f} "
              f"| {r['th_med']:.4f} / {r['th_p95']:.4f} |")


if __name__ == "__main__":
    main()
