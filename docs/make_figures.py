"""Draw the README's picture: a rendered camera frame with the detected row line, beside
the top-down view of the field.

Command (from the repository root, about 10 s on one core)::

    python docs/make_figures.py            # writes docs/images/frame_topdown.png

rIBVS drives the ``paper`` scenario (kinematic plant, geometry features, test seed
1,000,000) for ``--time`` seconds, so that the robot has left its start outside the field
and follows the left edge row. At that pose the script then

* renders the 640x480 camera view with :class:`crowrow_env.vision.render.Renderer`,
* runs :class:`crowrow_env.vision.perception.RowDetector` on it (believing the
  episode's nominal, 20%-miscalibrated camera, its RoI seeded on the followed row as in
  the env), and draws the detected line and P (red), the true line and P (cyan) and the
  RoI (yellow) with :func:`crowrow_env.vision.perception.draw_overlay`,
* draws the top-down view with :func:`crowrow_env.vision.topdown.top_down`: rows, plants
  (crushed ones red) and the trajectory so far (yellow),

and lays the two out side by side with matplotlib.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import crowrow_env  # noqa: E402, F401  (registers the env ids)
from baselines import RIBVS  # noqa: E402
from crowrow_env.vision.perception import RowDetector, draw_overlay  # noqa: E402
from crowrow_env.vision.render import Appearance, Renderer  # noqa: E402
from crowrow_env.vision.topdown import top_down  # noqa: E402

OUT = Path(__file__).resolve().parent / "images" / "frame_topdown.png"


def drive(seed: int, t_end: float) -> tuple[object, np.ndarray, np.ndarray, dict]:
    """Run rIBVS on kinematic ``paper`` for ``t_end`` s; return the env, the pose (x, y,
    theta), the (N, 2) trajectory and the last ``info``."""
    env = gym.make("crowrow_env:CropRowPaper-v0", dynamics="kinematic")
    obs, info = env.reset(seed=seed)
    policy = RIBVS.from_env(env.unwrapped)
    trajectory = [info["pose"][:2]]
    start = True
    while info["t"] < t_end:
        action, _ = policy.predict(obs, episode_start=start)
        obs, _, terminated, truncated, info = env.step(action)
        start = False
        trajectory.append(info["pose"][:2])
        if terminated or truncated:
            break
    return env, np.asarray(info["pose"], float), np.asarray(trajectory, float), info


def camera_panel(env: object, pose: np.ndarray) -> tuple[np.ndarray, dict]:
    """The 640x480 camera frame at ``pose`` with the detected and the true row line."""
    base = env.unwrapped
    field, camera = base.field, base.camera
    renderer = Renderer(field, camera, Appearance())
    try:
        rgb = renderer.render_pose(pose)
    finally:
        renderer.close()
    p, d = field.row_line(pose, t_x=camera.t_x)
    true = camera.line_features(pose, p, d)
    detector = RowDetector(camera=base.nominal_camera,
                           plant_height=0.5 * base.scenario.field.plant_height)
    detector.seed_track(true)  # assumption A2: the RoI starts on the followed row
    measured = detector.detect(rgb)
    image = draw_overlay(rgb, measured, true, roi=detector.debug.roi)
    numbers = {"measured": measured, "true": true,
               "confidence": detector.debug.confidence}
    return image, numbers


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1_000_000, help="reset seed (default %(default)s)")
    ap.add_argument("--time", type=float, default=8.0,
                    help="seconds of rIBVS driving before the frame (default %(default)s)")
    ap.add_argument("--out", type=Path, default=OUT, help="PNG to write (default %(default)s)")
    args = ap.parse_args(argv)
    if not args.time > 0:
        ap.error(f"--time must be > 0, got {args.time}")

    env, pose, trajectory, info = drive(args.seed, args.time)
    try:
        cam_img, numbers = camera_panel(env, pose)
        x, y, _ = pose
        top = top_down(env.unwrapped.field, trajectory, W=300, H=480,
                       window=(x - 13.0, x + 3.0, y - 5.0, y + 5.0))
    finally:
        env.close()

    fig, (ax_cam, ax_top) = plt.subplots(
        1, 2, figsize=(11.0, 4.5), gridspec_kw={"width_ratios": [640 / 480, 300 / 480]})
    ax_cam.imshow(cam_img)
    m, t = numbers["measured"], numbers["true"]
    ax_cam.set_title(
        "Camera view, 640×480: detected line and P (red), true (cyan), RoI (yellow)\n"
        f"detected x_v = {m.x_v:.1f} px, θ_v = {m.theta_v:.3f} rad;  "
        f"true x_v = {t.x_v:.1f} px, θ_v = {t.theta_v:.3f} rad", fontsize=9)
    ax_top.imshow(top)
    ax_top.set_title("Top-down, 16 m × 10 m: rows, plants,\ntrajectory (yellow), robot (white)",
                     fontsize=9)
    for ax in (ax_cam, ax_top):
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"paper scenario, test seed {args.seed}, rIBVS at t = {info['t']:.1f} s "
                 f"(cross-track {info['cross_track_error'] * 100:+.1f} cm)", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}")
    return args.out


if __name__ == "__main__":
    main()
