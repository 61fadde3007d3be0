"""Unicycle kinematics, wheel mapping, actuator lag and the kinematic robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowrow_env.sim.kinematics import (
    FirstOrderLag,
    KinematicRobot,
    integrate_unicycle,
    unicycle_to_wheels,
    wheels_to_unicycle,
)

R, D = 0.2, 0.75


def test_wheel_mapping_signs():
    # Right wheel faster than left: counter-clockwise (left) turn, omega > 0.
    v, w = wheels_to_unicycle(5.0, 6.0, R, D)
    assert w > 0
    assert v == pytest.approx(0.2 * 11.0 / 2.0)
    assert w == pytest.approx(0.2 * 1.0 / 0.75)
    v, w = wheels_to_unicycle(6.0, 5.0, R, D)
    assert w < 0
    # A left turn (omega > 0) needs the right wheel faster.
    wl, wr = unicycle_to_wheels(1.5, 0.4, R, D)
    assert wr > wl
    assert wl == pytest.approx((1.5 - 0.4 * 0.375) / 0.2)
    assert wr == pytest.approx((1.5 + 0.4 * 0.375) / 0.2)
    # Turning on the spot.
    wl, wr = unicycle_to_wheels(0.0, 1.0, R, D)
    assert wl == pytest.approx(-wr) and wr > 0


def test_wheel_mapping_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(200):
        v, w = rng.uniform(-3, 3), rng.uniform(-3, 3)
        r, d = rng.uniform(0.05, 0.5), rng.uniform(0.2, 2.0)
        v2, w2 = wheels_to_unicycle(*unicycle_to_wheels(v, w, r, d), r, d)
        assert (v2, w2) == pytest.approx((v, w), abs=1e-12)
        wl, wr = rng.uniform(-10, 10, 2)
        wl2, wr2 = unicycle_to_wheels(*wheels_to_unicycle(wl, wr, r, d), r, d)
        assert (wl2, wr2) == pytest.approx((wl, wr), abs=1e-12)


def _euler(x, y, th, v, w, T, n):
    h = T / n
    for _ in range(n):
        x, y, th = x + h * v * math.cos(th), y + h * v * math.sin(th), th + h * w
    return x, y, th


@pytest.mark.parametrize(
    "v,w", [(1.5, 0.0), (1.5, 0.8), (1.5, -0.8), (-1.0, 0.3), (0.0, 1.0), (2.0, 1e-12)]
)
def test_exact_arc_vs_fine_euler(v, w):
    q0 = (0.3, -0.7, 0.9)
    T = 1.3
    exact = integrate_unicycle(*q0, v, w, T)
    euler = _euler(*q0, v, w, T, 200_000)
    assert exact == pytest.approx(euler, abs=2e-5)


def test_arc_closed_form():
    # A quarter circle of radius 2 from the origin heading +x, turning left.
    x, y, th = integrate_unicycle(0.0, 0.0, 0.0, 2.0, 1.0, math.pi / 2)
    assert (x, y, th) == pytest.approx((2.0, 2.0, math.pi / 2), abs=1e-12)
    # Straight line.
    assert integrate_unicycle(1.0, 2.0, math.pi / 2, 1.0, 0.0, 3.0) == pytest.approx(
        (1.0, 5.0, math.pi / 2), abs=1e-12
    )
    # Composition: two half-steps equal one step (exactness of the arc).
    q = integrate_unicycle(0.1, 0.2, 0.3, 1.5, 0.7, 0.05)
    q2 = integrate_unicycle(*integrate_unicycle(0.1, 0.2, 0.3, 1.5, 0.7, 0.025), 1.5, 0.7, 0.025)
    assert q == pytest.approx(q2, abs=1e-14)


@pytest.mark.parametrize("lam", [0.1, 0.3, 0.5])
def test_first_order_lag_step_response(lam):
    dt = 0.01
    lag = FirstOrderLag(lam, dt, size=2)
    u = np.array([1.0, -2.0])
    for k in range(1, 301):
        y = lag.step(u).copy()
        expected = (1.0 - math.exp(-k * dt / lam)) * u
        np.testing.assert_allclose(y, expected, rtol=1e-10, atol=1e-12)
    # 63.2 % at t = lambda.
    lag.reset(0.0)
    n = int(round(lam / dt))
    for _ in range(n):
        y = lag.step(np.array([1.0, 1.0]))
    assert y[0] == pytest.approx(1 - math.exp(-1), rel=1e-9)


def test_first_order_lag_passthrough_and_reset():
    lag = FirstOrderLag(0.0, 0.01)
    np.testing.assert_array_equal(lag.step(np.array([3.0, -1.0])), [3.0, -1.0])
    lag = FirstOrderLag(0.2, 0.01)
    lag.reset(np.array([2.0, 2.0]))
    np.testing.assert_allclose(lag.step(np.array([2.0, 2.0])), [2.0, 2.0])
    with pytest.raises(ValueError):
        FirstOrderLag(-0.1, 0.01)


def test_kinematic_robot_straight_and_turn():
    robot = KinematicRobot(wheel_radius=R, track=D, dt=0.01)
    robot.reset((0.0, 0.0, 0.0), unicycle_to_wheels(1.5, 0.0, R, D))
    for _ in range(100):
        v, w = robot.step(*unicycle_to_wheels(1.5, 0.0, R, D))
    assert (v, w) == pytest.approx((1.5, 0.0))
    np.testing.assert_allclose(robot.pose, [1.5, 0.0, 0.0], atol=1e-12)
    robot.reset((0.0, 0.0, 0.0), unicycle_to_wheels(1.0, 0.5, R, D))
    for _ in range(200):
        robot.step(*unicycle_to_wheels(1.0, 0.5, R, D))
    np.testing.assert_allclose(robot.pose, integrate_unicycle(0, 0, 0, 1.0, 0.5, 2.0),
                               atol=1e-10)
    assert robot.pose[1] > 0  # a left turn


def test_kinematic_robot_saturation():
    robot = KinematicRobot(wheel_radius=R, track=D, wheel_speed_max=10.0, dt=0.01)
    robot.reset((0.0, 0.0, 0.0), (0.0, 0.0))
    v, w = robot.step(50.0, -50.0)
    np.testing.assert_allclose(robot.wheel_speeds, [10.0, -10.0])
    assert v == pytest.approx(0.0)
    assert w == pytest.approx(R * (-10.0 - 10.0) / D)
    v, w = robot.step(50.0, 50.0)
    assert v == pytest.approx(R * 10.0)
    # Commands within the limit pass unchanged.
    robot.step(3.0, -4.0)
    np.testing.assert_allclose(robot.wheel_speeds, [3.0, -4.0])


def test_kinematic_robot_lag():
    lam, dt = 0.3, 0.01
    robot = KinematicRobot(wheel_radius=R, track=D, lag=lam, dt=dt)
    robot.reset((0.0, 0.0, 0.0), (0.0, 0.0))
    for _ in range(30):
        robot.step(5.0, 5.0)
    np.testing.assert_allclose(robot.wheel_speeds, 5.0 * (1 - math.exp(-0.3 / lam)), rtol=1e-10)
    robot.set_lag(0.0)
    robot.step(1.0, 2.0)
    np.testing.assert_allclose(robot.wheel_speeds, [1.0, 2.0])
