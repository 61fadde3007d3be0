"""The row-gain supervisor (``gain_adapt``): it lowers the row primitive's gain while the
applied omega oscillates, leaves it alone in steady following and in the column
primitive, and calms a limit cycle of the row loop through a long lag (kinematic
harness, 2.5 m/s, lag 0.5 s)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from baselines import RIBVS, UVC, FieldRIBVS, FieldUVC
from crowrow_env.scenario import Scenario
from crowrow_env.study.harness import HarnessConfig, run_closed_loop
from crowrow_env.vision.camera import CameraModel

CAM = CameraModel()
W, H = CAM.W, CAM.H


def _gain(ctrl: RIBVS) -> float:
    return ctrl.state(0).gain


def test_oscillating_row_error_lowers_the_gain_to_its_floor_and_scales_omega():
    ctrl = RIBVS(camera=CAM, gain_adapt=True, adapt_min=0.3)
    ref = RIBVS(camera=CAM)
    start = np.array([True])
    gains = []
    for k in range(1000):  # 10 s: P swings +-60 px on the bottom row every 0.5 s
        x = 60.0 if (k // 50) % 2 == 0 else -60.0
        obs = np.array([x, H / 2, 0.0, 1.0])
        om = float(ctrl.predict(obs, None, start)[0][0])
        om_ref = float(ref.predict(obs, None, start)[0][0])
        start = np.array([False])
        gains.append(_gain(ctrl))
        if k < 199:  # adapt_delay = 2 s of row primitive: the law's own gain
            assert gains[-1] == 1.0 and om == pytest.approx(om_ref, rel=1e-9, abs=1e-12)
    assert abs(om_ref) > 0.2  # the unscaled law swings omega hard
    assert min(gains) == pytest.approx(0.3) and gains[-1] == pytest.approx(0.3)
    assert np.all(np.diff(gains) <= 1e-15)  # it only shrinks while omega oscillates
    # the shrink rate: exp(-adapt_rate t) once d > adapt_threshold
    first = next(i for i, g in enumerate(gains) if g < 1.0)
    assert gains[first + 100] == pytest.approx(math.exp(-0.5 * 1.01), rel=0.02)


def test_steady_following_and_the_column_leave_the_gain_at_one():
    rng = np.random.default_rng(0)
    ctrl = UVC(camera=CAM, gain_adapt=True)
    start = np.array([True])
    for _ in range(1500):  # row primitive, 2 px / 0.01 rad noise about a small error
        obs = np.array([5.0 + 2.0 * rng.standard_normal(), H / 2,
                        0.01 * rng.standard_normal(), 1.0])
        ctrl.predict(obs, None, start)
        start = np.array([False])
    assert _gain(ctrl) == 1.0 and ctrl.state(0).omega_dev < 0.05
    col = RIBVS(camera=CAM, gain_adapt=True)
    start = np.array([True])
    for k in range(600):  # P on the right column, swinging: the column is never scaled
        y = 100.0 if (k // 50) % 2 == 0 else -100.0
        col.predict(np.array([W / 2, y, -0.3, 1.0]), None, start)
        start = np.array([False])
    assert col.last_mode == "column" and _gain(col) == 1.0


def test_gain_supervisor_options_are_checked_and_on_in_the_field_laws():
    assert not RIBVS(camera=CAM).gain_adapt and not UVC(camera=CAM).gain_adapt
    assert FieldRIBVS(camera=CAM).gain_adapt and FieldUVC(camera=CAM).gain_adapt
    for key, bad in (("adapt_threshold", 0.0), ("adapt_rate", -1.0), ("adapt_tau", math.nan),
                     ("adapt_recover", -0.1), ("adapt_delay", math.inf),
                     ("adapt_min", 0.0), ("adapt_min", 1.5)):
        with pytest.raises(ValueError, match=key):
            RIBVS(camera=CAM, gain_adapt=True, **{key: bad})


@functools.cache
def _limit_cycle(gain_adapt: bool) -> dict:
    cfg = HarnessConfig.from_scenario(Scenario(), start_pose=(0.0, 0.15, 0.05), lag=0.5,
                                      v_d=2.5, duration=30.0, noise={"px": 2.0, "rad": 0.01})
    tr = run_closed_loop(UVC(camera=CAM, v_d=2.5, gain_adapt=gain_adapt), CAM, cfg)
    t, om = np.asarray(tr["t"]), np.asarray(tr["omega"])
    tail = t > 20.0
    ft = np.asarray(tr["features_true"])
    return {"lost": bool(np.any(ft[:, 3] < 0.5)),
            "mad": float(np.mean(np.abs(om[tail] - om[tail].mean()))),
            "ct": float(np.max(np.abs(np.asarray(tr["cross_track_error"])[tail])))}


def test_supervisor_calms_a_limit_cycle_through_a_long_lag():
    """UVC at 2.5 m/s through lag 0.5 s keeps omega swinging (MAD ~0.15 rad/s over the
    last 10 s); with the supervisor the MAD is about a third, the row held within 0.1 m."""
    off, on = _limit_cycle(False), _limit_cycle(True)
    print(f"\n[UVC 2.5 m/s, lag 0.5] off {off}, on {on}")
    assert off["mad"] > 0.12 and on["mad"] < 0.08
    assert not off["lost"] and not on["lost"] and on["ct"] < 0.1
