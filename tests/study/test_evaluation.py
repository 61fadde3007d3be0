"""The harness's statistics: the 95% CI and the aggregation over episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowrow_env.study.evaluation import EpisodeResult, aggregate, mean_ci95


def test_mean_ci95_hand_values():
    m, ci = mean_ci95([1.0, 2.0, 3.0])  # sd 1, t(2) = 4.303
    assert m == pytest.approx(2.0)
    assert ci == pytest.approx(4.303 / math.sqrt(3.0))
    m, ci = mean_ci95([5.0])
    assert m == 5.0 and math.isnan(ci)
    m, ci = mean_ci95([])
    assert math.isnan(m) and math.isnan(ci)


def test_mean_ci95_ignores_nan():
    assert mean_ci95([1.0, float("nan"), 3.0]) == mean_ci95([1.0, 3.0])


def test_aggregate_counts_only_finite_episodes():
    res = [EpisodeResult(s, {"a": a, "b": b}, {}) for s, a, b in
           [(0, 1.0, float("nan")), (1, 2.0, 4.0), (2, 3.0, 6.0)]]
    agg = aggregate(res)
    assert agg["a"].n == 3 and agg["a"].value == pytest.approx(2.0)
    assert agg["b"].n == 2 and agg["b"].value == pytest.approx(5.0)
    half = 12.706 * np.std([4.0, 6.0], ddof=1) / math.sqrt(2)
    # the Student-t interval [5 - half, 5 + half], cut at the metric's range [0, inf)
    assert agg["b"].ci95 == pytest.approx([0.0, 5.0 + half], abs=1e-3)
    assert agg["b"].as_dict(point="mean") == {"mean": 5.0, "ci95": agg["b"].ci95, "n": 2}


def test_table1_intervals_stay_in_the_metrics_range():
    """Success 1 of 2 was 0.5 ± 6.35 as a half-width; now the Wilson interval."""
    res = [EpisodeResult(s, {"is_success": v, "plants_damaged": p}, {}) for s, v, p in
           [(0, 1.0, 0.0), (1, 0.0, 23.0)]]
    agg = aggregate(res)
    lo, hi = agg["is_success"].ci95
    assert 0.0 <= lo < 0.5 < hi <= 1.0
    assert agg["is_success"].value == 0.5
    assert agg["plants_damaged"].ci95[0] == 0.0 and agg["plants_damaged"].value == 11.5
