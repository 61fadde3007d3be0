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
    assert agg["a"]["n"] == 3 and agg["a"]["mean"] == pytest.approx(2.0)
    assert agg["b"]["n"] == 2 and agg["b"]["mean"] == pytest.approx(5.0)
    assert agg["b"]["ci95"] == pytest.approx(12.706 * np.std([4.0, 6.0], ddof=1) / math.sqrt(2))
