"""``crowrow leaderboard``: every policy on every scenario of every track, ranked.

The tracks, their scenarios and policy specs live in ``configs/leaderboard.yaml``
(:func:`load_config` validates it). Each (track, scenario, policy) runs over the first
N test seeds of the scenario (N = ``seeds``, 10 by default); all the episodes run in
parallel worker processes (:mod:`crowrow_env.study.runner`). Under ``--out`` (default
``results/leaderboard/``) it writes

* ``leaderboard.json``, following :data:`LEADERBOARD_SCHEMA` (a JSON Schema);
* ``leaderboard.md``: the rankings and, per scenario, every metric's mean with its 95%
  bootstrap CI and its paired difference against the track's reference policy;
* ``leaderboard.png``: success rate and RMSE of x_v per track and scenario.

Metrics (:data:`METRICS`) are those of :func:`~crowrow_env.study.metrics.episode_metrics`:
Table I's RMSE of x_v, y_v (px, 640x480 feature frame), theta_v (rad), MAD of omega and
of the wheel speeds (rad/s, Table I), the cross-track error's RMS and max (m), the
plants damaged (count) and the success flag (the env's ``is_success``). Means and CIs
come from :mod:`crowrow_env.study.stats`.

Ranking rule (:func:`rank_scenario`, :func:`rank_overall`):

* per scenario, policies are ordered by success rate (higher first), then RMSE x_v
  (lower first), then MAD omega (lower first); a missing value (no finished episode)
  is the worst; policies equal on all three share the best of their ranks
  (competition ranking, 1, 2, 2, 4);
* overall (per track) by the mean success rate over the track's scenarios (higher
  first), ties broken by the mean of the per-scenario ranks (lower first), ties again
  shared. Following the row comes first; among policies that follow it equally often,
  the per-scenario ranks (precision, then smoothness) decide.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from crowrow_env.scenario import load_scenario
from crowrow_env.study.evaluation import block_seeds, resolve
from crowrow_env.study.outputs import (
    OutputDirError,
    OutputSet,
    atomic_savefig,
    atomic_write_text,
    check_out_dir,
    write_output_set,
)
from crowrow_env.study.reproduce import StudyInterrupted, StudySetupError, _names
from crowrow_env.study.runner import (
    MISCALIBRATE_MODES,
    Backend,
    EpisodeJob,
    EpisodeOutcome,
    RunInterrupted,
    miscalibrate_override,
    run_jobs,
)
from crowrow_env.study.stats import bootstrap_mean, paired_difference

#: The repository's leaderboard config.
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "leaderboard.yaml"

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
#: Per-episode values kept in the JSON beside :data:`METRICS`.
EPISODE_EXTRA = ("terminated", "duration", "reach_time")
RANKING_RULE = ("per scenario: success rate (higher first), then RMSE x_v (lower), then "
                "MAD ω (lower), missing values worst, ties share the best rank; overall "
                "per track: mean success rate over the scenarios (higher first), then mean "
                "per-scenario rank (lower first)")

#: Keys of the config file, of a track, and the env kwargs a track may set.
CONFIG_KEYS = ("seeds", "miscalibrate", "tracks", "quick")
TRACK_KEYS = ("description", "env", "scenarios", "policies", "reference")
ENV_KEYS = ("obs_type", "feature_source", "dynamics", "image_size", "action_type",
            "render_scale", "render_backend")
QUICK_KEYS = ("seeds", "duration", "scenarios")


class LeaderboardConfigError(StudySetupError):
    """An invalid leaderboard config; the message names the key."""


@dataclass(frozen=True)
class Track:
    """One track: env kwargs shared by its scenarios, its policies and the reference
    policy of its paired differences."""

    name: str
    description: str
    env: dict[str, Any]
    scenarios: tuple[str, ...]
    policies: tuple[str, ...]
    reference: str


@dataclass(frozen=True)
class LeaderboardConfig:
    """A validated ``leaderboard.yaml``."""

    seeds: int
    miscalibrate: str
    tracks: tuple[Track, ...]
    quick_seeds: int = 2
    quick_duration: float = 3.0
    quick_scenarios: dict[str, tuple[str, ...]] = field(default_factory=dict)


def _err(key: str, msg: str) -> LeaderboardConfigError:
    return LeaderboardConfigError(f"leaderboard config key {key!r}: {msg}")


def _mapping(value: Any, key: str, allowed: Sequence[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _err(key, f"must be a mapping, got {value!r}")
    for k in value:
        if k not in allowed:
            raise _err(f"{key}.{k}" if key else str(k), f"unknown key; allowed: {list(allowed)}")
    return value


def _int_at_least(value: Any, key: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise _err(key, f"must be an integer >= {lo}, got {value!r}")
    return int(value)


def _names_list(value: Any, key: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise _err(key, f"must be a non-empty list of strings, got {value!r}")
    if len(set(value)) != len(value):
        raise _err(key, f"lists a name twice: {value!r}")
    return tuple(value)


def load_config(path: str | Path | None = None) -> LeaderboardConfig:
    """Read and validate a leaderboard config (default :data:`DEFAULT_CONFIG`): keys,
    types, scenario names and policy specs (each resolved), before any episode runs."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    if not path.exists():
        raise LeaderboardConfigError(f"leaderboard config not found: {path}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise LeaderboardConfigError(f"leaderboard config {path} is not valid YAML: {exc}") \
            from exc
    return parse_config(data)


def parse_config(data: Any) -> LeaderboardConfig:
    """Validate a config mapping (see :func:`load_config`)."""
    data = _mapping(data, "", CONFIG_KEYS)
    for key in ("seeds", "tracks"):
        if key not in data:
            raise _err(key, "is required")
    seeds = _int_at_least(data["seeds"], "seeds", 1)
    mis = data.get("miscalibrate", "camera")
    if mis not in MISCALIBRATE_MODES:
        raise _err("miscalibrate", f"must be one of {list(MISCALIBRATE_MODES)}, got {mis!r}")
    tracks_data = data["tracks"]
    if not isinstance(tracks_data, dict) or not tracks_data:
        raise _err("tracks", f"must be a non-empty mapping of track names, got {tracks_data!r}")
    tracks = []
    for name, td in tracks_data.items():
        key = f"tracks.{name}"
        td = _mapping(td, key, TRACK_KEYS)
        for req in ("env", "scenarios", "policies"):
            if req not in td:
                raise _err(f"{key}.{req}", "is required")
        env = dict(_mapping(td["env"], f"{key}.env", ENV_KEYS))
        if "image_size" in env:
            size = env["image_size"]
            if (not isinstance(size, list) or len(size) != 2
                    or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 8
                               for v in size)):
                raise _err(f"{key}.env.image_size", f"must be [W, H], integers >= 8, got {size!r}")
            env["image_size"] = tuple(size)
        scenarios = _names_list(td["scenarios"], f"{key}.scenarios")
        for i, sc in enumerate(scenarios):
            try:
                load_scenario(sc)
            except ValueError as exc:
                raise _err(f"{key}.scenarios[{i}]", str(exc)) from exc
        policies = _names_list(td["policies"], f"{key}.policies")
        for i, spec in enumerate(policies):
            try:
                resolve(spec)
            except ValueError as exc:
                raise _err(f"{key}.policies[{i}]", str(exc)) from exc
        reference = td.get("reference", policies[0])
        if reference not in policies:
            raise _err(f"{key}.reference", f"{reference!r} is not one of its policies "
                                           f"{list(policies)}")
        tracks.append(Track(str(name), str(td.get("description", "")), env, scenarios,
                            policies, reference))
    quick = _mapping(data.get("quick", {}), "quick", QUICK_KEYS)
    q_seeds = _int_at_least(quick.get("seeds", 2), "quick.seeds", 1)
    q_dur = quick.get("duration", 3.0)
    if isinstance(q_dur, bool) or not isinstance(q_dur, (int, float)) or not (
            math.isfinite(q_dur) and q_dur > 0):
        raise _err("quick.duration", f"must be a number > 0 (s), got {q_dur!r}")
    names = {t.name: t for t in tracks}
    q_sc = _mapping(quick.get("scenarios", {}), "quick.scenarios", list(names))
    q_scenarios: dict[str, tuple[str, ...]] = {}
    for tname, lst in q_sc.items():
        q_scenarios[tname] = _names_list(lst, f"quick.scenarios.{tname}")
        for i, sc in enumerate(q_scenarios[tname]):
            if sc not in names[tname].scenarios:
                raise _err(f"quick.scenarios.{tname}[{i}]",
                           f"{sc!r} is not a scenario of track {tname!r}")
    return LeaderboardConfig(seeds, mis, tuple(tracks), q_seeds, float(q_dur), q_scenarios)


# ---------------------------------------------------------------------------- ranking
def _rank_key(stats: Mapping[str, Mapping[str, Any]]) -> tuple[float, float, float]:
    def mean(key: str, missing: float) -> float:
        m = stats.get(key, {}).get("mean")
        return missing if m is None or not math.isfinite(m) else float(m)

    return (-mean("is_success", -1.0), mean("rmse_x_v", math.inf),
            mean("mad_omega", math.inf))


def _competition(keys: Mapping[str, tuple]) -> dict[str, int]:
    """Competition ranks (1, 2, 2, 4) of the names by their ascending sort keys."""
    order = sorted(keys, key=lambda n: (keys[n], n))
    ranks: dict[str, int] = {}
    for i, n in enumerate(order):
        prev = order[i - 1] if i else None
        ranks[n] = ranks[prev] if prev is not None and keys[prev] == keys[n] else i + 1
    return ranks


def rank_scenario(metrics: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> dict[str, int]:
    """Ranks of the policies on one scenario from their metric summaries
    (``{policy: {metric: {"mean": ...}}}``), by the per-scenario rule (module docstring)."""
    return _competition({p: _rank_key(m) for p, m in metrics.items()})


def rank_overall(ranks: Mapping[str, Mapping[str, int]],
                 success: Mapping[str, Mapping[str, float | None]]
                 ) -> list[dict[str, Any]]:
    """The track's overall ranking from the per-scenario ``ranks`` ``{scenario: {policy:
    rank}}`` and success rates ``{scenario: {policy: rate}}``: rows ``{policy, rank,
    mean_rank, mean_success}`` in rank order (module docstring)."""
    policies = sorted({p for r in ranks.values() for p in r})
    rows = {}
    for p in policies:
        rs = [r[p] for r in ranks.values() if p in r]
        ss = [s[p] for s in success.values() if s.get(p) is not None]
        rows[p] = {"policy": p, "mean_rank": sum(rs) / len(rs),
                   "mean_success": (sum(ss) / len(ss)) if ss else None}
    keys = {p: (-(r["mean_success"] if r["mean_success"] is not None else -1.0),
                r["mean_rank"]) for p, r in rows.items()}
    final = _competition(keys)
    for p in rows:
        rows[p]["rank"] = final[p]
    return sorted(rows.values(), key=lambda r: (r["rank"], r["policy"]))


# ---------------------------------------------------------------------------- running
def _clean(x: Any) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def plan_jobs(config: LeaderboardConfig, quick: bool = False, n_seeds: int | None = None,
              miscalibrate: str | None = None
              ) -> tuple[list[EpisodeJob], dict[tuple[str, str], dict[str, Any]]]:
    """The episodes of a leaderboard run, and per (track, scenario) its seeds, overrides
    and scenario facts; every scenario is loaded and every seed range checked here."""
    mis = miscalibrate if miscalibrate is not None else config.miscalibrate
    n = n_seeds if n_seeds is not None else (config.quick_seeds if quick else config.seeds)
    if n < 1:
        raise StudySetupError(f"seeds must be >= 1, got {n}")
    try:
        base = miscalibrate_override(mis)
    except ValueError as exc:
        raise StudySetupError(str(exc)) from exc
    if quick:
        base = {**base, "duration": config.quick_duration}
    jobs: list[EpisodeJob] = []
    cells: dict[tuple[str, str], dict[str, Any]] = {}
    for track in config.tracks:
        scenarios = config.quick_scenarios.get(track.name, track.scenarios[:1]) if quick \
            else track.scenarios
        for sc_name in scenarios:
            try:
                sc = load_scenario(sc_name, dict(base) or None)
                seeds = block_seeds(sc, n, "test")
            except ValueError as exc:
                raise StudySetupError(f"track {track.name!r}, scenario {sc_name!r}: {exc}") \
                    from exc
            env_kwargs = {**track.env, "scenario": sc_name,
                          "scenario_overrides": dict(base) or None}
            cells[(track.name, sc_name)] = {
                "seeds": seeds, "v_d": sc.v_d, "duration": sc.duration,
                "miscalibration": sc.miscalibration, "env_kwargs": env_kwargs}
            jobs += [EpisodeJob(spec, env_kwargs, s, tag=(track.name, sc_name))
                     for spec in track.policies for s in seeds]
    return jobs, cells


def summarise(config: LeaderboardConfig, cells: Mapping[tuple[str, str], Mapping[str, Any]],
              outcomes: Sequence[EpisodeOutcome]) -> dict[str, Any]:
    """The leaderboard table (``leaderboard.json``'s ``tracks`` and ``errors``) from the
    episodes' outcomes."""
    per: dict[tuple[str, str, str], dict[int, dict[str, float]]] = {}
    cost: dict[tuple[str, str, str, int], float] = {}
    errors = []
    for o in outcomes:
        track, sc = o.job.tag
        if o.result is None:
            errors.append({"track": track, "scenario": sc, "spec": o.job.spec,
                           "seed": o.job.seed, "error": o.error or ""})
            continue
        per.setdefault((track, sc, o.job.spec), {})[o.job.seed] = o.result.metrics
        cost[(track, sc, o.job.spec, o.job.seed)] = o.cpu_s
    tracks_out: dict[str, Any] = {}
    for track in config.tracks:
        names = _names(track.policies)
        scen_out: dict[str, Any] = {}
        ranks: dict[str, dict[str, int]] = {}
        success: dict[str, dict[str, float | None]] = {}
        for (tname, sc), cell in cells.items():
            if tname != track.name:
                continue
            ref = per.get((tname, sc, track.reference), {})
            pols: dict[str, Any] = {}
            for spec in track.policies:
                eps = per.get((tname, sc, spec), {})
                metrics = {k: bootstrap_mean([m.get(k, math.nan) for m in eps.values()]
                                             ).as_dict() for k in METRIC_KEYS}
                paired = None if spec == track.reference else {
                    k: paired_difference({s: m.get(k, math.nan) for s, m in eps.items()},
                                         {s: m.get(k, math.nan) for s, m in ref.items()}
                                         ).as_dict() for k in METRIC_KEYS}
                pols[names[spec]] = {
                    "spec": spec, "n_episodes": len(eps), "metrics": metrics,
                    "paired_vs_reference": paired,
                    "episodes": [{"seed": s, "cpu_s": cost[(tname, sc, spec, s)],
                                  "metrics": {k: _clean(eps[s].get(k))
                                              for k in METRIC_KEYS + EPISODE_EXTRA}}
                                 for s in sorted(eps)]}
            r = rank_scenario({n: p["metrics"] for n, p in pols.items()})
            for n, p in pols.items():
                p["rank"] = r[n]
            ranks[sc] = r
            success[sc] = {n: p["metrics"]["is_success"]["mean"] for n, p in pols.items()}
            scen_out[sc] = {"seeds": cell["seeds"], "v_d": cell["v_d"],
                            "duration": cell["duration"],
                            "miscalibration": cell["miscalibration"],
                            "ranking": sorted(r, key=lambda n: (r[n], n)), "policies": pols}
        tracks_out[track.name] = {
            "description": track.description,
            "env_kwargs": {k: (list(v) if isinstance(v, tuple) else v)
                           for k, v in track.env.items()},
            "reference": names[track.reference], "scenarios": scen_out,
            "overall": rank_overall(ranks, success) if ranks else []}
    return {"tracks": tracks_out, "errors": errors}


def run_leaderboard(config: LeaderboardConfig | str | Path | None = None, quick: bool = False,
                    n_seeds: int | None = None, miscalibrate: str | None = None,
                    workers: int = 2, out: Path | None = Path("results/leaderboard"),
                    progress: bool = True, backend: Backend | None = None,
                    written: list[Path] | None = None,
                    notes: list[str] | None = None) -> dict[str, Any]:
    """Run the leaderboard; write ``leaderboard.{md,json,png}`` under ``out`` (if not
    None) and return the table (:data:`LEADERBOARD_SCHEMA`). ``written``, if given,
    receives the paths of the files written, ``notes`` a line naming the earlier
    outputs replaced. ``out`` is checked before any episode runs; Ctrl-C writes the
    finished episodes as a table marked ``incomplete`` and raises
    :class:`~crowrow_env.study.reproduce.StudyInterrupted`."""
    cfg = config if isinstance(config, LeaderboardConfig) else load_config(config)
    mis = miscalibrate if miscalibrate is not None else cfg.miscalibrate
    jobs, cells = plan_jobs(cfg, quick, n_seeds, mis)
    if out is not None:
        try:
            check_out_dir(out)
        except OutputDirError as exc:
            raise StudySetupError(str(exc)) from exc
    t0 = time.perf_counter()
    missing: list[dict[str, Any]] = []
    try:
        outcomes = run_jobs(jobs, workers=workers, progress=progress, desc="leaderboard",
                            backend=backend)
    except RunInterrupted as stop:
        outcomes = stop.outcomes
        missing = [{"track": j.tag[0], "scenario": j.tag[1], "spec": j.spec, "seed": j.seed}
                   for j in stop.missing]
    elapsed = time.perf_counter() - t0
    table = {"schema": "crowrow.leaderboard/1", "quick": bool(quick),
             "miscalibrate": mis, "n_seeds": len(next(iter(cells.values()))["seeds"]),
             "backend": getattr(backend, "name", "local"),
             "workers": int(getattr(backend, "workers", workers)), "episodes": len(jobs),
             "elapsed_s": elapsed,
             "episode_cpu_s": sum(o.cpu_s for o in outcomes),
             "ranking_rule": RANKING_RULE,
             "metrics": [{"key": k, "label": lab, "unit": u, "better": b}
                         for k, lab, u, b in METRICS]}
    table.update(summarise(cfg, cells, outcomes))
    table["incomplete"], table["missing"] = bool(missing), missing
    files = write_output_set(out, LEADERBOARD_FILES,
                             lambda outputs: write_outputs(table, Path(out), outputs),
                             written, notes)
    if missing:
        raise StudyInterrupted.after(len(outcomes), len(jobs), missing, files,
                                     Path(out) / "leaderboard.json" if out is not None else None)
    return table


# ---------------------------------------------------------------------------- outputs
def _fmt(x: float | None) -> str:
    if x is None:
        return "n/a"
    return f"{x:.2f}" if abs(x) >= 10 else f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.1e}"


def _cell(stat: Mapping[str, Any] | None) -> str:
    """``mean [lo, hi]`` (``n/a`` without values)."""
    if not stat or stat.get("mean") is None:
        return "n/a"
    ci = stat.get("ci95")
    return _fmt(stat["mean"]) + ("" if ci is None else f" [{_fmt(ci[0])}, {_fmt(ci[1])}]")


def leaderboard_markdown(table: Mapping[str, Any]) -> str:
    """The leaderboard as Markdown: per track its overall ranking, then per scenario the
    metrics (mean [95% CI]) and the paired differences against the reference."""
    lines = ["# crowrow leaderboard", "",
             f"{table['n_seeds']} test seed{'s' if table['n_seeds'] != 1 else ''} per policy "
             "and scenario"
             f"{' (--quick: short episodes)' if table['quick'] else ''}; "
             f"`miscalibrate: {table['miscalibrate']}`; {table['episodes']} episodes in "
             f"{table['elapsed_s']:.0f} s on {table['workers']} "
             f"{'Ray CPU(s)' if table.get('backend') == 'ray' else 'worker process(es)'} "
             f"({table['episode_cpu_s']:.0f} CPU-seconds of episodes).", "",
             "Mean [95% bootstrap CI] over the seeds. Ranking: " + table["ranking_rule"] + ".",
             ""]
    if table.get("incomplete"):
        lines += ["**INCOMPLETE: interrupted before these episodes finished:** "
                  + ", ".join(f"{m['spec']} on {m['track']}/{m['scenario']} seed {m['seed']}"
                              for m in table["missing"]), ""]
    labels = [(k, lab, u) for k, lab, u, _ in METRICS]
    for tname, track in table["tracks"].items():
        lines += [f"## Track `{tname}`", "", track["description"], "",
                  "| rank | policy | mean success | mean scenario rank |", "|---|---|---|---|"]
        for row in track["overall"]:
            lines.append(f"| {row['rank']} | {row['policy']} | {_fmt(row['mean_success'])} | "
                         f"{row['mean_rank']:.2f} |")
        for sc, cell in track["scenarios"].items():
            lines += ["", f"### `{tname}` / `{sc}` (v_d = {cell['v_d']} m/s, "
                      f"{cell['duration']} s, seeds {cell['seeds'][0]}–{cell['seeds'][-1]})", "",
                      "| rank | policy | " + " | ".join(f"{lab} ({u})" for _, lab, u in labels)
                      + " |", "|---|---|" + "---|" * len(labels)]
            for name in cell["ranking"]:
                p = cell["policies"][name]
                lines.append(f"| {p['rank']} | {name} | " + " | ".join(
                    _cell(p["metrics"][k]) for k, _, _ in labels) + " |")
            others = [n for n in cell["ranking"] if cell["policies"][n]["paired_vs_reference"]]
            if others:
                lines += ["", f"Paired differences, policy − {track['reference']} "
                          "(same seeds: same field, true camera, λ):", "",
                          "| policy | " + " | ".join(f"Δ {lab}" for _, lab, _ in labels)
                          + " |", "|---|" + "---|" * len(labels)]
                for name in others:
                    d = cell["policies"][name]["paired_vs_reference"]
                    lines.append(f"| {name} | " + " | ".join(_cell(d[k]) for k, _, _ in labels)
                                 + " |")
        lines.append("")
    for e in table.get("errors", []):
        lines.append(f"- FAILED: {e['track']}/{e['scenario']} {e['spec']} seed {e['seed']}: "
                     f"{e['error'].splitlines()[0] if e['error'] else ''}")
    return "\n".join(lines) + "\n"


def leaderboard_plot(table: Mapping[str, Any], path: Path) -> None:
    """``leaderboard.png``: per track (rows), the success rate and the RMSE of x_v per
    scenario and policy (bars: means; whiskers: 95% bootstrap CIs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tracks = list(table["tracks"].items())
    fig, axes = plt.subplots(len(tracks), 2, figsize=(12, 3.2 * len(tracks) + 0.6),
                             squeeze=False)
    for row, (tname, track) in enumerate(tracks):
        scen = list(track["scenarios"])
        policies = sorted({n for c in track["scenarios"].values() for n in c["policies"]})
        width = 0.8 / max(1, len(policies))
        for col, (key, label) in enumerate((("is_success", "success rate"),
                                            ("rmse_x_v", "RMSE x_v (px)"))):
            ax = axes[row, col]
            for j, name in enumerate(policies):
                means, lo, hi = [], [], []
                for sc in scen:
                    st = track["scenarios"][sc]["policies"].get(name, {}).get(
                        "metrics", {}).get(key, {})
                    m = st.get("mean")
                    ci = st.get("ci95")
                    means.append(np.nan if m is None else m)
                    lo.append(0.0 if m is None or ci is None else m - ci[0])
                    hi.append(0.0 if m is None or ci is None else ci[1] - m)
                x = np.arange(len(scen)) + (j - (len(policies) - 1) / 2) * width
                bars = ax.bar(x, means, width, yerr=[lo, hi], capsize=3, label=name)
                if key == "is_success":  # a zero-height bar is still read as a number
                    ax.bar_label(bars, fmt="%.2g", fontsize=7, padding=2)
            ax.set_xticks(np.arange(len(scen)), scen)
            ax.set_title(f"track {tname}: {label}", fontsize=10)
            ax.set_ylabel(label, fontsize=9)
            if key == "is_success":
                ax.set_ylim(0, 1.15)
            ax.grid(axis="y", alpha=0.3)
            if col == 1:
                ax.legend(fontsize=8, loc="best")
    fig.suptitle(f"crowrow leaderboard: {table['n_seeds']} test seeds, "
                 f"miscalibrate {table['miscalibrate']}"
                 f"{', quick' if table['quick'] else ''} (mean, 95% bootstrap CI)")
    fig.tight_layout()
    try:
        atomic_savefig(fig, path, dpi=110)
    finally:
        plt.close(fig)


#: The files ``leaderboard`` writes under ``--out``.
LEADERBOARD_FILES = ("leaderboard.md", "leaderboard.json", "leaderboard.png")


def write_outputs(table: Mapping[str, Any], out: Path,
                  outputs: OutputSet | None = None) -> list[Path]:
    """Write leaderboard.json, leaderboard.md and leaderboard.png under ``out``, each
    atomically; returns the paths written (``outputs`` records what was replaced)."""
    out.mkdir(parents=True, exist_ok=True)
    outputs = outputs if outputs is not None else OutputSet(out, LEADERBOARD_FILES)
    outputs.add(atomic_write_text(out / "leaderboard.md", leaderboard_markdown(table)))
    outputs.add(atomic_write_text(out / "leaderboard.json", json.dumps(table, indent=1)))
    leaderboard_plot(table, out / "leaderboard.png")
    outputs.add(out / "leaderboard.png")
    return outputs.finish()


# ---------------------------------------------------------------------------- schema
_NUM = {"type": ["number", "null"]}
_STAT = {"type": "object", "required": ["mean", "ci95", "n"],
         "properties": {"mean": _NUM, "n": {"type": "integer", "minimum": 0},
                        "ci95": {"oneOf": [{"type": "null"},
                                           {"type": "array", "items": {"type": "number"},
                                            "minItems": 2, "maxItems": 2}]}},
         "additionalProperties": False}
_METRIC_STATS = {"type": "object", "required": list(METRIC_KEYS),
                 "properties": {k: _STAT for k in METRIC_KEYS}, "additionalProperties": False}
_POLICY = {
    "type": "object",
    "required": ["spec", "rank", "n_episodes", "metrics", "paired_vs_reference", "episodes"],
    "properties": {
        "spec": {"type": "string"}, "rank": {"type": "integer", "minimum": 1},
        "n_episodes": {"type": "integer", "minimum": 0},
        "metrics": _METRIC_STATS,
        "paired_vs_reference": {"oneOf": [{"type": "null"}, _METRIC_STATS]},
        "episodes": {"type": "array", "items": {
            "type": "object", "required": ["seed", "cpu_s", "metrics"],
            "properties": {"seed": {"type": "integer"},
                           "cpu_s": {"type": "number", "minimum": 0},
                           "metrics": {"type": "object", "required": list(METRIC_KEYS),
                                       "additionalProperties": _NUM}}}}}}
_SCENARIO = {
    "type": "object",
    "required": ["seeds", "v_d", "duration", "miscalibration", "ranking", "policies"],
    "properties": {
        "seeds": {"type": "array", "items": {"type": "integer"}, "minItems": 1},
        "v_d": {"type": "number"}, "duration": {"type": "number"},
        "miscalibration": {"type": "number"},
        "ranking": {"type": "array", "items": {"type": "string"}},
        "policies": {"type": "object", "additionalProperties": _POLICY}}}
#: JSON Schema of ``leaderboard.json`` (draft 2020-12). Per track: its description, env
#: kwargs, reference policy, overall ranking and scenarios; per scenario: seeds, timing,
#: ranking and policies; per policy: every metric of :data:`METRICS` as ``{mean, ci95:
#: [lo, hi] | null, n}``, the same for its paired differences against the reference
#: (null for the reference itself), its rank, and each episode's metrics.
LEADERBOARD_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["schema", "quick", "miscalibrate", "n_seeds", "workers", "episodes",
                 "elapsed_s", "episode_cpu_s", "ranking_rule", "metrics", "tracks",
                 "errors"],
    "properties": {
        "schema": {"const": "crowrow.leaderboard/1"},
        "quick": {"type": "boolean"},
        "miscalibrate": {"enum": list(MISCALIBRATE_MODES)},
        "n_seeds": {"type": "integer", "minimum": 1},
        "backend": {"enum": ["local", "ray"]},
        "workers": {"type": "integer", "minimum": 1},
        "episodes": {"type": "integer", "minimum": 0},
        "elapsed_s": {"type": "number", "minimum": 0},
        "episode_cpu_s": {"type": "number", "minimum": 0},
        "ranking_rule": {"type": "string"},
        "metrics": {"type": "array", "items": {
            "type": "object", "required": ["key", "label", "unit", "better"],
            "properties": {"key": {"enum": list(METRIC_KEYS)}, "label": {"type": "string"},
                           "unit": {"type": "string"},
                           "better": {"enum": ["lower", "higher"]}}}},
        "tracks": {"type": "object", "additionalProperties": {
            "type": "object",
            "required": ["description", "env_kwargs", "reference", "scenarios", "overall"],
            "properties": {
                "description": {"type": "string"}, "env_kwargs": {"type": "object"},
                "reference": {"type": "string"},
                "scenarios": {"type": "object", "additionalProperties": _SCENARIO},
                "overall": {"type": "array", "items": {
                    "type": "object",
                    "required": ["policy", "rank", "mean_rank", "mean_success"],
                    "properties": {"policy": {"type": "string"},
                                   "rank": {"type": "integer", "minimum": 1},
                                   "mean_rank": {"type": "number"},
                                   "mean_success": _NUM}}}}}},
        "incomplete": {"type": "boolean"},
        "missing": {"type": "array", "items": {
            "type": "object", "required": ["track", "scenario", "spec", "seed"]}},
        "errors": {"type": "array", "items": {
            "type": "object", "required": ["track", "scenario", "spec", "seed", "error"],
            "properties": {"track": {"type": "string"}, "scenario": {"type": "string"},
                           "spec": {"type": "string"}, "seed": {"type": "integer"},
                           "error": {"type": "string"}}}},
    },
}
