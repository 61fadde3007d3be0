"""Summaries of a metric over seeds (and runs): one :class:`Summary` type, one interval
form ``[lo, hi]``, never outside the metric's range.

* Continuous metrics (RMSE, MAD, cross-track, plants damaged): the interquartile mean
  (IQM, the 25% trimmed mean) with its stratified bootstrap 95% CI, both from
  ``rliable`` (Agarwal et al. 2021): :func:`iqm`. The strata are the scenarios (one
  stratum for one scenario); inside each, the values of every run on every field are
  resampled with replacement. Percentile intervals, :data:`N_RESAMPLES` resamples.
* Rates (success): the fraction with its Wilson score interval
  (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``): :func:`rate`.
  10 of 10 gets [0.722, 1]; 9 of 10 gets [0.596, 0.982] whichever seed failed.
* Paired differences against a reference (same seeds: same field, true camera, lag,
  noise and start): for a continuous metric the mean of the per-field differences
  d_i = a_i - b_i with its stratified bootstrap interval (:func:`paired_difference`);
  for success Newcombe's interval for a difference of paired proportions (his method
  10, built on the Wilson intervals of the two rates) with the exact McNemar test's
  p-value from ``statsmodels`` (:func:`paired_rate_difference`).
* The probability of improvement P(X better than Y) (``rliable``'s Mann-Whitney form,
  ties counting one half, averaged over the strata) with its stratified bootstrap
  interval (:func:`probability_of_improvement`).
* Table I's means (``crowrow reproduce`` and ``crowrow evaluate``): the mean with its
  Student-t 95% interval intersected with the metric's range (:func:`mean_interval`;
  a rate gets its Wilson interval instead). The intersection keeps the coverage: the
  true value always lies in the range.

rliable draws its resamples from NumPy's global generator; every call here seeds it
with :data:`RNG_SEED` and restores its state afterwards, so the same values always give
the same interval and nothing else's randomness moves.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

#: Bootstrap resamples, the confidence level and the generator seed of every interval.
N_RESAMPLES = 2_000
CONFIDENCE = 0.95
RNG_SEED = 0


@dataclass(frozen=True)
class Summary:
    """A metric over seeds (and runs): a point ``value`` of ``statistic`` (``"iqm"``,
    ``"rate"``, ``"mean"``, ``"mean_difference"``, ``"rate_difference"`` or
    ``"probability_of_improvement"``) with its 95% interval ``[lo, hi]`` over ``n``
    finite values (``lo``/``hi`` None where there is no interval; ``value`` None where
    n = 0). ``p_value``: a test's p-value where one applies (McNemar's)."""

    statistic: str
    value: float | None
    lo: float | None
    hi: float | None
    n: int
    p_value: float | None = None

    @property
    def ci95(self) -> list[float] | None:
        """The interval as ``[lo, hi]`` (None without one)."""
        return None if self.lo is None or self.hi is None else [self.lo, self.hi]

    def excludes(self, x: float) -> bool:
        """Whether the interval lies wholly above or below ``x``."""
        ci = self.ci95
        return ci is not None and (ci[0] > x or ci[1] < x)

    def as_dict(self, point: str = "value") -> dict[str, Any]:
        """The JSON form ``{"statistic", point: value, "ci95": [lo, hi] | None, "n"}``
        (``point="mean"`` gives ``table1.json``'s ``{"mean", "ci95", "n"}``)."""
        if point != "value":
            return {point: self.value, "ci95": self.ci95, "n": self.n}
        out: dict[str, Any] = {"statistic": self.statistic, "value": self.value,
                               "ci95": self.ci95, "n": self.n}
        if self.p_value is not None:
            out["p_value"] = self.p_value
        return out


def _finite(values: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1)
    return a[np.isfinite(a)]


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """NumPy's global generator seeded for rliable, its earlier state restored after."""
    state = np.random.get_state()  # noqa: NPY002 - rliable draws from the legacy global
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _strata(values: Mapping[Any, Sequence[float]] | Sequence[float]) -> np.ndarray:
    """A (rows, strata) array, NaN-padded, from one sequence or a mapping of strata."""
    cols = list(values.values()) if isinstance(values, Mapping) else [values]
    cols = [np.asarray(c, dtype=float).reshape(-1) for c in cols]
    rows = max((c.size for c in cols), default=0)
    out = np.full((rows, len(cols)), np.nan)
    for j, c in enumerate(cols):
        out[:c.size, j] = c
    return out


def _bootstrap(scores: np.ndarray | list[np.ndarray], func: Callable[..., np.ndarray],
               n_resamples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(point, lo, hi) arrays of the vector ``func`` by rliable's stratified bootstrap
    (percentile) over the rows of each stratum (axis 1)."""
    from rliable import library as rly

    with _seeded(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # NaN-only resamples: handled
        point, ci = rly.get_interval_estimates({"x": scores}, func, reps=n_resamples,
                                               confidence_interval_size=CONFIDENCE)
    return np.asarray(point["x"], float), np.asarray(ci["x"][0]), np.asarray(ci["x"][1])


def _per_metric(stat: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], np.ndarray]:
    """A (rows, strata, metrics) -> (metrics,) function of ``stat`` on each metric's
    finite values (NaN where a metric has none)."""
    def func(scores: np.ndarray) -> np.ndarray:
        out = np.full(scores.shape[2], np.nan)
        for k in range(scores.shape[2]):
            a = scores[:, :, k]
            a = a[np.isfinite(a)]
            if a.size:
                out[k] = stat(a)
        return out
    return func


def _aggregate_iqm(a: np.ndarray) -> float:
    from rliable import metrics

    return float(metrics.aggregate_iqm(a))


def _iqm_per_metric(scores: np.ndarray) -> np.ndarray:
    """(rows, strata, metrics) -> each metric's IQM over its finite values. The
    statistic of rliable's ``aggregate_iqm`` (scipy's 25% trimmed mean: sort, cut
    int(0.25 n) values at each end, average the rest), computed for all metrics with
    one sort, because scipy's per-call overhead (about 1 ms) would make the thousands
    of resamples take minutes; a test checks it against ``aggregate_iqm``."""
    flat = np.sort(scores.reshape(-1, scores.shape[2]), axis=0)  # NaN sorts last
    counts = np.isfinite(flat).sum(axis=0)
    res = np.full(scores.shape[2], np.nan)
    for n in np.unique(counts):
        if n:
            cols = counts == n
            cut = int(0.25 * n)
            res[cols] = flat[cut:n - cut][:, cols].mean(axis=0)
    return res


def _mean_per_metric(scores: np.ndarray) -> np.ndarray:
    """(rows, strata, metrics) -> each metric's mean over its finite values."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a metric without values: NaN
        return np.nanmean(scores.reshape(-1, scores.shape[2]), axis=0)


def _cube(table: Mapping[str, Mapping[Any, Sequence[float]] | Sequence[float]]) -> np.ndarray:
    """(rows, strata, metrics), NaN-padded, from ``{metric: values or {stratum: values}}``."""
    mats = [_strata(v) for v in table.values()]
    rows = max((m.shape[0] for m in mats), default=0)
    cols = max((m.shape[1] for m in mats), default=0)
    out = np.full((rows, cols, len(mats)), np.nan)
    for k, m in enumerate(mats):
        out[:m.shape[0], :m.shape[1], k] = m
    return out


def _needs_own_bootstrap(col: np.ndarray) -> bool:
    """Whether a (rows, strata) column needs its own bootstrap over its finite values:
    it has a missing value above a finite one in some stratum (a metric undefined on
    some episodes, e.g. a steady half never reached), or no stratum is finite on every
    row (a metric with fewer values than the others, padded to their length), so that a
    resample could hold no finite value. The padding of shorter strata beside a full
    one needs nothing: every resample draws the full stratum's values."""
    fin = np.isfinite(col)
    return bool(np.any(~fin[:-1] & fin[1:])) or not bool(fin.all(axis=0).any())


def _compact(col: np.ndarray) -> np.ndarray:
    """A (rows, strata) column as a (rows', strata, 1) cube of each stratum's finite
    values only (NaN-padded to the longest), so that its resamples draw from the values
    that exist: a resample of the whole column can hold no finite value at all, and
    then the percentile interval is NaN."""
    return _strata({j: c[np.isfinite(c)] for j, c in enumerate(col.T)})[:, :, None]


def _summaries(statistic: str, table: Mapping[str, Any], cube: np.ndarray,
               func: Callable[[np.ndarray], np.ndarray], n_resamples: int, seed: int,
               bounds: tuple[float, float] | None = None) -> dict[str, Summary]:
    """One stratified bootstrap for every metric of ``table`` at once (``func``: a
    (rows, strata, metrics) -> (metrics,) statistic)."""
    keys = list(table)
    n = [int(np.isfinite(cube[:, :, k]).sum()) for k in range(len(keys))]
    spread = [n[k] > 1 and float(np.ptp(cube[:, :, k][np.isfinite(cube[:, :, k])])) > 0
              for k in range(len(keys))]
    point = func(cube) if cube.size else np.full(len(keys), np.nan)
    lo = hi = point
    if any(spread):
        _, lo, hi = _bootstrap(cube, func, n_resamples, seed)
        for k in (k for k in range(len(keys)) if spread[k] and _needs_own_bootstrap(cube[:, :, k])):
            _, lk, hk = _bootstrap(_compact(cube[:, :, k]), func, n_resamples, seed)
            lo, hi = lo.copy(), hi.copy()
            lo[k], hi[k] = lk[0], hk[0]
    out = {}
    for k, key in enumerate(keys):
        v = float(point[k])
        if n[k] == 0 or not math.isfinite(v):
            out[key] = Summary(statistic, None, None, None, n[k])
        elif n[k] == 1:
            out[key] = Summary(statistic, v, None, None, 1)
        elif not spread[k]:
            out[key] = Summary(statistic, v, v, v, n[k])
        else:
            a, b = min(float(lo[k]), v), max(float(hi[k]), v)
            if bounds is not None:
                a, b = max(bounds[0], a), min(bounds[1], b)
            out[key] = Summary(statistic, v, a, b, n[k])
    return out


def iqm(table: Mapping[str, Mapping[Any, Sequence[float]] | Sequence[float]],
        n_resamples: int = N_RESAMPLES, seed: int = RNG_SEED) -> dict[str, Summary]:
    """Per metric, the IQM of its finite values with its stratified bootstrap 95% CI
    (``rliable``); ``table``: ``{metric: values}`` or ``{metric: {stratum: values}}``
    (the strata: scenarios). One bootstrap serves every metric."""
    return _summaries("iqm", table, _cube(table), _iqm_per_metric, n_resamples, seed)


def paired_difference(a: Mapping[str, Mapping[Any, float]],
                      b: Mapping[str, Mapping[Any, float]],
                      strata: Callable[[Any], Any] | None = None,
                      n_resamples: int = N_RESAMPLES,
                      seed: int = RNG_SEED) -> dict[str, Summary]:
    """Per metric of ``a`` (``{metric: {pair key: value}}``), the mean of a[k] - b[k]
    over the keys in both where both are finite, with its stratified bootstrap 95% CI
    (``rliable``; strata ``strata(key)``, a single one if None)."""
    diffs: dict[str, dict[Any, list[float]]] = {}
    for metric, av in a.items():
        bv = b.get(metric, {})
        groups: dict[Any, list[float]] = {}
        for k in sorted(set(av) & set(bv), key=repr):
            if math.isfinite(av[k]) and math.isfinite(bv[k]):
                groups.setdefault(strata(k) if strata else 0, []).append(av[k] - bv[k])
        diffs[metric] = groups
    strata_keys = sorted({g for d in diffs.values() for g in d}, key=repr)
    table = {m: {g: d.get(g, []) for g in strata_keys} for m, d in diffs.items()}
    return _summaries("mean_difference", table, _cube(table), _mean_per_metric,
                      n_resamples, seed)


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """rliable's probability of improvement of x over y (higher better) per metric,
    NaN-aware: per stratum P(X > Y) + P(X = Y) / 2 over the finite pairs, averaged
    over the strata that have one. The statistic of
    ``rliable.metrics.probability_of_improvement`` (a test checks it), computed for
    every metric at once without a scipy call per stratum, so that thousands of
    resamples take seconds."""
    with np.errstate(invalid="ignore"):
        d = x[:, None, :, :] - y[None, :, :, :]  # (rows x, rows y, strata, metrics)
    ok = np.isfinite(d)
    wins = np.where(ok, (d > 0) + 0.5 * (d == 0), 0.0).sum(axis=(0, 1))
    pairs = ok.sum(axis=(0, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        per = np.where(pairs > 0, wins / np.maximum(pairs, 1), np.nan)  # (strata, metrics)
        return np.nanmean(per, axis=0)


def _aligned(x: Mapping[str, Any], y: Mapping[str, Any]
             ) -> tuple[dict[str, Any], dict[str, Any]]:
    """``x`` and ``y`` over the same strata in the same columns: x's strata in its
    order, then those only y has; a stratum one side lacks is empty there (its column
    NaN, so it has no pair and drops out of the mean over strata). Plain sequences are
    one stratum. Where both sides have the same strata nothing moves."""
    def strata(v: Any) -> dict[Any, Any]:
        return dict(v) if isinstance(v, Mapping) else {0: v}

    keys: list[Any] = []
    for side in (x, y):
        for v in side.values():
            keys += [k for k in strata(v) if k not in keys]
    return ({m: {k: strata(v).get(k, []) for k in keys} for m, v in x.items()},
            {m: {k: strata(v).get(k, []) for k in keys} for m, v in y.items()})


def probability_of_improvement(
        x: Mapping[str, Mapping[Any, Sequence[float]] | Sequence[float]],
        y: Mapping[str, Mapping[Any, Sequence[float]] | Sequence[float]],
        better: Mapping[str, str], n_resamples: int = N_RESAMPLES,
        seed: int = RNG_SEED) -> dict[str, Summary]:
    """Per metric, P(a value of X is better than one of Y) on the same strata
    (scenarios), with its stratified independent bootstrap 95% CI (``rliable``);
    ``better[metric]``: ``"higher"`` or ``"lower"`` (the values are then negated)."""
    for m in x:
        if better.get(m) not in ("higher", "lower"):
            raise ValueError(f"better[{m!r}] must be 'higher' or 'lower', got "
                             f"{better.get(m)!r}")
    sign = np.array([1.0 if better[m] == "higher" else -1.0 for m in x])
    xa, ya = _aligned(x, {m: y[m] for m in x})
    xs, ys = _cube(xa) * sign, _cube(ya) * sign
    keys = list(x)
    point = _poi(xs, ys) if xs.size and ys.size else np.full(len(keys), np.nan)
    n = [int(np.isfinite(xs[:, :, k]).sum()) for k in range(len(keys))]
    lo = hi = point
    if np.isfinite(point).any():
        _, lo, hi = _bootstrap([xs, ys], _poi, n_resamples, seed)
    out = {}
    for k, key in enumerate(keys):
        v = float(point[k])
        out[key] = (Summary("probability_of_improvement", None, None, None, n[k])
                    if not math.isfinite(v) else
                    Summary("probability_of_improvement", v, max(0.0, min(float(lo[k]), v)),
                            min(1.0, max(float(hi[k]), v)), n[k]))
    return out


def _wilson(k: int, n: int) -> tuple[float, float]:
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=CONFIDENCE, method="wilson")
    return float(ci.low), float(ci.high)


def rate(flags: Sequence[float]) -> Summary:
    """The fraction of true (1.0) finite flags with its Wilson score 95% interval."""
    a = _finite(flags)
    if a.size == 0:
        return Summary("rate", None, None, None, 0)
    k = int(np.sum(a > 0.5))
    lo, hi = _wilson(k, int(a.size))
    return Summary("rate", k / a.size, lo, hi, int(a.size))


def paired_rate_difference(a: Mapping[Any, float], b: Mapping[Any, float]) -> Summary:
    """rate(a) - rate(b) over the keys (seeds) in both, with Newcombe's interval for
    paired proportions (method 10 of Newcombe 1998, from the two Wilson intervals and
    the phi correlation of the pairs) and the exact McNemar test's p-value
    (``statsmodels``)."""
    from statsmodels.stats.contingency_tables import mcnemar

    keys = [k for k in set(a) & set(b) if math.isfinite(a[k]) and math.isfinite(b[k])]
    n = len(keys)
    if n == 0:
        return Summary("rate_difference", None, None, None, 0)
    xa = np.array([a[k] > 0.5 for k in keys])
    xb = np.array([b[k] > 0.5 for k in keys])
    t = [[int(np.sum(xa & xb)), int(np.sum(xa & ~xb))],
         [int(np.sum(~xa & xb)), int(np.sum(~xa & ~xb))]]
    p1, p2 = float(xa.mean()), float(xb.mean())
    l1, u1 = _wilson(int(xa.sum()), n)
    l2, u2 = _wilson(int(xb.sum()), n)
    (e, f), (g, h) = t
    denom = (e + f) * (g + h) * (e + g) * (f + h)
    phi = 0.0 if denom == 0 else (e * h - f * g) / math.sqrt(denom)
    if e * h - f * g > 0:  # Newcombe's correction: phi's numerator reduced by n/2
        phi = 0.0 if denom == 0 else max(0.0, e * h - f * g - n / 2) / math.sqrt(denom)
    d = p1 - p2
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2)
                           + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2)
                           + (p2 - l2) ** 2))
    p = float(mcnemar(t, exact=True).pvalue) if f + g else 1.0
    return Summary("rate_difference", d, max(-1.0, lo), min(1.0, hi), n, p)


def mean_interval(values: Sequence[float], low: float | None = 0.0,
                  high: float | None = None) -> Summary:
    """Mean of the finite values and its Student-t 95% interval, intersected with the
    metric's range [low, high] (None: unbounded); no interval for fewer than 2 values."""
    a = _finite(values)
    if a.size == 0:
        return Summary("mean", None, None, None, 0)
    m = float(a.mean())
    if a.size == 1:
        return Summary("mean", m, None, None, 1)
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, a.size - 1) * a.std(ddof=1)
                 / math.sqrt(a.size))
    lo, hi = m - half, m + half
    if low is not None:
        lo = max(lo, low)
    if high is not None:
        hi = min(hi, high)
    return Summary("mean", m, lo, hi, int(a.size))


def summarise_metric(key: str, values: Sequence[float]) -> Summary:
    """Table I's summary of one metric over seeds: a rate (``is_success``,
    ``terminated``, ``detection_rate``) as its mean with the Wilson interval, anything
    else by :func:`mean_interval` (every metric there is >= 0)."""
    if key in ("is_success", "terminated"):
        r = rate(values)
        return Summary("mean", r.value, r.lo, r.hi, r.n)
    if key == "detection_rate":
        return mean_interval(values, 0.0, 1.0)
    return mean_interval(values, 0.0, None)
