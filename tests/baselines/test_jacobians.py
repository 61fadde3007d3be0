"""Image Jacobians J_v, J_omega: the reference vectors, central finite differences of the
exact projection under unicycle motion, and the classic rows against the exact ones."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from baselines.jacobians import (
    angle_row,
    image_jacobians,
    interaction_rows,
    normalized_angle,
    point_rows,
)
from crowrow_env.sim.kinematics import integrate_unicycle
from crowrow_env.vision.camera import CameraModel
from tests.conftest import sample_line

NOMINAL = CameraModel()
FD_H = 1e-5
#: Floors of the relative comparison: px/s (P row) and rad/s (angle row).
FLOOR = np.array([1e-2, 1e-4])


def _rel_err(J, ref):
    return np.abs(np.asarray(J) - np.asarray(ref)) / np.maximum(np.abs(ref), FLOOR)


def test_reference_vectors_jacobians(reference_vectors):
    for i, c in enumerate(reference_vectors["cases"]):
        s = c["features"]
        J_v, J_w = image_jacobians((s["x_v"], s["y_v"], s["theta_v"]), c["primitive"], NOMINAL)
        assert J_v.shape == (2,) and J_w.shape == (2,)
        ref_v, ref_w = np.array(c["J_v"]), np.array(c["J_omega"])
        rel = np.maximum(np.abs(ref_v), 1e-3)
        assert np.all(np.abs(J_v - ref_v) / rel < 1e-5), (i, J_v, ref_v)
        rel = np.maximum(np.abs(ref_w), 1e-3)
        assert np.all(np.abs(J_w - ref_w) / rel < 1e-5), (i, J_w, ref_w)


def _fd_jacobians(cam, pose, p0, d, h=None):
    """Central differences of the primitive's (P coordinate, theta_v) for v=1 and omega=1,
    or None where the border changes within +-h.

    h = 1e-5 s, or 1e-6 s where the line is within ~3 degrees of parallel to P's border:
    there P slides at up to ~1e5 px/s and the O(h^2) truncation error of h = 1e-5 alone
    reaches ~1e-4 relative.
    """
    f0 = cam.line_features(pose, p0, d)
    idx = 0 if f0.border == "bottom" else 1
    if h is None:
        Theta = normalized_angle(f0.theta_v, cam)
        along = abs(np.cos(Theta)) if idx == 0 else abs(np.sin(Theta))
        h = FD_H if along > 0.05 else FD_H / 10
    out = []
    for v, w in ((1.0, 0.0), (0.0, 1.0)):
        fp = cam.line_features(integrate_unicycle(*pose, v, w, h), p0, d)
        fm = cam.line_features(integrate_unicycle(*pose, v, w, -h), p0, d)
        if not (fp.valid and fm.valid) or fp.border != f0.border or fm.border != f0.border:
            return None
        sp = np.array([(fp.x_v, fp.y_v)[idx], fp.theta_v])
        sm = np.array([(fm.x_v, fm.y_v)[idx], fm.theta_v])
        dth = np.angle(np.exp(1j * (sp[1] - sm[1])))
        out.append(np.array([sp[0] - sm[0], dth]) / (2 * h))
    return out


def _samples(cam, border_kind, n, seed):
    """n valid (pose, p0, d, features) with P on the bottom row or on a side column."""
    rng = np.random.default_rng(seed)
    got = []
    tries = 0
    while len(got) < n:
        tries += 1
        assert tries < 50 * n
        border = "bottom" if border_kind == "bottom" else rng.choice(["left", "right"])
        pose, p0, d = sample_line(cam, rng, border)
        if not np.all(np.isfinite(p0)):
            continue
        f = cam.line_features(pose, p0, d)
        if not f.valid or (f.border == "bottom") != (border_kind == "bottom"):
            continue
        # Away from the image corners, where P jumps between borders.
        hw, hh = cam.W / 2, cam.H / 2
        if f.border == "bottom" and abs(f.x_v) > hw - 1:
            continue
        if f.border != "bottom" and f.y_v > hh - 1:
            continue
        got.append((pose, p0, d, f))
    return got


@pytest.mark.parametrize(
    "cam",
    [NOMINAL, NOMINAL.miscalibrated(0.2, np.random.default_rng(4))],
    ids=["nominal", "miscalibrated"],
)
@pytest.mark.parametrize("border_kind", ["bottom", "side"])
def test_exact_rows_match_central_finite_differences(cam, border_kind):
    # 2 x 400 (nominal) + 2 x 150 (miscalibrated) = 1100 poses/lines, >= 550 per primitive.
    n = 400 if cam is NOMINAL else 150
    samples = _samples(cam, border_kind, n, seed=11 if border_kind == "bottom" else 12)
    n_checked = 0
    worst = 0.0
    borders = set()
    for pose, p0, d, f in samples:
        fd = _fd_jacobians(cam, pose, p0, d)
        if fd is None:
            continue
        prim = "row" if f.border == "bottom" else "column"
        J_v, J_w = image_jacobians((f.x_v, f.y_v, f.theta_v), prim, cam, "exact")
        err = max(_rel_err(J_v, fd[0]).max(), _rel_err(J_w, fd[1]).max())
        worst = max(worst, err)
        assert err < 1e-5, (pose, p0, d, f, J_v, fd[0], J_w, fd[1])
        borders.add(f.border)
        n_checked += 1
    assert n_checked >= 0.95 * n
    assert borders == ({"bottom"} if border_kind == "bottom" else {"left", "right"})


def test_off_centre_principal_point_finite_differences():
    cam = dataclasses.replace(NOMINAL, x_v0=20.0, y_v0=-15.0)
    for kind in ("bottom", "side"):
        for pose, p0, d, f in _samples(cam, kind, 60, seed=21):
            fd = _fd_jacobians(cam, pose, p0, d)
            if fd is None:
                continue
            prim = "row" if f.border == "bottom" else "column"
            J_v, J_w = image_jacobians((f.x_v, f.y_v, f.theta_v), prim, cam)
            assert _rel_err(J_v, fd[0]).max() < 1e-5
            assert _rel_err(J_w, fd[1]).max() < 1e-5


def _p_row(f, prim, cam, rows):
    J_v, J_w = image_jacobians((f.x_v, f.y_v, f.theta_v), prim, cam, rows)
    return J_v, J_w


def test_classic_rows_differ_from_exact_away_from_zero_angle():
    n_big = n_total = 0
    for kind in ("bottom", "side"):
        for _pose, _p0, _d, f in _samples(NOMINAL, kind, 300, seed=31):
            prim = "row" if f.border == "bottom" else "column"
            Theta = normalized_angle(f.theta_v, NOMINAL)
            # The classic rows are exact where the sliding term vanishes: Theta = 0 for
            # the row primitive (tan), Theta = +-pi/2 for the column primitive (cot).
            off = abs(np.tan(Theta)) if prim == "row" else abs(1.0 / np.tan(Theta))
            if prim == "row" and abs(f.theta_v) <= 0.3:
                continue
            if prim == "column" and off < 0.3:
                continue
            ev, ew = _p_row(f, prim, NOMINAL, "exact")
            cv, cw = _p_row(f, prim, NOMINAL, "classic")
            # The angle row is the same; only the P row changes.
            np.testing.assert_allclose(ev[1], cv[1], rtol=1e-12)
            np.testing.assert_allclose(ew[1], cw[1], rtol=1e-12)
            exact = np.array([ev[0], ew[0]])
            classic = np.array([cv[0], cw[0]])
            rel = np.linalg.norm(exact - classic) / np.linalg.norm(exact)
            n_total += 1
            n_big += rel > 0.10
    assert n_total > 200
    assert n_big / n_total > 0.9, (n_big, n_total)


def test_classic_rows_disagree_with_finite_differences():
    """The classic row (the paper's) fails the FD check on generic samples."""
    bad = total = 0
    for pose, p0, d, f in _samples(NOMINAL, "bottom", 100, seed=41):
        if abs(f.theta_v) < 0.3:
            continue
        fd = _fd_jacobians(NOMINAL, pose, p0, d)
        if fd is None:
            continue
        J_v, _ = image_jacobians((f.x_v, f.y_v, f.theta_v), "row", NOMINAL, "classic")
        total += 1
        bad += abs(J_v[0] - fd[0][0]) / abs(fd[0][0]) > 0.1
    assert total > 30 and bad / total > 0.9


def test_classic_equals_exact_at_zero_angle():
    rng = np.random.default_rng(3)
    for cam in (NOMINAL, NOMINAL.miscalibrated(0.2, rng)):
        for x_v in rng.uniform(-320, 320, 50):
            s = (x_v, cam.H / 2.0, 0.0)
            ev, ew = image_jacobians(s, "row", cam, "exact")
            cv, cw = image_jacobians(s, "row", cam, "classic")
            np.testing.assert_allclose(ev, cv, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(ew, cw, rtol=1e-12, atol=1e-12)
        for y_v in rng.uniform(-240, 240, 50):
            for th in (np.pi / 2, -np.pi / 2):  # horizontal line: cot(Theta) = 0
                s = (cam.W / 2.0, y_v, th)
                ev, ew = image_jacobians(s, "column", cam, "exact")
                cv, cw = image_jacobians(s, "column", cam, "classic")
                np.testing.assert_allclose(ev, cv, rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(ew, cw, rtol=1e-9, atol=1e-9)


def test_zero_angle_row_is_fd_exact():
    """At theta_v = 0 (the row target) both row variants agree with the FD rates."""
    for y_off in (-0.4, -0.1, 0.0, 0.2, 0.5):
        pose = (0.0, y_off, 0.0)
        f = NOMINAL.line_features(pose, (0.0, 0.0), (1.0, 0.0))
        # A row parallel to the heading but offset has theta_v != 0 unless centred.
        fd = _fd_jacobians(NOMINAL, np.array(pose), np.array([0.0, 0.0]), np.array([1.0, 0.0]))
        J_v, J_w = image_jacobians((f.x_v, f.y_v, f.theta_v), "row", NOMINAL, "exact")
        assert _rel_err(J_v, fd[0]).max() < 1e-5
        assert _rel_err(J_w, fd[1]).max() < 1e-5


def test_normalized_angle():
    cam = NOMINAL
    for th in np.linspace(-3.1, 3.1, 41):
        Th = normalized_angle(th, cam)
        assert np.sign(np.sin(Th)) == np.sign(np.sin(th)) or abs(np.sin(th)) < 1e-12
        if abs(np.cos(th)) > 1e-6:
            assert np.tan(Th) == pytest.approx(cam.fy / cam.fx * np.tan(th), rel=1e-10)
    assert normalized_angle(0.0, cam) == 0.0
    assert normalized_angle(np.pi / 2, cam) == pytest.approx(np.pi / 2)


def test_point_and_angle_rows_formulae():
    X, Y, iz = 0.3, -0.2, 0.7
    L_X, L_Y = point_rows(X, Y, iz)
    np.testing.assert_allclose(L_X, [-0.7, 0, 0.21, -0.06, -1.09, -0.2])
    np.testing.assert_allclose(L_Y, [0, -0.7, -0.14, 1.04, 0.06, -0.3])
    cam = NOMINAL
    Th = 0.4
    r = X * np.cos(Th) + Y * np.sin(Th)
    k = np.cos(cam.psi) / cam.t_z
    c, s = np.cos(Th), np.sin(Th)
    np.testing.assert_allclose(
        angle_row(X, Y, Th, cam), [k * c * c, k * c * s, -k * c * r, -r * c, -r * s, -1.0]
    )


def test_interaction_rows_bad_arguments():
    with pytest.raises(ValueError):
        interaction_rows((0.0, 240.0, 0.0), "diagonal", NOMINAL)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        interaction_rows((0.0, 240.0, 0.0), "row", NOMINAL, "approx")  # type: ignore[arg-type]
