"""Running a leaderboard: the plan of its episodes, the run and the table's files.

Every input is checked before any episode runs (:func:`plan_jobs`): each scenario and
its test-block seeds, each policy entry's runs and each checkpoint's selection seeds,
which must not touch a test block. The commit-independent inputs of a run
(:func:`inputs_of`: the config's hash, and per cell its seeds, its scenario file's
sha256 and its env kwargs) go into the JSON, so that ``--add``
(:mod:`crowrow_env.study.leaderboard_add`) can tell when an earlier run's episodes still
stand.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from crowrow_env.scenario import load_scenario
from crowrow_env.study.config import LeaderboardConfig, load_config
from crowrow_env.study.errors import StudyInterrupted, StudySetupError
from crowrow_env.study.evaluation import block_seeds
from crowrow_env.study.formatting import column_names as _names
from crowrow_env.study.metric_sets import metric_set
from crowrow_env.study.outputs import OutputDirError, check_out_dir, write_output_set
from crowrow_env.study.provenance import (
    checkpoint_facts,
    digest,
    file_sha256,
    run_specs,
    selection_overlap,
    software,
)
from crowrow_env.study.ranking import RANKING_RULE
from crowrow_env.study.report import LEADERBOARD_FILES, write_outputs
from crowrow_env.study.runner import (
    Backend,
    EpisodeJob,
    EpisodeOutcome,
    RunInterrupted,
    miscalibrate_override,
    run_jobs,
)
from crowrow_env.study.schema import SCHEMA_ID
from crowrow_env.study.standings import METRICS, build_tracks
from crowrow_env.study.stats import CONFIDENCE, N_RESAMPLES

#: The committed leaderboard that ``--add`` ranks against by default.
DEFAULT_AGAINST = (Path(__file__).resolve().parents[2] / "docs" / "results" / "leaderboard"
                   / "leaderboard.json")

STATISTICS = {
    "confidence": CONFIDENCE, "n_resamples": N_RESAMPLES, "bootstrap_seed": 0,
    "continuous": "IQM (25% trimmed mean) over runs x fields, stratified (by scenario) "
                  "percentile bootstrap CI, rliable",
    "rate": "success rate with its Wilson score interval",
    "paired_rate": "Δ success: Newcombe's paired interval (method 10), exact McNemar p",
    "paired": "mean per-field difference, stratified bootstrap CI",
    "improvement": "probability of improvement (rliable, Mann-Whitney form), stratified "
                   "independent bootstrap CI",
}


def _config_hash(config: Any) -> str:
    """sha256 of the validated config. A track's ``metrics`` and the quick
    ``overrides`` enter it only where they are not their defaults (``row``, none), so a
    config without them keeps the hash it had before they existed."""
    try:
        data = dataclasses.asdict(config)
    except TypeError:
        return digest(repr(config))
    for t in data.get("tracks", ()):
        if t.get("metrics") == "row":
            del t["metrics"]
    if not (data.get("quick") or {}).get("overrides", True):
        del data["quick"]["overrides"]
    return digest(data)


def _scenario_file(name: str) -> str | None:
    from crowrow_env.scenario import SCENARIO_DIR

    path = Path(name) if name.endswith((".yaml", ".yml")) else SCENARIO_DIR / f"{name}.yaml"
    return file_sha256(path)


def entry_facts(spec: str) -> dict[str, Any]:
    """A policy entry: its runs' specs and checkpoint facts, and the union of the
    scenarios its runs were trained on (None for a policy that is not trained)."""
    try:
        runs = run_specs(spec)
    except ValueError as exc:
        raise StudySetupError(str(exc)) from exc
    facts = [checkpoint_facts(r) for r in runs]
    trained = sorted({s for f in facts for s in (f["trained_on"] or [])})
    return {"spec": spec, "n_runs": len(runs), "runs": facts,
            "trained_on": trained or None}


def plan_jobs(config: LeaderboardConfig, quick: bool = False, n_seeds: int | None = None,
              miscalibrate: str | None = None, tracks: Sequence[str] | None = None,
              only: Sequence[str] | None = None
              ) -> tuple[list[EpisodeJob], dict[tuple[str, str], dict[str, Any]],
                         dict[str, dict[str, Any]]]:
    """The episodes of a leaderboard run, per (track, scenario) its seeds, overrides and
    scenario facts, and per policy entry its runs (:func:`entry_facts`). ``tracks``:
    only these tracks; ``only``: run only these entries' episodes (the cells and
    entries still cover every policy). Everything is checked here, before any episode."""
    mis = miscalibrate if miscalibrate is not None else config.miscalibrate
    n = n_seeds if n_seeds is not None else (config.quick_seeds if quick else config.seeds)
    if n < 1:
        raise StudySetupError(f"seeds must be >= 1, got {n}")
    try:
        base = miscalibrate_override(mis)
    except ValueError as exc:
        raise StudySetupError(str(exc)) from exc
    chosen = [t for t in config.tracks if tracks is None or t.name in tracks]
    entries = {s: entry_facts(s) for t in chosen for s in t.policies}
    jobs: list[EpisodeJob] = []
    cells: dict[tuple[str, str], dict[str, Any]] = {}
    blocks: dict[str, tuple[int, int]] = {}
    for track in chosen:
        scenarios = config.quick_scenarios.get(track.name, track.scenarios[:1]) if quick \
            else track.scenarios
        over = {**base, **config.quick_overrides(track.name)} if quick else base
        episode = metric_set(track.metrics).episode
        for sc_name in scenarios:
            try:
                sc = load_scenario(sc_name, dict(over) or None)
                seeds = block_seeds(sc, n, "test")
            except ValueError as exc:
                raise StudySetupError(f"track {track.name!r}, scenario {sc_name!r}: {exc}") \
                    from exc
            blocks[sc_name] = (int(sc.seeds.test[0]), int(sc.seeds.test[1]))
            env_kwargs = {**track.env, "scenario": sc_name,
                          "scenario_overrides": dict(over) or None}
            cells[(track.name, sc_name)] = {
                "seeds": seeds, "v_d": sc.v_d, "duration": sc.duration,
                "miscalibration": sc.miscalibration, "env_kwargs": env_kwargs,
                "scenario_sha256": _scenario_file(sc_name)}
            for spec in track.policies:
                if only is not None and spec not in only:
                    continue
                jobs += [EpisodeJob(run["spec"], env_kwargs, s,
                                    tag=(track.name, sc_name, spec, str(i)), episode=episode)
                         for i, run in enumerate(entries[spec]["runs"]) for s in seeds]
    for e in entries.values():
        for run in e["runs"]:
            reason = selection_overlap(run, blocks)
            if reason is not None:
                raise StudySetupError(reason)
    return jobs, cells, entries


def inputs_of(config: Any, cells: Mapping[tuple[str, str], Mapping[str, Any]],
              quick: bool, miscalibrate: str,
              entries: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The commit-independent inputs of a run: the config's hash, per policy entry its
    runs' checkpoint sha256s (None for an analytic run) and, per cell, its seeds,
    scenario file sha256 and env kwargs (JSON-able)."""
    return {"config_hash": _config_hash(config), "quick": bool(quick),
            "miscalibrate": miscalibrate,
            "checkpoints": {s: [r["sha256"] for r in e["runs"]]
                            for s, e in (entries or {}).items()},
            "cells": {f"{t}/{sc}": {"seeds": list(c["seeds"]),
                                    "scenario_sha256": c["scenario_sha256"],
                                    "env_kwargs": json.loads(json.dumps(c["env_kwargs"]))}
                      for (t, sc), c in cells.items()}}


def summarise(config: Any, cells: Mapping[tuple[str, str], Mapping[str, Any]],
              outcomes: Sequence[Any], entries: Mapping[str, Mapping[str, Any]] | None = None,
              tracks: Sequence[str] | None = None, workers: int = 1) -> dict[str, Any]:
    """The leaderboard's ``tracks``, ``errors`` and ``policies`` from the outcomes
    (:func:`~crowrow_env.study.standings.build_tracks`)."""
    chosen = [t for t in config.tracks if tracks is None or t.name in tracks]
    specs = tuple(dict.fromkeys(s for t in chosen for s in t.policies))
    entries = entries if entries is not None else {s: entry_facts(s) for s in specs}
    names = _names(specs)
    out = build_tracks(chosen, cells, outcomes, entries, names, workers)
    out["policies"] = {names[s]: dict(entries[s]) for s in specs}
    return out


def execute(jobs: list[EpisodeJob], workers: int, progress: bool, backend: Backend | None
             ) -> tuple[list[EpisodeOutcome], list[dict[str, Any]], float]:
    t0 = time.perf_counter()
    missing: list[dict[str, Any]] = []
    try:
        outcomes = run_jobs(jobs, workers=workers, progress=progress, desc="leaderboard",
                            backend=backend)
    except RunInterrupted as stop:
        outcomes = stop.outcomes
        missing = [{"track": j.tag[0], "scenario": j.tag[1], "spec": j.spec, "seed": j.seed}
                   for j in stop.missing]
    return list(outcomes), missing, time.perf_counter() - t0


def make_table(cfg: Any, cells: Any, entries: Any, outcomes: Sequence[Any], quick: bool,
           mis: str, backend: Backend | None, workers: int, n_jobs: int, elapsed: float,
           missing: list[dict[str, Any]], tracks: Sequence[str] | None) -> dict[str, Any]:
    table: dict[str, Any] = {
        "schema": SCHEMA_ID, "quick": bool(quick), "miscalibrate": mis,
        "seed_block": "test", "n_seeds": len(next(iter(cells.values()))["seeds"]),
        "backend": getattr(backend, "name", "local"),
        "workers": int(getattr(backend, "workers", workers)), "episodes": n_jobs,
        "resumed_episodes": int(getattr(backend, "resumed", 0)),
        "reference_cache": getattr(backend, "reference_cache", None), "elapsed_s": elapsed,
        "episode_cpu_s": sum(getattr(o, "cpu_s", 0.0) for o in outcomes),
        "ranking_rule": RANKING_RULE, "statistics": STATISTICS,
        "metrics": [{"key": k, "label": lab, "unit": u, "better": b}
                    for k, lab, u, b in METRICS],
        "provenance": {**software(), "inputs": inputs_of(cfg, cells, quick, mis, entries)}}
    table["provenance"]["config_hash"] = table["provenance"]["inputs"]["config_hash"]
    table.update(summarise(cfg, cells, outcomes, entries, tracks,
                           int(getattr(backend, "workers", workers) or 1)))
    table["incomplete"], table["missing"] = bool(missing), missing
    return table


def config_of(config: Any) -> Any:
    return config if isinstance(config, LeaderboardConfig) else load_config(config)


def run_leaderboard(config: LeaderboardConfig | str | Path | None = None, quick: bool = False,
                    n_seeds: int | None = None, miscalibrate: str | None = None,
                    workers: int = 2, out: Path | None = Path("results/leaderboard"),
                    progress: bool = True, backend: Backend | None = None,
                    written: list[Path] | None = None,
                    notes: list[str] | None = None) -> dict[str, Any]:
    """Run the leaderboard; write :data:`~crowrow_env.study.report.LEADERBOARD_FILES`
    under ``out`` (if not None) and return the table. ``written``, if given, receives
    the paths written, ``notes`` a line naming the earlier outputs replaced. ``out`` is
    checked before any episode runs; Ctrl-C writes the finished episodes as a table
    marked ``incomplete`` and raises :class:`~crowrow_env.study.reproduce.StudyInterrupted`."""
    cfg = config_of(config)
    mis = miscalibrate if miscalibrate is not None else cfg.miscalibrate
    jobs, cells, entries = plan_jobs(cfg, quick, n_seeds, mis)
    check_out(out)
    outcomes, missing, elapsed = execute(jobs, workers, progress, backend)
    table = make_table(cfg, cells, entries, outcomes, quick, mis, backend, workers, len(jobs),
                   elapsed, missing, None)
    return write_table(table, out, written, notes, len(outcomes), len(jobs), missing)


def check_out(out: Path | None) -> None:
    if out is not None:
        try:
            check_out_dir(out)
        except OutputDirError as exc:
            raise StudySetupError(str(exc)) from exc


def write_table(table: dict[str, Any], out: Path | None, written: list[Path] | None,
           notes: list[str] | None, done: int, total: int,
           missing: list[dict[str, Any]]) -> dict[str, Any]:
    files = write_output_set(out, LEADERBOARD_FILES,
                             lambda outputs: write_outputs(table, outputs.out, outputs),
                             written, notes)
    if missing:
        raise StudyInterrupted.after(done, total, missing, files,
                                     Path(out) / "leaderboard.json" if out is not None else None)
    return table
