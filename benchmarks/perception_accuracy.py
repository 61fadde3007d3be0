"""Accuracy of the camera perception in closed loop, against the true row's geometry.

Runs ``CropRowEnv(feature_source="perception", image_size=(640, 480), split="test")``
driven by a baseline controller (UVC by default) on each scenario's test fields, and at
every NEW camera frame compares the measured features with the true ones (both in the
true camera's 640x480 pixels; the detector itself only knows the scenario's nominal,
possibly miscalibrated, camera):

* |x_v err|, |y_v err|, |theta_v err| (median and 95th percentile) over the frames where
  both are valid and P lies on the same border;
* how often the borders disagree (both valid);
* the detection rate while the row is in view (true valid), and false detections
  (measured valid while the true row is not in view).

    python benchmarks/perception_accuracy.py --scenarios nominal paper --seeds 3 --duration 20
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import crowrow_env  # noqa: E402, F401
from crowrow_env.camera import LineFeatures  # noqa: E402
from crowrow_env.evaluation import make_policy  # noqa: E402

BORDERS = ("bottom", "left", "right")


def _frames(env: Any, policy: str, seed: int, duration: float,
            render_scale: float | None) -> list[tuple[LineFeatures, LineFeatures]]:
    """(true, measured) features at every camera frame of one episode."""
    u = env.unwrapped
    log: list[tuple[LineFeatures, LineFeatures]] = []
    orig = u._frame

    def frame(pose: Any) -> None:  # record each camera frame as the env takes it
        orig(pose)
        log.append((u._true, u._meas))

    u._frame = frame
    try:
        obs, _ = env.reset(seed=seed)
        if render_scale is not None:
            u._renderer.set_render_scale(render_scale)
        pol = make_policy(policy, env)
        start = np.array([True])
        done = False
        while not done and u.t < duration - 1e-9:
            a, _ = pol.predict(obs, None, start, True)
            start = np.array([False])
            obs, _, term, trunc, _ = env.step(np.asarray(a, np.float32).reshape(-1))
            done = term or trunc
    finally:
        del u._frame
    return log


def summarise(log: list[tuple[LineFeatures, LineFeatures]]) -> dict[str, float]:
    """Error statistics of (true, measured) pairs (see the module docstring)."""
    errs, disagree, both, in_view, hits, out_view, false_pos = [], 0, 0, 0, 0, 0, 0
    for t, m in log:
        if t.valid:
            in_view += 1
            hits += int(m.valid)
        else:
            out_view += 1
            false_pos += int(m.valid)
        if t.valid and m.valid:
            both += 1
            if t.border != m.border:
                disagree += 1
                continue
            dth = (m.theta_v - t.theta_v + np.pi) % (2 * np.pi) - np.pi
            errs.append([abs(m.x_v - t.x_v), abs(m.y_v - t.y_v), abs(dth)])
    e = np.array(errs).reshape(-1, 3)
    med = np.median(e, 0) if len(e) else np.full(3, np.nan)
    p95 = np.percentile(e, 95, 0) if len(e) else np.full(3, np.nan)
    return {"frames": len(log), "in_view": in_view, "rate": hits / max(in_view, 1),
            "false": false_pos, "out_view": out_view,
            "disagree": disagree / max(both, 1), "n_cmp": len(e),
            "x_med": med[0], "x_p95": p95[0], "y_med": med[1], "y_p95": p95[1],
            "th_med": med[2], "th_p95": p95[2],
            "col_frac": sum(t.valid and t.border != "bottom" for t, _ in log) / max(in_view, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["nominal", "paper"])
    ap.add_argument("--seeds", type=int, default=3, help="first N test seeds")
    ap.add_argument("--duration", type=float, default=20.0, help="s per episode")
    ap.add_argument("--policy", default="baselines.uvc:UVC")
    ap.add_argument("--dynamics", default="pybullet", choices=["pybullet", "kinematic"])
    ap.add_argument("--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    ap.add_argument("--render-scale", type=float, default=None,
                    help="override the Renderer's default render_scale")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rows = []
    for name in args.scenarios:
        env = gym.make("crowrow_env:CropRow-v0", scenario=name, feature_source="perception",
                       image_size=tuple(args.size), split="test", dynamics=args.dynamics)
        t0 = time.perf_counter()
        log: list[tuple[LineFeatures, LineFeatures]] = []
        for seed in range(args.seeds):
            log += _frames(env, args.policy, seed, args.duration, args.render_scale)
        env.close()
        r = summarise(log)
        r["wall"] = time.perf_counter() - t0
        rows.append((name, r))
    W, H = args.size
    print(f"Perception accuracy at {W}x{H}, {args.policy}, {args.dynamics}, first "
          f"{args.seeds} test seeds x {args.duration:g} s; errors in the true camera's "
          "640x480 px (P on the same border)\n")
    print("| scenario | frames | detection (true valid) | false det. | border disagree "
          "| |x_v| med / p95 px | |y_v| med / p95 px | |θ_v| med / p95 rad | P on column |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in rows:
        print(f"| {name} | {r['frames']} | {100 * r['rate']:.2f}% of {r['in_view']} "
              f"| {r['false']} of {r['out_view']} | {100 * r['disagree']:.2f}% "
              f"| {r['x_med']:.2f} / {r['x_p95']:.2f} | {r['y_med']:.2f} / {r['y_p95']:.2f} "
              f"| {r['th_med']:.4f} / {r['th_p95']:.4f} | {100 * r['col_frac']:.1f}% |")
    print("\nwall time: " + ", ".join(f"{n} {r['wall']:.0f} s" for n, r in rows))


if __name__ == "__main__":
    main()
