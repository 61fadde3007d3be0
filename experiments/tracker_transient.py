"""Where the tracked x_v error comes from: one episode, the tracker's parameters and camera
belief changed one at a time.

Runs ``CropRowEnv(feature_source=..., image_size=(640, 480), split="test")`` driven by UVC
on PyBullet for ``--duration`` s of one test seed and, at every camera frame, compares the
measured x_v with the true one (both in the true camera's 640x480 pixels, P on the same
border). ``--kwargs`` replaces :class:`~crowrow_env.vision.tracking.RowTracker` parameters
(JSON, e.g. ``'{"q_motion": 0, "q_turn": 0.1}'``: odometry trusted as exact);
``--true-camera`` lets the detector and the tracker believe the true camera instead of
the scenario's nominal (miscalibrated) one: an experiment, not the env's behaviour.
Prints the median, 95th percentile and maximum |x_v| error, over all frames and after the
first quarter of the run (past the reaching transient), and the median |θ_v| error.

    python experiments/tracker_transient.py --scenario paper --seed 0 --duration 6
    python experiments/tracker_transient.py --scenario paper --seed 0 --duration 6 \\
        --kwargs '{"q_motion": 0, "q_turn": 0.1}' [--true-camera]
"""

from __future__ import annotations

import argparse
import json

import cv2
import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: E402, F401
from crowrow_env.study.evaluation import make_policy  # noqa: E402
from crowrow_env.vision.perception import RowDetector  # noqa: E402
from crowrow_env.vision.tracking import RowTracker  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seed", type=int, default=0, help="index into the test seeds")
    ap.add_argument("--duration", type=float, default=6.0, help="s")
    from crowrow_env.env import FEATURE_SOURCES

    ap.add_argument("--source", default="tracked",
                    choices=[k for k, c in FEATURE_SOURCES.items() if c.needs_image])
    ap.add_argument("--kwargs", default="{}", help="RowTracker parameters (JSON)")
    ap.add_argument("--true-camera", action="store_true")
    args = ap.parse_args()
    kw = json.loads(args.kwargs)
    cv2.setNumThreads(1)
    env = gym.make("crowrow_env:CropRow-v0", scenario=args.scenario,
                   feature_source=args.source, image_size=(640, 480), split="test",
                   dynamics="pybullet")
    u = env.unwrapped
    log = []
    orig = u._frame

    def frame(pose: object) -> None:
        orig(pose)
        log.append((u._true, u._meas))

    u._frame = frame
    obs, _ = env.reset(seed=args.seed)
    det = getattr(u.sensor.detector, "detector", u.sensor.detector)
    if args.true_camera:
        det = RowDetector(camera=u.camera.with_resolution(640, 480),
                          plant_height=det.plant_height)
    u.sensor.detector = RowTracker(detector=det, **kw) if args.source == "tracked" else det
    u.sensor.detector.seed_track(u._to_image(u._true))
    pol = make_policy("baselines.uvc:UVC", env)
    start, done = np.array([True]), False
    while not done and u.t < args.duration - 1e-9:
        a, _ = pol.predict(obs, None, start, True)
        start = np.array([False])
        obs, _, term, trunc, _ = env.step(np.asarray(a, np.float32).reshape(-1))
        done = term or trunc
    env.close()
    same = [(t, m) for t, m in log if t.valid and m.valid and t.border == m.border]
    ex = np.array([abs(m.x_v - t.x_v) for t, m in same])
    eth = np.array([abs((m.theta_v - t.theta_v + np.pi) % (2 * np.pi) - np.pi)
                    for t, m in same])
    late = ex[len(ex) // 4:]
    print(f"{args.scenario} test seed {args.seed}, {args.duration:g} s, {args.source}, "
          f"kwargs {kw}{', true camera' if args.true_camera else ''}: "
          f"|x_v| med {np.median(ex):.2f} / p95 {np.percentile(ex, 95):.2f} / "
          f"max {ex.max():.1f} px; after the first quarter med {np.median(late):.2f} px; "
          f"|θ_v| med {np.median(eth):.4f} rad; {len(ex)} of {len(log)} frames")


if __name__ == "__main__":
    main()
