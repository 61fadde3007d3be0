"""The leaderboard's table (``leaderboard.json``) from its episodes' outcomes.

Per (track, scenario, policy) cell: every metric of :data:`METRICS` over the policy's
runs x fields, for the whole run and (where :data:`~crowrow_env.study.metrics.STEADY_KEYS`
has it) the steady second half: the success rate with its Wilson interval, the other
metrics' IQM with its stratified bootstrap CI (:mod:`crowrow_env.study.stats`); against
the track's reference, the paired differences and the probability of improvement on
RMSE x_v and MAD ω; the rank (:mod:`crowrow_env.study.ranking`); whether the policy was
trained on the scenario (``in_distribution``: True, False, or None for a policy that is
not trained). Per track the same aggregated over all its scenarios and over the
held-out ones only (the strata: scenarios).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from crowrow_env.study.formatting import clean
from crowrow_env.study.metrics import STEADY_KEYS
from crowrow_env.study.ranking import (
    honest_ranks,
    order,
    paired_vs,
    scenario_points,
)
from crowrow_env.study.stats import Summary, iqm, probability_of_improvement, rate

#: (key, label, unit, better) of every metric the leaderboard reports.
METRICS: tuple[tuple[str, str, str, str], ...] = (
    ("is_success", "success", "fraction", "higher"),
    ("rmse_x_v", "RMSE x_v", "px", "lower"),
    ("rmse_y_v", "RMSE y_v", "px", "lower"),
    ("rmse_theta_v", "RMSE θ_v", "rad", "lower"),
    ("mad_omega", "MAD ω", "rad/s", "lower"),
    ("mad_omega_wheels", "MAD ω_L, ω_R", "rad/s", "lower"),
    ("rms_cross_track", "RMS cross-track", "m", "lower"),
    ("max_abs_cross_track", "max cross-track", "m", "lower"),
    ("plants_damaged", "plants damaged", "count", "lower"),
)
METRIC_KEYS = tuple(k for k, *_ in METRICS)
BETTER = {k: b for k, _, _, b in METRICS}
#: The phases a metric is reported over: the whole run, and the steady second half.
PHASES = ("whole", "steady")
#: The metrics of the probability of improvement and the performance profiles.
IMPROVEMENT_KEYS = ("rmse_x_v", "mad_omega")
#: Per-episode values kept in the JSON beside :data:`METRICS`.
EPISODE_EXTRA = ("terminated", "duration", "reach_time") + tuple(f"steady_{k}"
                                                                 for k in STEADY_KEYS)


def phase_key(key: str, phase: str) -> str | None:
    """The episode metric holding ``key`` over ``phase`` (None where it has none)."""
    if phase == "whole":
        return key
    return f"steady_{key}" if key in STEADY_KEYS else None


#: One policy's episodes on a set of scenarios: ``{(scenario, seed, run): metrics}``.
Episodes = Mapping[tuple[str, int, int], Mapping[str, float]]


def _values(eps: Episodes, key: str | None) -> dict[tuple[str, int, int], float]:
    if key is None:
        return {}
    return {k: float(m.get(key, math.nan)) if m.get(key) is not None else math.nan
            for k, m in eps.items()}


def _by_stratum(v: Mapping[tuple[str, int, int], float]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for k in sorted(v, key=repr):
        out.setdefault(k[0], []).append(v[k])
    return out


def _phased(fn: Any) -> dict[str, dict[str, Any]]:
    return {k: {ph: fn(k, ph) for ph in PHASES} for k in METRIC_KEYS}


def summarise_policy(eps: Episodes) -> dict[str, dict[str, Summary | None]]:
    """Every metric and phase of one policy's episodes (strata: scenarios)."""
    table = {f"{k}/{ph}": _by_stratum(_values(eps, phase_key(k, ph)))
             for k in METRIC_KEYS if k != "is_success" for ph in PHASES
             if phase_key(k, ph) is not None}
    stats = iqm(table)
    flags = list(_values(eps, "is_success").values())
    return _phased(lambda k, ph: (rate(flags) if ph == "whole" else None)
                   if k == "is_success" else stats.get(f"{k}/{ph}"))


def versus(eps: Episodes, ref: Episodes) -> tuple[dict[str, Any], dict[str, Any]]:
    """(paired differences per metric and phase, probability of improvement on
    :data:`IMPROVEMENT_KEYS` per phase) of ``eps`` against the reference ``ref``."""
    keys = [(k, ph) for k in METRIC_KEYS for ph in PHASES if phase_key(k, ph)]
    va = {f"{k}/{ph}": _values(eps, phase_key(k, ph)) for k, ph in keys}
    vb = {f"{k}/{ph}": _values(ref, phase_key(k, ph)) for k, ph in keys}
    # the success difference goes through the rate path of paired_vs
    diffs = paired_vs({"is_success": va.pop("is_success/whole")},
                      {"is_success": vb.pop("is_success/whole")}, ["is_success"])
    cont = paired_vs(va, vb, list(va))
    poi_keys = [f"{k}/{ph}" for k in IMPROVEMENT_KEYS for ph in PHASES]
    poi = probability_of_improvement({m: _by_stratum(va[m]) for m in poi_keys},
                                     {m: _by_stratum(vb[m]) for m in poi_keys},
                                     {m: BETTER[m.split("/")[0]] for m in poi_keys})
    paired = _phased(lambda k, ph: diffs["is_success"] if (k, ph) == ("is_success", "whole")
                     else cont.get(f"{k}/{ph}"))
    improvement = {k: {ph: poi[f"{k}/{ph}"] for ph in PHASES} for k in IMPROVEMENT_KEYS}
    return paired, improvement


def _dicts(tree: Any) -> Any:
    if isinstance(tree, Summary):
        return tree.as_dict()
    if isinstance(tree, dict):
        return {k: _dicts(v) for k, v in tree.items()}
    return tree


def _rank_values(eps: Episodes) -> dict[str, dict[tuple[str, int, int], float]]:
    return {k: _values(eps, k) for k in ("is_success", "rmse_x_v", "mad_omega")}


def rank_cell(summaries: Mapping[str, Mapping[str, Mapping[str, Summary | None]]],
              episodes: Mapping[str, Episodes]) -> dict[str, Any]:
    """Honest ranks on one scenario (:mod:`crowrow_env.study.ranking`)."""
    points = scenario_points({p: {k: s[k]["whole"] for k in s} for p, s in summaries.items()})
    return honest_ranks(order(points), {p: _rank_values(e) for p, e in episodes.items()},
                        points)


def cell_table(episodes: Mapping[str, Episodes], reference: str,
               trained_on: Mapping[str, list[str] | None], scenario: str
               ) -> tuple[dict[str, Any], list[str]]:
    """The policies of one (track, scenario) cell and their ranking order."""
    summaries = {p: summarise_policy(e) for p, e in episodes.items()}
    ranks = rank_cell(summaries, episodes)
    out: dict[str, Any] = {}
    for p, eps in episodes.items():
        vs = None if p == reference or reference not in episodes else \
            versus(eps, episodes[reference])
        tr = trained_on.get(p)
        out[p] = {"in_distribution": None if tr is None else scenario in tr,
                  "n_fields": len({k[1] for k in eps}),
                  "n_runs": len({k[2] for k in eps}), "n_episodes": len(eps),
                  **ranks[p].as_dict(), "metrics": _dicts(summaries[p]),
                  "paired_vs_reference": None if vs is None else _dicts(vs[0]),
                  "improvement_vs_reference": None if vs is None else _dicts(vs[1])}
    ranking = sorted(out, key=lambda n: (out[n]["rank"], list(ranks).index(n)))
    return out, ranking


def track_aggregate(episodes: Mapping[str, Episodes], reference: str,
                    scenarios: Sequence[str]) -> dict[str, Any]:
    """Per policy, its metrics over ``scenarios`` pooled (strata: scenarios) and, but
    for the reference, the paired differences and the probability of improvement."""
    out: dict[str, Any] = {}
    ref = {k: v for k, v in episodes.get(reference, {}).items() if k[0] in scenarios}
    for p, eps in episodes.items():
        sub = {k: v for k, v in eps.items() if k[0] in scenarios}
        if not sub:
            out[p] = None
            continue
        vs = None if p == reference or not ref else versus(sub, ref)
        out[p] = {"scenarios": sorted({k[0] for k in sub}),
                  "n_episodes": len(sub), "metrics": _dicts(summarise_policy(sub)),
                  "paired_vs_reference": None if vs is None else _dicts(vs[0]),
                  "improvement_vs_reference": None if vs is None else _dicts(vs[1])}
    return out


def overall_ranking(episodes: Mapping[str, Episodes],
                    cell_ranks: Mapping[str, Mapping[str, int]],
                    aggregate: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The track's ranking: success rate over all its episodes, then the mean
    per-scenario rank, with honest shared ranks (pairs over every scenario)."""
    rows = {}
    for p in episodes:
        rs = [r[p] for r in cell_ranks.values() if p in r]
        agg = aggregate.get(p) or {}
        succ = (agg.get("metrics") or {}).get("is_success", {}).get("whole") or {}
        rows[p] = {"policy": p, "mean_rank": sum(rs) / len(rs) if rs else math.inf,
                   "success": succ.get("value"), "success_ci95": succ.get("ci95")}
    points = {p: (-(r["success"] if r["success"] is not None else -1.0), r["mean_rank"])
              for p, r in rows.items()}
    ranks = honest_ranks(order(points), {p: _rank_values(e) for p, e in episodes.items()},
                         points)
    for p, r in ranks.items():
        rows[p].update(r.as_dict())
    return sorted(rows.values(), key=lambda r: (r["rank"], order(points).index(r["policy"])))


def held_out(scenarios: Iterable[str], trained_on: list[str] | None) -> list[str]:
    """The scenarios a policy was not trained on (all of them for an analytic one)."""
    return [s for s in scenarios if not trained_on or s not in trained_on]


def build_tracks(tracks: Sequence[Any], cells: Mapping[tuple[str, str], Mapping[str, Any]],
                 outcomes: Sequence[Any], entries: Mapping[str, Mapping[str, Any]],
                 names: Mapping[str, str]) -> dict[str, Any]:
    """``leaderboard.json``'s ``tracks`` and ``errors`` from the outcomes of the jobs
    tagged ``(track, scenario, entry spec, run index)``; ``entries``: per entry spec
    its ``trained_on`` (None if not trained); ``names``: per spec its display name."""
    per: dict[tuple[str, str], dict[tuple[str, int, int], dict[str, float]]] = {}
    cost: dict[tuple[str, str, str, int, int], float] = {}
    errors = []
    for o in outcomes:
        track, sc, spec, run = o.job.tag
        if o.result is None:
            errors.append({"track": track, "scenario": sc, "spec": o.job.spec,
                           "seed": o.job.seed, "error": o.error or ""})
            continue
        per.setdefault((track, spec), {})[(sc, o.job.seed, int(run))] = o.result.metrics
        cost[(track, sc, spec, o.job.seed, int(run))] = o.cpu_s
    out: dict[str, Any] = {}
    for track in tracks:
        scen = [sc for (t, sc) in cells if t == track.name]
        eps = {names[s]: per.get((track.name, s), {}) for s in track.policies}
        trained = {names[s]: entries[s]["trained_on"] for s in track.policies}
        ref = names[track.reference]
        scen_out: dict[str, Any] = {}
        cell_ranks: dict[str, dict[str, int]] = {}
        for sc in scen:
            sub = {p: {k: m for k, m in e.items() if k[0] == sc} for p, e in eps.items()}
            pols, ranking = cell_table(sub, ref, trained, sc)
            for spec in track.policies:
                p = names[spec]
                pols[p]["spec"] = spec
                pols[p]["episodes"] = [
                    {"run": k[2], "seed": k[1], "cpu_s": cost[(track.name, sc, spec, k[1], k[2])],
                     "metrics": {m: clean(sub[p][k].get(m)) for m in METRIC_KEYS + EPISODE_EXTRA}}
                    for k in sorted(sub[p])]
            cell_ranks[sc] = {p: pols[p]["rank"] for p in pols}
            c = cells[(track.name, sc)]
            scen_out[sc] = {"seeds": c["seeds"], "v_d": c["v_d"], "duration": c["duration"],
                            "miscalibration": c["miscalibration"],
                            "n_fields": len(c["seeds"]), "ranking": ranking, "policies": pols}
        everything = track_aggregate(eps, ref, scen)
        held = {p: (track_aggregate({p: eps[p], ref: eps[ref]}, ref,
                                    held_out(scen, trained[p])).get(p)
                    if held_out(scen, trained[p]) else None) for p in eps}
        out[track.name] = {
            "description": track.description,
            "env_kwargs": {k: (list(v) if isinstance(v, tuple) else v)
                           for k, v in track.env.items()},
            "reference": ref, "scenarios": scen_out,
            "aggregate": {"all": everything, "held_out": held},
            "overall": overall_ranking(eps, cell_ranks, everything) if scen else []}
    return {"tracks": out, "errors": errors}
