"""Differential-drive kinematics: the unicycle of Eq. (1), wheel mapping, actuator lag.

Wheel mapping (MATH.md; the paper's omega = r(omega_L - omega_R)/d has the wrong sign
for a counter-clockwise theta):

    v = r (omega_R + omega_L) / 2,    omega = r (omega_R - omega_L) / d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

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


@dataclass
class KinematicRobot:
    """A unicycle driven through lagged, saturated wheel speeds (the ``kinematic``
    dynamics of the env, and the closed-loop harness's plant).

    Attributes:
        wheel_radius: r (m); the SoyBot's front wheels are 0.40 m in diameter.
        track: d, the distance between the drive-wheel centres (m).
        wheel_speed_max: |omega_L|, |omega_R| limit (rad/s).
        lag: the actuator time constant lambda (s) of D(s).
        dt: integration step (s).
    """

    wheel_radius: float = 0.2
    track: float = 0.75
    wheel_speed_max: float = 20.0
    lag: float = 0.0
    dt: float = 0.01
    pose: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        self._lag = FirstOrderLag(self.lag, self.dt)
        self.wheel_speeds = np.zeros(2)

    def set_lag(self, lag: float) -> None:
        self.lag = lag
        self._lag = FirstOrderLag(lag, self.dt)

    def reset(self, pose: tuple[float, float, float], wheel_speeds: tuple[float, float]) -> None:
        """Place the robot at ``pose`` with its wheels already turning at ``wheel_speeds``."""
        self.pose = np.array(pose, dtype=float)
        self.wheel_speeds = np.array(wheel_speeds, dtype=float)
        self._lag.reset(self.wheel_speeds)

    def step(self, omega_L_cmd: float, omega_R_cmd: float) -> tuple[float, float]:
        """Apply wheel-speed commands for one step; returns the applied (v, omega)."""
        lim = self.wheel_speed_max
        cmd = np.array([min(max(omega_L_cmd, -lim), lim), min(max(omega_R_cmd, -lim), lim)])
        self.wheel_speeds = self._lag.step(cmd).copy()
        v, w = wheels_to_unicycle(
            self.wheel_speeds[0], self.wheel_speeds[1], self.wheel_radius, self.track
        )
        x, y, th = integrate_unicycle(*self.pose, v, w, self.dt)
        self.pose[:] = (x, y, th)
        return v, w
