"""The tracker inside the closed loop: one Table I episode with every frame's filter state.

Runs ``CropRow-v0`` as ``crowrow reproduce`` does (``paper``, PyBullet, 640x480 unless
``--size``, the nominal camera miscalibrated: ``miscalibrate: belief``), driven by
``--policy`` (default rIBVS) for ``--duration`` s of the absolute reset seed ``--seed``
(Table I's are 1,000,000 to 1,000,004), and records at every camera frame:

* the true features, the tracker's output and the per-frame fit it was given (x_v px,
  theta_v rad, in the 640x480 feature frame);
* the filter: the prior and posterior (d, phi) in the nominal camera's ground frame, the
  measurement z, the innovation, its squared Mahalanobis distance (NIS), the Kalman gain
  K, whether it was accepted or gated, the re-acquisitions and losses, the coasted
  distance;
* the odometry of the frame (t_x, t_y, dtheta) against the robot's true motion between the
  frames, and the true line mapped into the nominal camera's ground frame (the true image
  line through the nominal homography, the state the filter should hold).

Prints the episode's second-half MAD of omega (``steady_mad_omega``, the Table I figure),
the false-valid frames (the row out of the true image, reported valid) and their longest
run, and a table per ``--window`` s: MAD of omega, median error of P along its border
(x_v on the bottom row, y_v on a side column) of the tracker and of the per-frame fit, the
share of gated frames, mean NIS, the Kalman gains K[1,1] and K[0,0], the odometry's yaw
against the true yaw change (the slope of a fit through the origin), the filter's delay
behind the measurements (the lag, in frames, that best aligns the filter's x_v with the
per-frame fit's), the re-acquisitions and losses, and the mean weave level rho (rad/s)
and hand-over w (:meth:`~crowrow_env.vision.tracking.RowTracker.handover`). ``--npz``
saves every record.

``--kwargs`` sets :class:`~crowrow_env.vision.tracking.RowTracker` parameters (JSON);
``--odometry true`` feeds the tracker the robot's true motion between frames instead of
the wheel odometry (an experiment: it removes wheel slip); ``--true-camera`` lets the
detector and the tracker believe the true camera (an experiment, the controller still
believes the miscalibrated one); ``--omega`` replaces the policy by a constant yaw rate
(rad/s) that turns the robot away from the row, so the row truly leaves the image.

    python experiments/tracker_closed_loop.py --seed 1000003 --duration 60
    python experiments/tracker_closed_loop.py --seed 1000003 --duration 60 --odometry true
    python experiments/tracker_closed_loop.py --seed 1000003 --duration 60 --source geometry
    python experiments/tracker_closed_loop.py --seed 1000000 --duration 6 --omega -0.8 \
        [--source perception]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: E402, F401
from crowrow_env.study.evaluation import make_policy  # noqa: E402
from crowrow_env.study.metrics import episode_metrics  # noqa: E402
from crowrow_env.study.trace import TraceRecorder  # noqa: E402
from crowrow_env.vision.camera import LineFeatures  # noqa: E402
from crowrow_env.vision.ground import apply_homography  # noqa: E402
from crowrow_env.vision.perception import RowDetector  # noqa: E402
from crowrow_env.vision.tracking import RowTracker  # noqa: E402

FIELDS = ("t", "x", "y", "yaw", "true_valid", "true_x_v", "true_y_v", "true_theta_v", "true_bottom",
          "out_valid", "out_x_v", "out_y_v", "out_theta_v", "out_bottom",
          "det_valid", "det_x_v", "det_y_v", "det_theta_v", "det_bottom",
          "odo_tx", "odo_ty", "odo_dth", "true_tx", "true_ty", "true_dth",
          "prior_d", "prior_phi", "post_d", "post_phi", "z_d", "z_phi",
          "truth_d", "truth_phi", "nis", "K_dd", "K_pp", "R_dd", "R_pp", "P_dd", "P_pp",
          "measured", "accepted", "reacquired", "lost", "coast", "weave", "handover")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _ground_line(trk: RowTracker, f: LineFeatures, W: int, H: int) -> tuple[float, float]:
    """(d, phi) of the image line of features ``f`` (image px) through the tracker's
    nominal ground homography; NaN if invalid."""
    if not f.valid:
        return math.nan, math.nan
    p = np.array([f.x_v, f.y_v])
    u = np.array([math.sin(f.theta_v), -math.cos(f.theta_v)])
    G, _ = trk._homographies(W, H)
    g = apply_homography(G, np.vstack([p, p + 20.0 * u]))
    if not np.all(np.isfinite(g)):
        return math.nan, math.nan
    e = g[1] - g[0]
    phi = (math.atan2(e[1], e[0]) + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    return -math.sin(phi) * g[0, 0] + math.cos(phi) * g[0, 1], phi


def instrument(env: gym.Env, source: str, kwargs: dict, odometry: str,
               true_camera: bool) -> list[dict]:
    """Replace the env's detector (after reset) by an instrumented one; the records."""
    u = env.unwrapped
    W, H = u.image_size
    log: list[dict] = []
    rec: dict = {}
    if source == "tracked":
        det = u.sensor.detector.detector
        if true_camera:
            det = RowDetector(camera=u.camera.with_resolution(W, H),
                              plant_height=det.plant_height)
        trk = RowTracker(detector=det, **kwargs)
        u.sensor.detector = trk
        orig_update, orig_lose, orig_detect = trk._update, trk._lose, det.detect
        orig_predict = trk._predict

        def predict() -> None:
            rec["odo"] = list(trk._odo)
            orig_predict()
            rec["prior"] = None if trk.x is None else (trk.x.copy(), trk.P.copy())

        def update(z: np.ndarray, R: np.ndarray) -> bool:
            prior = None if trk.x is None else (trk.x.copy(), trk.P.copy())
            rej = trk._rejected
            ok = orig_update(z, R)
            rec.update(z=z.copy(), R=R.copy())
            if prior is not None:
                x0, P0 = prior
                r = np.array([z[0] - x0[0], _wrap(z[1] - x0[1])])
                S = P0 + R
                rec["nis"] = float(r @ np.linalg.solve(S, r))
                rec["K"] = P0 @ np.linalg.inv(S)
                rec["reacquired"] = ok and rej + 1 >= trk.reacquire_after and \
                    rec["nis"] > trk.gate_chi2
            rec["accepted"] = ok
            return ok

        def lose() -> None:
            rec["lost"] = True
            orig_lose()

        def detect(rgb: np.ndarray) -> LineFeatures:
            f = orig_detect(rgb)
            rec["det"] = f
            return f

        trk._predict, trk._update, trk._lose, det.detect = predict, update, lose, detect
    else:
        trk = None
    orig_frame = u._frame
    last_pose: list = []

    def frame(pose: tuple) -> None:
        rec.clear()
        p = np.asarray(pose, float)
        if odometry == "true" and trk is not None and last_pose:
            x0, y0, th0 = last_pose[0]
            dx, dy = p[0] - x0, p[1] - y0
            c, s = math.cos(th0), math.sin(th0)
            trk._odo = [c * dx + s * dy, -s * dx + c * dy, _wrap(p[2] - th0)]
        if last_pose:
            x0, y0, th0 = last_pose[0]
            dx, dy = p[0] - x0, p[1] - y0
            c, s = math.cos(th0), math.sin(th0)
            true_motion = (c * dx + s * dy, -s * dx + c * dy, _wrap(p[2] - th0))
        else:
            true_motion = (math.nan,) * 3
        orig_frame(pose)
        last_pose[:] = [p[:3].copy()]
        tr, out = u._true, u._meas
        row = dict.fromkeys(FIELDS, math.nan)
        row.update(t=u.t, x=p[0], y=p[1], yaw=p[2],
                   true_valid=tr.valid, true_x_v=tr.x_v, true_y_v=tr.y_v, true_theta_v=tr.theta_v,
                   true_bottom=tr.border == "bottom",
                   out_valid=out.valid, out_x_v=out.x_v, out_y_v=out.y_v, out_theta_v=out.theta_v,
                   out_bottom=out.border == "bottom",
                   true_tx=true_motion[0], true_ty=true_motion[1], true_dth=true_motion[2],
                   measured=False, accepted=False, reacquired=False, lost=False)
        if trk is not None:
            f = rec.get("det")
            sc = u.camera.W / W  # image px -> the 640x480 feature frame
            if f is not None:
                row.update(det_valid=f.valid, det_x_v=f.x_v * sc, det_y_v=f.y_v * sc,
                           det_theta_v=f.theta_v,
                           det_bottom=f.border == "bottom", measured="z" in rec)
            if "odo" in rec:
                row.update(odo_tx=rec["odo"][0], odo_ty=rec["odo"][1], odo_dth=rec["odo"][2])
            if rec.get("prior") is not None:
                row.update(prior_d=rec["prior"][0][0], prior_phi=rec["prior"][0][1],
                           P_dd=rec["prior"][1][0, 0], P_pp=rec["prior"][1][1, 1])
            if trk.x is not None:
                row.update(post_d=trk.x[0], post_phi=trk.x[1])
            if "z" in rec:
                row.update(z_d=rec["z"][0], z_phi=rec["z"][1], R_dd=rec["R"][0, 0],
                           R_pp=rec["R"][1, 1], accepted=rec["accepted"])
            if "nis" in rec:
                row.update(nis=rec["nis"], K_dd=rec["K"][0, 0], K_pp=rec["K"][1, 1],
                           reacquired=rec["reacquired"])
            row.update(lost=rec.get("lost", False), coast=trk._coast, weave=trk.weave,
                       handover=trk.handover())
            scaled = LineFeatures(tr.x_v / sc, tr.y_v / sc, tr.theta_v, tr.border, tr.valid)
            row["truth_d"], row["truth_phi"] = _ground_line(trk, scaled, W, H)
        log.append(row)

    u._frame = frame
    return log


class ConstantOmega:
    """A policy that turns at a constant yaw rate (rad/s), e.g. away from the row, so
    that the row truly leaves the image (SB3's ``predict`` signature)."""

    def __init__(self, omega: float) -> None:
        self.omega = float(omega)

    def predict(self, obs: object, state: object = None, episode_start: object = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.array([self.omega], np.float32), None


def false_valid(rows: dict[str, np.ndarray]) -> tuple[int, int, int]:
    """(frames with the row out of view, of them reported valid, the longest run of
    consecutive such false-valid frames)."""
    out = rows["true_valid"] == 0
    fv = out & (rows["out_valid"] > 0)
    longest = run = 0
    for f in fv:
        run = run + 1 if f else 0
        longest = max(longest, run)
    return int(out.sum()), int(fv.sum()), longest


def _lag_frames(a: np.ndarray, b: np.ndarray, max_lag: int = 15) -> int:
    """The delay k (frames) of ``a`` behind ``b`` that minimises mean (a[t] - b[t-k])^2."""
    best, arg = math.inf, 0
    for k in range(min(max_lag, len(a) - 10) + 1):
        x, y = a[k:], b[:len(b) - k]
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() < 10:
            continue
        e = float(np.mean((x[ok] - y[ok]) ** 2))
        if e < best:
            best, arg = e, k
    return arg


def summarise(rows: dict[str, np.ndarray], omega_t: np.ndarray, omega: np.ndarray,
              window: float, duration: float) -> None:
    """Print the per-window table (module docstring)."""
    t = rows["t"]
    same = (rows["true_valid"] > 0) & (rows["out_valid"] > 0) & \
        (rows["true_bottom"] == rows["out_bottom"])
    def along(src: str) -> np.ndarray:  # P's error along its border (x_v or y_v)
        return np.where(rows["true_bottom"] > 0, rows[f"{src}_x_v"] - rows["true_x_v"],
                        rows[f"{src}_y_v"] - rows["true_y_v"])

    e_out = np.where(same, np.abs(along("out")), np.nan)
    dsame = (rows["true_valid"] > 0) & (rows["det_valid"] > 0) & \
        (rows["true_bottom"] == rows["det_bottom"])
    e_det = np.where(dsame, np.abs(along("det")), np.nan)
    print(f"{'window s':>10} {'MAD om':>7} {'|eP| trk':>8} {'|eP| det':>8} {'gated':>6} "
          f"{'NIS':>6} {'K_pp':>5} {'K_dd':>5} {'odo/true yaw':>12} {'lag fr':>6} "
          f"{'reacq':>5} {'lost':>4} {'rho':>5} {'w':>5}")
    edges = np.arange(0.0, duration + 1e-9, window)
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t > a) & (t <= b)
        mo = (omega_t > a) & (omega_t <= b)
        if not m.any():
            continue
        om = omega[mo]
        mad = float(np.mean(np.abs(om - np.mean(om)))) if om.size else math.nan
        meas = m & (rows["measured"] > 0)
        gated = float(np.mean(rows["accepted"][meas] == 0)) if meas.any() else math.nan
        od, td = rows["odo_dth"][m], rows["true_dth"][m]
        ok = np.isfinite(od) & np.isfinite(td)
        ratio = float(od[ok] @ td[ok] / max(td[ok] @ td[ok], 1e-12)) if ok.any() else math.nan
        lag = _lag_frames(rows["out_x_v"][m], rows["det_x_v"][m])
        print(f"{a:4.0f}-{b:<5.0f} {mad:7.4f} {np.nanmedian(e_out[m]):8.2f} "
              f"{np.nanmedian(e_det[m]):8.2f} {gated:6.1%} {np.nanmean(rows['nis'][m]):6.2f} "
              f"{np.nanmean(rows['K_pp'][m]):5.2f} {np.nanmean(rows['K_dd'][m]):5.2f} "
              f"{ratio:12.3f} {lag:6d} {int(np.nansum(rows['reacquired'][m])):5d} "
              f"{int(np.nansum(rows['lost'][m])):4d} {np.nanmean(rows['weave'][m]):5.3f} "
              f"{np.nanmean(rows['handover'][m]):5.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1_000_003, help="absolute reset seed")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--policy", default="baselines:RIBVS")
    ap.add_argument("--duration", type=float, default=60.0, help="s")
    from crowrow_env.env import FEATURE_SOURCES

    ap.add_argument("--source", default="tracked",
                    choices=list(FEATURE_SOURCES))
    ap.add_argument("--kwargs", default="{}", help="RowTracker parameters (JSON)")
    ap.add_argument("--odometry", default="wheels", choices=["wheels", "true"])
    ap.add_argument("--true-camera", action="store_true")
    ap.add_argument("--omega", type=float, default=None,
                    help="drive at this constant yaw rate (rad/s) instead of --policy")
    ap.add_argument("--size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    ap.add_argument("--window", type=float, default=5.0, help="s per table row")
    ap.add_argument("--npz", type=Path, default=None, help="save the records here")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    t0 = time.perf_counter()
    env = gym.make("crowrow_env:CropRow-v0", scenario=args.scenario,
                   scenario_overrides={"miscalibrate": "belief",
                                       "duration": float(args.duration)},
                   feature_source=args.source, image_size=tuple(args.size), dynamics="pybullet")
    u = env.unwrapped
    obs, _ = env.reset(seed=args.seed)
    log = instrument(env, args.source, json.loads(args.kwargs), args.odometry,
                     args.true_camera)
    if args.source != "geometry":
        u.sensor.detector.seed_track(u._to_image(u._true))
    pol = ConstantOmega(args.omega) if args.omega is not None else make_policy(args.policy, env)
    recorder = TraceRecorder()
    start, done = np.array([True]), False
    info: dict = {}
    while not done:
        a, _ = pol.predict(obs, None, start, True)
        start = np.array([False])
        obs, _, term, trunc, info = env.step(np.asarray(a, np.float32).reshape(-1))
        recorder.add(info["t"], info["pose"], info)
        done = term or trunc
    trace = recorder.arrays()
    trace["is_success"] = np.array([float(info.get("is_success", False))])
    trace["terminated"] = np.array([float(term)])
    met = episode_metrics(trace, u.camera.H, steady_from=0.5 * u.scenario.duration)
    nom, true = u.nominal_camera, u.camera
    k = getattr(u.sensor.detector, "k", None)
    env.close()
    print(f"{args.scenario} seed {args.seed}, {args.duration:g} s, {args.policy}, "
          f"{args.source}, odometry {args.odometry}, kwargs {args.kwargs}, "
          f"lag {u.lag:.3f} s; nominal/true camera: "
          + ", ".join(f"{n} {getattr(nom, n) / getattr(true, n):.3f}"
                      for n in ("f", "alpha_x", "alpha_y", "t_x", "t_z", "psi"))
          + f"; {time.perf_counter() - t0:.0f} s")
    print(f"steady_mad_omega {met['steady_mad_omega']:.4f} rad/s, steady_rmse_x_v "
          f"{met['steady_rmse_x_v']:.2f} px, terminated {bool(term)}"
          + ("" if k is None else f"; motion scales (k_d, k_phi) at the end {k[0]:.3f}, "
             f"{k[1]:.3f}"))
    rows = {k: np.array([r[k] for r in log], dtype=float) for k in FIELDS}
    n_out, n_fv, longest = false_valid(rows)
    print(f"frames {len(log)}; row out of view on {n_out}, reported valid on {n_fv} of them "
          f"(longest false-valid run {longest} frames)")
    summarise(rows, trace["t"], trace["omega"], args.window, args.duration)
    if args.npz is not None:
        np.savez_compressed(args.npz, omega_t=trace["t"], omega_trace=trace["omega"], **rows)


if __name__ == "__main__":
    main()
