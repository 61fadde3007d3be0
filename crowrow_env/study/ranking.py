"""Honest ranks: an order by point estimates, and shared ranks where the data cannot
tell neighbours apart.

The rule (:data:`RANKING_RULE`, stated in every leaderboard):

* Per scenario, policies are ordered by success rate (higher first), then the IQM of
  RMSE x_v over the whole run (lower first), then the IQM of MAD ω (lower first); a
  missing value (no finished episode) is the worst.
* Per track, by the success rate over all the track's episodes (higher first), then
  the mean per-scenario rank (lower first).
* Walking down that order, a policy shares the rank of the one above it when the
  paired 95% intervals of their differences in success (Newcombe), RMSE x_v and MAD ω
  (mean per-field difference, stratified bootstrap) all include 0: on these fields the
  two are not told apart. Otherwise it takes its position (competition ranking: 1, 1,
  3). A tie chains, so a shared rank may join policies that differ from each other
  while each differs from no neighbour.

Pairs: two policies meet the same fields (seeds). A run set (several training runs) is
paired field by field with each of its runs; a single run against k runs is repeated k
times (:func:`pair_keys`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from crowrow_env.study.stats import Summary, paired_difference, paired_rate_difference

#: The metrics that order the policies (key, better), in order.
RANK_METRICS = (("is_success", "higher"), ("rmse_x_v", "lower"), ("mad_omega", "lower"))
RANKING_RULE = (
    "per scenario: success rate (higher first), then the IQM of RMSE x_v (lower), then "
    "the IQM of MAD ω (lower), missing values worst; per track: success rate over all "
    "its episodes (higher first), then the mean per-scenario rank (lower); a policy "
    "shares the rank of the one above it when the paired 95% intervals of their "
    "differences in success (Newcombe), RMSE x_v and MAD ω (stratified bootstrap) all "
    "include 0, i.e. these fields do not tell them apart (ties chain)")

#: Per-episode values of one policy: ``{metric: {(stratum, seed, run): value}}``.
Values = Mapping[str, Mapping[tuple[Any, int, int], float]]


@dataclass(frozen=True)
class Rank:
    """A policy's rank; ``tied_with``: the policy above it whose rank it shares (None
    if it has its own), ``why``: the reason in words."""

    rank: int
    tied_with: str | None
    why: str

    def as_dict(self) -> dict[str, Any]:
        return {"rank": self.rank, "tied_with": self.tied_with, "why": self.why}


def pair_keys(a: Mapping[tuple[Any, int, int], float],
              b: Mapping[tuple[Any, int, int], float]
              ) -> tuple[dict[tuple[Any, int, int], float], dict[tuple[Any, int, int], float]]:
    """Re-key two policies' values ``{(stratum, seed, run): v}`` onto common pair keys
    ``(stratum, seed, i)``, i < max(runs of a, runs of b) on that field, the run with
    fewer runs repeated (a single-run analytic policy against a run set)."""
    def by_field(v: Mapping[tuple[Any, int, int], float]) -> dict[tuple[Any, int], list[float]]:
        out: dict[tuple[Any, int], list[float]] = {}
        for (st, seed, run) in sorted(v, key=repr):
            out.setdefault((st, seed), []).append(v[(st, seed, run)])
        return out

    fa, fb = by_field(a), by_field(b)
    pa: dict[tuple[Any, int, int], float] = {}
    pb: dict[tuple[Any, int, int], float] = {}
    for f in sorted(set(fa) & set(fb), key=repr):
        n = max(len(fa[f]), len(fb[f]))
        for i in range(n):
            pa[(*f, i)] = fa[f][i % len(fa[f])]
            pb[(*f, i)] = fb[f][i % len(fb[f])]
    return pa, pb


def paired_vs(a: Values, b: Values, metrics: Sequence[str],
              rates: Sequence[str] = ("is_success",)) -> dict[str, Summary]:
    """Paired differences a - b per metric: a rate (``rates``: success) by Newcombe's
    interval with McNemar's p-value, the others by the stratified bootstrap of the mean
    per-field difference."""
    out: dict[str, Summary] = {}
    cont_a, cont_b = {}, {}
    for m in metrics:
        pa, pb = pair_keys(a.get(m, {}), b.get(m, {}))
        if m in rates:
            out[m] = paired_rate_difference(pa, pb)
        else:
            cont_a[m], cont_b[m] = pa, pb
    if cont_a:
        out.update(paired_difference(cont_a, cont_b, strata=lambda k: k[0]))
    return {m: out[m] for m in metrics}


def _sort_value(s: Summary | None, better: str) -> float:
    if s is None or s.value is None or not math.isfinite(s.value):
        return math.inf
    return -s.value if better == "higher" else s.value


def order(points: Mapping[str, Sequence[float]]) -> list[str]:
    """Names sorted by their ascending sort keys, then by name."""
    return sorted(points, key=lambda n: (tuple(points[n]), n))


def honest_ranks(ordered: Sequence[str], values: Mapping[str, Values],
                 points: Mapping[str, Sequence[float]] | None = None,
                 rank_metrics: Sequence[tuple[str, str]] = RANK_METRICS,
                 rates: Sequence[str] = ("is_success",)) -> dict[str, Rank]:
    """Ranks down ``ordered`` by the module's rule: each policy shares the rank of the
    one above it when the paired intervals of every ``rank_metrics`` difference
    (default :data:`RANK_METRICS`; ``rates``: those compared as rates) include 0, or
    when their sort keys are equal (``points``)."""
    keys = [m for m, _ in rank_metrics]
    told = ("Δ success, Δ RMSE x_v and Δ MAD ω" if tuple(rank_metrics) == RANK_METRICS
            else ", ".join(f"Δ {m}" for m in keys))
    ranks: dict[str, Rank] = {}
    for i, name in enumerate(ordered):
        if i == 0:
            ranks[name] = Rank(1, None, "first in the order")
            continue
        above = ordered[i - 1]
        if points is not None and tuple(points[name]) == tuple(points[above]):
            ranks[name] = Rank(ranks[above].rank, above, f"equal to {above} on every key")
            continue
        diffs = paired_vs(values.get(name, {}), values.get(above, {}), keys, rates)
        apart = [m for m in keys if diffs[m].excludes(0.0)]
        if not apart and all(diffs[m].ci95 is not None for m in keys):
            ranks[name] = Rank(ranks[above].rank, above,
                               f"not told apart from {above}: the paired 95% intervals of "
                               f"{told} all include 0")
        else:
            why = (f"differs from {above} in " + ", ".join(f"Δ {m}" for m in apart)
                   if apart else f"too few paired values to compare with {above}")
            ranks[name] = Rank(i + 1, None, why)
    return ranks


def scenario_order(summaries: Mapping[str, Mapping[str, Summary | None]]) -> list[str]:
    """The per-scenario order from each policy's ``{metric: Summary}`` (whole run)."""
    return order(scenario_points(summaries))


def scenario_points(summaries: Mapping[str, Mapping[str, Summary | None]],
                    rank_metrics: Sequence[tuple[str, str]] = RANK_METRICS
                    ) -> dict[str, tuple[float, ...]]:
    """Each policy's sort key on one scenario (``rank_metrics``, default
    :data:`RANK_METRICS`, lower first)."""
    return {p: tuple(_sort_value(s.get(m), b) for m, b in rank_metrics)
            for p, s in summaries.items()}
