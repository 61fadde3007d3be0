"""The statistics of the leaderboard and of Table I: rliable's IQM and probability of
improvement with their stratified bootstrap, Wilson and Newcombe intervals, one
``Summary`` type whose interval never leaves the metric's range."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rliable import metrics as rly_metrics
from scipy import stats as sps
from statsmodels.stats.contingency_tables import mcnemar

from crowrow_env.study import stats
from crowrow_env.study.stats import (
    Summary,
    iqm,
    mean_interval,
    paired_difference,
    paired_rate_difference,
    probability_of_improvement,
    rate,
)


def test_the_fast_iqm_is_rliables_aggregate_iqm() -> None:
    rng = np.random.default_rng(4)
    for shape in ((10, 1, 3), (7, 4, 2), (33, 2, 5)):
        cube = rng.lognormal(1.0, 1.0, shape)
        cube[rng.random(shape) < 0.1] = np.nan  # a phase metric missing in some episodes
        fast = stats._iqm_per_metric(cube)
        for k in range(shape[2]):
            a = cube[:, :, k]
            assert fast[k] == pytest.approx(rly_metrics.aggregate_iqm(a[np.isfinite(a)]))


def test_the_fast_probability_of_improvement_is_rliables() -> None:
    rng = np.random.default_rng(5)
    x, y = rng.normal(0, 1, (10, 3, 1)), rng.normal(0.4, 1, (12, 3, 1))
    x[0, 0, 0] = y[0, 0, 0] = 0.25  # a tie counts one half
    assert stats._poi(x, y)[0] == pytest.approx(
        rly_metrics.probability_of_improvement(x[:, :, 0], y[:, :, 0]))


def test_iqm_interval_contains_the_value_shrinks_with_n_and_is_deterministic() -> None:
    rng = np.random.default_rng(3)
    widths = []
    for n in (10, 40, 160):
        x = rng.normal(5.0, 2.0, n)
        s = iqm({"m": x})["m"]
        assert s.statistic == "iqm" and s.n == n
        assert s.lo < s.value < s.hi
        widths.append(s.hi - s.lo)
    assert widths[0] > 1.5 * widths[1] > 1.5 * 1.5 * widths[2]  # ~ 1/sqrt(n)
    before = np.random.get_state()[1].copy()  # noqa: NPY002 - rliable's global generator
    assert iqm({"m": x}) == iqm({"m": list(x)})  # seeded: the same values, the same CI
    assert (np.random.get_state()[1] == before).all()  # noqa: NPY002 - and restored


def test_iqm_edge_cases() -> None:
    out = iqm({"const": [2.0] * 5, "one": [3.0, math.nan], "none": [math.nan], "empty": []})
    assert out["const"].ci95 == [2.0, 2.0] and out["const"].n == 5
    assert out["one"].value == 3.0 and out["one"].ci95 is None and out["one"].n == 1
    assert out["none"] == Summary("iqm", None, None, None, 0) == out["empty"]


def test_stratified_iqm_resamples_within_each_scenario() -> None:
    """Two scenarios of very different scale: the stratified interval keeps each
    scenario's share, so it is tighter than resampling the pooled values would be."""
    rng = np.random.default_rng(8)
    a, b = rng.normal(10, 1, 10), rng.normal(100, 1, 10)
    strat = iqm({"m": {"a": a, "b": b}})["m"]
    assert strat.n == 20 and strat.value == pytest.approx(
        rly_metrics.aggregate_iqm(np.concatenate([a, b])))
    assert strat.hi - strat.lo < 20.0  # pooled resampling would swing by ~45


def test_success_gets_wilson_not_bca() -> None:
    ten = rate([1.0] * 10)
    assert ten.value == 1.0 and ten.ci95 == pytest.approx([0.7225, 1.0], abs=1e-4)
    ci = sps.binomtest(9, 10).proportion_ci(method="wilson")
    for fail in range(10):  # which seed failed does not matter
        flags = [1.0] * 10
        flags[fail] = 0.0
        r = rate(flags)
        assert r.value == pytest.approx(0.9) and r.ci95 == [ci.low, ci.high]
    assert rate([]).ci95 is None and rate([math.nan, 1.0]).n == 1


def test_paired_rate_difference_is_newcombes_with_mcnemars_p() -> None:
    a = {s: 1.0 for s in range(10)}
    b = {s: float(s < 8) for s in range(10)}  # the reference fails 2 of 10
    d = paired_rate_difference(a, b)
    assert d.statistic == "rate_difference" and d.value == pytest.approx(0.2) and d.n == 10
    assert -1.0 <= d.lo < 0.0 < 0.2 < d.hi <= 1.0  # 2 discordant pairs: not different
    assert d.p_value == pytest.approx(mcnemar([[8, 2], [0, 0]], exact=True).pvalue)
    swapped = paired_rate_difference(b, a)
    assert swapped.value == pytest.approx(-0.2)
    assert swapped.ci95 == pytest.approx([-d.hi, -d.lo])  # the interval mirrors
    same = paired_rate_difference(a, a)
    assert same.value == 0.0 and same.lo <= 0.0 <= same.hi and same.p_value == 1.0
    many = paired_rate_difference({s: 1.0 for s in range(40)},
                                  {s: float(s % 2) for s in range(40)})
    assert many.lo > 0.0 and many.p_value < 0.001  # 20 discordant pairs: different


def test_paired_difference_removes_the_seeds_difficulty() -> None:
    rng = np.random.default_rng(0)
    seeds = range(100, 112)
    hard = {s: float(rng.uniform(10, 100)) for s in seeds}  # per-seed difficulty
    b = {s: hard[s] for s in seeds}
    a = {s: hard[s] + 2.0 + float(rng.normal(0, 0.3)) for s in seeds}
    d = paired_difference({"m": a}, {"m": b})["m"]
    assert d.n == 12 and d.value == pytest.approx(np.mean([a[s] - b[s] for s in seeds]))
    assert 0.0 < d.lo < 2.0 < d.hi < 3.0  # excludes 0, contains the true shift
    ia, ib = iqm({"m": list(a.values())})["m"], iqm({"m": list(b.values())})["m"]
    assert ia.lo < ib.hi  # unpaired, the two intervals overlap: no difference seen
    a[999], b[100] = 5.0, math.nan  # a seed only in a, a NaN in b: both left out
    assert paired_difference({"m": a}, {"m": b})["m"].n == 11


def test_probability_of_improvement_direction_and_range() -> None:
    rng = np.random.default_rng(2)
    low, high = rng.normal(1.0, 0.2, 10), rng.normal(3.0, 0.2, 10)
    p = probability_of_improvement({"rmse": low}, {"rmse": high}, {"rmse": "lower"})["rmse"]
    assert p.value == 1.0 and p.lo > 0.5 and p.hi <= 1.0
    q = probability_of_improvement({"rmse": high}, {"rmse": low}, {"rmse": "lower"})["rmse"]
    assert q.value == 0.0 and q.lo >= 0.0 and q.hi < 0.5
    with pytest.raises(ValueError, match="better"):
        probability_of_improvement({"m": low}, {"m": high}, {"m": "smaller"})


def test_table1_mean_interval_never_leaves_the_range() -> None:
    s = mean_interval([0.0, 23.0])  # plants damaged 11.5 ± 31.8 as a half-width
    assert s.value == 11.5 and s.lo == 0.0 and s.hi > 11.5
    t = sps.t.interval(0.95, 4, loc=np.mean([1, 2, 3, 4, 5]),
                       scale=sps.sem([1, 2, 3, 4, 5]))
    assert mean_interval([1, 2, 3, 4, 5]).ci95 == pytest.approx(list(t))
    assert mean_interval([0.2, 0.9], 0.0, 1.0).hi == 1.0
    assert mean_interval([5.0]).ci95 is None and mean_interval([]).value is None
    assert Summary("rate", 0.5, 0.1, 0.9, 2).as_dict(point="mean") == {
        "mean": 0.5, "ci95": [0.1, 0.9], "n": 2}


def test_a_metric_missing_on_most_episodes_still_gets_a_finite_interval() -> None:
    """A steady-half metric is defined only on the episodes that reach their second
    half: 3 of 10 here. Resampling all 10 rows would give resamples with no finite
    value (0.7^10 = 2.8% of them) and a NaN interval; the interval is the bootstrap of
    the 3 values that exist, and the metrics without gaps keep their own intervals."""
    half = [math.nan] * 10
    half[2], half[5], half[9] = 4.0, 5.0, 7.5
    whole = [float(v) for v in range(10)]
    out = iqm({"half": half, "whole": whole})
    alone = iqm({"half": [4.0, 5.0, 7.5]})["half"]
    assert out["half"].n == 3 and out["half"].value == alone.value
    assert out["half"].ci95 == alone.ci95
    assert 4.0 <= out["half"].lo <= out["half"].value <= out["half"].hi <= 7.5
    no_gaps = iqm({"half": [1.0] * 9 + [2.0], "whole": whole})
    assert out["whole"] == no_gaps["whole"]  # the joint bootstrap, as without gaps
    strata = iqm({"half": {"a": half, "b": [1.0, 2.0, math.nan, 3.0]}})["half"]
    assert strata.n == 6 and math.isfinite(strata.lo) and math.isfinite(strata.hi)


def test_a_paired_difference_over_few_pairs_gets_a_finite_interval() -> None:
    """A metric finite on 5 pairs beside one finite on 20 (the other 15 episodes have no
    value for it): its differences are padded to 20 rows in the joint table, and its
    interval is the bootstrap of its own 5 differences, never NaN."""
    a = {"many": {k: float(k) for k in range(20)},
         "few": {k: (float(k) if k < 5 else math.nan) for k in range(20)}}
    b = {"many": {k: 0.5 * k for k in range(20)}, "few": {k: 0.0 for k in range(20)}}
    out = paired_difference(a, b)
    assert out["few"].n == 5 and out["few"].value == pytest.approx(2.0)
    assert math.isfinite(out["few"].lo) and math.isfinite(out["few"].hi)
    assert 0.0 <= out["few"].lo <= 2.0 <= out["few"].hi <= 4.0
    alone = paired_difference({"few": a["few"]}, {"few": b["few"]})["few"]
    assert out["few"].ci95 == alone.ci95


def test_the_probability_of_improvement_over_strata_one_side_lacks() -> None:
    """An interrupted run's aggregate: the policy has a scenario the reference has not
    (and the other way round). The PoI is over the strata both have."""
    from crowrow_env.study.stats import probability_of_improvement

    rng = np.random.default_rng(3)
    a, b, c = (rng.normal(size=10) for _ in range(3))
    ra, rb, rd = (rng.normal(size=10) + 0.5 for _ in range(3))
    both = probability_of_improvement({"m": {"a": a, "b": b}}, {"m": {"a": ra, "b": rb}},
                                      {"m": "higher"}, n_resamples=200)["m"]
    uneven = probability_of_improvement({"m": {"a": a, "b": b, "c": c}},
                                        {"m": {"a": ra, "b": rb, "d": rd}},
                                        {"m": "higher"}, n_resamples=200)["m"]
    assert uneven.value == pytest.approx(both.value)
    assert 0.0 <= uneven.lo <= uneven.value <= uneven.hi <= 1.0
