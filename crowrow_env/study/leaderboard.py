"""``crowrow leaderboard``: every policy on every scenario of every track, ranked.

The tracks, their scenarios and policy specs live in ``configs/leaderboard.yaml``
(:func:`load_config` validates it). Each (track, scenario, policy) runs every run of the
policy (a learned entry is a run set, :mod:`crowrow_env.study.provenance`) on the first
N seeds of the scenario's TEST block (N = ``seeds``, 10 by default; the block nothing
else reads, see :class:`~crowrow_env.scenario.Seeds`); all the episodes run in parallel
worker processes (:mod:`crowrow_env.study.runner`). A checkpoint selected on seeds
inside a test block is refused before any episode runs. Under ``--out`` (default
``results/leaderboard/``) it writes ``leaderboard.json`` (:data:`LEADERBOARD_SCHEMA`),
``leaderboard.md``, ``leaderboard.html`` and ``leaderboard.png``
(:mod:`crowrow_env.study.report`).

The statistics are those of :mod:`crowrow_env.study.stats` (IQM and probability of
improvement through rliable, Wilson and Newcombe intervals for rates), the table's
construction :mod:`crowrow_env.study.standings`, the ranking rule
:mod:`crowrow_env.study.ranking`. :func:`add_policy` (``crowrow leaderboard --add SPEC``)
runs one more policy and ranks it against the episodes of an earlier leaderboard JSON.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from crowrow_env.scenario import load_scenario
from crowrow_env.study.evaluation import resolve
from crowrow_env.study.leaderboard_run import (
    DEFAULT_AGAINST,
    add_policy,
    plan_jobs,
    run_leaderboard,
    summarise,
)
from crowrow_env.study.ranking import RANKING_RULE
from crowrow_env.study.report import (
    LEADERBOARD_FILES,
    leaderboard_markdown,
    leaderboard_plot,
    write_outputs,
)
from crowrow_env.study.reproduce import StudySetupError
from crowrow_env.study.runner import MISCALIBRATE_MODES
from crowrow_env.study.schema import LEADERBOARD_SCHEMA, SCHEMA_ID
from crowrow_env.study.standings import EPISODE_EXTRA, METRIC_KEYS, METRICS

#: The repository's leaderboard config.
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "leaderboard.yaml"

__all__ = ["DEFAULT_AGAINST", "DEFAULT_CONFIG", "EPISODE_EXTRA", "LEADERBOARD_FILES",
           "LEADERBOARD_SCHEMA", "METRICS", "METRIC_KEYS", "RANKING_RULE", "SCHEMA_ID",
           "LeaderboardConfig", "LeaderboardConfigError", "Track", "add_policy",
           "leaderboard_markdown", "leaderboard_plot", "load_config", "parse_config",
           "plan_jobs", "run_leaderboard", "summarise", "write_outputs"]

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


