"""The task interface: what an episode asks of the robot, apart from the world it runs in.

:class:`~crowrow_env.env.CropRowEnv` is the junction of a world (the field, drawn per
episode), a plant (:mod:`crowrow_env.dynamics`), sensing (a feature source and the
camera clock, :mod:`crowrow_env.vision.sensing`), the axes of its spaces
(:mod:`crowrow_env.observations`, :mod:`crowrow_env.actions`) and a **task**, in the
manner of panda-gym's ``RobotTaskEnv``. The task owns everything that depends on what
the robot is asked to do: the reference it is judged against (the row line to follow and
the errors to it), the reward terms of each step (built with
:func:`crowrow_env.rewards.reward_terms`), termination, truncation, success and its
metrics, and the ``info`` keys it adds. The env owns the rest: the robot's state, the
sensors, the spaces, the seeds.

A task is any class with the methods of :class:`Task` below (a ``typing.Protocol``: no
base class to inherit), built as ``TaskClass(scenario, dt, weights, omega_max)``, and
registered by name in :data:`TASKS`; the env's ``task`` keyword picks it (default
``"row"``, :class:`~crowrow_env.row_task.RowTask`). A new task is one class and one
entry here: a whole-field task, for example, keeps its phase (``in_row``, ``headland``,
``entering``), the current row and the rows completed in its own state, returns them from
:meth:`Task.reset` and :meth:`Task.step` as extra ``info`` keys, follows whichever row
is current through :meth:`Task.row_line` (None in the headland: no row in view), and
ends the episode by its own rules. The field it runs on is the scenario's
(``scenario.field``), drawn by :func:`crowrow_env.episode.draw_episode`; observations
that need more than the features and the image (wheel odometry over the last decision,
say) are an observation type, which reads the env.

The per-step calls are on the env's hot path (about 10k steps/s): plain floats in and
out, one dict of ``info`` keys per step. The study's metrics read ``cross_track_error``
and ``heading_error`` (m, rad, to the row being followed) from it, and the env sums
``reward_terms``: a task returns those keys too.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from crowrow_env.field_task import FieldTask
from crowrow_env.rewards import RewardWeights
from crowrow_env.row_task import RowTask
from crowrow_env.scenario import Scenario
from crowrow_env.sim.field import Field

#: A planar pose (x, y, theta): metres and radians, in the world frame.
Pose = tuple[float, float, float]
#: A 3-D line: (a point on it, its direction), each (x, y, z) in metres, world frame.
Line = tuple[tuple[float, float, float], tuple[float, float, float]]


@runtime_checkable
class Task(Protocol):
    """What the env asks of a task (module docstring). Built as
    ``TaskClass(scenario, dt, weights, omega_max)``: the validated scenario, the control
    period h (s), the :class:`~crowrow_env.rewards.RewardWeights` and the yaw-rate action
    bound (rad/s) that normalises the reward's effort and smoothness terms.

    Attributes:
        terminated, truncated: the episode's state after the last :meth:`step`.
    """

    terminated: bool
    truncated: bool

    def __init__(self, scenario: Scenario, dt: float, weights: RewardWeights | None = None,
                 omega_max: float = 1.5) -> None: ...

    def reset(self, field: Field, pose: Pose, damaged: int) -> dict[str, Any]:
        """Start an episode on ``field`` at ``pose`` with ``damaged`` plants already
        damaged. Returns the task's ``info`` keys for the start state, the same keys
        :meth:`step` returns, with every reward term 0.0."""
        ...

    def step(self, t: float, pose: Pose, v: float, omega: float, omega_cmd: float,
             damaged: int, distance: float, tipped: bool
             ) -> tuple[dict[str, Any], float, bool, bool]:
        """Record one control step: time ``t`` (s) after it, the ``pose``, the applied
        ``v`` (m/s) and ``omega`` (rad/s), the commanded ``omega_cmd`` (rad/s), the plants
        ``damaged`` so far, the ``distance`` driven so far (m), whether the robot
        ``tipped`` over. Returns (the task's ``info`` keys, among them
        ``reward_terms``; the reward, the sum of those terms; terminated; truncated)."""
        ...

    def terrain_corridor(self, field: Field, pose: Pose, robot_length: float) -> float | None:
        """The metres beside the followed row that a physics ground must cover for an
        episode started at ``pose``: every place the robot (``robot_length`` m long) can
        reach before the task terminates it, with a margin; None: the whole field."""
        ...

    def row_line(self, pose: Pose, t_x: float) -> Line | None:
        """The row line the camera should see from ``pose`` (the reference of the true
        features and of the geometry feature source), for a camera ``t_x`` metres ahead
        of the base; None when there is no row to follow (the features are invalid)."""
        ...

    def is_success(self) -> bool:
        """Whether the episode so far succeeded (read at its end: ``info["is_success"]``)."""
        ...

    def success_metrics(self) -> dict[str, float]:
        """The measured values behind :meth:`is_success` (``info["success_metrics"]``)."""
        ...


#: The tasks by the env's ``task`` keyword.
TASKS: dict[str, type[Task]] = {"row": RowTask, "field": FieldTask}


def make_task(name: str, scenario: Scenario, dt: float, weights: RewardWeights,
              omega_max: float) -> Task:
    """The task registered as ``name`` in :data:`TASKS`; an unknown name raises
    ValueError naming the allowed ones."""
    if name not in TASKS:
        raise ValueError(f"task={name!r} is not one of {list(TASKS)}")
    return TASKS[name](scenario, dt, weights, omega_max)


__all__ = ["FieldTask", "Line", "Pose", "RowTask", "TASKS", "Task", "make_task"]
