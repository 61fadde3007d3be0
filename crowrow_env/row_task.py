"""Follow one row: the row-following task (:class:`RowTask`, the env's ``task="row"``).

One :class:`RowTask` per env, reset at every episode and stepped at every control step.
It follows the field's followed row: the errors to it (``field.track``), the line the
camera should see (``field.row_line``), and the rules below.

* **Reward**: the terms of :func:`crowrow_env.rewards.reward_terms`, with ds the arc
  length gained along the followed row.
* **Termination** (the robot failed): it left the row corridor, i.e. |cross-track| >
  c0 = row_spacing / 2 after having been inside it (|cross-track| <= c0 once: "reached"),
  or, while still reaching it, |cross-track| > |cross-track at the start| + c0; or it
  tipped over.
* **Truncation** (time is up): not terminated, and t >= the scenario's ``duration`` or the
  arc length s >= row_length - ``end_margin``.
* **Success**, judged at the end of the episode over its last ``success.window`` seconds
  (default 10 s; the whole episode if it is shorter), needs all of:

  - the episode was not terminated and the row was reached;
  - RMS cross-track error < ``success.rms_cross_track`` (default 0.1 m);
  - MAD about the mean of the applied omega < ``success.mad_omega`` (default 0.2 rad/s):
    rIBVS and UVC following the row, noise and perception included, measure 0.010-0.032
    rad/s, while the seed-1,000,005 limit cycle on ``paper`` runs at 0.52-0.57 rad/s,
    though centred well enough for the RMS bound;
  - plants damaged per 100 m driven < ``success.damage_per_100m`` (default 20): steady
    following damages none, the limit cycle 214-294, its wheels weaving over the row;
  - forward progress: the arc length gained along the row over the window >=
    :data:`PROGRESS` (0.8) x v_d x the window's duration, so a robot that stops (or
    crawls) on the row does not succeed however well centred it is.

  A bound set to ``null`` in the scenario is not checked (the progress bound always is).
  :meth:`RowTask.success_metrics` gives the measured values (``info["success_metrics"]``
  at the end); ``progress`` is the arc length gained over v_d x the window's duration.
"""

from __future__ import annotations

import math
from typing import Any

from crowrow_env.rewards import RewardWeights, reward_terms, zero_terms
from crowrow_env.scenario import Scenario
from crowrow_env.sim.field import Field
from crowrow_env.sim.kinematics import wrap_angle

#: The forward progress that success needs: the arc length gained over the success
#: window, as a fraction of v_d x the window's duration.
PROGRESS = 0.8


def _mad(values: list[float]) -> float:
    """Mean absolute deviation about the mean."""
    if not values:
        return float("nan")
    m = sum(values) / len(values)
    return sum(abs(v - m) for v in values) / len(values)


class RowTask:
    """Follow the field's followed row: reward, termination, truncation and success of
    one episode (module doc); an implementation of :class:`crowrow_env.task.Task`.

    Args:
        scenario: the validated scenario (duration, end_margin, row spacing, v_d, success).
        dt: the control period h (s).
        weights: the reward's weights (default :class:`RewardWeights`).
        omega_max: the yaw-rate action bound (rad/s) that normalises the effort and
            smoothness terms.
    """

    def __init__(self, scenario: Scenario, dt: float, weights: RewardWeights | None = None,
                 omega_max: float = 1.5) -> None:
        self.scenario = scenario
        self.dt = float(dt)
        self.weights = weights or RewardWeights()
        self.omega_max = float(omega_max)
        self.v_d = scenario.v_d
        self.half_spacing = 0.5 * scenario.field.row_spacing
        self.rule = scenario.success
        self._n_window = max(1, int(round(self.rule.window / self.dt)))
        self._t_end = scenario.duration - 1e-9
        self.field: Field | None = None
        self.start(0.0, 0.0, math.inf)

    # ------------------------------------------------------------ the Task protocol
    def reset(self, field: Field, pose: tuple[float, float, float],
              damaged: int = 0) -> dict[str, Any]:
        """Start an episode on ``field`` at ``pose``; the start state's ``info`` keys."""
        self.field = field
        ct0, _, s0 = field.track(pose[:2])
        _, row_heading, _ = field.track(pose)
        self._omega_cmd_prev = 0.0
        self._damage_prev = int(damaged)
        self.start(ct0, s0, field.row_length, damaged)
        return {"cross_track_error": ct0, "heading_error": wrap_angle(pose[2] - row_heading),
                "arc_length": s0, "reward_terms": zero_terms()}

    def step(self, t: float, pose: tuple[float, float, float], v: float, omega: float,
             omega_cmd: float, damaged: int, distance: float, tipped: bool
             ) -> tuple[dict[str, Any], float, bool, bool]:
        """One control step (:meth:`crowrow_env.task.Task.step`)."""
        assert self.field is not None, "reset() first"
        ct, row_heading, s = self.field.track(pose)
        ds = s - self.s[-1]
        heading_error = wrap_angle(pose[2] - row_heading)
        terminated, truncated = self.update(t, ct, s, omega, damaged, distance, tipped)
        om = self.omega_max
        terms = reward_terms(
            self.weights, h=self.dt, v_d=self.v_d, ds=ds, ct=ct,
            heading_error=heading_error, omega_norm=omega / om,
            d_omega_cmd_norm=(omega_cmd - self._omega_cmd_prev) / om,
            new_damage=damaged - self._damage_prev, failed=terminated)
        self._omega_cmd_prev, self._damage_prev = omega_cmd, damaged
        info = {"cross_track_error": ct, "heading_error": heading_error, "arc_length": s,
                "reward_terms": terms}
        return info, sum(terms.values()), terminated, truncated

    def terrain_corridor(self, field: Field, pose: tuple[float, float, float],
                         robot_length: float) -> float:
        """|cross-track at the start| + half the row spacing (the corridor the robot may
        not leave) + the robot's length + 1 m."""
        return abs(field.track(pose)[0]) + self.half_spacing + robot_length + 1.0

    def row_line(self, pose: tuple[float, float, float], t_x: float
                 ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The followed row's line as seen from ``pose`` (``Field.row_line``), in 3-D."""
        assert self.field is not None, "reset() first"
        p, d = self.field.row_line(pose, t_x=t_x)
        (px, py), (dx, dy) = p.tolist(), d.tolist()
        return (px, py, 0.0), (dx, dy, 0.0)

    # ------------------------------------------------------------ the rules
    def start(self, ct0: float, s0: float, row_length: float, damaged: int = 0) -> None:
        """Start the rules' record at cross-track error ``ct0`` (m) and arc length ``s0``
        (m) on a row ``row_length`` long, with ``damaged`` plants already damaged."""
        self.reached = False  # set by the first step inside the corridor
        self.ct_start = abs(ct0)
        self._s_end = row_length - self.scenario.end_margin
        self.terminated = self.truncated = False
        self.ct: list[float] = []  # per step
        self.omega: list[float] = []
        self.damage: list[int] = [int(damaged)]  # at the start, then per step
        self.distance: list[float] = [0.0]
        self.s: list[float] = [float(s0)]

    def update(self, t: float, ct: float, s: float, omega: float, damaged: int,
               distance: float, tipped: bool) -> tuple[bool, bool]:
        """Record one control step's outcome; (terminated, truncated) after it.

        ``t`` (s), ``ct`` cross-track error (m), ``s`` arc length (m), ``omega`` the
        applied yaw rate (rad/s), ``damaged`` plants damaged so far, ``distance`` driven so
        far (m), ``tipped`` whether the robot tipped over."""
        half = self.half_spacing
        a = ct if ct >= 0.0 else -ct
        if a <= half:
            self.reached = True
        terminated = a > (half if self.reached else self.ct_start + half) or tipped
        truncated = not terminated and (t >= self._t_end or s >= self._s_end)
        self.ct.append(ct)
        self.omega.append(omega)
        self.damage.append(damaged)
        self.distance.append(distance)
        self.s.append(s)
        self.terminated, self.truncated = terminated, truncated
        return terminated, truncated

    def success_metrics(self) -> dict[str, float]:
        """Over the last ``window`` s: RMS cross-track error (m), MAD of the applied
        omega (rad/s), plants damaged per 100 m driven, and the progress (the arc length
        gained over v_d x the window's duration); NaN before any step."""
        n = self._n_window
        ct, om = self.ct[-n:], self.omega[-n:]
        if not ct:
            nan = float("nan")
            return {"rms_cross_track": nan, "mad_omega": nan, "damage_per_100m": nan,
                    "progress": nan}
        k = max(0, len(self.damage) - 1 - n)  # the state just before the window
        dmg = self.damage[-1] - self.damage[k]
        dist = self.distance[-1] - self.distance[k]
        window_s = (len(self.s) - 1 - k) * self.dt
        return {
            "rms_cross_track": math.sqrt(sum(c * c for c in ct) / len(ct)),
            "mad_omega": _mad(om),
            "damage_per_100m": 100.0 * dmg / dist if dist > 0 else (0.0 if dmg == 0 else
                                                                    math.inf),
            "progress": (self.s[-1] - self.s[k]) / (self.v_d * window_s),
        }

    def is_success(self) -> bool:
        """The success rule (module doc), for the episode so far."""
        if self.terminated or not self.reached or not self.ct:
            return False
        m = self.success_metrics()
        bounded = all(bound is None or m[key] < bound for key, bound in (
            ("rms_cross_track", self.rule.rms_cross_track),
            ("mad_omega", self.rule.mad_omega),
            ("damage_per_100m", self.rule.damage_per_100m)))
        return bounded and m["progress"] >= PROGRESS
