"""The field-coverage record of a scenario: which rows, in which order, and the turning
needs that the headland must meet.

A scenario with a ``layout`` block (:class:`~crowrow_env.sim.layout.FieldLayout`: the
headlands and gaps) and a ``coverage`` block (:class:`Coverage`) describes a whole
field that the robot covers row after row (:mod:`crowrow_env.field_task`).

Row order. The first row is the followed one (``field.followed``: ``right``, row 0, or
``left``, row ``n_rows - 1``; a ``middle`` start is refused), and the robot drives the
rows in serpentine order, the direction alternating from one row to the next:

* ``next_row``: 1, 2, 3, ..., N (counted from the first row);
* ``skip_one``: 1, 3, 5, ..., then the rows left out, back: ..., 6, 4, 2. Every switch
  but one then crosses two spacings, and a wider turn needs less headland.

Turning needs. With the omega action the robot drives at v_d, so its tightest turn has
the radius R = v_d / ``turn_omega``. A switch to a row w metres to the side is a U-turn
(quarter circles joined by a straight) when w >= 2 R; closer rows need an omega (bulb)
turn, which first turns away, then through a large arc and back, its large arc centred
x2 = sqrt(4 R^2 - (R + w / 2)^2) beyond where the turn starts (0 for a U-turn). The
axle reaches x2 + R beyond the start (:func:`turn_reach`); a corner of the body, a
metres ahead of the axle and ``width / 2`` outside the axle's arc, reaches x2 +
hypot(R + width / 2, a) (:func:`body_reach`): on this long robot the rear corners
(``length - front_overhang`` = 1.55 m behind the axle) swing out the farthest as it
comes about. The turn starts once the castors (``|castor_x| + castor_radius`` behind
the axle) have cleared the row's last plant, so the headland must be at least

    |castor_x| + castor_radius + x2 + hypot(R + width / 2, length - front_overhang)

for every switch of the first K rows (:func:`headland_needed`; with the default robot,
v_d = 1.5 m/s and turn_omega = 1.5 rad/s, a next-row switch needs 5.18 m). The duration
must fit the K rows and the K - 1 switches at v_d (:func:`time_needed`). The actuator
lag widens a real turn (the arcs start late): the headland should keep a margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from crowrow_env.sim.robot import RobotSpec

Pattern = Literal["next_row", "skip_one"]
PATTERNS = ("next_row", "skip_one")


@dataclass(frozen=True)
class Coverage:
    """What the robot must cover, and the bounds of a row entry.

    Attributes:
        rows: K, how many rows to cover (None: all ``field.n_rows``).
        pattern: ``"next_row"`` or ``"skip_one"`` (module docstring).
        damage_per_entry: the episode terminates once more than this many plants were
            damaged during one row entry (the ``entering`` phase).
        entry_length: the ``entering`` phase lasts until the axle is this far (m) into
            the row; then the phase is ``in_row``.
        turn_omega: the yaw rate (rad/s) the turning needs are computed with: the
            headland check uses R = v_d / turn_omega.
        boundary_margin: the episode fails once the axle is this far (m) beyond the
            headland's outer edge (or the outer rows' flanks, grown by the headland).
    """

    rows: int | None = None
    pattern: Pattern = "next_row"
    damage_per_entry: int = 5
    entry_length: float = 3.0
    turn_omega: float = 1.5
    boundary_margin: float = 2.0


def row_order(n_rows: int, k: int, pattern: str) -> list[int]:
    """The first ``k`` rows of the serpentine order, counted from the first row (0)."""
    if pattern == "skip_one":
        order = list(range(0, n_rows, 2)) + list(range(n_rows - 1, -1, -1))
        order = order[:(n_rows + 1) // 2] + [r for r in order[(n_rows + 1) // 2:] if r % 2]
    else:
        order = list(range(n_rows))
    return order[:k]


def _arc_centre(w: float, R: float) -> float:
    """x2: how far beyond the turn's start its large arc (or half circle) is centred."""
    return 0.0 if w >= 2 * R else math.sqrt(4 * R * R - (R + w / 2) ** 2)


def turn_reach(w: float, R: float) -> float:
    """How far (m) beyond its start the axle reaches in a switch to a row ``w`` m to the
    side with turning radius ``R`` (module docstring)."""
    return _arc_centre(w, R) + R


def body_reach(w: float, R: float, robot: RobotSpec) -> float:
    """How far (m) beyond the turn's start the body's outer corners reach: a corner a
    metres ahead of the axle and ``width / 2`` outside its arc reaches x2 + hypot(R +
    width / 2, a) (at a heading the turn passes through), the rear ones (a = the body's
    length behind the front) the farthest."""
    rear = robot.length - robot.front_overhang
    return _arc_centre(w, R) + math.hypot(R + 0.5 * robot.width,
                                          max(robot.front_overhang, rear))


def turn_path(w: float, R: float) -> float:
    """The length (m) of that turn's path: pi R + (w - 2 R) for a U-turn, R (pi + 4 a)
    for an omega turn that first turns away by a = pi / 2 - atan2(R + w / 2, x2)."""
    if w >= 2 * R:
        return math.pi * R + (w - 2 * R)
    x2 = _arc_centre(w, R)
    a = math.pi / 2 - math.atan2(R + w / 2, x2)
    return R * (math.pi + 4 * a)


def _switch_widths(n_rows: int, k: int, pattern: str, spacing: float) -> list[float]:
    order = row_order(n_rows, k, pattern)
    return [abs(b - a) * spacing for a, b in zip(order, order[1:])]


def clearance(robot: RobotSpec) -> float:
    """How far (m) the axle drives past a row's end before the castors clear it."""
    return abs(robot.castor_x) + robot.castor_radius


def headland_needed(n_rows: int, k: int, pattern: str, spacing: float, v_d: float,
                    turn_omega: float, robot: RobotSpec | None = None) -> float:
    """The least headland (m) for the switches of the first ``k`` rows (module doc)."""
    robot = robot or RobotSpec(track=spacing)
    R = v_d / turn_omega
    widths = _switch_widths(n_rows, k, pattern, spacing)
    if not widths:
        return 0.0
    return clearance(robot) + max(body_reach(w, R, robot) for w in widths)


def time_needed(n_rows: int, k: int, pattern: str, spacing: float, row_length: float,
                v_d: float, turn_omega: float, robot: RobotSpec | None = None) -> float:
    """The least time (s) to cover ``k`` rows of ``row_length`` at ``v_d``: the rows,
    and per switch the drive out, the turn and the drive back in to the row end."""
    robot = robot or RobotSpec(track=spacing)
    R = v_d / turn_omega
    turns = sum(2 * clearance(robot) + turn_path(w, R)
                for w in _switch_widths(n_rows, k, pattern, spacing))
    return (k * row_length + turns) / v_d


def coverage_problem(scenario: Any) -> tuple[str, str] | None:
    """(key, reason) of the first inconsistency of a scenario's ``layout`` and
    ``coverage`` blocks with its field, v_d and duration, or None. Checked by the
    scenario on load, before any episode."""
    layout, cov, fc = scenario.layout, scenario.coverage, scenario.field
    if cov is None and layout is None:
        return None
    if cov is None or layout is None:
        missing = "coverage" if cov is None else "layout"
        return missing, "a field with a layout needs a coverage block and vice versa"
    if fc.margin < layout.headland + cov.boundary_margin:
        return "field.margin", (f"{fc.margin} m must cover the headland and the boundary "
                                f"margin ({layout.headland + cov.boundary_margin} m): the "
                                f"terrain ends there")
    from crowrow_env.sim.layout import check_layout

    try:
        check_layout(fc, layout)
    except ValueError as exc:
        name = str(exc).split()[0].split(".")[-1]
        return f"field.{name}", str(exc)
    if fc.followed == "middle":
        return "field.followed", "a covered field starts on an edge row: 'left' or 'right'"
    k = fc.n_rows if cov.rows is None else cov.rows
    if k > fc.n_rows:
        return "coverage.rows", f"K = {k} rows to cover, but the field has n_rows = {fc.n_rows}"
    need = headland_needed(fc.n_rows, k, cov.pattern, fc.row_spacing, scenario.v_d,
                           cov.turn_omega)
    if layout.headland < need:
        return "layout.headland", (
            f"{layout.headland} m is narrower than the turn needs: {need:.2f} m for "
            f"v_d = {scenario.v_d} m/s at turn_omega = {cov.turn_omega} rad/s (radius "
            f"{scenario.v_d / cov.turn_omega:.2f} m) between rows {fc.row_spacing} m apart")
    t = time_needed(fc.n_rows, k, cov.pattern, fc.row_spacing, fc.row_length, scenario.v_d,
                    cov.turn_omega)
    if t > scenario.duration:
        return "field.row_length", (
            f"{k} rows of {fc.row_length} m and their switches need {t:.1f} s at v_d = "
            f"{scenario.v_d} m/s, longer than the duration ({scenario.duration} s)")
    return None
