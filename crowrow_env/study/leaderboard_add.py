"""``crowrow leaderboard --add SPEC``: one more policy, ranked against the episodes of an
earlier leaderboard JSON.

Only the new policy's episodes run when the earlier run's commit-independent inputs
(:func:`~crowrow_env.study.leaderboard_run.inputs_of`: the config's hash, and per cell its
seeds, scenario file and env kwargs) match this run's; otherwise every policy's episodes
are recomputed and a note says what differs. A JSON of another schema or made from
another config, an unknown track and a spec that does not resolve are refused before any
episode (:class:`~crowrow_env.study.errors.StudySetupError`: exit 2, one line).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crowrow_env.study.config import LeaderboardConfig
from crowrow_env.study.errors import StudySetupError
from crowrow_env.study.evaluation import resolve_policy
from crowrow_env.study.leaderboard_run import (
    DEFAULT_AGAINST,
    check_out,
    config_of,
    execute,
    inputs_of,
    make_table,
    plan_jobs,
    run_leaderboard,
    write_table,
)
from crowrow_env.study.runner import Backend, EpisodeJob
from crowrow_env.study.schema import SCHEMA_ID


@dataclass(frozen=True)
class _Stored:
    """An episode of an earlier leaderboard JSON, in the shape of an outcome."""

    job: EpisodeJob
    result: Any
    cpu_s: float


@dataclass(frozen=True)
class _Metrics:
    metrics: dict[str, float]


def _load_against(path: Path) -> dict[str, Any]:
    try:
        table = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise StudySetupError(f"--against {path}: not a readable leaderboard JSON: "
                              f"{str(exc).splitlines()[0]}") from exc
    if not isinstance(table, dict) or table.get("schema") != SCHEMA_ID:
        got = table.get("schema") if isinstance(table, dict) else type(table).__name__
        raise StudySetupError(f"--against {path}: schema {got!r}, expected {SCHEMA_ID!r}; "
                              "re-run crowrow leaderboard to make one")
    return table


def _stored_outcomes(table: Mapping[str, Any], tracks: Sequence[str]) -> list[_Stored]:
    out = []
    for tname in tracks:
        for sc, cell in table["tracks"][tname]["scenarios"].items():
            for pol in cell["policies"].values():
                runs = table["policies"].get(_short(pol["spec"], table), {}).get("runs", [])
                for ep in pol["episodes"]:
                    run_spec = runs[ep["run"]]["spec"] if ep["run"] < len(runs) else pol["spec"]
                    job = EpisodeJob(run_spec, {}, int(ep["seed"]),
                                     tag=(tname, sc, pol["spec"], str(ep["run"])))
                    metrics = {k: float("nan") if v is None else float(v)
                               for k, v in ep["metrics"].items()}
                    out.append(_Stored(job, _Metrics(metrics), float(ep.get("cpu_s", 0.0))))
    return out


def _short(spec: str, table: Mapping[str, Any]) -> str:
    for name, p in table.get("policies", {}).items():
        if p.get("spec") == spec:
            return name
    return spec


def add_policy(spec: str, config: LeaderboardConfig | str | Path | None = None,
               track: str | None = None, against: Path | None = None, quick: bool = False,
               n_seeds: int | None = None, miscalibrate: str | None = None,
               workers: int = 2, out: Path | None = Path("results/leaderboard"),
               progress: bool = True, backend: Backend | None = None,
               written: list[Path] | None = None,
               notes: list[str] | None = None) -> dict[str, Any]:
    """``crowrow leaderboard --add SPEC``: run only ``spec``'s episodes (on ``track``, or
    every track) and rank them against the episodes of the leaderboard JSON ``against``
    (default :data:`DEFAULT_AGAINST`) where its commit-independent inputs match this
    run's; where they do not, its episodes are recomputed and ``notes`` says why. An
    unknown track, a spec that does not resolve, or a JSON of another config or schema
    raises :class:`~crowrow_env.study.reproduce.StudySetupError` before any episode."""
    cfg = config_of(config)
    names = [t.name for t in cfg.tracks]
    if track is not None and track not in names:
        raise StudySetupError(f"--track {track!r}: not a track of the config; tracks: {names}")
    try:
        resolve_policy(spec)
    except ValueError as exc:
        raise StudySetupError(f"--add: {exc}") from exc
    against = Path(against) if against is not None else DEFAULT_AGAINST
    earlier = _load_against(against)
    mis = miscalibrate if miscalibrate is not None else cfg.miscalibrate
    chosen = [track] if track is not None else names
    cfg = dataclasses.replace(cfg, tracks=tuple(
        dataclasses.replace(t, policies=tuple(dict.fromkeys((*t.policies, spec))))
        for t in cfg.tracks if t.name in chosen))
    base_cfg = config_of(config)
    jobs_all, cells, entries = plan_jobs(cfg, quick, n_seeds, mis)
    mine = inputs_of(base_cfg, cells, quick, mis,
                     {s: e for s, e in entries.items() if s != spec})
    theirs = (earlier.get("provenance") or {}).get("inputs") or {}
    if theirs.get("config_hash") != mine["config_hash"]:
        raise StudySetupError(f"--against {against}: made from another config (config hash "
                              f"{str(theirs.get('config_hash'))[:12]}, this config's "
                              f"{mine['config_hash'][:12]}); pass its --config")
    reasons = _mismatch(theirs, mine)
    check_out(out)
    notes = notes if notes is not None else []
    if reasons:
        notes.append(f"recomputing every policy's episodes: {reasons}")
        jobs = jobs_all
        stored: list[_Stored] = []
    else:
        jobs = [j for j in jobs_all if j.tag[2] == spec]
        stored = [o for o in _stored_outcomes(earlier, chosen) if o.job.tag[2] != spec]
        notes.append(f"ranked against the episodes of {against} (same config hash, seeds, "
                     "scenario files and env kwargs)")
    outcomes, missing, elapsed = execute(jobs, workers, progress, backend)
    table = make_table(cfg, cells, entries, [*stored, *outcomes], quick, mis, backend, workers,
                   len(jobs), elapsed, missing, chosen)
    table["provenance"]["inputs"]["config_hash"] = mine["config_hash"]
    table["provenance"]["config_hash"] = mine["config_hash"]
    table["added"] = {"spec": spec, "against": str(against), "reused": not reasons,
                      "reason": reasons or None}
    return write_table(table, out, written, notes, len(outcomes), len(jobs), missing)


def add_options(p: Any) -> None:
    """``crowrow leaderboard``'s ``--add SPEC``, ``--track`` and ``--against`` options."""
    p.add_argument("--add", default=None, metavar="SPEC",
                   help="rank one more policy spec (e.g. mypkg.agent:Make, resolved from "
                        "the current folder too): run only its episodes and rank them "
                        "against the --against leaderboard's episodes")
    p.add_argument("--track", default=None, metavar="NAME",
                   help="with --add: only this track (default: every track)")
    p.add_argument("--against", type=Path, default=None, metavar="PATH.json",
                   help="with --add: the leaderboard JSON to rank against (default: the "
                        "committed docs/results/leaderboard/leaderboard.json)")


def check_options(args: Any) -> None:
    """``--track`` and ``--against`` only with ``--add`` (StudySetupError: exit 2)."""
    if args.add is None and (args.track is not None or args.against is not None):
        raise StudySetupError("--track and --against go with --add SPEC")


def run_from_args(args: Any, backend: Backend, written: list[Path],
                  notes: list[str]) -> dict[str, Any]:
    """``crowrow leaderboard``'s run from its parsed options: :func:`add_policy` with
    ``--add``, else :func:`run_leaderboard`."""
    common: dict[str, Any] = dict(
        quick=args.quick, n_seeds=args.seeds, miscalibrate=args.miscalibrate,
        workers=args.workers, out=args.out, progress=not args.no_progress, backend=backend,
        written=written, notes=notes)
    if args.add is not None:
        return add_policy(args.add, args.config, track=args.track, against=args.against,
                          **common)
    return run_leaderboard(args.config, **common)


def _mismatch(theirs: Mapping[str, Any], mine: Mapping[str, Any]) -> str:
    """Why an earlier run's episodes do not stand for this run ('' if they do)."""
    why = []
    for key in ("quick", "miscalibrate"):
        if theirs.get(key) != mine.get(key):
            why.append(f"{key} {theirs.get(key)!r} there, {mine.get(key)!r} here")
    cells_t = theirs.get("cells") or {}
    for name, c in mine["cells"].items():
        t = cells_t.get(name)
        if t is None:
            why.append(f"{name} not in it")
            continue
        for key, label in (("seeds", "seeds"), ("scenario_sha256", "scenario file"),
                           ("env_kwargs", "env kwargs")):
            if t.get(key) != c[key]:
                why.append(f"{name}: its {label} differ")
    ck_t = theirs.get("checkpoints") or {}
    for spec, shas in (mine.get("checkpoints") or {}).items():
        if spec in ck_t and ck_t[spec] != shas:
            why.append(f"{spec}: its checkpoints differ")
    return "; ".join(why)
