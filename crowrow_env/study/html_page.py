"""``leaderboard.html``: the leaderboard as one static, self-contained page.

Inline CSS and JavaScript, the plots as base64 PNG, no server, no CDN, no request of
any kind: the file opens from disk. Per track a sortable overall table (success,
RMSE x_v and MAD ω over both phases, the probabilities of improvement, the ranks and
why they are shared), the held-out aggregate, the plots, and per scenario a sortable
table of every metric with the in/out-of-distribution marks and the cell's facts; per
policy its spec, runs and checkpoint hashes. A click on a column header sorts by that
column (again: the other way); each cell sorts by its value (``data-v``).
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping
from typing import Any

from crowrow_env.study.report import IN_MARK, cell, columns, in_out, labels, track_set

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222;max-width:110em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.85em}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right;white-space:nowrap}
th{background:#f0f0f0;cursor:pointer;user-select:none}
th.asc::after{content:" \\25B2"}th.desc::after{content:" \\25BC"}
td.l,th.l{text-align:left}tr.ref td{background:#f7f7ff}
.note{color:#555;font-size:.85em}img{max-width:100%;border:1px solid #ddd}
code{background:#f4f4f4;padding:0 .2em}
"""

_JS = """
document.querySelectorAll('table.sortable').forEach(function(t){
  t.querySelectorAll('th').forEach(function(th,i){
    th.addEventListener('click',function(){
      var asc=!th.classList.contains('asc');
      t.querySelectorAll('th').forEach(function(h){h.classList.remove('asc','desc');});
      th.classList.add(asc?'asc':'desc');
      var body=t.tBodies[0],rows=Array.prototype.slice.call(body.rows);
      rows.sort(function(a,b){
        var x=a.cells[i].getAttribute('data-v'),y=b.cells[i].getAttribute('data-v');
        var nx=parseFloat(x),ny=parseFloat(y);
        var c=(isNaN(nx)||isNaN(ny))?String(x).localeCompare(String(y)):nx-ny;
        if(isNaN(nx)&&!isNaN(ny))c=1;if(!isNaN(nx)&&isNaN(ny))c=-1;
        return asc?c:-c;});
      rows.forEach(function(r){body.appendChild(r);});
    });
  });
});
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _td(text: str, v: Any = None, left: bool = False) -> str:
    val = text if v is None else v
    return (f'<td data-v="{_e(val)}"{" class=l" if left else ""}>{_e(text)}</td>')


def _stat_td(stat: Mapping[str, Any] | None, p_value: bool = False) -> str:
    v = None if not stat else stat.get("value")
    return _td(cell(stat, p_value), "" if v is None else v)


def _table(cls: str, head: list[str], rows: list[str]) -> str:
    ths = "".join(f"<th{' class=l' if i < 2 else ''}>{_e(h)}</th>" for i, h in enumerate(head))
    return (f'<table class="sortable {cls}"><thead><tr>{ths}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table>")


def _overall(track: Mapping[str, Any], tname: str) -> str:
    ref = track["reference"]
    agg = track.get("aggregate", {})
    ms = track_set(track)
    lab = labels(ms)
    head = ["rank", "policy", lab[ms.rate], *(h for _, _, h in ms.overview),
            *(f"P({lab[k]} better than ref)" for k in ms.improvement),
            "mean scenario rank", "rank note"]
    rows = []
    for r in track["overall"]:
        name = r["policy"]
        a = (agg.get("all") or {}).get(name) or {}
        m, imp = a.get("metrics") or {}, a.get("improvement_vs_reference") or {}
        rows.append(
            f'<tr class="{"ref" if name == ref else ""}">' + _td(str(r["rank"]), r["rank"])
            + _td(name, left=True) + _stat_td(m.get(ms.rate, {}).get("whole"))
            + "".join(_stat_td(m.get(k, {}).get(ph)) for k, ph, _ in ms.overview)
            + "".join(_td("(ref)", "") if name == ref else
                      _stat_td(imp.get(k, {}).get("whole")) for k in ms.improvement)
            + _td(f"{r['mean_rank']:.2f}", r["mean_rank"])
            + _td(r["why"] if r.get("tied_with") else "", left=True) + "</tr>")
    return _table(f"overall track-{tname}", head, rows)


def _held_out(track: Mapping[str, Any]) -> str:
    ref = track["reference"]
    ms = track_set(track)
    lab = labels(ms)
    whole = [(k, h) for k, ph, h in ms.overview if ph == "whole"]
    head = ["policy", "held-out scenarios", lab[ms.rate], *(h for _, h in whole),
            *(f"P({lab[k]} better than ref)" for k in ms.improvement)]
    rows = []
    for r in track["overall"]:
        name = r["policy"]
        h = (track.get("aggregate", {}).get("held_out") or {}).get(name)
        if not h:
            rows.append("<tr>" + _td(name, left=True) + _td("none held out", left=True)
                        + _td("") * (1 + len(whole) + len(ms.improvement)) + "</tr>")
            continue
        m, imp = h["metrics"], h.get("improvement_vs_reference") or {}
        rows.append("<tr>" + _td(name, left=True) + _td(", ".join(h["scenarios"]), left=True)
                    + _stat_td(m[ms.rate]["whole"])
                    + "".join(_stat_td(m[k]["whole"]) for k, _ in whole)
                    + "".join(_td("(ref)", "") if name == ref else
                              _stat_td(imp.get(k, {}).get("whole")) for k in ms.improvement)
                    + "</tr>")
    return _table("held-out", head, rows)


def _scenario(tname: str, sc: str, c: Mapping[str, Any], track: Mapping[str, Any]) -> str:
    cols = columns(track_set(track))
    head = ["rank", "policy", "runs", "fields", "in/out"] + [h for _, _, h in cols]
    rows = []
    for name in c["ranking"]:
        p = c["policies"][name]
        mark = f" {IN_MARK}" if p.get("in_distribution") else ""
        rows.append("<tr>" + _td(str(p["rank"]), p["rank"]) + _td(name + mark, left=True)
                    + _td(str(p["n_runs"]), p["n_runs"]) + _td(str(p["n_fields"]), p["n_fields"])
                    + _td(in_out(p)) + "".join(_stat_td(p["metrics"][k][ph]) for k, ph, _ in cols)
                    + "</tr>")
    facts = (f"v_d = {c['v_d']} m/s, {c['duration']} s; {c['n_fields']} fields (test seeds "
             f"{c['seeds'][0]}–{c['seeds'][-1]}); miscalibration {c['miscalibration']:g}")
    ties = "".join(f"<li>{_e(n)} shares rank {c['policies'][n]['rank']}: "
                   f"{_e(c['policies'][n]['why'])}</li>" for n in c["ranking"]
                   if c["policies"][n].get("tied_with"))
    return (f'<h4 id="{_e(tname)}-{_e(sc)}">{_e(tname)} / {_e(sc)}</h4>'
            f'<p class="note">{_e(facts)}</p>'
            + _table(f"scenario track-{tname}", head, rows)
            + (f'<ul class="note">{ties}</ul>' if ties else ""))


def _policies(table: Mapping[str, Any]) -> str:
    head = ["policy", "spec", "runs", "trained on", "checkpoints (sha256)"]
    rows = []
    for name, p in (table.get("policies") or {}).items():
        ck = "; ".join(f"{r['spec']}: {r['checkpoint']} {r['sha256']}" for r in p["runs"]
                       if r.get("checkpoint")) or "(analytic: no checkpoint)"
        rows.append("<tr>" + _td(name, left=True) + _td(p["spec"], left=True)
                    + _td(str(p["n_runs"]), p["n_runs"])
                    + _td(", ".join(p.get("trained_on") or []) or "—", left=True)
                    + _td(ck, left=True) + "</tr>")
    return _table("policies", head, rows)


def leaderboard_html(table: Mapping[str, Any], pngs: Mapping[str, bytes]) -> str:
    """The page (module docstring); ``pngs``: each track's plots as PNG bytes
    (:func:`~crowrow_env.study.leaderboard_plot.leaderboard_plot`)."""
    prov = table.get("provenance") or {}
    ver = ", ".join(f"{k} {v}" for k, v in (prov.get("versions") or {}).items())
    parts = [
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
        "<title>crowrow leaderboard</title>", f"<style>{_CSS}</style></head><body>",
        "<h1>crowrow leaderboard</h1>",
        f'<p class="note">{table["n_seeds"]} test-block fields per policy run and scenario'
        f'{" (--quick)" if table["quick"] else ""}; miscalibrate {_e(table["miscalibrate"])}; '
        f'{table["episodes"]} episodes. Commit {_e(prov.get("commit") or "unknown")}; '
        f'config hash {_e(str(prov.get("config_hash"))[:12])}; {_e(ver)}.</p>',
        f'<p class="note">Values: value [95% interval]. Success: rate, Wilson interval; '
        f"others: IQM over runs × fields, stratified bootstrap CI (rliable). ½: the steady "
        f"second half of the run. {IN_MARK}: trained on that scenario. Ranking: "
        f'{_e(table["ranking_rule"])}.</p>',
        "<h2>Policies</h2>", _policies(table)]
    for tname, track in table["tracks"].items():
        img = base64.b64encode(pngs.get(tname, b"")).decode("ascii")
        parts += [f'<section class="track" data-track="{_e(tname)}">',
                  f"<h2>Track {_e(tname)}</h2>",
                  f'<p class="note">{_e(track["description"].rstrip("."))}. '
                  f'Reference: {_e(track["reference"])}.'
                  + (f' Ranking on this track: {_e(track["ranking_rule"])}.'
                     if "ranking_rule" in track else "") + "</p>",
                  "<h3>Overall: every scenario</h3>", _overall(track, tname),
                  "<h3>Held-out scenarios only</h3>", _held_out(track),
                  f'<img alt="plots of track {_e(tname)}" src="data:image/png;base64,{img}">',
                  "<h3>Per scenario</h3>"]
        parts += [_scenario(tname, sc, c, track) for sc, c in track["scenarios"].items()]
        parts.append("</section>")
    parts += [f"<script>{_JS}</script></body></html>"]
    return "\n".join(parts) + "\n"
