"""The analytic row switcher's plan and input checks (baselines.row_switch); its runs on
whole fields are in tests/task/test_field_task.py."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.row_switch import (
    BODY_LAG,
    YAW_SCALE,
    RowSwitcher,
    Switch,
    plan_switches,
    serpentine,
)
from crowrow_env.coverage import row_order
from crowrow_env.env import CropRowEnv
from crowrow_env.vision.camera import CameraModel


def test_the_switchers_plan_is_the_tasks_order() -> None:
    for n in range(1, 9):
        for pattern in ("next_row", "skip_one"):
            assert serpentine(n, pattern) == row_order(n, n, pattern)
    assert plan_switches(6, "next_row", 0.75, "right") == [
        (1.0, 0.75), (-1.0, 0.75), (1.0, 0.75), (-1.0, 0.75), (1.0, 0.75)]
    # skip one from the right edge: 0 -> 2 (left of +x), 2 -> 4 (right of -x) ... 3 -> 1
    assert plan_switches(6, "skip_one", 0.75, "right") == [
        (1.0, 1.5), (-1.0, 1.5), (1.0, 0.75), (1.0, 1.5), (-1.0, 1.5)]
    assert plan_switches(4, "next_row", 0.75, "left") == [(-1.0, 0.75), (1.0, 0.75),
                                                         (-1.0, 0.75)]


def test_the_switcher_rejects_a_row_scenario_and_bad_observations() -> None:
    env = CropRowEnv(scenario="nominal", dynamics="kinematic")
    with pytest.raises(ValueError, match="whole-field scenario"):
        RowSwitcher.from_env(env)
    env.close()
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        RowSwitcher().predict(np.zeros(4))


# ------------------------------------------------------------------ the state machine's
# odometry and its row tracking, on line features made by the camera model



def _obs(cam: CameraModel, pose: tuple[float, float, float], row_y: float | None,
         d: float = 0.0, dth: float = 0.0, row_end: float = 0.0,
         jitter: float = 0.0) -> np.ndarray:
    """The switcher's observation of the straight row y = row_y (along x) seen from
    ``pose``, with the wheel odometry (d, dth); ``jitter`` (px) makes a new frame."""
    if row_y is None:
        feats = np.zeros(4)
    else:
        f = cam.line_features(pose, (0.0, row_y), (1.0, 0.0))
        feats = f.as_observation().astype(float) if f.valid else np.zeros(4)
        feats[1] += jitter
    return np.array([*feats, d, dth, row_end])


def test_the_odometry_integrates_the_position_along_the_lagged_body_heading() -> None:
    for lag in (0.0, 0.35):
        sw = RowSwitcher(plan=[(1.0, 0.75)], body_lag=lag, yaw_scale=1.0)
        m = Switch(state="drive_out", out_distance=1e9)
        for _ in range(100):  # 1 s at 1.5 m/s with the wheels turning at 1 rad/s
            sw.step(np.array([0, 0, 0, 0, 0.015, 0.01, 0]), m)
        assert m.th == pytest.approx(1.0)
        if lag == 0.0:  # the arc of radius 1.5 m
            assert m.thb == m.th
            assert (m.x, m.y) == pytest.approx((1.5 * np.sin(1.0), 1.5 * (1 - np.cos(1.0))),
                                              abs=0.01)
        else:  # a first-order lag behind a ramp: r tau (1 - exp(-t / tau)) behind it
            assert m.th - m.thb == pytest.approx(0.35 * (1 - np.exp(-1 / 0.35)), rel=0.03)
            assert m.y < 1.5 * (1 - np.cos(1.0)) - 0.1  # the body has turned less
    # the plants' calibrations: the PyBullet body lags its wheels, the kinematic one not
    assert BODY_LAG["pybullet"] > 0 and BODY_LAG["kinematic"] == 0.0
    assert YAW_SCALE["kinematic"] == 1.0
    with pytest.raises(ValueError, match="body_lag"):
        RowSwitcher(body_lag=-0.1)


def test_the_approach_tracks_the_row_it_saw_first_and_not_its_neighbour() -> None:
    cam = CameraModel()
    sw = RowSwitcher(camera=cam, plan=[(1.0, 0.75)])
    # the drive out's frame: the row just left is y = 0, the planned one y = 0.75; the
    # robot heads back (-x) at y = 0.6, 0.15 m short of the planned row
    pose = (2.0, 0.6, np.pi)
    m = Switch(state="approach", x=2.0, y=0.6, th=np.pi, thb=np.pi)
    sw.step(_obs(cam, pose, 0.75), m)
    assert m.acquired and m.ae == pytest.approx(0.15, abs=0.01)
    assert m.valid_frames == 1
    # the camera jumps to the row just left (0.6 m away): not the tracked row
    sw.step(_obs(cam, pose, 0.0), m)
    assert m.ae == pytest.approx(0.15, abs=0.01) and m.valid_frames == 0
    # a row first seen far from where the odometry puts the planned one is not taken
    fresh = Switch(state="approach", x=2.0, y=0.6, th=np.pi, thb=np.pi)
    sw.step(_obs(cam, pose, 0.0), fresh)
    assert not fresh.acquired
    # the planned row for `handover` frames in a row, aligned: follow it, switch done
    for i in range(sw.handover):
        sw.step(_obs(cam, pose, 0.75, jitter=0.01 * (i + 1)), m)
    assert m.state == "follow" and m.k == 1


def test_in_the_row_a_neighbour_seen_through_a_gap_shows_the_row_and_no_other_line_does(
) -> None:
    cam = CameraModel()
    sw = RowSwitcher(camera=cam, plan=[(1.0, 0.75)], row_spacing=0.75)
    m = Switch(row_dist=10.0)
    pose = [0.0, 0.02, 0.0]  # 2 cm left of the row y = 0, along it
    for i in range(20):  # the tracked pose to the row converges on the camera's
        pose[0] += 0.05
        sw.step(_obs(cam, tuple(pose), 0.0, d=0.05, jitter=0.01 * (i % 2)), m)
    assert m.row_ok and m.virtual is None and m.ry == pytest.approx(0.02, abs=0.005)
    # the detector slides onto the left neighbour (y = 0.75): the row, drawn beside it
    sw.step(_obs(cam, tuple(pose), 0.75, d=0.05), m)
    assert m.row_ok and m.virtual is not None and m.state == "follow"
    assert m.virtual == pytest.approx(_obs(cam, tuple(pose), 0.0)[:4], abs=0.5)
    # a line 0.4 m beside the row is neither it nor a neighbour: straight on by odometry
    omega = sw.step(_obs(cam, tuple(pose), -0.4, d=0.05), m)
    assert not m.row_ok and m.state == "follow"
    assert omega == pytest.approx(-sw.k_hold * m.rth)
    # a gap after the row-end flag: the row comes back within gap_bridge, the flag clears
    m.lost_dist = 0.0
    sw.step(_obs(cam, tuple(pose), 0.0, d=0.05, row_end=1.0, jitter=0.02), m)
    assert m.seen_end
    for _ in range(5):
        sw.step(_obs(cam, tuple(pose), None, d=0.05), m)
    assert m.state == "follow"
    sw.step(_obs(cam, tuple(pose), 0.0, d=0.05, jitter=0.03), m)
    assert m.row_ok and not m.seen_end
    # the row's end: the flag, then nothing for more than gap_bridge: drive out
    sw.step(_obs(cam, tuple(pose), 0.0, d=0.05, row_end=1.0, jitter=0.04), m)
    for _ in range(int(sw.gap_bridge / 0.05) + 2):
        sw.step(_obs(cam, tuple(pose), None, d=0.05), m)
    assert m.state == "drive_out"
