"""Table I and task metrics against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowrow_env.study.metrics import (
    STEADY_KEYS,
    episode_metrics,
    image_errors,
    mad,
    phase_metrics,
    rmse,
    table1,
    task_metrics,
)

H = 480


def test_rmse_hand_values():
    assert rmse([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))  # sqrt((9 + 16) / 2)
    assert rmse([1.0, -1.0, 1.0, -1.0]) == pytest.approx(1.0)
    assert rmse([-2.0]) == pytest.approx(2.0)
    assert rmse(np.array([[1.0, 2.0], [2.0, 1.0]])) == pytest.approx(math.sqrt(2.5))


def test_mad_hand_values():
    assert mad([1.0, 2.0, 3.0, 6.0]) == pytest.approx(1.5)  # mean 3: (2 + 1 + 0 + 3) / 4
    assert mad([0.0, 0.0, 0.0, 4.0]) == pytest.approx(1.5)  # mean 1: (1 + 1 + 1 + 3) / 4
    assert mad([5.0, 5.0, 5.0]) == 0.0
    assert mad([-1.0, 1.0]) == pytest.approx(1.0)
    # Not the median absolute deviation (which is 1.0 for [1, 2, 3, 6]) nor the std.
    assert mad([1.0, 2.0, 3.0, 6.0]) != pytest.approx(np.std([1.0, 2.0, 3.0, 6.0]))


def test_empty_is_nan():
    assert math.isnan(rmse([]))
    assert math.isnan(mad([]))


def _trace():
    return {
        # x_v, y_v, theta_v, valid; row 2 is invalid and must be excluded.
        "features_measured": np.array(
            [
                [3.0, 240.0, 0.1, 1.0],
                [-4.0, 244.0, -0.1, 1.0],
                [100.0, 0.0, 5.0, 0.0],
                [0.0, 242.0, 0.2, 1.0],
            ]
        ),
        "features_true": np.array(
            [
                [1.0, 240.0, 0.0, 1.0],
                [1.0, 240.0, 0.0, 1.0],
                [-1.0, 243.0, 0.0, 1.0],
                [-1.0, 240.0, 0.0, 1.0],
            ]
        ),
        "omega": np.array([0.1, 0.3, 0.5, 0.1]),
        "omega_L": np.array([1.0, 2.0, 3.0, 6.0]),
        "omega_R": np.array([2.0, 2.0, 2.0, 2.0]),
        "cross_track_error": np.array([0.3, -0.4, 0.0, 0.0]),
        "heading_error": np.array([0.1, -0.1, 0.1, -0.1]),
        "distance": np.array([0.0, 1.0, 2.0, 3.5]),
    }


def test_image_errors_exclude_invalid_rows():
    e_x, e_y, e_th = image_errors(_trace()["features_measured"], H)
    np.testing.assert_allclose(e_x, [3.0, -4.0, 0.0])
    np.testing.assert_allclose(e_y, [0.0, 4.0, 2.0])
    np.testing.assert_allclose(e_th, [0.1, -0.1, 0.2])


def test_table1_hand_values():
    t = table1(_trace(), H)
    assert t["rmse_x_v"] == pytest.approx(math.sqrt(25.0 / 3.0))  # (9 + 16 + 0) / 3
    assert t["rmse_y_v"] == pytest.approx(math.sqrt(20.0 / 3.0))  # (0 + 16 + 4) / 3
    assert t["rmse_theta_v"] == pytest.approx(math.sqrt(0.02))  # (.01 + .01 + .04) / 3
    assert t["mad_omega"] == pytest.approx(0.15)  # mean .25: (.15 + .05 + .25 + .15) / 4
    assert t["mad_omega_L"] == pytest.approx(1.5)
    assert t["mad_omega_R"] == pytest.approx(0.0)
    assert t["mad_omega_wheels"] == pytest.approx(0.75)
    tt = table1(_trace(), H, source="true")
    assert tt["rmse_x_v"] == pytest.approx(1.0)
    assert tt["rmse_y_v"] == pytest.approx(1.5)  # sqrt(9 / 4)
    assert tt["rmse_theta_v"] == pytest.approx(0.0)
    with pytest.raises(ValueError):
        table1(_trace(), H, source="estimated")


def test_table1_all_invalid_is_nan():
    tr = _trace()
    tr["features_measured"][:, 3] = 0.0
    t = table1(tr, H)
    assert math.isnan(t["rmse_x_v"]) and math.isnan(t["rmse_y_v"])
    assert math.isnan(t["rmse_theta_v"])
    assert t["mad_omega"] == pytest.approx(0.15)  # the applied signals still count


def test_task_metrics_hand_values():
    m = task_metrics(_trace())
    assert m["rms_cross_track"] == pytest.approx(0.25)  # sqrt((.09 + .16) / 4)
    assert m["max_abs_cross_track"] == pytest.approx(0.4)
    assert m["rms_heading_error"] == pytest.approx(0.1)
    assert m["max_abs_heading_error"] == pytest.approx(0.1)
    assert m["detection_rate"] == pytest.approx(0.75)
    assert m["distance"] == pytest.approx(3.5)
    assert "plants_damaged" not in m


def test_task_metrics_empty_is_nan():
    empty = {
        "cross_track_error": np.zeros(0),
        "heading_error": np.zeros(0),
        "features_measured": np.zeros((0, 4)),
    }
    m = task_metrics(empty)
    for key in ("rms_cross_track", "max_abs_cross_track", "rms_heading_error",
                "max_abs_heading_error", "detection_rate"):
        assert math.isnan(m[key]), key


def test_episode_metrics_combines():
    m = episode_metrics(_trace(), H)
    assert m["rmse_x_v"] == pytest.approx(math.sqrt(25.0 / 3.0))
    assert m["true_rmse_x_v"] == pytest.approx(1.0)
    assert m["true_rmse_y_v"] == pytest.approx(1.5)
    assert "true_mad_omega" not in m
    assert m["rms_cross_track"] == pytest.approx(0.25)


def test_phase_metrics_reach_time_and_steady_half():
    tr = _trace()
    tr["t"] = np.array([0.01, 0.02, 0.03, 0.04])
    tr["primitive"] = np.array(["column", "row", "column", "row"])
    m = phase_metrics(tr, H, steady_from=0.02)
    assert m["reach_time"] == pytest.approx(0.02)
    # rows 1..3; row 2 invalid: e_x = (-4, 0), theta = (-0.1, 0.2)
    assert m["steady_rmse_x_v"] == pytest.approx(math.sqrt(8.0))
    assert m["steady_rmse_theta_v"] == pytest.approx(math.sqrt(0.025))
    # omega (.3, .5, .1), mean .3: (0 + .2 + .2) / 3
    assert m["steady_mad_omega"] == pytest.approx(0.4 / 3.0)
    # omega_L (2, 3, 6), mean 11/3: MAD 14/9; omega_R constant
    assert m["steady_mad_omega_wheels"] == pytest.approx(0.5 * 14.0 / 9.0)
    assert episode_metrics(tr, H, steady_from=0.02)["steady_mad_omega"] == m["steady_mad_omega"]
    assert "reach_time" not in episode_metrics(tr, H)


def test_phase_metrics_nan_when_never_reached_or_ended_early():
    tr = _trace()
    tr["t"] = np.array([0.01, 0.02, 0.03, 0.04])
    tr["primitive"] = np.array(["column"] * 4)
    m = phase_metrics(tr, H, steady_from=0.05)  # the run ended before its second half
    assert set(m) == {"reach_time", "steady_rmse_x_v", "steady_rmse_theta_v",
                      "steady_mad_omega", "steady_mad_omega_wheels"}
    assert all(math.isnan(v) for v in m.values())
    # The second half is covered, but the row primitive was never reached: still NaN.
    m = phase_metrics(tr, H, steady_from=0.02)
    assert all(math.isnan(v) for v in m.values()), m
    # Reached at the last step: the steady metrics exist.
    tr["primitive"] = np.array(["column"] * 3 + ["row"])
    m = phase_metrics(tr, H, steady_from=0.02)
    assert m["reach_time"] == pytest.approx(0.04)
    assert all(math.isfinite(m[f"steady_{k}"]) for k in STEADY_KEYS)
    with pytest.raises(ValueError, match="steady_from"):
        phase_metrics(tr, H, steady_from=float("nan"))
