"""The leaderboard's metric sets: what a track measures, ranks and shows.

A track names its metric set (``metrics:`` in ``configs/leaderboard.yaml``, default
``row``); :data:`METRIC_SETS` holds them by name. A :class:`MetricSet` says

* which per-episode metrics the track reports (``metrics``: key, label, unit, better),
  which of them are rates (the fraction of episodes, Wilson interval) and which are
  pooled ratios (a sum over the cell's episodes over another sum, stratified bootstrap
  CI over the episodes), the others being IQMs;
* which have a steady-phase counterpart (``steady``);
* which order the policies (``rank``: per scenario, in order; the first one orders the
  track overall, before the mean per-scenario rank) and which get the probability of
  improvement (``improvement``) and the performance profiles (``profiles``);
* how one episode runs (``episode``: ``row``, one env episode,
  :func:`crowrow_env.study.evaluation.run_episode`; ``field``, one field driven with
  interventions, :func:`crowrow_env.study.field.field_job`);
* what the overall tables and the plot's bars show.

``row`` is the row-following set of Table I (success, RMSE x_v, MAD ω, ...); ``field``
the whole-field set (docs/field.md): rows completed, fully covered, interventions,
distance between interventions, time per switch, headland overrun, plants damaged per
entry, RMS cross-track error and RMSE x_v in the rows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crowrow_env.study.stats import Summary

#: (key, label, unit, better) of a metric.
Metric = tuple[str, str, str, str]


@dataclass(frozen=True)
class MetricSet:
    """One metric set (module docstring)."""

    name: str
    metrics: tuple[Metric, ...]
    rates: tuple[str, ...]
    rank: tuple[tuple[str, str], ...]
    improvement: tuple[str, ...]
    profiles: tuple[tuple[str, str], ...]
    bars: tuple[tuple[str, str, bool], ...]
    overview: tuple[tuple[str, str, str], ...]
    steady: tuple[str, ...] = ()
    ratios: tuple[tuple[str, str, str], ...] = ()
    extra: tuple[str, ...] = ()
    episode: str = "row"

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, *_ in self.metrics)

    @property
    def better(self) -> dict[str, str]:
        return {k: b for k, _, _, b in self.metrics}

    @property
    def rate(self) -> str:
        """The set's headline rate (the overall table's ``success`` column)."""
        return self.rates[0]

    def phase_key(self, key: str, phase: str) -> str | None:
        """The episode metric holding ``key`` over ``phase`` (None where it has none)."""
        if phase == "whole":
            return key
        return f"steady_{key}" if key in self.steady else None

    def rule(self) -> str:
        """The ranking rule in words."""
        if self.name == "row":
            from crowrow_env.study.ranking import RANKING_RULE

            return RANKING_RULE
        labels = {k: lab for k, lab, _, _ in self.metrics}
        words = [f"{'the rate of ' if k in self.rates else 'the IQM of '}{labels[k]} "
                 f"({'higher' if b == 'higher' else 'lower'})" for k, b in self.rank]
        return (f"per scenario: {', then '.join(words)}, missing values worst; per track: "
                f"{words[0]} over all its episodes, then the mean per-scenario rank "
                "(lower); a policy shares the rank of the one above it when the paired "
                "95% intervals of their differences in "
                + ", ".join(labels[k] for k, _ in self.rank)
                + " all include 0 (ties chain)")


ROW = MetricSet(
    name="row",
    metrics=(
        ("is_success", "success", "fraction", "higher"),
        ("rmse_x_v", "RMSE x_v", "px", "lower"),
        ("rmse_y_v", "RMSE y_v", "px", "lower"),
        ("rmse_theta_v", "RMSE θ_v", "rad", "lower"),
        ("mad_omega", "MAD ω", "rad/s", "lower"),
        ("mad_omega_wheels", "MAD ω_L, ω_R", "rad/s", "lower"),
        ("rms_cross_track", "RMS cross-track", "m", "lower"),
        ("max_abs_cross_track", "max cross-track", "m", "lower"),
        ("plants_damaged", "plants damaged", "count", "lower"),
    ),
    rates=("is_success",),
    steady=("rmse_x_v", "rmse_theta_v", "mad_omega", "mad_omega_wheels"),
    rank=(("is_success", "higher"), ("rmse_x_v", "lower"), ("mad_omega", "lower")),
    improvement=("rmse_x_v", "mad_omega"),
    profiles=(("rmse_x_v", "px"), ("mad_omega", "rad/s")),
    bars=(("is_success", "success rate [Wilson 95%]", True),
          ("rmse_x_v", "RMSE x_v (px), IQM [95% CI]", False)),
    overview=(("rmse_x_v", "whole", "RMSE x_v (px)"), ("rmse_x_v", "steady", "RMSE x_v ½ (px)"),
              ("mad_omega", "whole", "MAD ω (rad/s)"),
              ("mad_omega", "steady", "MAD ω ½ (rad/s)")),
    extra=("terminated", "duration", "reach_time", "steady_rmse_x_v", "steady_rmse_theta_v",
           "steady_mad_omega", "steady_mad_omega_wheels"),
)

FIELD = MetricSet(
    name="field",
    metrics=(
        ("rows_completed", "rows completed", "rows", "higher"),
        ("covered", "fully covered", "fraction", "higher"),
        ("interventions", "interventions", "count", "lower"),
        ("distance_between_interventions", "distance between interventions", "m", "higher"),
        ("switch_time", "time per switch", "s", "lower"),
        ("headland_overrun", "headland overrun, max", "m", "lower"),
        ("damage_per_entry", "plants damaged per entry", "plants", "lower"),
        ("rms_cross_track_in_row", "RMS cross-track in rows", "m", "lower"),
        ("rmse_x_v_in_row", "RMSE x_v in rows", "px", "lower"),
    ),
    rates=("covered",),
    ratios=(("distance_between_interventions", "distance", "interventions"),),
    rank=(("rows_completed", "higher"), ("interventions", "lower"),
          ("rmse_x_v_in_row", "lower")),
    improvement=("rows_completed", "rmse_x_v_in_row"),
    profiles=(("rmse_x_v_in_row", "px"), ("switch_time", "s")),
    bars=(("covered", "fully covered [Wilson 95%]", True),
          ("rows_completed", "rows completed, IQM [95% CI]", False)),
    overview=(("rows_completed", "whole", "rows completed"),
              ("interventions", "whole", "interventions"),
              ("distance_between_interventions", "whole",
               "distance between interventions (m)"),
              ("rmse_x_v_in_row", "whole", "RMSE x_v in rows (px)")),
    extra=("distance", "entries", "switches", "terminated"),
    episode="field",
)

#: The metric sets by the name a track gives (``metrics:``).
METRIC_SETS: dict[str, MetricSet] = {"row": ROW, "field": FIELD}


def metric_set(name: str) -> MetricSet:
    """The metric set ``name``; ValueError naming the allowed ones otherwise."""
    if name not in METRIC_SETS:
        raise ValueError(f"unknown metric set {name!r}; allowed: {list(METRIC_SETS)}")
    return METRIC_SETS[name]


def pooled_ratio(num: Mapping[Any, Sequence[float]], den: Mapping[Any, Sequence[float]],
                 n_resamples: int | None = None, seed: int | None = None) -> Summary:
    """sum(num) / max(1, sum(den)) over the episodes of every stratum (the distance
    between interventions: metres driven over interventions, the distance driven where
    there was none), with its stratified percentile bootstrap 95% CI: the episodes of
    each stratum resampled with replacement, numerator and denominator together.
    ``num``, ``den``: ``{stratum: per-episode values}`` in the same order; an episode
    with a non-finite value is left out."""
    from crowrow_env.study.stats import CONFIDENCE, N_RESAMPLES, RNG_SEED

    pairs = {s: np.array([(a, b) for a, b in zip(num[s], den.get(s, []))
                          if math.isfinite(a) and math.isfinite(b)], float).reshape(-1, 2)
             for s in num}
    pairs = {s: p for s, p in pairs.items() if len(p)}
    n = sum(len(p) for p in pairs.values())
    if n == 0:
        return Summary("ratio", None, None, None, 0)
    allp = np.concatenate(list(pairs.values()))
    value = float(allp[:, 0].sum() / max(1.0, allp[:, 1].sum()))
    if n < 2:
        return Summary("ratio", value, None, None, n)
    rng = np.random.default_rng(RNG_SEED if seed is None else seed)
    reps = N_RESAMPLES if n_resamples is None else n_resamples
    tot = np.zeros((reps, 2))
    for p in pairs.values():
        idx = rng.integers(0, len(p), size=(reps, len(p)))
        tot += p[idx].sum(axis=1)
    boot = tot[:, 0] / np.maximum(1.0, tot[:, 1])
    a = (1.0 - CONFIDENCE) / 2
    lo, hi = np.quantile(boot, [a, 1.0 - a])
    return Summary("ratio", value, float(min(lo, value)), float(max(hi, value)), n)
