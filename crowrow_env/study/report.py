"""The leaderboard's files: ``leaderboard.json``, ``leaderboard.md``, ``leaderboard.html``
(:mod:`crowrow_env.study.html_page`) and ``leaderboard.png``
(:mod:`crowrow_env.study.leaderboard_plot`), each written atomically.

Every value is shown as ``value [lo, hi]`` (its 95% interval); "½" marks the steady
second half of the run, beside the whole run; † marks a scenario the policy was trained
on (in distribution).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from crowrow_env.study.formatting import short as fmt
from crowrow_env.study.metric_sets import ROW, MetricSet, metric_set
from crowrow_env.study.outputs import OutputSet, atomic_write_text

#: The files ``leaderboard`` writes under ``--out``.
LEADERBOARD_FILES = ("leaderboard.md", "leaderboard.json", "leaderboard.html",
                     "leaderboard.png")
IN_MARK = "†"


def cell(stat: Mapping[str, Any] | None, p_value: bool = False) -> str:
    """``value [lo, hi]`` of a JSON summary (``n/a`` without a value)."""
    if not stat or stat.get("value") is None:
        return "n/a"
    ci = stat.get("ci95")
    text = fmt(stat["value"]) + ("" if ci is None else f" [{fmt(ci[0])}, {fmt(ci[1])}]")
    if p_value and stat.get("p_value") is not None:
        text += f" (p = {stat['p_value']:.2g})"
    return text


def columns(ms: MetricSet = ROW) -> list[tuple[str, str, str]]:
    """(metric, phase, header) of every metric column: the whole run, then the steady
    second half where the metric has one."""
    cols = []
    for key, label, unit, _ in ms.metrics:
        for phase in ("whole", "steady"):
            if ms.phase_key(key, phase) is not None:
                cols.append((key, phase, f"{label}{' ½' if phase == 'steady' else ''} ({unit})"))
    return cols


def track_set(track: Mapping[str, Any]) -> MetricSet:
    """The metric set of a track of the JSON (``row`` where it names none)."""
    return metric_set(track.get("metric_set", "row"))


def labels(ms: MetricSet) -> dict[str, str]:
    return {k: lab for k, lab, _, _ in ms.metrics}


def improvement_columns(ms: MetricSet) -> list[tuple[str, str, str]]:
    """(metric, phase, label) of the probability-of-improvement columns."""
    lab = labels(ms)
    return [(k, ph, f"{lab[k]}{' ½' if ph == 'steady' else ''}") for k in ms.improvement
            for ph in ("whole", "steady") if ms.phase_key(k, ph) is not None]


def in_out(p: Mapping[str, Any]) -> str:
    """The in/out-of-distribution mark of a cell's policy."""
    d = p.get("in_distribution")
    return f"in {IN_MARK}" if d else "out" if d is False else "—"


def _runs_text(table: Mapping[str, Any], name: str) -> str:
    n = (table.get("policies") or {}).get(name, {}).get("n_runs", 1)
    return f"{n}"


def _track_lines(table: Mapping[str, Any], tname: str, track: Mapping[str, Any]) -> list[str]:
    ref = track["reference"]
    ms = track_set(track)
    lab = labels(ms)
    head = (f"{lab[ms.rate]} | " + "".join(f"{h} | " for _, _, h in ms.overview)
            + " | ".join(f"P({lab[k]} better than ref)" for k in ms.improvement))
    n_cols = 1 + len(ms.overview) + len(ms.improvement)
    rule = [] if ms is ROW else [f"Ranking on this track: {track['ranking_rule']}.", ""]
    lines = [f"## Track `{tname}`", "", track["description"], "",
             f"Reference: {ref}. {IN_MARK}: trained on that scenario (in distribution).", "",
             *rule, "### Overall: every scenario of the track", "",
             f"| rank | policy | runs | {head} | mean scenario rank | rank note |",
             "|---|---|---|" + "---|" * n_cols + "---|---|"]
    agg = track.get("aggregate", {})

    def values(m: Mapping[str, Any], imp: Mapping[str, Any], name: str) -> str:
        return (f"{cell(m.get(ms.rate, {}).get('whole'))} | "
                + "".join(f"{cell(m.get(k, {}).get(ph))} | " for k, ph, _ in ms.overview)
                + " | ".join(cell(imp.get(k, {}).get("whole")) if name != ref else "(ref)"
                             for k in ms.improvement))

    for row in track["overall"]:
        name = row["policy"]
        a = (agg.get("all") or {}).get(name) or {}
        m, imp = a.get("metrics") or {}, a.get("improvement_vs_reference") or {}
        lines.append(
            f"| {row['rank']} | {name} | {_runs_text(table, name)} | " + values(m, imp, name)
            + f" | {row['mean_rank']:.2f} | {row['why'] if row['tied_with'] else ''} |")
    lines += ["", "### Held-out scenarios only (each policy's scenarios not trained on)", "",
              f"| policy | scenarios | {head} |", "|---|---|" + "---|" * n_cols]
    for row in track["overall"]:
        name = row["policy"]
        h = (agg.get("held_out") or {}).get(name)
        if not h:
            lines.append(f"| {name} | none held out |" + " |" * n_cols)
            continue
        m, imp = h["metrics"], h.get("improvement_vs_reference") or {}
        lines.append(f"| {name} | {', '.join(h['scenarios'])} | " + values(m, imp, name)
                     + " |")
    cols = columns(ms)
    poi = improvement_columns(ms)
    for sc, c in track["scenarios"].items():
        lines += ["", f"### `{tname}` / `{sc}`", "",
                  f"v_d = {c['v_d']} m/s, {c['duration']} s; {c['n_fields']} fields (test "
                  f"seeds {c['seeds'][0]}–{c['seeds'][-1]}); miscalibration "
                  f"{c['miscalibration']:g} (the true camera drawn within "
                  f"±{100 * c['miscalibration']:g}% per episode"
                  + ("; none: the true camera is the nominal one" if not c["miscalibration"]
                     else "") + ").", "",
                  "| rank | policy | runs | fields | in/out | "
                  + " | ".join(h for _, _, h in cols) + " |",
                  "|---|---|---|---|---|" + "---|" * len(cols)]
        notes = []
        for name in c["ranking"]:
            p = c["policies"][name]
            mark = f" {IN_MARK}" if p.get("in_distribution") else ""
            lines.append(f"| {p['rank']} | {name}{mark} | {p['n_runs']} | {p['n_fields']} | "
                         f"{in_out(p)} | "
                         + " | ".join(cell(p["metrics"][k][ph]) for k, ph, _ in cols) + " |")
            if p.get("tied_with"):
                notes.append(f"- {name} shares rank {p['rank']}: {p['why']}.")
        lines += ([""] + notes) if notes else []
        others = [n for n in c["ranking"] if c["policies"][n].get("paired_vs_reference")]
        if others:
            lines += ["", f"Paired against {ref} (same fields: same field, true camera, λ), "
                      "and the probability of improvement:", "",
                      "| policy | " + " | ".join(f"Δ {h}" for _, _, h in cols)
                      + "".join(f" | P({h} better)" for _, _, h in poi) + " |",
                      "|---|" + "---|" * (len(cols) + len(poi))]
            for name in others:
                p = c["policies"][name]
                d, imp = p["paired_vs_reference"], p["improvement_vs_reference"]
                lines.append(f"| {name} | " + " | ".join(
                    cell(d[k][ph], p_value=k in ms.rates) for k, ph, _ in cols) + " | "
                    + " | ".join(cell(imp[k][ph]) for k, ph, _ in poi) + " |")
    return lines + [""]


def leaderboard_markdown(table: Mapping[str, Any]) -> str:
    """The leaderboard as Markdown: how it was made, the ranking rule, the policies and
    their runs, then per track the overall and held-out aggregates and per scenario
    every metric over both phases with the paired differences against the reference."""
    prov = table.get("provenance") or {}
    ver = prov.get("versions") or {}
    lines = ["# crowrow leaderboard", "",
             f"{table['n_seeds']} test-block seed{'s' if table['n_seeds'] != 1 else ''} "
             "(fields) per policy run and scenario"
             f"{' (--quick: short episodes)' if table['quick'] else ''}; "
             f"`miscalibrate: {table['miscalibrate']}`; {table['episodes']} episodes"
             + (f" ({table['resumed_episodes']} of them read back by `--resume` from the "
                "journal of an earlier run, their CPU seconds counted here)"
                if table.get("resumed_episodes") else "")
             + (f" ({cache['hits']} analytic episodes read from the reference cache "
                f"`{cache['dir']}`, not run, their CPU seconds counted here)"
                if (cache := table.get("reference_cache") or {}).get("hits") else "")
             + f" run in {table['elapsed_s']:.0f} s on {table['workers']} "
             f"{'Ray CPU(s)' if table.get('backend') == 'ray' else 'worker process(es)'} "
             f"({table['episode_cpu_s']:.0f} CPU-seconds of episodes).", "",
             f"Commit {prov.get('commit') or 'unknown'}"
             f"{' (with uncommitted changes)' if prov.get('dirty') else ''}; config hash "
             f"{str(prov.get('config_hash'))[:12]}; "
             + ", ".join(f"{k} {v}" for k, v in ver.items()) + ".", "",
             "Each value: `value [95% interval]`. Success: the rate over runs × fields with "
             "its Wilson interval. Other metrics: the IQM over runs × fields with its "
             "stratified bootstrap CI (rliable). ½: the steady second half of the run, "
             "beside the whole run (which includes the reaching transient). P(... better "
             "than ref): rliable's probability of improvement over the track's reference. "
             "Δ: paired against the reference on the same fields (success: Newcombe's "
             "interval, with the exact McNemar p; others: mean difference, bootstrap CI).",
             "", "Ranking: " + table["ranking_rule"] + ".", ""]
    if table.get("added"):
        a = table["added"]
        lines += [f"Added policy `{a['spec']}`: " + (
            f"ranked against the stored episodes of `{a['against']}`." if a["reused"]
            else f"every episode recomputed ({a['reason']})."), ""]
    if table.get("incomplete"):
        lines += ["**INCOMPLETE: interrupted before these episodes finished:** "
                  + ", ".join(f"{m['spec']} on {m['track']}/{m['scenario']} seed {m['seed']}"
                              for m in table["missing"]), ""]
    lines += ["## Policies", "", "| policy | spec | runs | trained on | checkpoints (sha256) |",
              "|---|---|---|---|---|"]
    for name, p in (table.get("policies") or {}).items():
        ck = ", ".join(f"`{r['checkpoint']}` {str(r['sha256'])[:12]}" for r in p["runs"]
                       if r.get("checkpoint")) or "— (analytic)"
        flag = "" if p["n_runs"] > 1 or not p["runs"][0].get("checkpoint") else \
            " (one run: n_runs = 1)"
        lines.append(f"| {name} | `{p['spec']}` | {p['n_runs']}{flag} | "
                     f"{', '.join(p['trained_on']) if p.get('trained_on') else '—'} | {ck} |")
    lines.append("")
    for tname, track in table["tracks"].items():
        lines += _track_lines(table, tname, track)
    for e in table.get("errors", []):
        lines.append(f"- FAILED: {e['track']}/{e['scenario']} {e['spec']} seed {e['seed']}: "
                     f"{e['error'].splitlines()[0] if e['error'] else ''}")
    return "\n".join(lines) + "\n"


def write_outputs(table: Mapping[str, Any], out: Path,
                  outputs: OutputSet | None = None) -> list[Path]:
    """Write :data:`LEADERBOARD_FILES` under ``out``, each atomically; returns the paths
    written (``outputs`` records what was replaced)."""
    from crowrow_env.study.html_page import leaderboard_html
    from crowrow_env.study.leaderboard_plot import leaderboard_plot

    out.mkdir(parents=True, exist_ok=True)
    outputs = outputs if outputs is not None else OutputSet(out, LEADERBOARD_FILES)
    outputs.add(atomic_write_text(out / "leaderboard.md", leaderboard_markdown(table)))
    outputs.add(atomic_write_text(out / "leaderboard.json", json.dumps(table, indent=1)))
    pngs = leaderboard_plot(table, out / "leaderboard.png")
    outputs.add(out / "leaderboard.png")
    outputs.add(atomic_write_text(out / "leaderboard.html", leaderboard_html(table, pngs)))
    return outputs.finish()


def leaderboard_plot(table: Mapping[str, Any], path: Path) -> dict[str, bytes]:
    """``leaderboard.png`` (:func:`crowrow_env.study.leaderboard_plot.leaderboard_plot`)."""
    from crowrow_env.study.leaderboard_plot import leaderboard_plot as plot

    return plot(table, path)
