"""Cover a whole field: drive each row to its end, turn in the headland, enter the next
(:class:`FieldTask`, the env's ``task="field"``), on a scenario with ``layout`` and
``coverage`` blocks (:mod:`crowrow_env.coverage`, :mod:`crowrow_env.sim.layout`).

The robot covers K rows in the serpentine order of ``coverage.pattern``; the k-th row
(k = 0, 1, ...) is driven along +x for even k and along -x for odd k, so each switch
turns in the headland at the end where the last row ended. Geometry is straight rows:
row j lies on y = ``row_offsets[j]`` for x in [0, row_length].

**Phases** (``info["phase"]``), from the axle's position u along the current target row
in its direction of travel (u = 0 at the row's start, u = row_length at its end):

* ``entering``: from the start of the episode, and from the moment the axle crosses
  u = 0 after a turn, until u >= ``coverage.entry_length``;
* ``in_row``: from there until u >= row_length: the row is then completed, the next
  row becomes the target, and the phase is ``headland``;
* ``headland``: until the axle crosses the next row's start (u = 0 for it).

**Termination** (a failure; ``info["failure"]`` names it):

* ``boundary``: the axle left the field's outer boundary, the headland's outer edge
  (:func:`crowrow_env.sim.layout.boundary`: the rows' box grown by the headland) grown
  by ``coverage.boundary_margin``;
* ``entry_damage``: more than ``coverage.damage_per_entry`` plants damaged during one
  entry;
* ``missed_row``: at the end of an entry the axle is not within half a row spacing of
  the target row, or it left that corridor while ``in_row``;
* ``tipped``: the robot tipped over.

The episode also ends (``terminated``, a goal state, ``info["is_success"]`` true) once
the order's last (K-th) row is completed; it is truncated at the scenario's
``duration``. The row the episode starts on is the one the start pose lies on, driven
the way it heads (the first row from the scenario's start; the reset option
``start_pose`` of an intervention puts the robot back on another,
:mod:`crowrow_env.study.field`).

**info** per step: ``row`` (the target row's index in the field, 0 = the rightmost),
``phase``, ``rows_completed``, ``headland_overrun`` (m: how far the body has reached
beyond the headland's outer edge in the current or last switch), ``entry_damage``
(plants damaged in the current or last entry), ``switch_time`` (s: the current or last
switch, from a row's end to the next row's ``in_row``), ``cross_track_error`` and
``heading_error`` (to the target row, in its direction of travel), ``failure``
(None, or the reason above) and ``reward_terms``. At the end,
:meth:`FieldTask.success_metrics` holds every switch's and entry's values.

**Reward**: :func:`crowrow_env.rewards.reward_terms`, with ds the progress along the
current target: along the row in rows, and toward the next row's start point (the
decrease of the axle's distance to it) in the headland; the cross-track and heading
terms act in rows and entries only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from crowrow_env.coverage import Coverage, row_order
from crowrow_env.rewards import RewardWeights, reward_terms, zero_terms
from crowrow_env.scenario import Scenario
from crowrow_env.sim.field import Field
from crowrow_env.sim.kinematics import wrap_angle
from crowrow_env.sim.layout import Boundary, boundary
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.vision.camera import CameraModel

PHASES = ("entering", "in_row", "headland")
FAILURES = ("boundary", "entry_damage", "missed_row", "tipped")
#: How far from the camera (m) the row is looked for in :meth:`FieldTask.row_line`, and
#: the step (m) of the points looked at.
VIEW_RANGE, VIEW_STEP = 8.0, 0.25


class FieldTask:
    """The field-coverage task (module docstring); an implementation of
    :class:`crowrow_env.task.Task`.

    Args:
        scenario: a validated scenario with ``layout`` and ``coverage`` blocks.
        dt: the control period h (s).
        weights: the reward's weights.
        omega_max: the yaw-rate action bound (rad/s) normalising effort and smoothness.
        robot: the robot (its body bounds the headland overrun); default the SoyBot on
            the scenario's spacing.
    """

    def __init__(self, scenario: Scenario, dt: float, weights: RewardWeights | None = None,
                 omega_max: float = 1.5, robot: RobotSpec | None = None) -> None:
        if scenario.layout is None or scenario.coverage is None:
            raise ValueError(f"task='field' needs a scenario with layout and coverage "
                             f"blocks (e.g. 'field'), got {scenario.name!r}")
        self.scenario = scenario
        self.layout = scenario.layout
        self.cov: Coverage = scenario.coverage
        self.dt = float(dt)
        self.start_k = 0  # the order index of the row the episode starts on (reset)
        self.weights = weights or RewardWeights()
        self.omega_max = float(omega_max)
        self.v_d = scenario.v_d
        fc = scenario.field
        self.half_spacing = 0.5 * fc.row_spacing
        self.L = fc.row_length
        self.k_rows = fc.n_rows if self.cov.rows is None else self.cov.rows
        rel = row_order(fc.n_rows, self.k_rows, self.cov.pattern)
        self.order = rel if fc.followed == "right" else [fc.n_rows - 1 - r for r in rel]
        self.robot = robot or RobotSpec(track=fc.row_spacing)
        self._camera = CameraModel()
        self.field: Field | None = None
        self.terminated = self.truncated = False
        self._view_key: Any = None
        self._view = (False, False)

    # ------------------------------------------------------------ geometry
    def _target(self) -> tuple[float, float]:
        """(row offset y (m), direction +1 / -1) of the current target row."""
        assert self.field is not None
        return float(self.field.row_offsets[self.order[self.k]]), self._dir

    def _along(self, x: float) -> float:
        """u: the axle's position along the target row in its direction of travel."""
        return x if self._dir > 0 else self.L - x

    def _errors(self, pose: tuple[float, float, float]) -> tuple[float, float]:
        """(cross-track m, + left of the travel direction; heading error rad)."""
        off, d = self._target()
        ct = (pose[1] - off) * d
        return ct, wrap_angle(pose[2] - (0.0 if d > 0 else math.pi))

    def _overrun(self, pose: tuple[float, float, float]) -> float:
        """How far (m) the body reaches beyond the headland's outer edge at ``pose``."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        sp = self.robot
        w = 0.5 * sp.width
        out = 0.0
        for a in (sp.front_overhang, sp.front_overhang - sp.length):
            for b in (-w, w):
                out = max(out, self._edge.outside_by(x + c * a - s * b, y + s * a + c * b))
        return out

    def visible_row(self, pose: tuple[float, float, float], t_x: float,
                    camera: CameraModel | None = None) -> tuple[bool, bool]:
        """(whether some of the target row is in the camera's view from ``pose``,
        whether its far end (in the direction of travel) is): the row's segment sampled
        every :data:`VIEW_STEP` m within :data:`VIEW_RANGE` of the camera, projected by
        ``camera`` (default the nominal ``CameraModel()``) from the flat pose (the
        projection of ``CameraModel.project``, in plain floats: this runs twice a
        frame). The last pose's answer is cached."""
        key = (pose, t_x, self.k, camera)
        if self._view_key == key:
            return self._view
        off, d = self._target()
        cam = camera or self._camera
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        cx, cy = x + t_x * c, y + t_x * s
        lo, hi = max(0.0, cx - VIEW_RANGE), min(self.L, cx + VIEW_RANGE)
        seen = end_seen = False
        if hi > lo and abs(cy - off) <= VIEW_RANGE:
            sp, cp = math.sin(cam.psi), math.cos(cam.psi)
            fx, fy, x0, y0 = cam.fx, cam.fy, cam.x_v0, cam.y_v0
            hw, hh, tx, tz = cam.W / 2, cam.H / 2, cam.t_x, cam.t_z
            n = int((hi - lo) / VIEW_STEP)
            end = self.L if d > 0 else 0.0
            xs = [lo + i * VIEW_STEP for i in range(n + 1)]
            for i, px in enumerate([*xs, end]):
                rx = c * (px - x) + s * (off - y) - tx
                ry = -s * (px - x) + c * (off - y)
                zc = cp * rx + sp * tz
                if zc <= 1e-9:
                    continue
                u = fx * -ry / zc + x0
                v = fy * (-sp * rx + cp * tz) / zc + y0
                if abs(u) <= hw and abs(v) <= hh:
                    if i <= n:
                        seen = True
                    elif lo <= end <= hi:
                        end_seen = True
        self._view_key, self._view = key, (seen, end_seen)
        return self._view

    # ------------------------------------------------------------ the Task protocol
    def reset(self, field: Field, pose: tuple[float, float, float],
              damaged: int = 0) -> dict[str, Any]:
        """Start an episode on ``field`` at ``pose`` (on the first row's approach)."""
        self.field = field
        self._view_key = None
        self._edge: Boundary = boundary(field, self.layout)
        m = self.cov.boundary_margin
        e = self._edge
        self._outer = Boundary(e.x0 - m, e.x1 + m, e.y0 - m, e.y1 + m)
        self.k = self._start_index(field, pose)
        self.start_k = self.k
        self._dir = 1.0 if self.k % 2 == 0 else -1.0
        self.phase = "entering" if self._along(pose[0]) < self.cov.entry_length else "in_row"
        self.rows_completed = 0
        self.covered = False  # the order's last row completed
        self.failure: str | None = None
        self.terminated = self.truncated = False
        self._damage_prev = self._entry_start = int(damaged)
        self._omega_cmd_prev = 0.0
        self.entry_damage = 0
        self.entry_damages: list[int] = []
        self.overrun = 0.0
        self.overruns: list[float] = []
        self.switch_time = 0.0
        self.switch_times: list[float] = []
        self._switch_t0: float | None = None
        self._ct_sq = 0.0
        self._n_in_row = 0
        self._in_row_dist = 0.0
        self._dist_prev = 0.0
        self._goal_dist: float | None = None
        self._u_prev: float | None = self._along(pose[0])
        ct, he = self._errors(pose)
        return self._info(ct, he, zero_terms())

    def _start_index(self, field: Field, pose: tuple[float, float, float]) -> int:
        """The position in the row order of the row the robot starts on: the nearest
        row, driven the way the robot heads (the first row from the scenario's start; an
        intervention's start pose puts it back on the row it was in)."""
        row = int(np.argmin(np.abs(field.row_offsets - pose[1])))
        way = 0 if math.cos(pose[2]) >= 0 else 1
        for k, r in enumerate(self.order):
            if r == row and k % 2 == way:
                return k
        raise ValueError(f"start pose {pose} is not on a row of the coverage order "
                         f"{self.order} heading the way that row is driven")

    def _info(self, ct: float, he: float, terms: dict[str, float]) -> dict[str, Any]:
        return {"row": self.order[self.k], "phase": self.phase,
                "rows_completed": self.rows_completed, "headland_overrun": self.overrun,
                "entry_damage": self.entry_damage, "switch_time": self.switch_time,
                "cross_track_error": ct, "heading_error": he, "failure": self.failure,
                "reward_terms": terms}

    def _next_row(self, t: float) -> None:
        """The target row was completed at time ``t``: on to the next, or done."""
        self.rows_completed += 1
        if self.k == len(self.order) - 1:
            self.covered = True
            return
        self.k += 1
        self._dir = -self._dir
        self.phase = "headland"
        self.overrun = 0.0
        self._switch_t0 = t
        self._goal_dist = None

    def step(self, t: float, pose: tuple[float, float, float], v: float, omega: float,
             omega_cmd: float, damaged: int, distance: float, tipped: bool
             ) -> tuple[dict[str, Any], float, bool, bool]:
        """One control step (:meth:`crowrow_env.task.Task.step`)."""
        assert self.field is not None, "reset() first"
        x, y, _ = pose
        u = self._along(x)
        u_before = u if self._u_prev is None else self._u_prev
        ct, he = self._errors(pose)
        failure = None
        ds = 0.0
        if self.phase == "headland":
            self.overrun = max(self.overrun, self._overrun(pose))
            self.switch_time = t - (self._switch_t0 or 0.0)
            off, d = self._target()
            gx = 0.0 if d > 0 else self.L
            dist = math.hypot(x - gx, y - off)
            ds = 0.0 if self._goal_dist is None else self._goal_dist - dist
            self._goal_dist = dist
            if u > 0.0:
                self.phase = "entering"
                self._entry_start = damaged
        elif self.phase == "entering":
            ds = u - u_before
            if self._switch_t0 is not None:
                self.switch_time = t - self._switch_t0
            self.entry_damage = damaged - self._entry_start
            if self.entry_damage > self.cov.damage_per_entry:
                failure = "entry_damage"
            elif u >= self.cov.entry_length:
                if abs(ct) > self.half_spacing:
                    failure = "missed_row"
                else:
                    self.phase = "in_row"
                    self.entry_damages.append(self.entry_damage)
                    if self._switch_t0 is not None:
                        self.switch_times.append(self.switch_time)
                        self.overruns.append(self.overrun)
        else:  # in_row
            ds = u - u_before
            if abs(ct) > self.half_spacing:
                failure = "missed_row"
            else:
                self._ct_sq += ct * ct
                self._n_in_row += 1
                self._in_row_dist += distance - self._dist_prev
                if u >= self.L:
                    self._next_row(t)
        self._dist_prev = distance
        if failure is None and tipped:
            failure = "tipped"
        if failure is None and not self._outer.contains(x, y):
            failure = "boundary"
        self.failure = failure
        terminated = failure is not None or self.covered
        truncated = not terminated and t >= self.scenario.duration - 1e-9
        self.terminated, self.truncated = terminated, truncated
        in_rows = self.phase != "headland"
        om = self.omega_max
        terms = reward_terms(
            self.weights, h=self.dt, v_d=self.v_d, ds=ds, ct=ct if in_rows else 0.0,
            heading_error=he if in_rows else 0.0, omega_norm=omega / om,
            d_omega_cmd_norm=(omega_cmd - self._omega_cmd_prev) / om,
            new_damage=damaged - self._damage_prev, failed=failure is not None)
        self._omega_cmd_prev, self._damage_prev = omega_cmd, damaged
        self._u_prev = self._along(x)  # for the (possibly new) target
        return self._info(ct, he, terms), sum(terms.values()), terminated, truncated

    def terrain_corridor(self, field: Field, pose: tuple[float, float, float],
                         robot_length: float) -> float | None:
        """None: the physics ground covers the whole field (the robot drives all of it;
        the ground window that follows the robot keeps each build small)."""
        return None

    def row_line(self, pose: tuple[float, float, float], t_x: float
                 ) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
        """The target row's line, or None when none of the row is in the camera's
        view (:meth:`visible_row`): past its end, or in the headland before the turn
        brings the next row into view."""
        if not self.visible_row(pose, t_x)[0]:
            return None
        off, d = self._target()
        return (0.0, off, 0.0), (d, 0.0, 0.0)

    def row_end_in_view(self, pose: tuple[float, float, float], t_x: float) -> bool:
        """Whether the target row's far end is in the camera's view (the geometric
        row-end flag of the observation)."""
        return self.visible_row(pose, t_x)[1]

    def is_success(self) -> bool:
        """All K rows covered without a failure (in this episode: from the scenario's
        start, all K)."""
        return self.failure is None and self.covered

    def success_metrics(self) -> dict[str, Any]:
        """The episode's field metrics: rows completed, whether the field was covered,
        the RMS cross-track error in the rows (m), the distance driven in rows (m), and
        per switch its time (s) and headland overrun (m), per entry its plants damaged."""
        rms = math.sqrt(self._ct_sq / self._n_in_row) if self._n_in_row else float("nan")
        return {"rows_completed": self.rows_completed, "covered": self.is_success(),
                "rms_cross_track": rms, "in_row_distance": self._in_row_dist,
                "switch_times": list(self.switch_times), "headland_overruns":
                list(self.overruns), "entry_damages": list(self.entry_damages),
                "failure": self.failure}
