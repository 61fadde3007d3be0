"""The analytic row switcher's plan and input checks (baselines.row_switch); its runs on
whole fields are in tests/task/test_field_task.py."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.row_switch import RowSwitcher, plan_switches, serpentine
from crowrow_env.coverage import row_order
from crowrow_env.env import CropRowEnv


def test_the_switchers_plan_is_the_tasks_order() -> None:
    for n in range(1, 9):
        for pattern in ("next_row", "skip_one"):
            assert serpentine(n, pattern) == row_order(n, n, pattern)
    assert plan_switches(6, "next_row", 0.75, "right") == [
        (1.0, 0.75), (-1.0, 0.75), (1.0, 0.75), (-1.0, 0.75), (1.0, 0.75)]
    # skip one from the right edge: 0 -> 2 (left of +x), 2 -> 4 (right of -x) ... 3 -> 1
    assert plan_switches(6, "skip_one", 0.75, "right") == [
        (1.0, 1.5), (-1.0, 1.5), (1.0, 0.75), (1.0, 1.5), (-1.0, 1.5)]
    assert plan_switches(4, "next_row", 0.75, "left") == [(-1.0, 0.75), (1.0, 0.75),
                                                         (-1.0, 0.75)]


def test_the_switcher_rejects_a_row_scenario_and_bad_observations() -> None:
    env = CropRowEnv(scenario="nominal", dynamics="kinematic")
    with pytest.raises(ValueError, match="whole-field scenario"):
        RowSwitcher.from_env(env)
    env.close()
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        RowSwitcher().predict(np.zeros(4))
