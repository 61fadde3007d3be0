"""The whole-field study: interventions, the field metrics, the figure."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from crowrow_env.env import CropRowEnv
from crowrow_env.study.field import field_figure, field_summary, run_field

STILL = {"start": {"jitter_y": 0.0, "jitter_theta": 0.0}, "lag": [0.0, 0.0],
         "miscalibration": 0.0, "noise": {"px": 0.0, "rad": 0.0}}


class Straight:
    """A policy that never turns: it drives each row and out of the field's far end."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):  # noqa: ANN001,ANN201
        return np.zeros(1, np.float32), None


def _env() -> CropRowEnv:
    return CropRowEnv(scenario="field", task="field", obs_type="field_features",
                      dynamics="kinematic", scenario_overrides=STILL)


def test_each_failure_is_an_intervention_that_puts_the_robot_back_on_its_row() -> None:
    env = _env()
    run = run_field(env, Straight(), 7)
    # row 0, out of the far headland; back 1 m before row 1's start, heading -x; ...
    assert run.interventions == 5 and run.rows_first_pass == 1 and not run.covered
    assert [f for _, _, f in run.failures] == ["boundary"] * 5
    assert [s["rows_completed"] for s in run.segments] == [1] * 6
    assert run.segments[-1]["covered"] and run.segments[-1]["failure"] is None
    # the boundary lies 2 m beyond the 6 m headlands, at x = -8 and x = 38
    xs = [x for x, _, _ in run.failures]
    assert all(abs(x - 38.0) < 0.1 or abs(x + 8.0) < 0.1 for x in xs)
    summary = field_summary([run])
    assert summary["interventions"] == 5 and summary["covered"] == 0.0
    assert summary["distance_between_interventions"] == pytest.approx(run.distance / 5)
    # each segment drives 1 m + 30 m + 8 m (axle out of the boundary), the last one ends
    # at its row's end: 5 x 39 + 31 m
    assert run.distance == pytest.approx(5 * 39.0 + 31.0, abs=1.0)
    assert summary["rows_completed"] == 1.0
    env.close()


def test_a_covered_field_has_no_intervention(tmp_path: Path) -> None:
    env = _env()
    run = run_field(env, "baselines:RowSwitcher", 99_002)
    assert run.interventions == 0 and run.covered and run.rows_first_pass == 6
    s = field_summary([run])
    assert s["covered"] == 1.0 and s["covered_ci95"][0] > 0.0 and s["switches"] == 5
    assert s["entries"] == 6 and s["damage_per_entry"] == 0.0
    assert 0 <= s["headland_overrun_max"] < 1.0 and math.isfinite(s["rmse_in_row"])
    assert s["distance_between_interventions"] == pytest.approx(run.distance)
    env.reset(seed=99_002)
    field_figure(env, run, tmp_path / "field.png")
    assert (tmp_path / "field.png").stat().st_size > 10_000
    env.close()


def test_the_start_pose_reset_option() -> None:
    env = _env()
    obs, info = env.reset(seed=1, options={"start_pose": (31.0, 0.75, math.pi)})
    assert info["pose"][:2] == pytest.approx((31.0, 0.75)) and info["row"] == 1
    assert info["phase"] == "entering"
    _, info = env.reset(seed=1, options={"start_pose": (12.0, 1.5, 0.0)})
    assert info["row"] == 2 and info["phase"] == "in_row"
    with pytest.raises(ValueError, match="start_pose must be"):
        env.reset(seed=1, options={"start_pose": (1.0, "a")})
    with pytest.raises(ValueError, match="start_pose must be finite"):
        env.reset(seed=1, options={"start_pose": (1.0, 0.0, math.nan)})
    with pytest.raises(ValueError, match="heading the way that row is driven"):
        env.reset(seed=1, options={"start_pose": (12.0, 0.75, 0.0)})  # row 1 runs -x
    env.close()


def test_after_an_intervention_the_switcher_goes_on_with_the_switches_left() -> None:
    """The handle tells where the robot was put back (``field_plan["start"]``), as the
    person who did it would: the switcher's plan starts at that row's switch, so it
    turns the way the next row lies, not the way the first switch did."""
    from baselines.row_switch import RowSwitcher, plan_switches

    env = _env()
    env.reset(seed=3)
    full = plan_switches(6, "next_row", 0.75, "right")
    handle = env.policy_handle()
    assert handle.field_plan["start"] == 0
    pol = RowSwitcher.from_env(env)
    assert pol.plan == full
    order = env.task.order
    y = float(env.field.row_offsets[order[3]])
    env.reset(seed=3, options={"start_pose": (31.0, y, math.pi)})  # row 3, heading -x
    assert env.policy_handle().field_plan["start"] == 3
    assert handle.field_plan["start"] == 3  # read live, like the nominal camera
    assert RowSwitcher.from_env(env).plan == full[3:]
    # the same policy, re-synced at the episode's start, covers the three rows left from
    # there, on the kinematic plant
    start = True
    obs = env.reset(seed=3, options={"start_pose": (31.0, y, math.pi)})[0]
    while True:
        action, _ = pol.predict(obs, None, np.array([start]), True)
        if start:
            assert pol.plan == full[3:]
        start = False
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    assert info["is_success"] and info["failure"] is None
    assert info["rows_completed"] == 3
    env.close()
