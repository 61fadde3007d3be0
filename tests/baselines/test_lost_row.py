"""A lost row: the paper's decay (the default) against the search option, which turns
back toward the side the row was last seen on, bounded, then stops turning."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from baselines import IBVS, RIBVS, UVC
from crowrow_env.scenario import Scenario
from crowrow_env.study.harness import HarnessConfig, run_closed_loop
from crowrow_env.vision.camera import CameraModel

CAM = CameraModel()
W, H = CAM.W, CAM.H
CLASSES = {"IBVS": IBVS, "RIBVS": RIBVS, "UVC": UVC}
LOST = np.zeros(4)


def test_search_turns_toward_the_last_side_then_stops():
    # the row last seen ahead-right of the robot (P right of centre, leaning right)
    right = np.array([200.0, H / 2, 0.3, 1.0])
    ctrl = RIBVS(camera=CAM, lost_row="search", search_rate=0.5, search_angle=0.6,
                 search_delay=0.2)
    ctrl.predict(right, None, np.array([True]))
    omegas = np.array([float(ctrl.predict(LOST)[0][0]) for _ in range(400)])
    n_delay = 20  # 0.2 s at dt = 0.01 s: the paper's decay first
    first = float(RIBVS(camera=CAM).predict(right, None, np.array([True]))[0][0])
    np.testing.assert_allclose(omegas[:n_delay],
                               first * ctrl.hold_decay ** np.arange(1, n_delay + 1), rtol=1e-5)
    searching = omegas[n_delay:n_delay + 120]
    np.testing.assert_allclose(searching, -0.5, rtol=1e-6)  # 0.6 rad at 0.5 rad/s: 1.2 s
    assert np.sum(np.abs(omegas[n_delay:])) * 0.01 < 0.6 + 0.5 * 0.5 + 1e-6  # then decays
    assert abs(omegas[-1]) < 0.01
    # mirrored: last seen on the left, the search turns left
    ctrl.predict(np.array([-200.0, H / 2, -0.3, 1.0]), None, np.array([True]))
    left = [float(ctrl.predict(LOST)[0][0]) for _ in range(40)]
    assert left[-1] == pytest.approx(0.5)
    # a short drop-out (under search_delay) is the paper's decay
    for _ in range(5):
        ctrl.predict(right)
    assert ctrl.state(0).lost_for == 0.0 and ctrl.state(0).searched == 0.0


def test_decay_is_the_default_and_never_seen_does_not_search():
    ctrl = UVC(camera=CAM)
    assert ctrl.lost_row == "decay"
    ctrl.predict(np.array([200.0, H / 2, 0.3, 1.0]), None, np.array([True]))
    om = [float(ctrl.predict(LOST)[0][0]) for _ in range(300)]
    assert abs(om[-1]) < 1e-2 and np.all(np.diff(np.abs(om)) <= 1e-9)
    blind = UVC(camera=CAM, lost_row="search")
    a, _ = blind.predict(LOST, None, np.array([True]))
    for _ in range(100):
        a, _ = blind.predict(LOST)
    assert float(a[0]) == 0.0
    with pytest.raises(ValueError, match="lost_row"):
        UVC(camera=CAM, lost_row="spin")
    with pytest.raises(ValueError, match="search_angle"):
        UVC(camera=CAM, lost_row="search", search_angle=0.0)


@functools.cache
def _cross(name: str, lost_row: str, side: float) -> dict:
    """0.3 m beside the row, heading 1 rad across it: the row leaves the image at 0.26 s
    as the robot crosses it (true camera, lag 0.3 s, no noise)."""
    cfg = HarnessConfig.from_scenario(Scenario(), start_pose=(0.0, 0.3 * side, -1.0 * side),
                                      lag=0.3, duration=30.0)
    tr = run_closed_loop(CLASSES[name](camera=CAM, lost_row=lost_row), CAM, cfg)
    ft = np.asarray(tr["features_true"])
    ct = np.abs(np.asarray(tr["cross_track_error"]))
    return {"lost_steps": int(np.sum(ft[:, 3] < 0.5)), "final_valid": bool(ft[-1, 3] > 0.5),
            "max_ct": float(ct.max()), "tail_ct": float(ct[tr["t"] >= 20.0].max())}


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("name", ["IBVS", "RIBVS", "UVC"])
def test_search_regains_a_lost_row(name, side):
    decay = _cross(name, "decay", side)
    search = _cross(name, "search", side)
    print(f"\n[lost row, side {side:+.0f}] {name}: decay {decay}, search {search}")
    assert decay["lost_steps"] > 2000 and not decay["final_valid"] and decay["max_ct"] > 5.0
    assert search["final_valid"] and search["lost_steps"] < 300
    assert search["max_ct"] < 1.5 and search["tail_ct"] < 0.02
