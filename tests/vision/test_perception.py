"""Tests of crowrow_env.vision.perception on synthetic frames (tests/synthetic.py) and, when the
PyBullet renderer is available, on rendered frames."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crowrow_env.vision.camera import CameraModel, LineFeatures
from crowrow_env.vision.perception import (
    RowDetector,
    draw_overlay,
    features_from_image_line,
    log_nfa,
)
from crowrow_env.vision.segmentation import Segmenter
from tests.synthetic import FieldSpec, random_pose, random_spec, render_synthetic

#: Effective plant height of the synthetic sphere plants (measured best, see bench).
SYN_H = 0.04


def _errors(W: int, H: int, n: int, seed: int) -> tuple[np.ndarray, float]:
    cam = CameraModel().with_resolution(W, H)
    rng = np.random.default_rng(seed)
    errs, hits, total = [], 0, 0
    for _ in range(n):
        pose = random_pose(rng)
        img, truth = render_synthetic(cam, pose, rng)
        f = RowDetector(camera=cam, plant_height=SYN_H).detect(img)
        if not truth.valid:
            continue
        total += 1
        if f.valid:
            hits += 1
            errs.append([abs(f.x_v - truth.x_v), abs(f.y_v - truth.y_v),
                         abs(f.theta_v - truth.theta_v)])
    return np.array(errs), hits / max(total, 1)


@pytest.mark.parametrize(("W", "H", "med_px", "p95_px"), [(640, 480, 3.0, 9.0),
                                                          (160, 120, 1.0, 2.5),
                                                          (84, 84, 0.75, 1.5)])
def test_accuracy_random_poses(W: int, H: int, med_px: float, p95_px: float) -> None:
    e, rate = _errors(W, H, 80, seed=11)
    assert rate >= 0.98
    med, p95 = np.median(e, 0), np.percentile(e, 95, 0)
    assert med[0] <= med_px and p95[0] <= p95_px
    assert np.all(e[:, 1] < 1e-6)  # P on the bottom row for these poses
    assert med[2] <= 0.02 and p95[2] <= 0.04


def test_tracking_sequence_keeps_the_row() -> None:
    cam = CameraModel().with_resolution(160, 120)
    rng = np.random.default_rng(3)
    spec = random_spec(rng)
    det = RowDetector(camera=cam, plant_height=SYN_H)
    x, y, th = 0.0, 0.2, -0.1
    modes = []
    for _ in range(30):
        img, truth = render_synthetic(cam, (x, y, th), rng, spec)
        f = det.detect(img)
        modes.append(det.debug.mode)
        assert f.valid and abs(f.x_v - truth.x_v) < 3.0
        x, y, th = x + 0.05, y - 0.006, th + 0.003
    assert modes[0] == "search" and set(modes[1:]) == {"track"}


def test_centred_vertical_row_convention() -> None:
    cam = CameraModel()
    rng = np.random.default_rng(0)
    spec = FieldSpec(lateral_jitter=0.0, weeds_per_m2=0.0)
    img, truth = render_synthetic(cam, (0.0, 0.0, 0.0), rng, spec)
    f = RowDetector(camera=cam, plant_height=SYN_H).detect(img)
    assert truth.x_v == pytest.approx(0.0, abs=1e-9) and truth.theta_v == pytest.approx(0.0)
    assert f.valid and f.border == "bottom"
    assert abs(f.x_v) < 2.0 and f.y_v == pytest.approx(cam.H / 2) and abs(f.theta_v) < 0.01


@pytest.mark.parametrize("brightness", [0.05, 0.3, 1.0, 1.8, 4.0])
def test_soil_only_is_invalid(brightness: float) -> None:
    rng = np.random.default_rng(int(brightness * 10))
    for W, H in ((640, 480), (160, 120), (84, 84)):
        cam = CameraModel().with_resolution(W, H)
        for soil in range(6):
            spec = random_spec(rng, followed_row=False, neighbour_rows=(), weeds_per_m2=0.0,
                               brightness=brightness)
            spec.soil_rgb = tuple(float(c) for c in np.array(
                [[120, 90, 65], [150, 112, 82], [100, 82, 70], [160, 135, 105],
                 [140, 85, 60], [90, 80, 75]][soil]))
            img, _ = render_synthetic(cam, random_pose(rng), rng, spec)
            # dark frames are sensor-noise dominated: isolated speckle may survive (and
            # at 84x84 there is no blur / morphology to remove it)
            if W >= 160:
                assert Segmenter().segment(img).mean() < (0.005 if brightness >= 1.0 else 0.05)
            assert not RowDetector(camera=cam).detect(img).valid


def test_no_lock_on_neighbour_while_tracking() -> None:
    cam = CameraModel().with_resolution(320, 240)
    rng = np.random.default_rng(5)
    for trial in range(6):
        spec = random_spec(rng, weeds_per_m2=0.5)
        pose = random_pose(rng, cross=0.2, heading=0.2)
        det = RowDetector(camera=cam, plant_height=SYN_H)
        img, _ = render_synthetic(cam, pose, rng, spec)
        assert det.detect(img).valid
        spec.followed_row = False  # the followed row vanishes: neighbours + weeds only
        for _ in range(2):
            img, _ = render_synthetic(cam, pose, rng, spec)
            assert not det.detect(img).valid, trial
            assert det.debug.mode == "track"


def test_gap_and_end_of_row_are_invalid() -> None:
    cam = CameraModel().with_resolution(160, 120)
    rng = np.random.default_rng(8)
    spec = random_spec(rng, neighbour_rows=(), weeds_per_m2=0.2, gaps=[(0.0, 20.0)])
    assert not RowDetector(camera=cam).detect(render_synthetic(cam, (10, 0, 0), rng, spec)[0]).valid
    spec = random_spec(rng, row_end=10.2)  # only a few plants before the end
    assert not RowDetector(camera=cam).detect(render_synthetic(cam, (10, 0, 0), rng, spec)[0]).valid


def test_features_from_image_line_match_camera_model() -> None:
    rng = np.random.default_rng(2)
    cam = CameraModel()
    for _ in range(200):
        pose = (0.0, float(rng.uniform(-1, 1)), float(rng.uniform(-1.2, 1.2)))
        truth = cam.line_features(pose, (0.0, 0.0), (1.0, 0.0))
        if not truth.valid:
            continue
        far = cam.project(np.array([[pose[0] + 20.0 * np.cos(pose[2]), 0.0, 0.0]]), pose)[0]
        p = np.array([truth.x_v, truth.y_v])
        d = np.array([np.sin(truth.theta_v), -np.cos(truth.theta_v)])
        f = features_from_image_line(p + 37.0 * d, -d, cam.W, cam.H)
        assert f.valid and f.border == truth.border
        assert f.x_v == pytest.approx(truth.x_v, abs=1e-6)
        assert f.y_v == pytest.approx(truth.y_v, abs=1e-6)
        assert f.theta_v == pytest.approx(truth.theta_v, abs=1e-9)
        assert np.all(np.isfinite(far))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 90), st.integers(1, 90), st.integers(0, 2**31 - 1), st.booleans())
def test_detect_never_raises(H: int, W: int, seed: int, blobs: bool) -> None:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    if blobs:
        img[:] = rng.integers(0, 256, 3, dtype=np.uint8)
        for _ in range(int(rng.integers(1, 30))):
            y, x = int(rng.integers(0, H)), int(rng.integers(0, W))
            r = int(rng.integers(1, 6))
            img[max(0, y - r):y + r, max(0, x - r):x + r] = rng.integers(0, 256, 3)
    det = RowDetector()
    for _ in range(3):
        f = det.detect(img)
        assert f.valid in (True, False)
        assert np.all(np.isfinite(f.as_observation()))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(8, 120), st.integers(8, 160), st.integers(0, 2**31 - 1),
       st.sampled_from(["uniform", "gaussian", "green"]), st.booleans())
def test_noise_is_never_a_row(H: int, W: int, seed: int, kind: str, tracking: bool) -> None:
    """A frame with no row-like structure gives valid = False, searching or tracking
    (the RoI seeded on a plausible row), for every size and noise kind."""
    from experiments.noise_rows import noise_image

    rng = np.random.default_rng(seed)
    det = RowDetector(camera=CameraModel().with_resolution(W, H))
    if tracking:
        det.seed_track(LineFeatures(0.0, H / 2.0, 0.0, "bottom", True))
    for _ in range(2):
        assert not det.detect(noise_image(kind, W, H, rng)).valid


@pytest.mark.parametrize(("W", "H"), [(64, 48), (160, 120), (320, 240)])
def test_noise_gates_each_reject_noise(W: int, H: int) -> None:
    """Each of the two noise gates alone rejects the noise images that the old gates
    passed: Otsu's effectiveness in the segmenter, and the a-contrario / inlier-fraction
    gates of the detector (the segmenter's gate off)."""
    from experiments.noise_rows import noise_image

    rng = np.random.default_rng(7)
    seg = Segmenter()
    loose = RowDetector(camera=CameraModel().with_resolution(W, H),
                        segmenter=Segmenter(min_effectiveness=0.0))
    old = RowDetector(camera=CameraModel().with_resolution(W, H),
                      segmenter=Segmenter(min_effectiveness=0.0), min_inlier_fraction=0.0,
                      max_nfa=math.inf)
    n_old = 0
    for _ in range(30):
        img = noise_image("uniform", W, H, rng)
        assert seg.segment(img).sum() == 0
        assert seg.effectiveness(seg.excess_green(img)) < seg.min_effectiveness
        loose.reset()
        old.reset()
        assert not loose.detect(img).valid
        n_old += old.detect(img).valid
    assert n_old >= 3  # the old gates did see rows in this noise


def test_log_nfa() -> None:
    """ln NFA: no evidence (k <= n p) gives ln n_tests; it falls with more inliers and
    more points; the Chernoff bound lies above the exact binomial tail."""
    from scipy.stats import binom

    assert log_nfa(100, 20, 0.2, 49) == pytest.approx(math.log(49))
    assert log_nfa(0, 0, 0.2, 10) == pytest.approx(math.log(10))
    assert log_nfa(100, 60, 0.2, 1) < log_nfa(100, 40, 0.2, 1) < 0
    assert log_nfa(200, 120, 0.2, 1) < log_nfa(100, 60, 0.2, 1)
    for n, k, p in ((20, 12, 0.2), (50, 20, 0.25), (10, 10, 0.2)):
        exact = math.log(binom.sf(k - 1, n, p))
        assert exact <= log_nfa(n, k, p, 1) + 1e-9
    assert log_nfa(10, 10, 0.2, 1) == pytest.approx(10 * math.log(0.2))


def test_rendered_rows_are_bimodal() -> None:
    """The segmenter's effectiveness gate keeps a synthetic row frame at 84x84."""
    cam = CameraModel().with_resolution(84, 84)
    rng = np.random.default_rng(2)
    img, _ = render_synthetic(cam, (0.0, 0.0, 0.0), rng, FieldSpec())
    seg = Segmenter()
    assert seg.effectiveness(cv2.blur(seg.excess_green(img), (3, 3))) > 0.85
    assert seg.segment(img).sum() > 0


@pytest.mark.parametrize("bad", [np.zeros((10, 10, 3), np.float32), np.zeros((10, 10), np.uint8),
                                 np.zeros((10, 10, 2), np.uint8), [[1, 2, 3]]])
def test_bad_inputs_raise_value_error(bad: object) -> None:
    with pytest.raises(ValueError):
        RowDetector().detect(bad)  # type: ignore[arg-type]


def test_draw_overlay() -> None:
    cam = CameraModel().with_resolution(160, 120)
    rng = np.random.default_rng(1)
    img, truth = render_synthetic(cam, (0.0, 0.1, 0.1), rng)
    det = RowDetector(camera=cam, plant_height=SYN_H)
    f = det.detect(img)
    out = draw_overlay(img, f, truth, det.debug.roi, det.debug.inliers)
    assert out.shape == img.shape and out.dtype == np.uint8 and np.any(out != img)
    assert np.array_equal(img, render_synthetic(cam, (0.0, 0.1, 0.1),
                                                np.random.default_rng(1))[0])


def test_rendered_frames() -> None:
    render = pytest.importorskip("crowrow_env.vision.render")
    field_mod = pytest.importorskip("crowrow_env.sim.field")
    cam = CameraModel().with_resolution(160, 120)
    rng = np.random.default_rng(0)
    fld = field_mod.generate_field(field_mod.FieldConfig(weed_density=0.3), rng)
    r = render.Renderer(fld, cam)
    try:
        y0 = float(fld.row_line((0.0, 0.0, 0.0))[0][1])
        errs = []
        for _ in range(15):
            pose = (float(rng.uniform(5, 80)), y0 + float(rng.uniform(-0.3, 0.3)),
                    float(rng.uniform(-0.3, 0.3)))
            truth = cam.line_features(pose, *fld.row_line(pose))
            f = RowDetector(camera=cam, plant_height=0.15).detect(r.render_pose(pose))
            assert f.valid
            errs.append([abs(f.x_v - truth.x_v), abs(f.theta_v - truth.theta_v)])
        med = np.median(np.array(errs), 0)
        assert med[0] < 2.0 and med[1] < 0.03
    finally:
        r.close()


def test_rendered_frames_640_default_scale() -> None:
    """The env's configuration: 640x480 from the Renderer's default render_scale (0.5),
    one fresh detector per frame (Hough search), weeds present. Measured on this seed:
    all 20 valid, median |x_v err| 3.32 px, max 7.57 px, median |theta_v err| 0.0084 rad
    (seeds 1, 2: medians 2.9 / 4.4 px); bounds ~1.35x the measured values."""
    from crowrow_env.sim.field import FieldConfig, generate_field
    from crowrow_env.vision.render import Renderer

    cam = CameraModel()
    rng = np.random.default_rng(0)
    fld = generate_field(FieldConfig(row_length=60.0, weed_density=0.3), rng)
    r = Renderer(fld, cam)
    try:
        assert r.render_scale == 0.5
        y0 = float(fld.row_line((0.0, 0.0, 0.0))[0][1])
        errs = []
        for _ in range(20):
            pose = (float(rng.uniform(3, 50)), y0 + float(rng.uniform(-0.2, 0.2)),
                    float(rng.uniform(-0.2, 0.2)))
            truth = cam.line_features(pose, *fld.row_line(pose))
            f = RowDetector(camera=cam, plant_height=0.15).detect(r.render_pose(pose))
            assert f.valid and f.border == truth.border == "bottom"
            errs.append([abs(f.x_v - truth.x_v), abs(f.theta_v - truth.theta_v)])
        e = np.array(errs)
        assert np.median(e[:, 0]) < 4.5 and e[:, 0].max() < 10.0
        assert np.median(e[:, 1]) < 0.012 and e[:, 1].max() < 0.03
    finally:
        r.close()


@pytest.mark.parametrize("size", [(640, 480), (160, 120)])
def test_rendered_frame_without_plants_is_invalid(size: tuple[int, int]) -> None:
    """A rendered view of bare soil (the row starts 20 m ahead) gives valid = 0, from a
    search and from a seeded track."""
    from crowrow_env.sim.field import FieldConfig, generate_field
    from crowrow_env.vision.render import Renderer

    cam = CameraModel().with_resolution(*size)
    fld = generate_field(FieldConfig(n_rows=3, row_length=30.0), np.random.default_rng(0))
    r = Renderer(fld, cam)
    try:
        pose = (-20.0, 0.0, 0.0)
        img = r.render_pose(pose)
        det = RowDetector(camera=cam, plant_height=0.15)
        assert not det.detect(img).valid
        det.seed_track(cam.line_features((2.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0)))
        for _ in range(3):
            assert not det.detect(img).valid
    finally:
        r.close()


def test_paper_start_row_cut_by_the_right_border() -> None:
    """The paper scenario starts outside the field: the followed row is at the right image
    edge, its plants cut by the border, P on the right column. Cut runs' visible midpoints
    are biased inward (before the cut-run intervals: P on the bottom on 10 of 10 of these
    starts, median |theta_v err| 0.085 rad, max 0.156). Measured (seeds 1000000-1000009,
    kinematic, 640x480): P on the right column on 9 of 10, median |theta_v err| 0.036
    rad, max 0.099 (seed 1000005)."""
    import gymnasium as gym

    import crowrow_env  # noqa: F401

    env = gym.make("crowrow_env:CropRow-v0", scenario="paper", feature_source="perception",
                   image_size=(640, 480), dynamics="kinematic").unwrapped
    try:
        errs, right = [], 0
        for s in range(1000000, 1000010):
            _, info = env.reset(seed=s)
            t, m = info["features_true"], info["features_measured"]
            assert t[3] == 1.0 and t[0] == 320.0  # true P on the right column
            assert m[3] == 1.0
            right += m[0] == 320.0 and abs(m[1]) < 240.0
            errs.append(abs(m[2] - t[2]))
        assert right >= 8
        assert np.median(errs) < 0.05 and max(errs) < 0.13
    finally:
        env.close()
