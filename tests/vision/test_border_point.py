"""P off its border: the controllers move it along the measured line onto the active
primitive's border, so omega is continuous in (x_v, y_v, theta_v) away from the two
primitive switches; and the isotropic feature noise that moves P off its border."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import IBVS, RIBVS, UVC
from baselines.switching import border_point
from crowrow_env.scenario import ScenarioError, load_scenario
from crowrow_env.vision.camera import CameraModel, LineFeatures
from crowrow_env.vision.sensing import noisy_features

CAM = CameraModel()
W, H = CAM.W, CAM.H
CONTROLLERS = [IBVS, RIBVS, UVC]
#: The bound on |omega| between neighbouring grid cells (1 px in x_v and y_v, 0.01 rad
#: in theta_v), in rad/s. The largest measured step is ~0.013 rad/s (UVC at the corner);
#: the old snap of an off-border P to the image corner jumped by ~0.74 rad/s.
NEIGHBOUR_BOUND = 0.03


def test_border_point_moves_along_the_line():
    # on its border already: unchanged
    assert border_point(10.0, H / 2, 0.05, W, H) == pytest.approx((10.0, H / 2))
    assert border_point(W / 2, 100.0, -0.5, W, H) == pytest.approx((W / 2, 100.0))
    # 4 px above the bottom row, leaning right: back along the line to the bottom row
    x, y = border_point(10.0, H / 2 - 4, 0.05, W, H)
    assert y == pytest.approx(H / 2)
    assert x == pytest.approx(10.0 - 4 * math.tan(0.05))
    # the result lies on the measured line: (P' - P) is parallel to (sin th, -cos th)
    for (px, py, th) in [(300.0, 230.0, -0.4), (-310.0, 200.0, 0.6), (0.0, 0.0, 1.2)]:
        qx, qy = border_point(px, py, th, W, H)
        assert abs((qx - px) * math.cos(th) + (qy - py) * math.sin(th)) < 1e-9
        assert abs(qx) == pytest.approx(W / 2) or qy == pytest.approx(H / 2)
    # near the bottom-right corner, heading up-left, the line meets the right column
    x, y = border_point(318.0, 230.0, -0.3, W, H)
    assert x == pytest.approx(W / 2) and y == pytest.approx(230.0 + 2.0 / math.tan(0.3))
    # a P outside the image is first kept inside it
    assert border_point(5.0, H / 2 + 3, 0.0, W, H) == pytest.approx((5.0, H / 2))


def _omega(cls, obs, prime=None, omega_max=1.0, ctrl=None):
    """omega for ``obs`` from a fresh memory, after one ``prime`` frame if given."""
    ctrl = ctrl if ctrl is not None else cls(camera=CAM, omega_max=omega_max)
    if prime is not None:
        ctrl.predict(np.asarray(prime, float), None, np.array([True]))
        a, _ = ctrl.predict(np.asarray(obs, float))
    else:
        a, _ = ctrl.predict(np.asarray(obs, float), None, np.array([True]))
    return float(a[0]), ctrl.last_mode


def _grid(cls, xs, ys, ths, prime):
    om = np.empty((len(xs), len(ys), len(ths)))
    modes = set()
    ctrl = cls(camera=CAM, omega_max=50.0)
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            for k, th in enumerate(ths):
                om[i, j, k], m = _omega(cls, (x, y, th, 1.0), prime, ctrl=ctrl)
                modes.add(m)
    assert np.max(np.abs(om)) < 50.0  # unsaturated: the law itself is measured
    steps = [np.max(np.abs(np.diff(om, axis=ax))) for ax in range(3)]
    print(f" steps (x_v, y_v, theta_v): {np.round(steps, 4)}")
    return float(max(steps)), modes


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_omega_continuous_near_bottom_row(cls):
    """Fresh controller; P from 24 px above the bottom row onto it."""
    step, modes = _grid(cls, np.arange(-12.0, 13.0, 1.0), np.arange(216.0, 241.0, 1.0),
                        np.arange(0.0, 0.031, 0.01), None)
    assert modes == {"row"}
    assert step < NEIGHBOUR_BOUND, step
    print(f"\n[{cls.__name__}] bottom row: max neighbour step {step:.4f} rad/s")
    # the case: x_v = 10, theta_v = 0.05, y_v from 240 down to 224, fresh and
    # after a frame in row mode: omega stays within 0.02 rad/s of its on-border value
    on, _ = _omega(cls, (10.0, H / 2, 0.05, 1.0))
    for y in np.arange(224.0, 240.0, 1.0):
        assert abs(_omega(cls, (10.0, y, 0.05, 1.0))[0] - on) < 0.02
        after_row, mode = _omega(cls, (10.0, y, 0.05, 1.0), prime=(10.0, H / 2, 0.05, 1.0))
        assert mode == "row" and abs(after_row - on) < 0.02


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_omega_continuous_at_corner_in_row_mode(cls):
    """Row mode (after a bottom-row frame); P around the bottom-right corner, on either
    side of it: the row law with P moved to the bottom row or clamped to the corner."""
    step, modes = _grid(cls, np.arange(304.0, 321.0, 1.0), np.arange(226.0, 241.0, 1.0),
                        np.arange(-0.3, -0.265, 0.01), prime=(300.0, H / 2, -0.25, 1.0))
    assert modes == {"row"}
    assert step < NEIGHBOUR_BOUND, step
    print(f"\n[{cls.__name__}] corner: max neighbour step {step:.4f} rad/s")


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_omega_continuous_on_side_column(cls):
    """Column mode; P a few px inside the right column, above the switching band."""
    step, modes = _grid(cls, np.arange(314.0, 321.0, 1.0), np.arange(150.0, 181.0, 1.0),
                        np.arange(-0.35, -0.295, 0.01), prime=(W / 2, 100.0, -0.3, 1.0))
    assert modes == {"column"}
    assert step < NEIGHBOUR_BOUND, step
    print(f"\n[{cls.__name__}] side column: max neighbour step {step:.4f} rad/s")


def test_isotropic_noise_moves_p_off_its_border():
    rng = np.random.default_rng(0)
    f = LineFeatures(10.0, H / 2, 0.05, "bottom", True)
    along = [noisy_features(f, CAM, 2.0, 0.01, rng) for _ in range(400)]
    iso = [noisy_features(f, CAM, 2.0, 0.01, rng, "isotropic") for _ in range(400)]
    assert all(g.y_v == H / 2 for g in along)
    ys = np.array([g.y_v for g in iso])
    xs = np.array([g.x_v for g in iso])
    assert np.all(ys <= H / 2) and 0.35 < np.mean(ys < H / 2) < 0.65
    assert 1.5 < np.std(xs) < 2.5
    side = LineFeatures(W / 2, 100.0, -0.5, "right", True)
    iso_side = [noisy_features(side, CAM, 2.0, 0.0, rng, "isotropic") for _ in range(200)]
    assert np.mean([g.x_v < W / 2 for g in iso_side]) > 0.35
    with pytest.raises(ValueError, match="noise mode"):
        noisy_features(f, CAM, 2.0, 0.01, rng, "gaussian")


def test_noise_mode_scenario_key():
    assert load_scenario("paper").noise.mode == "along_border"
    sc = load_scenario("paper", {"noise": {"mode": "isotropic"}})
    assert sc.noise.mode == "isotropic" and sc.noise.px == 2.0
    with pytest.raises(ScenarioError, match="noise.mode"):
        load_scenario("paper", {"noise": {"mode": "gaussian"}})
