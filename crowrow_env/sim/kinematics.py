"""Differential-drive kinematics: the unicycle of Eq. (1), wheel mapping, actuator lag.

Wheel mapping (``docs/math.md``; the paper's omega = r(omega_L - omega_R)/d has the wrong sign
for a counter-clockwise theta):

    v = r (omega_R + omega_L) / 2,    omega = r (omega_R - omega_L) / d.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def unicycle_to_wheels(v: float, omega: float, r: float, d: float) -> tuple[float, float]:
    """Wheel speeds (omega_L, omega_R) in rad/s for body velocities (v, omega)."""
    return (v - omega * d / 2.0) / r, (v + omega * d / 2.0) / r


def wheels_to_unicycle(omega_L: float, omega_R: float, r: float, d: float) -> tuple[float, float]:
    """Body velocities (v, omega) for wheel speeds (omega_L, omega_R)."""
    return r * (omega_R + omega_L) / 2.0, r * (omega_R - omega_L) / d


def integrate_unicycle(
    x: float, y: float, theta: float, v: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """Exact integration of Eq. (1) over dt with (v, omega) held constant (an arc)."""
    if abs(omega) < 1e-9:
        c, s = math.cos(theta), math.sin(theta)
        return x + v * dt * c, y + v * dt * s, theta + omega * dt
    th1 = theta + omega * dt
    R = v / omega
    return x + R * (math.sin(th1) - math.sin(theta)), y - R * (math.cos(th1) - math.cos(theta)), th1


class FirstOrderLag:
    """Unmodeled actuator dynamics D(s) = 1/(lambda s + 1), discretised exactly for a
    zero-order-hold input over steps of ``dt``. ``lam = 0`` is a pass-through."""

    def __init__(self, lam: float, dt: float, size: int = 2) -> None:
        if not (lam >= 0.0 and math.isfinite(lam)):
            raise ValueError(f"actuator lag lambda must be finite and >= 0, got {lam!r}")
        self.lam = float(lam)
        self.alpha = 1.0 if lam == 0.0 else 1.0 - math.exp(-dt / lam)
        self.y = np.zeros(size)

    def reset(self, value: NDArray[np.float64] | float = 0.0) -> None:
        self.y[:] = value

    def step(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Advance one step with input ``u``; returns the output after the step."""
        self.y += self.alpha * (np.asarray(u, dtype=float) - self.y)
        return self.y

    def step2(self, u0: float, u1: float) -> tuple[float, float]:
        """:meth:`step` for a size-2 lag with float inputs, without array overhead (the
        env's per-step path); returns the two outputs."""
        y, a = self.y, self.alpha
        y0 = float(y[0]) + a * (u0 - float(y[0]))
        y1 = float(y[1]) + a * (u1 - float(y[1]))
        y[0], y[1] = y0, y1
        return y0, y1


class KinematicRobot:
    """A unicycle driven through lagged, saturated wheel speeds (the ``kinematic``
    dynamics of the env, and the closed-loop harness's plant). State is kept in Python
    floats: one step costs a few microseconds.

    Args:
        wheel_radius: r (m); the SoyBot's front wheels are 0.40 m in diameter.
        track: d, the distance between the drive-wheel centres (m).
        wheel_speed_max: |omega_L|, |omega_R| limit (rad/s).
        lag: the actuator time constant lambda (s) of D(s).
        dt: integration step (s).
    """

    def __init__(self, wheel_radius: float = 0.2, track: float = 0.75,
                 wheel_speed_max: float = 20.0, lag: float = 0.0, dt: float = 0.01) -> None:
        self.wheel_radius, self.track = float(wheel_radius), float(track)
        self.wheel_speed_max, self.dt = float(wheel_speed_max), float(dt)
        self.set_lag(lag)
        self.reset((0.0, 0.0, 0.0), (0.0, 0.0))

    def set_lag(self, lag: float) -> None:
        self._lag = FirstOrderLag(lag, self.dt)
        self.lag = self._lag.lam

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        """Place the robot at ``pose`` with its wheels already turning at ``wheel_speeds``."""
        x, y, th = (float(v) for v in pose)
        self.xyth = (x, y, th)
        self.wheels = (float(wheel_speeds[0]), float(wheel_speeds[1]))
        self._lag.reset(np.asarray(self.wheels))

    @property
    def pose(self) -> NDArray[np.float64]:
        """(x, y, theta) as a new array."""
        return np.array(self.xyth)

    @property
    def wheel_speeds(self) -> NDArray[np.float64]:
        """(omega_L, omega_R) as a new array."""
        return np.array(self.wheels)

    def step(self, omega_L_cmd: float, omega_R_cmd: float) -> tuple[float, float]:
        """Apply wheel-speed commands for one step; returns the applied (v, omega)."""
        lim = self.wheel_speed_max
        wl, wr = self._lag.step2(min(max(float(omega_L_cmd), -lim), lim),
                                 min(max(float(omega_R_cmd), -lim), lim))
        self.wheels = (wl, wr)
        v, w = wheels_to_unicycle(wl, wr, self.wheel_radius, self.track)
        self.xyth = integrate_unicycle(*self.xyth, v, w, self.dt)
        return v, w

def wrap_angle(a: float) -> float:
    """``a`` wrapped into (-pi, pi]."""
    w = math.atan2(math.sin(a), math.cos(a))
    return w + 2 * math.pi if w <= -math.pi else w
