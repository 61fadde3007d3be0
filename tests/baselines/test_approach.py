"""Reaching from farther out: the ground line seen by the nominal camera, the approach
bound, and a far start (kinematic harness) that the bound turns from lost to followed."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from baselines import RIBVS, UVC
from baselines.approach import approach_angle, bound_approach, ground_line
from crowrow_env.scenario import Scenario
from crowrow_env.study.harness import HarnessConfig, run_closed_loop
from crowrow_env.vision.camera import CameraModel

CAM = CameraModel()


@pytest.mark.parametrize("pose", [(0.0, 1.0, -0.3), (0.0, 1.5, 0.1), (0.0, -1.2, 0.2),
                                  (0.0, 0.3, 0.1), (0.0, -0.2, -0.1), (0.0, -2.0, 0.3)])
def test_ground_line_recovers_the_row(pose):
    """Row y = 0 along +x; robot at (x, y, theta): the row's direction in the robot frame
    is -theta and its offset along the robot's y axis is -y / cos(theta)."""
    f = CAM.line_features(np.array(pose), np.zeros(2), np.array([1.0, 0.0]))
    assert f.valid
    phi, lateral = ground_line(f.x_v, f.y_v, f.theta_v, CAM)
    _, y, th = pose
    assert phi == pytest.approx(-th, abs=1e-9)
    assert lateral == pytest.approx(-y / math.cos(th), rel=1e-9)
    alpha, side = approach_angle(f.x_v, f.y_v, f.theta_v, CAM)
    assert side == (1.0 if y > 0 else -1.0)  # the row is on the right of a robot at y > 0
    closing = -th if y > 0 else th  # toward y = 0
    assert alpha == pytest.approx(closing, abs=1e-9)


def test_bound_approach():
    # row on the right (s = +1): turning toward it is omega < 0
    assert bound_approach(-0.8, 0.2, 1.0, 0.5, 2.0) == pytest.approx(-0.6)  # limited
    assert bound_approach(-0.3, 0.2, 1.0, 0.5, 2.0) == -0.3  # inside the bound
    assert bound_approach(0.4, 0.2, 1.0, 0.5, 2.0) == 0.4  # turning away: never limited
    assert bound_approach(-0.1, 0.7, 1.0, 0.5, 2.0) == pytest.approx(0.4)  # beyond: away
    # mirrored: row on the left (s = -1), toward it is omega > 0
    assert bound_approach(0.8, 0.2, -1.0, 0.5, 2.0) == pytest.approx(0.6)
    with pytest.raises(ValueError, match="approach_max"):
        UVC(camera=CAM, approach_max=2.0)
    with pytest.raises(ValueError, match="approach_gain"):
        UVC(camera=CAM, approach_max=0.5, approach_gain=0.0)


@functools.cache
def _far_start(cls_name: str, approach_max: float | None) -> dict:
    """1.5 m right of the row, heading 0.15 rad toward it, 1.5 m/s, lag 0.3 s, 2 px /
    0.01 rad noise; the true camera tilted 15% more steeply than believed, the other
    parameters 20%-miscalibrated (draw 3)."""
    believed = CAM.miscalibrated(0.2, np.random.default_rng(3))
    believed = dataclasses.replace(believed, psi=CAM.psi / 1.15)
    cfg = HarnessConfig.from_scenario(Scenario(), start_pose=(0.0, -1.5, 0.15), lag=0.3,
                                      noise={"px": 2.0, "rad": 0.01})
    cls = {"UVC": UVC, "RIBVS": RIBVS}[cls_name]
    policy = cls(camera=believed, dt=cfg.scenario.control_dt, v_d=cfg.scenario.v_d,
                 approach_max=approach_max)
    tr = run_closed_loop(policy, CAM, cfg, seed=3)
    ft = np.asarray(tr["features_true"])
    tail = tr["t"] >= 40.0
    return {"lost": bool(np.any(ft[:, 3] < 0.5)),
            "max_heading": float(np.max(np.abs(tr["heading_error"]))),
            "tail_ct": float(np.max(np.abs(np.asarray(tr["cross_track_error"])[tail])))}


def test_far_start_uvc_unbounded_loses_the_row():
    s = _far_start("UVC", None)
    print(f"\n[far start] UVC unbounded: {s}")
    assert s["lost"] and s["max_heading"] > 1.0


@pytest.mark.parametrize("name", ["UVC", "RIBVS"])
def test_far_start_bounded_follows(name):
    s = _far_start(name, 0.5)
    print(f"\n[far start] {name} approach_max=0.5: {s}")
    assert not s["lost"]
    assert s["max_heading"] < 0.85
    assert s["tail_ct"] < 0.05


def test_wide_start_scenario_draws_both_sides_in_view():
    from crowrow_env.env import CropRowEnv
    from crowrow_env.scenario import ScenarioError, load_scenario

    sc = load_scenario("wide_start")
    assert sc.start.both_sides and sc.start.in_view
    env = CropRowEnv(scenario=sc, dynamics="kinematic")
    cts, heads = [], []
    for seed in range(1_000_000, 1_000_030):
        obs, info = env.reset(seed=seed)
        assert obs[3] == 1.0  # the row is in view at the start
        cts.append(info["cross_track_error"])
        heads.append(info["heading_error"])
    cts, heads = np.abs(np.array(cts)), np.array(heads)
    assert np.all((cts > 0.49) & (cts < 2.01)) and np.all(np.abs(heads) <= 0.3 + 1e-9)
    signed = np.array([env.reset(seed=s)[1]["cross_track_error"]
                       for s in range(1_000_000, 1_000_030)])
    assert 5 <= np.sum(signed > 0) <= 25  # both sides
    env.close()
    with pytest.raises(ScenarioError, match="start.jitter_y"):
        load_scenario("wide_start", {"start": {"jitter_y": -1.0}})
    with pytest.raises(ScenarioError, match="start.both_sides"):
        load_scenario("wide_start", {"start": {"both_sides": 1}})
