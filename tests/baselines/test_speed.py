"""The speed-aware rIBVS: the look-ahead point of the row primitive, and the row loop
at 2.5 m/s through a long lag (kinematic harness), against rIBVS."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from baselines import RIBVS, FieldRIBVS, FieldUVC, SpeedAwareRIBVS
from baselines.approach import ground_point
from baselines.speed import image_row_for_distance
from crowrow_env.scenario import Scenario
from crowrow_env.study.harness import HarnessConfig, run_closed_loop
from crowrow_env.vision.camera import CameraModel

CAM = CameraModel()
H = CAM.H


def test_image_row_for_distance_inverts_the_ground_projection():
    for d in (0.7, 1.0, 1.5, 2.5):
        y = image_row_for_distance(d, CAM)
        # the ground point seen at (0, y) lies d ahead of the axle, on the robot's axis
        fwd, left = ground_point(0.0, y, CAM)
        assert fwd == pytest.approx(d, rel=1e-9) and left == pytest.approx(0.0, abs=1e-12)
    assert image_row_for_distance(1.0, CAM) > image_row_for_distance(2.0, CAM)


def test_lookahead_point_on_the_line():
    ctrl = SpeedAwareRIBVS(camera=CAM, v_d=2.5, lookahead_time=0.45)
    assert ctrl.y_star == pytest.approx(image_row_for_distance(1.125, CAM))
    x, y = ctrl.row_point(20.0, H / 2, 0.1)
    assert y == ctrl.y_star and x == pytest.approx(20.0 + (H / 2 - y) * math.tan(0.1))
    slow = SpeedAwareRIBVS(camera=CAM, v_d=0.3)
    assert slow.y_star == H / 2  # never below the bottom row
    assert ctrl.approach_max == 0.5 and ctrl.lost_row == "search"
    assert SpeedAwareRIBVS(camera=CAM, approach_max=None).approach_max is None
    with pytest.raises(ValueError, match="lookahead_time"):
        SpeedAwareRIBVS(camera=CAM, lookahead_time=0.0)
    assert FieldRIBVS(camera=CAM).lost_row == "search"
    assert FieldUVC(camera=CAM, approach_max=0.3).approach_max == 0.3
    # at the row equilibrium both laws command nothing
    eq = np.array([0.0, H / 2, 0.0, 1.0])
    assert abs(float(ctrl.predict(eq, None, np.array([True]))[0][0])) < 1e-9


@functools.cache
def _fast(name: str, lag: float) -> dict:
    cls = {"RIBVS": RIBVS, "SpeedAwareRIBVS": SpeedAwareRIBVS}[name]
    cfg = HarnessConfig.from_scenario(Scenario(), start_pose=(0.0, 0.15, 0.05), lag=lag,
                                      v_d=2.5, duration=20.0, noise={"px": 2.0, "rad": 0.01})
    tr = run_closed_loop(cls(camera=CAM, v_d=2.5), CAM, cfg)
    tail = tr["t"] > 10.0
    ft = np.asarray(tr["features_true"])
    return {"lost": bool(np.any(ft[:, 3] < 0.5)),
            "tail_ct": float(np.max(np.abs(np.asarray(tr["cross_track_error"])[tail]))),
            "tail_omega": float(np.max(np.abs(np.asarray(tr["omega"])[tail])))}


def test_speed_aware_calms_the_row_loop_at_speed():
    """2.5 m/s, lag 0.5 s: rIBVS settles into a limit cycle (|omega| ~0.3 rad/s), the
    speed-aware law does not; at lag 0.8 s rIBVS loses the row and it holds it."""
    r, s = _fast("RIBVS", 0.5), _fast("SpeedAwareRIBVS", 0.5)
    print(f"\n[2.5 m/s, lag 0.5] rIBVS {r}, speed-aware {s}")
    assert r["tail_omega"] > 0.2 and s["tail_omega"] < 0.1
    assert s["tail_ct"] < 0.03 < r["tail_ct"]
    r, s = _fast("RIBVS", 0.8), _fast("SpeedAwareRIBVS", 0.8)
    print(f"[2.5 m/s, lag 0.8] rIBVS {r}, speed-aware {s}")
    assert r["lost"] and not s["lost"]
