"""CameraModel: projection against OpenCV, the reference vectors, the conventions of
docs/math.md for P and theta_v, miscalibration, T_cr and R_cr."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from crowrow_env.vision.camera import CameraModel

NOMINAL = CameraModel()


def _cv2_project(cam: CameraModel, pts_world: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """OpenCV projection (top-left origin) with rvec/tvec of the world->camera map."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    Rz_T = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> robot
    R = cam.R_cr @ Rz_T
    t = -cam.R_cr @ (Rz_T @ np.array([x, y, 0.0]) + cam.t_cr)
    rvec, _ = cv2.Rodrigues(R)
    img, _ = cv2.projectPoints(pts_world.reshape(-1, 1, 3), rvec, t, cam.K, np.zeros(5))
    return img.reshape(-1, 2)


def _random_points_in_front(cam, pose, rng, n):
    """World points at depths 0.5..20 m in front of the camera, some off the ground."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    pc = np.stack(
        [rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(0.5, 20.0, n)], axis=1
    )
    pr = pc @ cam.R_cr + cam.t_cr  # camera -> robot (R_cr^T p_c + t_cr), row form
    return np.stack([x + c * pr[:, 0] - s * pr[:, 1], y + s * pr[:, 0] + c * pr[:, 1],
                     pr[:, 2]], axis=1)


@pytest.mark.parametrize(
    "cam",
    [
        NOMINAL,
        NOMINAL.miscalibrated(0.2, np.random.default_rng(7)),
        dataclasses.replace(NOMINAL, x_v0=13.5, y_v0=-21.25),
        dataclasses.replace(
            NOMINAL.miscalibrated(0.2, np.random.default_rng(3)), x_v0=-9.0, y_v0=17.0
        ),
    ],
    ids=["nominal", "miscalibrated", "off-centre", "miscalibrated-off-centre"],
)
def test_projection_agrees_with_opencv(cam):
    rng = np.random.default_rng(12345)
    for _ in range(200):
        pose = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-np.pi, np.pi)])
        pts = _random_points_in_front(cam, pose, rng, 25)
        ours = cam.project(pts, pose)
        ref = _cv2_project(cam, pts, pose)
        ref[:, 0] -= cam.W / 2.0  # F_v has its origin at the image centre
        ref[:, 1] -= cam.H / 2.0
        assert np.all(np.isfinite(ours))
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-6)


def test_points_behind_camera_are_nan():
    pose = np.zeros(3)
    behind = np.array([[-3.0, 0.0, 0.0], [-1.0, 0.5, 1.0]])  # behind the axle and camera
    assert np.all(np.isnan(NOMINAL.project(behind, pose)))


def test_k_matrix():
    cam = dataclasses.replace(NOMINAL, x_v0=5.0, y_v0=-3.0)
    np.testing.assert_allclose(
        cam.K, [[555.2, 0, 325.0], [0, 416.8, 237.0], [0, 0, 1]], rtol=0, atol=1e-9
    )


def test_reference_vectors_features_and_border(reference_vectors):
    cases = reference_vectors["cases"]
    assert len(cases) == 60
    borders = [c["border"] for c in cases]
    assert borders.count("bottom") == 20
    assert borders.count("left") == 20
    assert borders.count("right") == 20
    cam_ref = reference_vectors["camera"]
    assert NOMINAL.fx == pytest.approx(cam_ref["f"] * cam_ref["alpha_x_px_per_m"])
    assert NOMINAL.fy == pytest.approx(cam_ref["f"] * cam_ref["alpha_y_px_per_m"])
    for i, c in enumerate(cases):
        f = NOMINAL.line_features(c["pose"], c["line_point"], c["line_direction"])
        assert f.valid, i
        assert f.border == c["border"], i
        assert f.primitive == c["primitive"], i
        exp = c["features"]
        assert f.x_v == pytest.approx(exp["x_v"], abs=1e-6), i
        assert f.y_v == pytest.approx(exp["y_v"], abs=1e-6), i
        assert f.theta_v == pytest.approx(exp["theta_v"], abs=1e-6), i


def test_centred_straight_row():
    f = NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0))
    assert f.valid and f.border == "bottom" and f.primitive == "row"
    assert f.x_v == pytest.approx(0.0, abs=1e-9)
    assert f.y_v == pytest.approx(NOMINAL.H / 2.0, abs=1e-12)
    assert f.theta_v == pytest.approx(0.0, abs=1e-12)
    # The same row seen from a shifted, rotated pose that is on it and aligned with it.
    f2 = NOMINAL.line_features((3.0, 2.0, 0.7), (3.0 + np.cos(0.7), 2.0 + np.sin(0.7)),
                               (np.cos(0.7), np.sin(0.7)))
    assert (f2.x_v, f2.y_v, f2.theta_v) == pytest.approx((0.0, 240.0, 0.0), abs=1e-9)
    # Observation vector layout.
    np.testing.assert_array_equal(f.as_observation(), np.array([0, 240, 0, 1], np.float32))


def test_row_leaning_right_gives_positive_theta():
    # A row whose far end is to the robot's right (world -y): leans right in the image.
    f = NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, 0.0), (1.0, -0.2))
    assert f.valid and f.border == "bottom"
    assert f.theta_v > 0.05
    g = NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.2))
    assert g.theta_v == pytest.approx(-f.theta_v, abs=1e-12)
    # A row parallel to the heading but to the robot's right: P right of centre,
    # far end converging to the centre (leans left).
    h = NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, -0.3), (1.0, 0.0))
    assert h.border == "bottom" and h.x_v > 0 and h.theta_v < 0


def test_row_far_right_is_on_right_column():
    f = NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, -1.5), (1.0, 0.0))
    assert f.valid and f.border == "right" and f.primitive == "column"
    assert f.x_v == pytest.approx(NOMINAL.W / 2.0)
    assert -NOMINAL.H / 2.0 < f.y_v < NOMINAL.H / 2.0
    assert f.theta_v < 0  # pointing from P into the image: up and to the left
    g = NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, 1.5), (1.0, 0.0))
    assert g.border == "left" and g.x_v == pytest.approx(-NOMINAL.W / 2.0)
    assert g.y_v == pytest.approx(f.y_v, abs=1e-9)
    assert g.theta_v == pytest.approx(-f.theta_v, abs=1e-12)
    # The harness start pose (0, 1, 0) on the row y = 0: P on the right column.
    s = NOMINAL.line_features((0.0, 1.0, 0.0), (0.0, 0.0), (1.0, 0.0))
    assert s.border == "right"


def test_theta_direction_is_independent_of_line_direction_sign():
    a = NOMINAL.line_features((0.0, 0.0, 0.3), (1.0, -0.5), (1.0, 0.4))
    b = NOMINAL.line_features((0.0, 0.0, 0.3), (1.0, -0.5), (-1.0, -0.4))
    assert a.valid and a.border == b.border
    assert (a.x_v, a.y_v, a.theta_v) == pytest.approx((b.x_v, b.y_v, b.theta_v), abs=1e-9)


def test_theta_matches_projected_points():
    """theta_v is the angle from image-up to the direction from P into the image."""
    rng = np.random.default_rng(5)
    n_checked = 0
    for _ in range(300):
        pose = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi)])
        c, s = np.cos(pose[2]), np.sin(pose[2])
        p0 = pose[:2] + rng.uniform(1.0, 3.0) * np.array([c, s]) + rng.uniform(-1, 1) * np.array(
            [-s, c])
        phi = rng.uniform(-np.pi, np.pi)
        d = np.array([np.cos(phi), np.sin(phi)])
        f = NOMINAL.line_features(pose, p0, d)
        if not f.valid:
            continue
        pts = np.array([[*(p0 + k * d), 0.0] for k in (-0.05, 0.05)])
        uv = NOMINAL.project(pts, pose)
        if not np.all(np.isfinite(uv)):
            continue
        du, dv = uv[1] - uv[0]
        # The image direction of the line is +-(du, dv); theta_v's direction must be one.
        ang = np.arctan2(du, -dv)
        diff = np.angle(np.exp(1j * (f.theta_v - ang)))
        assert min(abs(diff), abs(abs(diff) - np.pi)) < 1e-6
        # P lies on the projected line.
        cross = (f.x_v - uv[0, 0]) * dv - (f.y_v - uv[0, 1]) * du
        assert abs(cross) / np.hypot(du, dv) < 1e-6
        # Pointing into the image from P: a small step stays in the image.
        step = np.array([np.sin(f.theta_v), -np.cos(f.theta_v)])
        q = np.array([f.x_v, f.y_v]) + 1.0 * step
        assert abs(q[0]) <= NOMINAL.W / 2 + 1e-9 and abs(q[1]) <= NOMINAL.H / 2 + 1e-9
        assert -np.pi < f.theta_v <= np.pi
        n_checked += 1
    assert n_checked > 100


def test_line_out_of_view_is_invalid():
    # Entirely behind the robot.
    f = NOMINAL.line_features((0.0, 0.0, 0.0), (-5.0, 0.0), (0.0, 1.0))
    assert not f.valid and f.border == "none"
    np.testing.assert_array_equal(f.as_observation(), np.zeros(4, np.float32))
    # Parallel, but far to the side: its image stays above the image's top border.
    assert not NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, -200.0), (1.0, 0.0)).valid
    # Degenerate inputs.
    assert not NOMINAL.line_features((0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0)).valid
    assert not NOMINAL.line_features((0.0, 0.0, 0.0), (np.nan, 0.0), (1.0, 0.0)).valid


def test_miscalibrated_scales_six_parameters():
    names = ("f", "alpha_x", "alpha_y", "t_x", "t_z", "psi")
    for seed in range(20):
        mis = NOMINAL.miscalibrated(0.2, np.random.default_rng(seed))
        again = NOMINAL.miscalibrated(0.2, np.random.default_rng(seed))
        assert mis == again  # reproducible from the seed
        factors = np.array([getattr(mis, n) / getattr(NOMINAL, n) for n in names])
        assert np.all(factors >= 0.8 - 1e-12) and np.all(factors <= 1.2 + 1e-12)
        assert np.all(np.abs(factors - 1.0) > 1e-9)  # every one of the six is changed
        # Exactly the documented draw: uniform in [1 - p, 1 + p], in this order.
        expected = np.random.default_rng(seed).uniform(0.8, 1.2, size=6)
        np.testing.assert_allclose(factors, expected, rtol=1e-12)
        assert (mis.W, mis.H, mis.x_v0, mis.y_v0) == (NOMINAL.W, NOMINAL.H, 0.0, 0.0)
    a = NOMINAL.miscalibrated(0.2, np.random.default_rng(0))
    b = NOMINAL.miscalibrated(0.2, np.random.default_rng(1))
    assert a != b
    assert NOMINAL.miscalibrated(0.0, np.random.default_rng(0)) == NOMINAL
    off = dataclasses.replace(NOMINAL, x_v0=4.0, y_v0=-2.0)
    m = off.miscalibrated(0.2, np.random.default_rng(0))
    assert (m.x_v0, m.y_v0) == (4.0, -2.0)
    with pytest.raises(ValueError):
        NOMINAL.miscalibrated(1.0, np.random.default_rng(0))


@pytest.mark.parametrize("psi", [np.pi / 4, 0.3, 1.2])
@pytest.mark.parametrize("t_x", [0.16, 0.5])
def test_T_cr_matches_math_md(psi, t_x):
    cam = dataclasses.replace(NOMINAL, psi=psi, t_x=t_x)
    T = cam.T_cr
    assert T.shape == (6, 2)
    np.testing.assert_allclose(T[:, 0], [0, -np.sin(psi), np.cos(psi), 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        T[:, 1], [-t_x, 0, 0, 0, -np.cos(psi), -np.sin(psi)], atol=1e-12
    )


def test_T_cr_is_the_camera_twist():
    """T_cr u is the velocity of the camera frame (finite differences of the pose)."""
    cam = NOMINAL
    pose = np.array([0.3, -0.2, 0.4])
    p_c = np.array([0.3, -0.1, 2.0])  # a fixed point in the camera frame now
    c, s = np.cos(pose[2]), np.sin(pose[2])
    pr = cam.R_cr.T @ p_c + cam.t_cr
    pw = np.array([pose[0] + c * pr[0] - s * pr[1], pose[1] + s * pr[0] + c * pr[1], pr[2]])
    h = 1e-6
    from crowrow_env.sim.kinematics import integrate_unicycle

    for k, (v, w) in enumerate([(1.0, 0.0), (0.0, 1.0)]):
        plus = cam.world_to_camera(pw[None], integrate_unicycle(*pose, v, w, h))[0]
        minus = cam.world_to_camera(pw[None], integrate_unicycle(*pose, v, w, -h))[0]
        pdot = (plus - minus) / (2 * h)
        V = cam.T_cr[:, k]
        # A fixed point seen from a camera with twist (v_c, w_c): p' = -v_c - w_c x p.
        np.testing.assert_allclose(pdot, -V[:3] - np.cross(V[3:], p_c), atol=1e-7)


def test_R_cr_is_a_rotation():
    for psi in (0.1, np.pi / 4, 1.4):
        R = dataclasses.replace(NOMINAL, psi=psi).R_cr
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        # Camera x is the robot's -y; the optical axis points forward and down by psi.
        np.testing.assert_allclose(R[0], [0, -1, 0], atol=1e-12)
        np.testing.assert_allclose(R[2], [np.cos(psi), 0, -np.sin(psi)], atol=1e-12)
        # Image-down (camera y) has a downward robot component.
        assert R[1, 2] < 0


def test_depth_inverse():
    rng = np.random.default_rng(2)
    for _ in range(50):
        u, v = rng.uniform(-320, 320), rng.uniform(-100, 240)
        ray_c = np.array([u / NOMINAL.fx, v / NOMINAL.fy, 1.0])
        ray_r = NOMINAL.R_cr.T @ ray_c
        Z = -NOMINAL.t_z / ray_r[2]  # depth along the optical axis of the ground point
        assert NOMINAL.depth_inverse(v / NOMINAL.fy) == pytest.approx(1.0 / Z, rel=1e-12)


def test_with_resolution_scales_projections():
    rng = np.random.default_rng(9)
    base = dataclasses.replace(NOMINAL, x_v0=6.0, y_v0=-4.0)
    for W, H in ((320, 240), (1280, 720), (64, 48)):
        cam = base.with_resolution(W, H)
        assert (cam.W, cam.H) == (W, H)
        sx, sy = W / base.W, H / base.H
        for _ in range(20):
            pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)])
            pts = _random_points_in_front(base, pose, rng, 10)
            np.testing.assert_allclose(
                cam.project(pts, pose), base.project(pts, pose) * [sx, sy], rtol=1e-12,
                atol=1e-9,
            )
        # Same extrinsics.
        assert (cam.t_x, cam.t_z, cam.psi, cam.f) == (base.t_x, base.t_z, base.psi, base.f)
    half = NOMINAL.with_resolution(320, 240)
    f0 = NOMINAL.line_features((0, 0.2, 0.1), (0, 0), (1, 0))
    f1 = half.line_features((0, 0.2, 0.1), (0, 0), (1, 0))
    assert f1.border == f0.border
    assert (f1.x_v, f1.y_v, f1.theta_v) == pytest.approx((f0.x_v / 2, f0.y_v / 2, f0.theta_v))


def test_invalid_camera_parameters_raise():
    for kw in ({"f": 0.0}, {"alpha_x": -1.0}, {"t_z": np.nan}, {"psi": 0.0},
               {"psi": np.pi / 2}, {"W": 0}):
        with pytest.raises(ValueError):
            CameraModel(**kw)


def test_flat_pose_gives_the_flat_line_features() -> None:
    cam = CameraModel()
    rng = np.random.default_rng(5)
    for _ in range(20):
        pose = (rng.uniform(-2, 2), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5))
        p0 = (rng.uniform(-1, 3), rng.uniform(-0.5, 0.5), 0.0)
        d = (1.0, rng.uniform(-0.3, 0.3), 0.0)
        flat = cam.line_features(pose, p0, d)
        full = cam.line_features_3d(*cam.flat_pose(pose), p0, d)
        assert flat.valid == full.valid and flat.border == full.border
        if flat.valid:
            np.testing.assert_allclose([full.x_v, full.y_v, full.theta_v],
                                       [flat.x_v, flat.y_v, flat.theta_v], atol=1e-9)
