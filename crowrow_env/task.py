"""The task's episode rules: corridor termination, truncation and success.

One :class:`RowTask` per env, reset at every episode and updated at every control step
with the step's cross-track error, arc length, applied omega, plant damage and distance.

* **Termination** (the robot failed): it left the row corridor, i.e. |cross-track| >
  c0 = row_spacing / 2 after having been inside it (|cross-track| <= c0 once: "reached"),
  or, while still reaching it, |cross-track| > |cross-track at the start| + c0; or it
  tipped over.
* **Truncation** (time is up): not terminated, and t >= the scenario's ``duration`` or the
  arc length s >= row_length - ``end_margin``.
* **Success**, judged at the end of the episode over its last ``success.window`` seconds
  (default 10 s), needs all of:

  - the episode was not terminated and the row was reached;
  - RMS cross-track error < ``success.rms_cross_track`` (default 0.1 m);
  - MAD about the mean of the applied omega < ``success.mad_omega`` (default 0.2 rad/s):
    rIBVS and UVC following the row, noise and perception included, measure 0.010-0.032
    rad/s, while the seed-1,000,005 limit cycle on ``paper`` runs at 0.52-0.57 rad/s,
    though centred well enough for the RMS bound;
  - plants damaged per 100 m driven < ``success.damage_per_100m`` (default 20): steady
    following damages none, the limit cycle 214-294, its wheels weaving over the row.

  A bound set to ``null`` in the scenario is not checked. :meth:`RowTask.success_metrics`
  gives the three measured values (``info["success_metrics"]`` at the end).
"""

from __future__ import annotations

import math

from crowrow_env.scenario import Scenario


def _mad(values: list[float]) -> float:
    """Mean absolute deviation about the mean."""
    if not values:
        return float("nan")
    m = sum(values) / len(values)
    return sum(abs(v - m) for v in values) / len(values)


class RowTask:
    """Termination, truncation and success of one row-following episode (module doc).

    Args:
        scenario: the validated scenario (duration, end_margin, row spacing, success).
        dt: the control period h (s).
    """

    def __init__(self, scenario: Scenario, dt: float) -> None:
        self.scenario = scenario
        self.dt = float(dt)
        self.half_spacing = 0.5 * scenario.field.row_spacing
        self.rule = scenario.success
        self._n_window = max(1, int(round(self.rule.window / self.dt)))
        self._t_end = scenario.duration - 1e-9
        self.reset(0.0, math.inf)

    def reset(self, ct0: float, row_length: float, damaged: int = 0) -> None:
        """Start an episode at cross-track error ``ct0`` (m) on a row ``row_length`` long,
        with ``damaged`` plants already damaged."""
        self.reached = False  # set by the first step inside the corridor
        self.ct_start = abs(ct0)
        self._s_end = row_length - self.scenario.end_margin
        self.terminated = self.truncated = False
        self.ct: list[float] = []  # per step
        self.omega: list[float] = []
        self.damage: list[int] = [int(damaged)]  # at reset, then per step
        self.distance: list[float] = [0.0]

    def step(self, t: float, ct: float, s: float, omega: float, damaged: int,
             distance: float, tipped: bool) -> tuple[bool, bool]:
        """Record one control step; (terminated, truncated) after it.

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
        self.terminated, self.truncated = terminated, truncated
        return terminated, truncated

    def success_metrics(self) -> dict[str, float]:
        """Over the last ``window`` s: RMS cross-track error (m), MAD of the applied
        omega (rad/s) and plants damaged per 100 m driven (NaN before any step)."""
        n = self._n_window
        ct, om = self.ct[-n:], self.omega[-n:]
        if not ct:
            nan = float("nan")
            return {"rms_cross_track": nan, "mad_omega": nan, "damage_per_100m": nan}
        k = max(0, len(self.damage) - 1 - n)  # the state just before the window
        dmg = self.damage[-1] - self.damage[k]
        dist = self.distance[-1] - self.distance[k]
        return {
            "rms_cross_track": math.sqrt(sum(c * c for c in ct) / len(ct)),
            "mad_omega": _mad(om),
            "damage_per_100m": 100.0 * dmg / dist if dist > 0 else (0.0 if dmg == 0 else
                                                                    math.inf),
        }

    def is_success(self) -> bool:
        """The success rule (module doc), for the episode so far."""
        if self.terminated or not self.reached or not self.ct:
            return False
        m = self.success_metrics()
        return all(bound is None or m[key] < bound for key, bound in (
            ("rms_cross_track", self.rule.rms_cross_track),
            ("mad_omega", self.rule.mad_omega),
            ("damage_per_100m", self.rule.damage_per_100m)))
