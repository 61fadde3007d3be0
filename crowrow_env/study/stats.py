"""Bootstrap confidence intervals of a mean, and of paired differences.

The leaderboard reports, for each metric over a policy's test seeds, the mean and a 95%
bootstrap confidence interval of it (:func:`bootstrap_mean`): ``scipy.stats.bootstrap``
with the bias-corrected and accelerated (BCa) method, 9,999 resamples and a fixed
generator seed, so that the same values give the same interval. Constant values (e.g.
a success rate of 10 of 10, where BCa's jackknife acceleration is 0/0) have the
zero-width interval [mean, mean]; should BCa still give NaN bounds, the percentile
interval is used; fewer than 2 values have no interval (``lo = hi = None``). With 10
seeds a success rate of 9 of 10 gets [0.5, 1.0].

Paired differences (:func:`paired_difference`): two policies run on the same seeds
meet the same field, true camera, lag lambda, noise and start, so the per-seed
difference d_i = a_i - b_i removes the seed's own difficulty; its mean and a
bootstrap interval of the mean of d are reported, over the seeds where both values
are finite. An interval that excludes 0 says the policies differ on this metric at
the 95% level.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

#: Bootstrap resamples, the confidence level and the generator seed of every interval.
N_RESAMPLES = 9_999
CONFIDENCE = 0.95
RNG_SEED = 0


@dataclass(frozen=True)
class Interval:
    """A mean with its confidence interval [lo, hi] over n finite values (None bounds
    where n < 2; mean None where n = 0)."""

    mean: float | None
    lo: float | None
    hi: float | None
    n: int

    def as_dict(self) -> dict[str, object]:
        return {"mean": self.mean, "ci95": None if self.lo is None else [self.lo, self.hi],
                "n": self.n}


def _finite(values: Sequence[float]) -> np.ndarray:
    a = np.asarray(list(values), dtype=float).reshape(-1)
    return a[np.isfinite(a)]


def bootstrap_mean(values: Sequence[float], confidence: float = CONFIDENCE,
                   n_resamples: int = N_RESAMPLES, seed: int = RNG_SEED) -> Interval:
    """Mean of the finite ``values`` and its bootstrap confidence interval (BCa, with
    the percentile interval where BCa is undefined); NaN values are left out."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    a = _finite(values)
    if a.size == 0:
        return Interval(None, None, None, 0)
    m = float(a.mean())
    if a.size == 1:
        return Interval(m, None, None, 1)
    if float(np.ptp(a)) == 0.0:
        return Interval(m, m, m, int(a.size))
    lo = hi = float("nan")
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():  # BCa's degenerate-jackknife warning: handled
            warnings.simplefilter("ignore")
            res = stats.bootstrap((a,), np.mean, n_resamples=n_resamples,
                                  confidence_level=confidence, method=method,
                                  vectorized=True, rng=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            break
    return Interval(m, lo, hi, int(a.size))


def paired_difference(a: Mapping[int, float], b: Mapping[int, float],
                      confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
                      seed: int = RNG_SEED) -> Interval:
    """Mean of a[s] - b[s] over the seeds s in both where both are finite, with its
    bootstrap interval (:func:`bootstrap_mean` of the differences)."""
    common = sorted(set(a) & set(b))
    d = [a[s] - b[s] for s in common if math.isfinite(a[s]) and math.isfinite(b[s])]
    return bootstrap_mean(d, confidence, n_resamples, seed)
