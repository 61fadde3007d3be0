"""Accuracy of the camera perception in closed loop, against the true row's geometry.

Runs ``CropRowEnv(feature_source=..., image_size=(640, 480), split="test")``
(``--split train`` for tuning) for each feature source in ``--sources``
(``perception``: the per-frame detector, ``tracked``: the detector inside the
Kalman-filter tracker), driven by a baseline controller (UVC by
default) on each scenario's test fields, and at every NEW camera frame compares the
measured features with the true ones (both in the true camera's 640x480 pixels; the
detector itself only knows the scenario's nominal, possibly miscalibrated, camera):

* |x_v err|, |y_v err|, |theta_v err| (median and 95th percentile) over the frames where
  both are valid and P lies on the same border;
* how often the borders disagree (both valid);
* the detection rate while the row is in view (true valid), false detections
  (measured valid while the true row is not in view) and the longest run of consecutive
  false detections (a false-valid streak).

    python experiments/perception_accuracy.py --scenarios nominal paper sparse --seeds 3 \
        --duration 20 --sources perception tracked
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import crowrow_env  # noqa: E402, F401
from crowrow_env.study.evaluation import make_policy  # noqa: E402
from crowrow_env.vision.camera import LineFeatures  # noqa: E402
from crowrow_env.vision.perception import RowDetector  # noqa: E402
from crowrow_env.vision.tracking import RowTracker  # noqa: E402

BORDERS = ("bottom", "left", "right")


def plant_line(u: Any) -> LineFeatures:
    """Features (true camera) of the least-squares line through the bases of the
    followed row's plants whose base is in view: what a perfect detector of the plants
    would measure; its distance to the true row is the field's own scatter."""
    pl, fld, cam = u.field.plants, u.field, u.camera
    sel = pl.row == fld.followed_row
    X = np.stack([pl.x[sel], pl.y[sel], pl.z[sel]], axis=1)
    c, R = u.plant.camera_pose(cam)
    pc = (X - c) @ np.asarray(R).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uu, vv = cam.fx * pc[:, 0] / pc[:, 2], cam.fy * pc[:, 1] / pc[:, 2]
    vis = (pc[:, 2] > 0.1) & (np.abs(uu) < cam.W / 2) & (np.abs(vv) < cam.H / 2)
    P = X[vis]
    if len(P) < 3:
        return LineFeatures(0.0, 0.0, 0.0, "none", False)
    # rows run along x in the straight scenarios measured here (y = a x + b)
    a, b = np.linalg.lstsq(np.c_[P[:, 0], np.ones(len(P))], P[:, 1], rcond=None)[0]
    return cam.line_features_3d(c, R, np.array([0.0, b, 0.0]), np.array([1.0, a, 0.0]))


def _frames(env: Any, policy: str, seed: int, duration: float, render_scale: float | None,
            true_camera: bool = False) -> list[tuple[LineFeatures, LineFeatures, LineFeatures]]:
    """(true, measured, plant-line) features at every camera frame of one episode;
    ``true_camera``: the detector believes the true camera, not the scenario's nominal
    (possibly miscalibrated) one: an experiment, not the env's behaviour."""
    u = env.unwrapped
    log: list[tuple[LineFeatures, LineFeatures, LineFeatures]] = []
    orig = u._frame

    def frame(pose: Any) -> None:  # record each camera frame as the env takes it
        orig(pose)
        log.append((u._true, u._meas, plant_line(u)))

    u._frame = frame
    try:
        obs, _ = env.reset(seed=seed)
        if render_scale is not None:
            u._renderer.set_render_scale(render_scale)
        if true_camera:
            W, H = u.image_size
            inner = getattr(u.sensor.detector, "detector", u.sensor.detector)
            det = RowDetector(camera=u.camera.with_resolution(W, H),
                              plant_height=inner.plant_height)
            u.sensor.detector = RowTracker(detector=det) if u.feature_source == "tracked" else det
            u.sensor.detector.seed_track(u._to_image(u._true))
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


def _errors(pairs: list[tuple[LineFeatures, LineFeatures]]) -> tuple[NDArray, int, int]:
    """|errors| (N, 3) of (reference, measured) pairs valid on the same border, and the
    counts of both-valid pairs and of those on different borders."""
    errs, both, disagree = [], 0, 0
    for t, m in pairs:
        if not (t.valid and m.valid):
            continue
        both += 1
        if t.border != m.border:
            disagree += 1
            continue
        dth = (m.theta_v - t.theta_v + np.pi) % (2 * np.pi) - np.pi
        errs.append([abs(m.x_v - t.x_v), abs(m.y_v - t.y_v), abs(dth)])
    return np.array(errs).reshape(-1, 3), both, disagree


def summarise(log: list[tuple[LineFeatures, LineFeatures, LineFeatures]]) -> dict[str, Any]:
    """Error statistics of (true, measured, plant-line) triples (module docstring)."""
    in_view = sum(t.valid for t, _, _ in log)
    hits = sum(t.valid and m.valid for t, m, _ in log)
    out_view = len(log) - in_view
    false_pos = sum((not t.valid) and m.valid for t, m, _ in log)
    streak = run = 0
    for t, m, _ in log:
        run = run + 1 if (not t.valid) and m.valid else 0
        streak = max(streak, run)
    e, both, disagree = _errors([(t, m) for t, m, _ in log])
    ep, _, _ = _errors([(pl, m) for _, m, pl in log])  # measured vs the plants' line
    es, _, _ = _errors([(t, pl) for t, _, pl in log])  # the plants' line vs the row

    def stats(x: NDArray) -> tuple[NDArray, NDArray]:
        if len(x) == 0:
            return np.full(3, np.nan), np.full(3, np.nan)
        return np.median(x, 0), np.percentile(x, 95, 0)

    return {"frames": len(log), "in_view": in_view, "rate": hits / max(in_view, 1),
            "false": false_pos, "out_view": out_view, "streak": streak,
            "disagree": disagree / max(both, 1),
            "true": stats(e), "plants": stats(ep), "scatter": stats(es),
            "col_frac": sum(t.valid and t.border != "bottom" for t, _, _ in log)
            / max(in_view, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["nominal", "paper"])
    ap.add_argument("--seeds", type=int, default=3, help="first N seeds of --split")
    from crowrow_env.env import DYNAMICS, FEATURE_SOURCES, SPLITS

    ap.add_argument("--split", default="test", choices=[s for s in SPLITS if s],
                    help="the seed range: test (the default) or train (for tuning)")
    ap.add_argument("--duration", type=float, default=20.0, help="s per episode")
    ap.add_argument("--policy", default="baselines.uvc:UVC")
    ap.add_argument("--dynamics", default="pybullet", choices=list(DYNAMICS))
    ap.add_argument("--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    ap.add_argument("--render-scale", type=float, default=None,
                    help="override the Renderer's default render_scale")
    ap.add_argument("--sources", nargs="+", default=["perception", "tracked"],
                    choices=[k for k, c in FEATURE_SOURCES.items() if c.needs_image],
                    help="feature sources to compare")
    ap.add_argument("--true-camera", action="store_true",
                    help="experiment: the detector believes the true camera")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rows = []
    for name in args.scenarios:
        for source in args.sources:
            env = gym.make("crowrow_env:CropRow-v0", scenario=name, feature_source=source,
                           image_size=tuple(args.size), split=args.split, dynamics=args.dynamics)
            t0 = time.perf_counter()
            log: list[tuple[LineFeatures, LineFeatures, LineFeatures]] = []
            for seed in range(args.seeds):
                log += _frames(env, args.policy, seed, args.duration, args.render_scale,
                               args.true_camera)
            env.close()
            r = summarise(log)
            r["wall"] = time.perf_counter() - t0
            rows.append((f"{name} | {source}", r))
    W, H = args.size
    who = "the TRUE camera" if args.true_camera else "the nominal camera"
    print(f"Perception accuracy at {W}x{H} (detector believes {who}), {args.policy}, "
          f"{args.dynamics}, first "
          f"{args.seeds} {args.split} seeds x {args.duration:g} s; errors in the true camera's "
          "640x480 px (P on the same border)\n")
    print("| scenario | source | frames | detection (true valid) | false det. (longest run) "
          "| border disagree "
          "| |x_v| med / p95 px | |y_v| med / p95 px | |θ_v| med / p95 rad | P on column |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, r in rows:
        (med, p95) = r["true"]
        print(f"| {name} | {r['frames']} | {100 * r['rate']:.2f}% of {r['in_view']} "
              f"| {r['false']} of {r['out_view']} ({r['streak']}) "
              f"| {100 * r['disagree']:.2f}% "
              f"| {med[0]:.2f} / {p95[0]:.2f} | {med[1]:.2f} / {p95[1]:.2f} "
              f"| {med[2]:.4f} / {p95[2]:.4f} | {100 * r['col_frac']:.1f}% |")
    print("\nSame statistics against the least-squares line of the visible plant bases "
          "(perception error proper), and of that line against the true row (the field's "
          "own scatter: a floor for any per-frame detector):\n")
    print("| scenario | source | vs plants: |x_v| med / p95 px | |θ_v| med / p95 rad "
          "| plants vs row: |x_v| med / p95 px | |θ_v| med / p95 rad |")
    print("|---|---|---|---|---|---|")
    for name, r in rows:
        (pm, pp), (sm, sp) = r["plants"], r["scatter"]
        print(f"| {name} | {pm[0]:.2f} / {pp[0]:.2f} | {pm[2]:.4f} / {pp[2]:.4f} "
              f"| {sm[0]:.2f} / {sp[0]:.2f} | {sm[2]:.4f} / {sp[2]:.4f} |")
    print("\nwall time: " + ", ".join(f"{n.replace(' | ', ' ')} {r['wall']:.0f} s"
                                     for n, r in rows))


if __name__ == "__main__":
    main()
