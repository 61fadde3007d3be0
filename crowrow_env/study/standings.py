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
from crowrow_env.study.metric_sets import ROW, MetricSet, metric_set, pooled_ratio
from crowrow_env.study.ranking import (
    honest_ranks,
    order,
    paired_vs,
    scenario_points,
)
from crowrow_env.study.stats import Summary, iqm, probability_of_improvement, rate

#: (key, label, unit, better) of every metric a row track reports (the ``row`` metric
#: set, :mod:`crowrow_env.study.metric_sets`; a track of another set reports its own).
METRICS: tuple[tuple[str, str, str, str], ...] = ROW.metrics
METRIC_KEYS = tuple(k for k, *_ in METRICS)
BETTER = {k: b for k, _, _, b in METRICS}
#: The phases a metric is reported over: the whole run, and the steady second half.
PHASES = ("whole", "steady")
#: The metrics of the probability of improvement and the performance profiles.
IMPROVEMENT_KEYS = ROW.improvement
#: Per-episode values kept in the JSON beside :data:`METRICS`.
EPISODE_EXTRA = ROW.extra


def phase_key(key: str, phase: str, ms: MetricSet = ROW) -> str | None:
    """The episode metric holding ``key`` over ``phase`` (None where it has none)."""
    return ms.phase_key(key, phase)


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


def _phased(fn: Any, ms: MetricSet = ROW) -> dict[str, dict[str, Any]]:
    return {k: {ph: fn(k, ph) for ph in PHASES} for k in ms.keys}


def summarise_policy(eps: Episodes, ms: MetricSet = ROW) -> dict[str, dict[str, Summary | None]]:
    """Every metric and phase of one policy's episodes (strata: scenarios): a rate's
    fraction (Wilson), a pooled ratio (:func:`~crowrow_env.study.metric_sets.pooled_ratio`),
    the IQM of the others."""
    ratios = {k: (a, b) for k, a, b in ms.ratios}
    table = {f"{k}/{ph}": _by_stratum(_values(eps, ms.phase_key(k, ph)))
             for k in ms.keys if k not in ms.rates and k not in ratios for ph in PHASES
             if ms.phase_key(k, ph) is not None}
    stats = iqm(table)
    for k, (a, b) in ratios.items():
        stats[f"{k}/whole"] = pooled_ratio(_by_stratum(_values(eps, a)),
                                           _by_stratum(_values(eps, b)))
    flags = {k: list(_values(eps, k).values()) for k in ms.rates}
    return _phased(lambda k, ph: (rate(flags[k]) if ph == "whole" else None)
                   if k in ms.rates else stats.get(f"{k}/{ph}"), ms)


def versus(eps: Episodes, ref: Episodes, ms: MetricSet = ROW
           ) -> tuple[dict[str, Any], dict[str, Any]]:
    """(paired differences per metric and phase, probability of improvement on the
    set's ``improvement`` keys per phase) of ``eps`` against the reference ``ref``."""
    keys = [(k, ph) for k in ms.keys for ph in PHASES if ms.phase_key(k, ph)]
    va = {f"{k}/{ph}": _values(eps, ms.phase_key(k, ph)) for k, ph in keys}
    vb = {f"{k}/{ph}": _values(ref, ms.phase_key(k, ph)) for k, ph in keys}
    # a rate's difference goes through the rate path of paired_vs
    diffs = paired_vs({k: va.pop(f"{k}/whole") for k in ms.rates},
                      {k: vb.pop(f"{k}/whole") for k in ms.rates}, list(ms.rates), ms.rates)
    cont = paired_vs(va, vb, list(va), ms.rates)
    poi_keys = [f"{k}/{ph}" for k in ms.improvement for ph in PHASES]
    poi = probability_of_improvement({m: _by_stratum(va[m]) for m in poi_keys if m in va},
                                     {m: _by_stratum(vb[m]) for m in poi_keys if m in vb},
                                     {m: ms.better[m.split("/")[0]] for m in poi_keys
                                      if m in va})
    paired = _phased(lambda k, ph: diffs[k] if k in ms.rates and ph == "whole"
                     else cont.get(f"{k}/{ph}"), ms)
    improvement = {k: {ph: poi.get(f"{k}/{ph}") for ph in PHASES} for k in ms.improvement}
    return paired, improvement


def _dicts(tree: Any) -> Any:
    if isinstance(tree, Summary):
        return tree.as_dict()
    if isinstance(tree, dict):
        return {k: _dicts(v) for k, v in tree.items()}
    return tree


def _rank_values(eps: Episodes, ms: MetricSet = ROW
                 ) -> dict[str, dict[tuple[str, int, int], float]]:
    return {k: _values(eps, k) for k, _ in ms.rank}


def rank_cell(summaries: Mapping[str, Mapping[str, Mapping[str, Summary | None]]],
              episodes: Mapping[str, Episodes], ms: MetricSet = ROW) -> dict[str, Any]:
    """Honest ranks on one scenario (:mod:`crowrow_env.study.ranking`)."""
    points = scenario_points({p: {k: s[k]["whole"] for k in s} for p, s in summaries.items()},
                             ms.rank)
    return honest_ranks(order(points), {p: _rank_values(e, ms) for p, e in episodes.items()},
                        points, ms.rank, ms.rates)


def cell_table(episodes: Mapping[str, Episodes], reference: str,
               trained_on: Mapping[str, list[str] | None], scenario: str,
               ms: MetricSet = ROW) -> tuple[dict[str, Any], list[str]]:
    """The policies of one (track, scenario) cell and their ranking order."""
    summaries = {p: summarise_policy(e, ms) for p, e in episodes.items()}
    ranks = rank_cell(summaries, episodes, ms)
    out: dict[str, Any] = {}
    for p, eps in episodes.items():
        vs = None if p == reference or reference not in episodes else \
            versus(eps, episodes[reference], ms)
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
                    scenarios: Sequence[str], ms: MetricSet = ROW) -> dict[str, Any]:
    """Per policy, its metrics over ``scenarios`` pooled (strata: scenarios) and, but
    for the reference, the paired differences and the probability of improvement."""
    out: dict[str, Any] = {}
    ref = {k: v for k, v in episodes.get(reference, {}).items() if k[0] in scenarios}
    for p, eps in episodes.items():
        sub = {k: v for k, v in eps.items() if k[0] in scenarios}
        if not sub:
            out[p] = None
            continue
        vs = None if p == reference or not ref else versus(sub, ref, ms)
        out[p] = {"scenarios": sorted({k[0] for k in sub}),
                  "n_episodes": len(sub), "metrics": _dicts(summarise_policy(sub, ms)),
                  "paired_vs_reference": None if vs is None else _dicts(vs[0]),
                  "improvement_vs_reference": None if vs is None else _dicts(vs[1])}
    return out


def overall_ranking(episodes: Mapping[str, Episodes],
                    cell_ranks: Mapping[str, Mapping[str, int]],
                    aggregate: Mapping[str, Any], ms: MetricSet = ROW) -> list[dict[str, Any]]:
    """The track's ranking: the set's first rank metric over all its episodes (success
    rate for ``row``, rows completed for ``field``), then the mean per-scenario rank,
    with honest shared ranks (pairs over every scenario). ``success`` holds the set's
    headline rate; a set whose first rank metric is not that rate adds ``primary``."""
    rows = {}
    first, better = ms.rank[0]
    prim: dict[str, Any] = {}
    for p in episodes:
        rs = [r[p] for r in cell_ranks.values() if p in r]
        m = (aggregate.get(p) or {}).get("metrics") or {}
        succ = m.get(ms.rate, {}).get("whole") or {}
        prim[p] = (m.get(first, {}).get("whole") or {}).get("value")
        rows[p] = {"policy": p, "mean_rank": sum(rs) / len(rs) if rs else math.inf,
                   "success": succ.get("value"), "success_ci95": succ.get("ci95")}
        if first != ms.rate:
            rows[p]["primary"] = {"key": first, **(m.get(first, {}).get("whole") or {})}
    points = {p: ((-(prim[p] if prim[p] is not None else -1.0)) if better == "higher"
                  else (prim[p] if prim[p] is not None else math.inf), r["mean_rank"])
              for p, r in rows.items()}
    ranks = honest_ranks(order(points), {p: _rank_values(e, ms) for p, e in episodes.items()},
                         points, ms.rank, ms.rates)
    for p, r in ranks.items():
        rows[p].update(r.as_dict())
    return sorted(rows.values(), key=lambda r: (r["rank"], order(points).index(r["policy"])))


def held_out(scenarios: Iterable[str], trained_on: list[str] | None) -> list[str]:
    """The scenarios a policy was not trained on (all of them for an analytic one)."""
    return [s for s in scenarios if not trained_on or s not in trained_on]


#: Fewer episodes than this: the statistics run in this process (a pool's start-up
#: would cost more than it saves).
POOL_FROM_EPISODES = 500


def _task(args: tuple[Any, ...]) -> Any:
    """One independent piece of the statistics (a cell's table or a track aggregate),
    by name, with its metric set by name: what a worker process runs."""
    kind, *rest, ms_name = args
    ms = metric_set(ms_name)
    return cell_table(*rest, ms) if kind == "cell" else track_aggregate(*rest, ms)


def _map_tasks(tasks: list[tuple[Any, ...]], workers: int) -> list[Any]:
    """:func:`_task` of each task, in order: over ``workers`` spawned processes where
    there is more than one, else here. Each bootstrap is seeded on its own
    (:mod:`crowrow_env.study.stats`), so the numbers do not depend on which process or
    in which order a task runs."""
    if workers <= 1 or len(tasks) <= 1:
        return [_task(t) for t in tasks]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    # the heaviest first (the most episodes), so that the pool ends together
    weight = [sum(len(e) for e in t[1].values()) for t in tasks]
    todo = sorted(range(len(tasks)), key=lambda i: -weight[i])
    with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=mp.get_context("spawn")) \
            as pool:
        done = dict(zip(todo, pool.map(_task, [tasks[i] for i in todo])))
    return [done[i] for i in range(len(tasks))]


def build_tracks(tracks: Sequence[Any], cells: Mapping[tuple[str, str], Mapping[str, Any]],
                 outcomes: Sequence[Any], entries: Mapping[str, Mapping[str, Any]],
                 names: Mapping[str, str], workers: int = 1) -> dict[str, Any]:
    """``leaderboard.json``'s ``tracks`` and ``errors`` from the outcomes of the jobs
    tagged ``(track, scenario, entry spec, run index)``; ``entries``: per entry spec
    its ``trained_on`` (None if not trained); ``names``: per spec its display name.
    The cells and aggregates are computed over ``workers`` processes from
    :data:`POOL_FROM_EPISODES` episodes on (the same numbers as in one)."""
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
    plans = []
    tasks: list[tuple[Any, ...]] = []
    for track in tracks:
        ms = metric_set(getattr(track, "metrics", "row"))
        scen = [sc for (t, sc) in cells if t == track.name]
        eps = {names[s]: per.get((track.name, s), {}) for s in track.policies}
        trained = {names[s]: entries[s]["trained_on"] for s in track.policies}
        ref = names[track.reference]
        subs = {sc: {p: {k: m for k, m in e.items() if k[0] == sc} for p, e in eps.items()}
                for sc in scen}
        first = len(tasks)
        tasks += [("cell", subs[sc], ref, trained, sc, ms.name) for sc in scen]
        tasks.append(("agg", eps, ref, scen, ms.name))
        held_tasks = {}
        for p in eps:
            if held_out(scen, trained[p]):
                held_tasks[p] = len(tasks)
                tasks.append(("agg", {p: eps[p], ref: eps[ref]}, ref,
                              held_out(scen, trained[p]), ms.name))
        plans.append((track, ms, scen, eps, ref, subs, first, held_tasks))
    pool = workers if len(outcomes) >= POOL_FROM_EPISODES else 1
    results = _map_tasks(tasks, pool)
    out: dict[str, Any] = {}
    for track, ms, scen, eps, ref, subs, first, held_tasks in plans:
        scen_out: dict[str, Any] = {}
        cell_ranks: dict[str, dict[str, int]] = {}
        for i, sc in enumerate(scen):
            sub = subs[sc]
            pols, ranking = results[first + i]
            for spec in track.policies:
                p = names[spec]
                pols[p]["spec"] = spec
                pols[p]["episodes"] = [
                    {"run": k[2], "seed": k[1], "cpu_s": cost[(track.name, sc, spec, k[1], k[2])],
                     "metrics": {m: clean(sub[p][k].get(m)) for m in ms.keys + ms.extra}}
                    for k in sorted(sub[p])]
            cell_ranks[sc] = {p: pols[p]["rank"] for p in pols}
            c = cells[(track.name, sc)]
            scen_out[sc] = {"seeds": c["seeds"], "v_d": c["v_d"], "duration": c["duration"],
                            "miscalibration": c["miscalibration"],
                            "n_fields": len(c["seeds"]), "ranking": ranking, "policies": pols}
        everything = results[first + len(scen)]
        held = {p: (results[held_tasks[p]].get(p) if p in held_tasks else None) for p in eps}
        out[track.name] = {
            "description": track.description,
            **({} if ms is ROW else {
                "metric_set": ms.name, "ranking_rule": ms.rule(),
                "metrics": [{"key": k, "label": lab, "unit": u, "better": b}
                            for k, lab, u, b in ms.metrics]}),
            "env_kwargs": {k: (list(v) if isinstance(v, tuple) else v)
                           for k, v in track.env.items()},
            "reference": ref, "scenarios": scen_out,
            "aggregate": {"all": everything, "held_out": held},
            "overall": overall_ranking(eps, cell_ranks, everything, ms) if scen else []}
    return {"tracks": out, "errors": errors}
