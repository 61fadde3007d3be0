"""Action types: the env's ``action_type`` axis, one class each, in :data:`ACTION_TYPES`.

An action type knows its Box (:attr:`ActionType.space`, physical units) and turns an
action into the wheel-speed commands (:meth:`ActionType.to_wheels`), with whether the
applied action differs from the command: clipped to the Box, or a (v, omega) whose wheel
speeds exceed the wheels' limit, so the robot saturates them. A NaN or infinite action,
one of the wrong shape, or one that is not real numbers (complex, str, object, the
string ``"0.1"``) raises ValueError. ``to_wheels`` runs every step: plain floats after
one conversion.

* ``omega``: [omega] rad/s in [-omega_max, omega_max], with v = v_d (the paper's setting);
* ``unicycle``: [v, omega], v in [0, v_max] m/s;
* ``wheels``: [omega_L, omega_R] rad/s, each within the wheels' limit.

A new action type is one subclass with ``name``, ``_bounds`` and ``_wheels``, and one
entry of :data:`ACTION_TYPES`.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from crowrow_env.sim.kinematics import unicycle_to_wheels
from crowrow_env.sim.robot import RobotSpec

_REAL_KINDS = frozenset("fiu")  # numpy dtype kinds of a real action: float, int, uint


class ActionType:
    """The base of the action types (module docstring).

    Args:
        robot_spec: the robot (wheel radius, track, wheel-speed limit).
        v_d: the desired speed (m/s), for ``omega``.
        omega_max: the yaw-rate bound (rad/s).
        v_max: the speed bound (m/s).
    """

    name: ClassVar[str]

    def __init__(self, robot_spec: RobotSpec, v_d: float, omega_max: float,
                 v_max: float) -> None:
        self.v_d, self.omega_max, self.v_max = float(v_d), float(omega_max), float(v_max)
        self._r, self._d = robot_spec.wheel_radius, robot_spec.track
        self._wmax = float(robot_spec.wheel_speed_limit)
        lo, hi = self._bounds()
        self.space = spaces.Box(np.array(lo, np.float32), np.array(hi, np.float32))
        self._lo = self.space.low.astype(float).tolist()
        self._hi = self.space.high.astype(float).tolist()
        self._shape = self.space.shape

    def _bounds(self) -> tuple[list[float], list[float]]:
        """The Box's (low, high) in physical units."""
        raise NotImplementedError

    def _wheels(self, a: list[float]) -> tuple[float, float]:
        """Wheel speeds (rad/s) of the clipped action ``a``."""
        raise NotImplementedError

    def values(self, action: Any) -> list[float]:
        """``action`` as plain floats, checked for type, shape and finiteness."""
        if (type(action) is np.ndarray and action.shape == self._shape
                and action.dtype.kind in _REAL_KINDS):
            vals: list[float] = action.tolist()  # the common case: the action space's own shape
        else:
            a = np.asarray(action) if not isinstance(action, (str, bytes)) else None
            if a is None or a.dtype.kind not in _REAL_KINDS:
                raise ValueError(f"action must be real numbers (an array of shape "
                                 f"{self._shape}), got {type(action).__name__} "
                                 f"{action!r:.60}")
            a = a.astype(np.float64)
            vals = a.reshape(-1).tolist()
            if len(vals) != len(self._lo) or a.ndim > 1 and a.shape != self._shape:
                raise ValueError(f"action must have shape {self._shape} for "
                                 f"action_type={self.name!r}, got {np.shape(action)}")
        if not all(map(math.isfinite, vals)):
            raise ValueError(f"action must be finite, got {vals}")
        return vals

    def to_wheels(self, action: Any) -> tuple[float, float, bool]:
        """(omega_L, omega_R) commands (rad/s) for ``action``, and whether the applied
        action differs from it (module docstring)."""
        vals = self.values(action)
        clipped = [min(max(x, lo), hi) for x, lo, hi in zip(vals, self._lo, self._hi)]
        wl, wr = self._wheels(clipped)
        wmax = self._wmax
        return wl, wr, clipped != vals or abs(wl) > wmax or abs(wr) > wmax


class OmegaAction(ActionType):
    """[omega] rad/s at v = v_d."""

    name = "omega"

    def _bounds(self) -> tuple[list[float], list[float]]:
        return [-self.omega_max], [self.omega_max]

    def _wheels(self, a: list[float]) -> tuple[float, float]:
        return unicycle_to_wheels(self.v_d, a[0], self._r, self._d)

    def to_wheels(self, action: Any) -> tuple[float, float, bool]:
        # the paper's setting, the hot path of every baseline: one value, no list work
        if (type(action) is np.ndarray and action.shape == self._shape
                and action.dtype.kind in _REAL_KINDS):
            x = action.tolist()[0]
            if not math.isfinite(x):
                raise ValueError(f"action must be finite, got {[x]}")
        else:
            x = self.values(action)[0]
        lo, hi = self._lo[0], self._hi[0]
        w = lo if x < lo else (hi if x > hi else x)
        wl, wr = unicycle_to_wheels(self.v_d, w, self._r, self._d)
        return wl, wr, w != x or abs(wl) > self._wmax or abs(wr) > self._wmax


class UnicycleAction(ActionType):
    """[v, omega]: m/s in [0, v_max] and rad/s in [-omega_max, omega_max]."""

    name = "unicycle"

    def _bounds(self) -> tuple[list[float], list[float]]:
        return [0.0, -self.omega_max], [self.v_max, self.omega_max]

    def _wheels(self, a: list[float]) -> tuple[float, float]:
        return unicycle_to_wheels(a[0], a[1], self._r, self._d)


class WheelsAction(ActionType):
    """[omega_L, omega_R] rad/s, each within the wheels' limit (so never saturated)."""

    name = "wheels"

    def _bounds(self) -> tuple[list[float], list[float]]:
        return [-self._wmax] * 2, [self._wmax] * 2

    def _wheels(self, a: list[float]) -> tuple[float, float]:
        return a[0], a[1]

    def to_wheels(self, action: Any) -> tuple[float, float, bool]:
        vals = self.values(action)
        clipped = [min(max(x, lo), hi) for x, lo, hi in zip(vals, self._lo, self._hi)]
        return clipped[0], clipped[1], clipped != vals  # the Box is the wheels' limit


#: The action types by the env's ``action_type`` keyword.
ACTION_TYPES: dict[str, type[ActionType]] = {
    c.name: c for c in (OmegaAction, UnicycleAction, WheelsAction)}
