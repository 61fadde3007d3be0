"""The task interface (crowrow_env.task) and the row task's rules (crowrow_env.row_task)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from crowrow_env.env import CropRowEnv
from crowrow_env.field_task import FieldTask
from crowrow_env.rewards import RewardWeights, zero_terms
from crowrow_env.row_task import PROGRESS, RowTask
from crowrow_env.scenario import load_scenario
from crowrow_env.task import TASKS, Task, make_task

CENTRED = {"start": {"y": 0.0, "theta": 0.0, "jitter_y": 0.0, "jitter_theta": 0.0},
           "duration": 3.0, "success": {"window": 2.0}}


def test_the_row_task_is_the_registered_task() -> None:
    assert TASKS == {"row": RowTask, "field": FieldTask}
    sc = load_scenario("paper")
    task = make_task("row", sc, sc.control_dt, RewardWeights(), 1.5)
    assert isinstance(task, Task) and isinstance(task, RowTask)
    with pytest.raises(ValueError, match=r"task='patrol' is not one of \['row', 'field'\]"):
        make_task("patrol", sc, sc.control_dt, RewardWeights(), 1.5)
    with pytest.raises(ValueError, match=r"task='nope' is not one of \['row', 'field'\]"):
        CropRowEnv(task="nope")
    with pytest.raises(ValueError, match="task='field' needs a scenario with layout"):
        make_task("field", sc, sc.control_dt, RewardWeights(), 1.5)


def _drive(task: RowTask, speed: float, seconds: float) -> None:
    """Drive the rules on the row (ct = 0, omega = 0) at ``speed`` m/s."""
    dt = task.dt
    task.start(0.0, 0.0, 1000.0)
    for k in range(int(round(seconds / dt))):
        s = speed * (k + 1) * dt
        task.update((k + 1) * dt, 0.0, s, 0.0, 0, s, False)


@pytest.mark.parametrize(("fraction", "success"), [
    (0.0, False),  # stopped on the row, perfectly centred
    (0.7, False),  # crawling
    (0.79, False),
    (0.81, True),
    (1.0, True),
    (1.5, True),  # faster than v_d is progress too
])
def test_success_needs_forward_progress(fraction: float, success: bool) -> None:
    sc = load_scenario("nominal", {"duration": 30.0})
    task = RowTask(sc, sc.control_dt)
    _drive(task, fraction * sc.v_d, 30.0)
    m = task.success_metrics()
    assert m["progress"] == pytest.approx(fraction)
    assert m["rms_cross_track"] == 0.0 and m["mad_omega"] == 0.0
    assert task.is_success() is success
    assert PROGRESS == 0.8


def test_progress_counts_only_the_window_and_a_short_episode_whole() -> None:
    sc = load_scenario("nominal", {"duration": 30.0})  # window 10 s
    task = RowTask(sc, sc.control_dt)
    dt, v = task.dt, sc.v_d
    task.start(0.0, 5.0, 1000.0)
    s = 5.0
    for k in range(3000):  # 20 s at v_d, then 10 s stopped
        s += v * dt if k < 2000 else 0.0
        task.update((k + 1) * dt, 0.0, s, 0.0, 0, s, False)
    assert task.success_metrics()["progress"] == pytest.approx(0.0, abs=1e-12)
    assert not task.is_success()
    _drive(task, v, 3.0)  # shorter than the window: over the 3 s driven
    assert task.success_metrics()["progress"] == pytest.approx(1.0)
    assert task.is_success()


def test_a_robot_that_stops_on_the_row_does_not_succeed() -> None:
    # through the env: a unicycle policy that stops, against one that drives at v_d
    outcomes = {}
    for v in (0.0, 1.5):
        env = CropRowEnv(scenario="nominal", scenario_overrides=CENTRED, dynamics="kinematic",
                         action_type="unicycle")
        env.reset(seed=0)
        done, info = False, {}
        while not done:
            _, _, term, trunc, info = env.step(np.array([v, 0.0], np.float32))
            done = term or trunc
        assert not term
        outcomes[v] = (info["is_success"], info["success_metrics"])
        env.close()
    stopped, driven = outcomes[0.0], outcomes[1.5]
    assert stopped[1]["rms_cross_track"] < 0.1 and stopped[1]["mad_omega"] < 0.2
    assert stopped[1]["progress"] < 0.2 and not stopped[0]
    assert driven[1]["progress"] == pytest.approx(1.0, abs=0.05) and driven[0]


def test_reset_info_of_the_task_has_every_step_key() -> None:
    sc = load_scenario("paper")
    env = CropRowEnv(scenario="paper", dynamics="kinematic")
    _, info = env.reset(seed=1_000_000)
    assert info["reward_terms"] == zero_terms()
    assert info["cross_track_error"] > 0.5  # paper starts 0.6 m beside the row
    _, _, _, _, step_info = env.step(np.zeros(1, np.float32))
    assert set(step_info) - {"is_success", "success_metrics"} == set(info) - {
        "nominal_camera", "true_camera", "lag", "episode_seed"}
    assert env.task.scenario == sc
    env.close()


class EveryOtherSecond:
    """A second task, one class: a toy with phases, its own info keys, no row in view in
    one phase, and its own termination (the shape a whole-field task takes)."""

    def __init__(self, scenario: Any, dt: float, weights: RewardWeights | None = None,
                 omega_max: float = 1.5) -> None:
        self.row = RowTask(scenario, dt, weights, omega_max)
        self.terminated = self.truncated = False

    def reset(self, field: Any, pose: Any, damaged: int) -> dict[str, Any]:
        self.phase = "in_row"
        return {**self.row.reset(field, pose, damaged), "phase": self.phase}

    def step(self, t: float, pose: Any, v: float, omega: float, omega_cmd: float,
             damaged: int, distance: float, tipped: bool) -> tuple[dict, float, bool, bool]:
        info, reward, _, _ = self.row.step(t, pose, v, omega, omega_cmd, damaged, distance,
                                           tipped)
        self.phase = "headland" if int(t) % 2 else "in_row"
        self.terminated = t >= 2.5 - 1e-9
        return {**info, "phase": self.phase}, reward, self.terminated, False

    def terrain_corridor(self, field: Any, pose: Any, robot_length: float) -> float | None:
        return None  # the whole field

    def row_line(self, pose: Any, t_x: float) -> Any:
        return None if self.phase == "headland" else self.row.row_line(pose, t_x)

    def is_success(self) -> bool:
        return self.terminated

    def success_metrics(self) -> dict[str, float]:
        return {"phases": 2.0}


def test_a_new_task_is_one_class(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(TASKS, "toy", EveryOtherSecond)
    env = CropRowEnv(scenario="nominal", scenario_overrides=CENTRED, dynamics="kinematic",
                     task="toy")
    assert isinstance(env.task, Task)
    obs, info = env.reset(seed=0)
    assert info["phase"] == "in_row" and obs[3] == 1.0
    seen = {}
    for _ in range(250):
        obs, _, term, _, info = env.step(np.zeros(1, np.float32))
        seen.setdefault(info["phase"], []).append(float(obs[3]))
        if term:
            break
    assert term and info["is_success"] and info["success_metrics"] == {"phases": 2.0}
    assert info["t"] == pytest.approx(2.5)
    assert set(seen) == {"in_row", "headland"}
    # no row to follow in the headland: once a frame is taken there, the features are invalid
    assert seen["headland"][-1] == 0.0 and seen["in_row"][0] == 1.0
    env.close()
