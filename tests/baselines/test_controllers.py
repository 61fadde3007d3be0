"""IBVS, RIBVS and UVC: the PolicyPredictor protocol, saturation, sign, switching."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import IBVS, RIBVS, UVC
from baselines.switching import clamp_to_mode, measured_border, next_mode
from crowrow_env.vision.camera import CameraModel

CAM = CameraModel()
W, H = CAM.W, CAM.H
CONTROLLERS = [IBVS, RIBVS, UVC]
ROW_OBS = np.array([40.0, H / 2, 0.05, 1.0])
COLUMN_OBS = np.array([W / 2, 100.0, -0.6, 1.0])


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_predict_shapes(cls):
    ctrl = cls(camera=CAM)
    action, state = ctrl.predict(ROW_OBS, None, np.array([True]), True)
    assert action.shape == (1,) and action.dtype == np.float32 and state is None
    assert np.isfinite(action).all()
    batch = np.stack([ROW_OBS, COLUMN_OBS, ROW_OBS * [-1, 1, -1, 1]])
    actions, _ = cls(camera=CAM).predict(batch, None, np.ones(3, bool), True)
    assert actions.shape == (3, 1)
    # Each batch index is its own env: equal to three separate controllers.
    for i in range(3):
        single, _ = cls(camera=CAM).predict(batch[i], None, np.array([True]))
        assert actions[i, 0] == pytest.approx(float(single[0]), abs=1e-6)
    # Mirror symmetry of the row primitive.
    assert actions[2, 0] == pytest.approx(-actions[0, 0], abs=1e-6)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_wrong_shape_raises(cls):
    ctrl = cls(camera=CAM)
    for bad in (np.zeros(3), np.zeros(5), np.zeros((2, 3)), np.zeros((4, 1)), np.zeros((2, 2, 4))):
        with pytest.raises(ValueError):
            ctrl.predict(bad)


@pytest.mark.parametrize("cls", [RIBVS, UVC])
def test_episode_start_resets_integrators(cls):
    # A small error and a high omega_max: no saturation, so the integrators run.
    obs = np.array([3.0, H / 2, 0.01, 1.0])
    fresh, _ = cls(camera=CAM, omega_max=100.0).predict(obs, None, np.array([True]))
    ctrl = cls(camera=CAM, omega_max=100.0)
    ctrl.predict(obs, None, np.array([True]))
    for _ in range(200):
        a, _ = ctrl.predict(obs, None, np.array([False]))
    assert abs(float(a[0]) - float(fresh[0])) > 1e-4  # the integrators moved omega
    assert np.any(ctrl.state(0).int_e != 0)
    again, _ = ctrl.predict(obs, None, np.array([True]))
    assert float(again[0]) == pytest.approx(float(fresh[0]), abs=1e-7)
    # Per-index reset in a batch.
    ctrl = cls(camera=CAM, omega_max=100.0)
    both = np.stack([obs, obs])
    ctrl.predict(both, None, np.array([True, True]))
    for _ in range(200):
        ctrl.predict(both, None, np.array([False, False]))
    out, _ = ctrl.predict(both, None, np.array([True, False]))
    assert out[0, 0] == pytest.approx(float(fresh[0]), abs=1e-7)
    assert abs(out[1, 0] - float(fresh[0])) > 1e-4


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_invalid_holds_and_decays(cls):
    ctrl = cls(camera=CAM)
    a0, _ = ctrl.predict(np.array([150.0, H / 2, 0.3, 1.0]), None, np.array([True]))
    w = float(a0[0])
    assert abs(w) > 0.05
    decay = math.exp(-ctrl.dt / 0.5)
    assert ctrl.hold_decay == pytest.approx(decay)
    prev = w
    for k in range(1, 301):
        a, _ = ctrl.predict(np.zeros(4), None, np.array([False]))
        cur = float(a[0])
        assert cur == pytest.approx(w * decay**k, rel=1e-5, abs=1e-9)
        assert abs(cur) <= abs(prev) + 1e-9 and np.sign(cur) == np.sign(w)
        prev = cur
    assert abs(prev) < 0.01 * abs(w)  # after 3 s = 6 tau
    # Valid flag 0 with garbage numbers still counts as invalid.
    a, _ = ctrl.predict(np.array([1e9, -1e9, 7.0, 0.0]))
    assert float(a[0]) == pytest.approx(prev * decay, rel=1e-5, abs=1e-9)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_nan_features_are_invalid(cls):
    ctrl = cls(camera=CAM)
    a0, _ = ctrl.predict(ROW_OBS, None, np.array([True]))
    for bad in ([np.nan, H / 2, 0.0, 1.0], [0.0, np.inf, 0.0, 1.0], [0.0, H / 2, np.nan, 1.0],
                [0.0, H / 2, 0.0, np.nan]):
        before = ctrl.state(0).omega
        a, _ = ctrl.predict(np.array(bad))
        assert np.isfinite(a).all()
        assert float(a[0]) == pytest.approx(before * ctrl.hold_decay, rel=1e-5, abs=1e-9)
    # From a fresh controller: zero.
    a, _ = cls(camera=CAM).predict(np.array([np.nan] * 4))
    assert float(a[0]) == 0.0


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_omega_saturation(cls):
    for omega_max in (1.0, 0.3):
        ctrl = cls(camera=CAM, omega_max=omega_max)
        a, _ = ctrl.predict(np.array([300.0, H / 2, 1.0, 1.0]), None, np.array([True]))
        assert float(a[0]) == pytest.approx(-omega_max, rel=1e-6)
        a, _ = ctrl.predict(np.array([-300.0, H / 2, -1.0, 1.0]), None, np.array([True]))
        assert float(a[0]) == pytest.approx(omega_max, rel=1e-6)


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("x_v", [5.0, 30.0, 120.0, 300.0])
def test_row_to_the_right_turns_right(cls, x_v):
    """A row to the right of the image centre (x_v > 0, on the bottom) gives omega < 0."""
    ctrl = cls(camera=CAM, feedforward=False)
    a, _ = ctrl.predict(np.array([x_v, H / 2, 0.0, 1.0]), None, np.array([True]))
    assert float(a[0]) < 0
    ctrl = cls(camera=CAM)
    a, _ = ctrl.predict(np.array([x_v, H / 2, 0.0, 1.0]), None, np.array([True]))
    assert float(a[0]) < 0
    a, _ = cls(camera=CAM).predict(np.array([-x_v, H / 2, 0.0, 1.0]), None, np.array([True]))
    assert float(a[0]) > 0


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_centred_row_gives_zero_omega(cls):
    a, _ = cls(camera=CAM).predict(np.array([0.0, H / 2, 0.0, 1.0]), None, np.array([True]))
    assert float(a[0]) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_row_on_right_column_turns_right(cls):
    """The harness's start: P high on the right column, line leaning left (theta < 0)."""
    f = CAM.line_features((0.0, 1.0, 0.0), (0.0, 0.0), (1.0, 0.0))
    assert f.border == "right"
    a, _ = cls(camera=CAM).predict(f.as_observation(), None, np.array([True]))
    assert float(a[0]) < 0


def _corner_jitter(n, rng):
    """P points jittering by +-2 px around the bottom-right corner: on the bottom row
    at x_v = W/2 - j or on the right column at y_v = H/2 - j, 0 <= j <= 2."""
    out = []
    for _ in range(n):
        j = rng.uniform(0.0, 2.0)
        if rng.random() < 0.5:
            out.append((W / 2 - j, H / 2))
        else:
            out.append((W / 2, H / 2 - j))
    return out


def _count_switches(points, enter_px, exit_px, start="column"):
    mode = start
    switches = 0
    for x_v, y_v in points:
        new = next_mode(mode, x_v, y_v, W, H, enter_px, exit_px)
        switches += new != mode
        mode = new
    return switches, mode


def test_switching_hysteresis_no_chatter_at_corner():
    rng = np.random.default_rng(0)
    # Approach along the right column from above, then jitter at the corner.
    approach = [(W / 2, y) for y in np.linspace(0.0, H / 2 - 3, 50)]
    jitter = _corner_jitter(2000, rng)
    switches, mode = _count_switches(approach + jitter, 4.0, 16.0)
    assert switches == 1 and mode == "row"
    # Starting in row mode at the corner it never leaves the row primitive.
    switches, mode = _count_switches(jitter, 4.0, 16.0, start="row")
    assert switches == 0 and mode == "row"
    # Without hysteresis the same sequence chatters.
    switches, _ = _count_switches(approach + jitter, 0.0, 0.0)
    assert switches > 500
    # In row mode, it goes back to column only above exit_px.
    assert next_mode("row", W / 2, H / 2 - 15.0, W, H, 4.0, 16.0) == "row"
    assert next_mode("row", W / 2, H / 2 - 17.0, W, H, 4.0, 16.0) == "column"
    assert next_mode("column", W / 2, H / 2 - 5.0, W, H, 4.0, 16.0) == "column"
    assert next_mode("column", W / 2, H / 2 - 3.0, W, H, 4.0, 16.0) == "row"
    assert next_mode(None, 10.0, H / 2, W, H) == "row"


def test_measured_border_and_clamp():
    assert measured_border(0.0, H / 2, W, H) == "row"
    assert measured_border(W / 2, 0.0, W, H) == "column"
    assert measured_border(-W / 2, H / 2 - 3, W, H) == "column"
    assert clamp_to_mode("row", W / 2, H / 2 - 3, W, H) == (W / 2, H / 2)
    assert clamp_to_mode("row", -W / 2, H / 2 - 3, W, H) == (-W / 2, H / 2)
    assert clamp_to_mode("column", W / 2, H / 2 - 3, W, H) == (W / 2, H / 2 - 3)
    assert clamp_to_mode("row", 10.0, H / 2, W, H) == (10.0, H / 2)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_controller_does_not_chatter_at_corner(cls):
    rng = np.random.default_rng(1)
    ctrl = cls(camera=CAM)
    ctrl.predict(np.array([W / 2, 0.0, -0.5, 1.0]), None, np.array([True]))
    modes = [ctrl.last_mode]
    for x_v, y_v in _corner_jitter(500, rng):
        a, _ = ctrl.predict(np.array([x_v, y_v, -0.3, 1.0]))
        assert np.isfinite(a).all()
        modes.append(ctrl.last_mode)
    switches = sum(a != b for a, b in zip(modes, modes[1:]))
    assert modes[0] == "column" and switches == 1


@pytest.mark.parametrize("cls", [RIBVS, UVC])
def test_integrators_reset_at_switch(cls):
    ctrl = cls(camera=CAM)
    col = np.array([W / 2, 0.0, -0.5, 1.0])
    ctrl.predict(col, None, np.array([True]))
    for _ in range(50):
        ctrl.predict(col)
    mem = ctrl.state(0)
    assert mem.mode == "column" and np.any(mem.int_e != 0)
    row = np.array([50.0, H / 2, 0.2, 1.0])
    a, _ = ctrl.predict(row)
    assert mem.mode == "row"
    fresh = cls(camera=CAM)
    b, _ = fresh.predict(row, None, np.array([True]))
    assert float(a[0]) == pytest.approx(float(b[0]), abs=1e-7)
    np.testing.assert_allclose(mem.int_e, fresh.state(0).int_e, atol=1e-12)
    np.testing.assert_allclose(mem.zeta, fresh.state(0).zeta, atol=1e-12)


def test_ribvs_integrators_accumulate():
    ctrl = RIBVS(camera=CAM)
    obs = np.array([20.0, H / 2, 0.05, 1.0])
    ctrl.predict(obs, None, np.array([True]))
    for _ in range(9):
        ctrl.predict(obs)
    mem = ctrl.state(0)
    np.testing.assert_allclose(mem.int_e, 10 * 0.01 * np.array([20.0, 0.05]), rtol=1e-9)
    np.testing.assert_allclose(mem.zeta, 10 * 0.01 * np.array([3.0, 0.01]), rtol=1e-9)
    flip = RIBVS(camera=CAM, zeta_sign=-1.0)
    flip.predict(obs, None, np.array([True]))
    np.testing.assert_allclose(flip.state(0).zeta, -0.01 * np.array([3.0, 0.01]))


def test_bad_arguments():
    with pytest.raises(ValueError):
        IBVS(camera=CAM, rows="approx")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        IBVS(camera=CAM, dt=0.0)
    with pytest.raises(ValueError):
        IBVS(camera=CAM, enter_px=10.0, exit_px=5.0)
    with pytest.raises(ValueError):
        RIBVS(camera=CAM, gamma=0.0)
    with pytest.raises(ValueError):
        UVC(camera=CAM, K_row=-1.0)
