"""Tests of crowrow_env.vision.tracking.RowTracker on synthetic frames (tests/synthetic.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowrow_env.vision.camera import CameraModel, LineFeatures
from crowrow_env.vision.perception import RowDetector
from crowrow_env.vision.tracking import RowTracker
from tests.synthetic import FieldSpec, render_synthetic

SYN_H = 0.04  # effective height of the synthetic sphere plants (tests/vision/test_perception.py)
W, H = 160, 120


def _tracker(**kw: float) -> RowTracker:
    cam = CameraModel().with_resolution(W, H)
    return RowTracker(detector=RowDetector(camera=cam, plant_height=SYN_H), **kw)


def _drive(trk: RowTracker, pose: tuple[float, float, float], v: float, omega: float,
           n: int = 3, dt: float = 0.01) -> tuple[float, float, float]:
    """Move the (unicycle) robot n control steps, feeding the odometry; the new pose."""
    x, y, th = pose
    for _ in range(n):
        trk.odometry(v, omega, dt)
        a = th + 0.5 * omega * dt
        x, y, th = x + v * dt * math.cos(a), y + v * dt * math.sin(a), th + omega * dt
    return x, y, th


def test_prediction_moves_the_line_with_the_robot() -> None:
    """A fixed line seen from the moved robot: phi' = phi - dtheta, d' = d - n . t."""
    trk = _tracker()
    trk.x, trk.P = np.array([0.2, 0.0]), np.eye(2) * 1e-4
    trk.odometry(1.0, 0.0, 1.0)  # 1 m straight ahead: offset unchanged
    trk._predict()
    assert trk.x == pytest.approx([0.2, 0.0], abs=1e-12)
    trk.odometry(0.0, 0.1, 1.0)  # turn left by 0.1 rad on the spot
    trk._predict()
    assert trk.x == pytest.approx([0.2, -0.1], abs=1e-12)
    trk.x = np.array([0.2, 0.0])
    trk._odo = [0.0, 0.05, 0.0]  # 5 cm to the left: the row is 5 cm nearer
    trk._predict()
    assert trk.x[0] == pytest.approx(0.15, abs=1e-12)
    assert trk.P[0, 0] > 1e-4  # the uncertainty grew with the motion


def test_round_trip_features() -> None:
    """The ground line of a detected image line, imaged again, gives the same features."""
    rng = np.random.default_rng(0)
    trk = _tracker()
    cam = trk.detector.camera
    img, truth = render_synthetic(cam, (0.0, 0.1, 0.05), rng, FieldSpec())
    f = trk.track(img)
    m = trk.detector.detect(img)  # the per-frame fit of the same frame (track mode)
    assert f.valid and m.valid and truth.valid
    assert f.x_v == pytest.approx(m.x_v, abs=0.05)
    assert f.theta_v == pytest.approx(m.theta_v, abs=1e-3)


def test_tracking_beats_per_frame_and_coasts_through_a_gap() -> None:
    """Over a straight, laterally scattered row the filtered x_v error is below the
    per-frame error; through a 0.5 m gap (blank frames) it stays valid and close; after
    more than max_coast_m without plants it reports the row lost."""
    rng = np.random.default_rng(4)
    spec = FieldSpec(lateral_jitter=0.04, weeds_per_m2=0.0, plant_spacing=0.15)
    trk = _tracker()
    det = RowDetector(camera=trk.detector.camera, plant_height=SYN_H)
    pose = (0.0, 0.12, -0.05)
    e_trk, e_det = [], []
    for k in range(45):
        img, truth = render_synthetic(det.camera, pose, rng, spec)
        f, m = trk.track(img), det.detect(img)
        assert f.valid and truth.valid
        if k >= 15:
            e_trk.append(abs(f.x_v - truth.x_v))
            e_det.append(abs(m.x_v - truth.x_v))
        pose = _drive(trk, pose, 1.5, 0.15 * math.sin(0.2 * k))
    assert np.median(e_trk) < 0.8 * np.median(e_det)
    # a gap: soil only for 0.5 m (plants removed from the whole view)
    soil = dict(vars(spec))
    soil.update(gaps=[(-100.0, 100.0)])
    blank = FieldSpec(**soil)
    for _ in range(10):
        pose = _drive(trk, pose, 1.5, 0.0)
        img, truth = render_synthetic(det.camera, pose, rng, blank)
        f = trk.track(img)
        assert f.valid and abs(f.x_v - truth.x_v) < 3.0
    for _ in range(15):  # another 0.7 m: more than max_coast_m (1 m) without plants
        pose = _drive(trk, pose, 1.5, 0.0)
        img, _ = render_synthetic(det.camera, pose, rng, blank)
        f = trk.track(img)
    assert not f.valid and trk.x is None


def test_outlier_is_gated() -> None:
    """A frame whose row jumps 0.25 m sideways (odometry says straight) is rejected and
    the output stays on the prediction; a persistent jump is re-acquired."""
    rng = np.random.default_rng(5)
    spec = FieldSpec(weeds_per_m2=0.0)
    trk = _tracker(reacquire_after=3)
    cam = trk.detector.camera
    pose = (0.0, 0.05, 0.0)
    for _ in range(20):
        img, truth = render_synthetic(cam, pose, rng, spec)
        f = trk.track(img)
        pose = _drive(trk, pose, 1.5, 0.0)
    assert trk.accepted
    jumped = (pose[0], pose[1] + 0.25, pose[2])
    img, _ = render_synthetic(cam, jumped, rng, spec)
    _, truth = render_synthetic(cam, pose, rng, spec)
    f = trk.track(img)
    assert not trk.accepted and f.valid and abs(f.x_v - truth.x_v) < 3.0
    for _ in range(2):
        jumped = _drive(trk, jumped, 1.5, 0.0)
        img, jt = render_synthetic(cam, jumped, rng, spec)
        f = trk.track(img)
    assert trk.accepted and abs(f.x_v - jt.x_v) < 5.0  # re-acquired after 3 rejections


@pytest.mark.parametrize(("t_z", "psi"), [(1.2, 0.85), (0.8, 1.15)])
def test_a_miscalibrated_camera_does_not_make_the_filter_lag(t_z: float, psi: float) -> None:
    """The robot drives toward the row at 0.3 rad; the tracker believes a camera 20%
    off in height and 15% off in tilt, so the odometry predicts the wrong motion of the
    line in its ground frame. The filter must follow the measurements there (the
    predicted motion's own noise, q_motion and q_turn), not lag behind them: with the
    odometry trusted as exact its x_v error reached 3.6 and 6.2 px (per-frame detector:
    2.1 and 0.9 px)."""
    import dataclasses

    rng = np.random.default_rng(3)
    true = CameraModel().with_resolution(W, H)
    believed = dataclasses.replace(true, t_z=true.t_z * t_z, psi=true.psi * psi)
    trk = RowTracker(detector=RowDetector(camera=believed, plant_height=SYN_H))
    spec = FieldSpec(weeds_per_m2=0.0, lateral_jitter=0.0, noise_sigma=2.0,
                     neighbour_rows=())
    pose = (0.0, 0.35, -0.3)
    trk.seed_track(render_synthetic(true, pose, rng, spec)[1])
    errors = []
    for _ in range(25):  # 1.1 m, from 0.35 m beside the row to 0.02 m
        img, truth = render_synthetic(true, pose, rng, spec)
        f = trk.track(img)
        assert f.valid and truth.valid and f.border == truth.border
        errors.append(abs(f.x_v - truth.x_v))
        pose = _drive(trk, pose, 1.5, 0.0)
    assert max(errors) < 2.0, errors


def _per_frame(trk: RowTracker) -> LineFeatures:
    """The features of the per-frame fit the tracker was given in its last frame."""
    from crowrow_env.vision.perception import features_from_image_line

    p, u = trk.debug.line
    return features_from_image_line(p, u, W, H)


def test_weaving_hands_over_to_the_measurement() -> None:
    """The robot weaves (omega = 0.9 cos(2 pi 0.6 t) rad/s; rIBVS weaved at 0.53 Hz and
    +-0.94 rad/s on Table I's seed 1,000,003, experiments/tracker_closed_loop.py) through
    a camera the tracker believes 20% off in height and 15% in tilt. The odometry's
    prediction of the line is then wrong by a fraction of a large motion, and a filter
    that smooths it lags the row: in closed loop that lag sustained the weave. Once the
    weave level (running RMS yaw rate) passes weave_hi the tracker must report the
    per-frame fit itself (a filter without the hand-over stayed up to 5.5 px off it);
    once the weave has died out it smooths again: its frame-to-frame jitter is below
    half the per-frame fit's."""
    import dataclasses

    rng = np.random.default_rng(7)
    true = CameraModel().with_resolution(W, H)
    believed = dataclasses.replace(true, t_z=true.t_z * 1.2, psi=true.psi * 0.85)
    trk = RowTracker(detector=RowDetector(camera=believed, plant_height=SYN_H))
    spec = FieldSpec(weeds_per_m2=0.0, lateral_jitter=0.03, neighbour_rows=())
    pose = (0.0, 0.05, 0.0)
    trk.seed_track(render_synthetic(true, pose, rng, spec)[1])
    gaps = []
    for k in range(100):  # two periods of the weave (3.3 s)
        img, truth = render_synthetic(true, pose, rng, spec)
        f = trk.track(img)
        assert f.valid and truth.valid
        if k >= 45:
            assert trk.handover() == 1.0
            m = _per_frame(trk)
            gaps.append(max(abs(f.x_v - m.x_v), 100.0 * abs(f.theta_v - m.theta_v)))
        t = k / 30.0
        pose = _drive(trk, pose, 1.5, 0.9 * math.cos(2.0 * math.pi * 0.6 * t))
    assert max(gaps) < 0.3, max(gaps)
    out, fit, err = [], [], []
    for k in range(150):  # 5 s straight: the weave level decays below weave_lo
        img, truth = render_synthetic(true, pose, rng, spec)
        f = trk.track(img)
        assert f.valid and truth.valid
        if k >= 105:
            assert trk.handover() == 0.0
            out.append(f.x_v)
            fit.append(_per_frame(trk).x_v)
            err.append(abs(f.x_v - truth.x_v))
        pose = _drive(trk, pose, 1.5, 0.0)
    jitter = [float(np.std(np.diff(x))) for x in (out, fit)]  # px per frame
    assert jitter[0] < 0.5 * jitter[1], jitter  # smoothing again
    assert max(err) < 3.0, max(err)


@pytest.mark.parametrize("omega", [0.25, -0.8])
def test_a_true_loss_gives_no_false_valid_frames(omega: float) -> None:
    """The robot turns away from the row at a constant yaw rate (0.25 rad/s: below
    weave_lo, the filter coasts; 0.8 rad/s: the hand-over is complete) until the row
    truly leaves the image, with no other row in view: from that frame on the tracker
    reports no row (no false-valid streak), and its track is dropped."""
    rng = np.random.default_rng(11)
    trk = _tracker()
    spec = FieldSpec(weeds_per_m2=0.0, neighbour_rows=())
    pose = (0.0, 0.0, 0.0)
    cam = trk.detector.camera
    trk.seed_track(render_synthetic(cam, pose, rng, spec)[1])
    seen = []
    for _ in range(90 if abs(omega) > 0.5 else 120):
        img, truth = render_synthetic(cam, pose, rng, spec)
        f = trk.track(img)
        seen.append((truth.valid, f.valid))
        pose = _drive(trk, pose, 1.5, omega)
    first = next(k for k, (t, _) in enumerate(seen) if not t)
    assert first > 10 and all(t for t, _ in seen[:first])  # in view, then out for good
    assert all(not t for t, _ in seen[first:])
    assert not any(v for _, v in seen[first:]), [v for _, v in seen[first:]]
    assert trk.x is None
    assert (trk.handover() == 1.0) == (abs(omega) > 0.5)


@pytest.mark.parametrize("omega, rows", [(0.8, (1,)), (-0.8, (-1,)), (0.25, (1, 2))])
def test_a_neighbour_row_coming_into_view_is_not_the_followed_row(omega: float,
                                                                   rows: tuple) -> None:
    """The robot turns off the followed row toward a neighbour row (0.75 m away): once
    the followed row has left the image, the neighbour row that comes into view is not
    reported as the row while the track coasts (max_coast_m of travel); only after the
    track is lost does a detection start a new track. (Without the out-of-view gate the
    neighbour row was reported on the next 14 to 26 frames.)"""
    rng = np.random.default_rng(11)
    trk = _tracker()
    spec = FieldSpec(weeds_per_m2=0.0, neighbour_rows=rows)
    pose = (0.0, 0.0, 0.0)
    cam = trk.detector.camera
    trk.seed_track(render_synthetic(cam, pose, rng, spec)[1])
    seen, states = [], []
    for _ in range(90 if abs(omega) > 0.5 else 120):
        img, truth = render_synthetic(cam, pose, rng, spec)
        f = trk.track(img)
        seen.append((truth.valid, f.valid))
        states.append(trk.x is not None)
        pose = _drive(trk, pose, 1.5, omega)
    first = next(k for k, (t, _) in enumerate(seen) if not t)
    assert first > 10 and all(t for t, _ in seen[:first])
    lost = next(k for k in range(first, len(seen)) if not states[k])  # the track dropped
    coasting = range(first, lost)  # the followed row's track coasting out of view
    assert len(coasting) >= 15  # 1 m at 1.5 m/s is 20 frames
    assert not any(seen[k][1] for k in coasting), [seen[k][1] for k in coasting]


@pytest.mark.parametrize("bad", [{"sigma_offset": 0.0}, {"q_offset": -1.0},
                                 {"q_motion": -0.5},
                                 {"gate_chi2": math.nan}, {"reacquire_after": 0},
                                 {"weave_tau": 0.0}, {"weave_lo": -0.1},
                                 {"weave_lo": 0.5, "weave_hi": 0.3}])
def test_bad_parameters_raise(bad: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        RowTracker(**bad)


def test_env_tracked_source() -> None:
    """feature_source='tracked' gives the usual feature observations."""
    import gymnasium as gym

    env = gym.make("crowrow_env:CropRow-v0", scenario="nominal", feature_source="tracked",
                   dynamics="kinematic", image_size=(320, 240))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and obs[3] == 1.0
    valid = []
    for _ in range(30):
        obs, _, term, trunc, info = env.step(np.zeros(1, np.float32))
        valid.append(obs[3])
        assert np.all(np.isfinite(obs))
    assert min(valid) == 1.0
    ft, fm = info["features_true"], info["features_measured"]
    assert abs(ft[0] - fm[0]) < 15.0 and abs(ft[2] - fm[2]) < 0.05
    env.close()


@pytest.mark.slow
def test_tracked_ribvs_settles_on_the_weaving_seed() -> None:
    """rIBVS with tracked perception on Table I's seed 1,000,003 (lambda = 0.24 s, the
    nominal camera's focal length 19% short), PyBullet, here at 160x120 and 40 s for
    speed: the loop weaves for 15-20 s after reaching the row, as with noisy geometry
    features, then follows it. Without the hand-over the filter kept it weaving
    (second-half MAD of omega 0.62 rad/s, experiments/tracker_closed_loop.py; 0.61 at 640x480
    over 60 s)."""
    from crowrow_env.study.evaluation import evaluate

    (res,) = evaluate("baselines:RIBVS", seeds=[1_000_003], env_kwargs={
        "scenario": "paper", "feature_source": "tracked", "dynamics": "pybullet",
        "image_size": (160, 120),
        "scenario_overrides": {"miscalibrate": "belief", "duration": 40.0}})
    assert not res.terminated
    assert res.metrics["steady_mad_omega"] < 0.05, res.metrics["steady_mad_omega"]
