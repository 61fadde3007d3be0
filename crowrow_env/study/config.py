"""The leaderboard's config (``configs/leaderboard.yaml``) as typed records.

Read by the one config loader (:mod:`crowrow_env.config`): unknown keys, wrong types,
bad env keywords (a keyword the leaderboard does not set per track, a bad choice, an
``image_size`` beyond the env's largest side), unknown scenarios and policy specs
(each resolved) are :class:`LeaderboardConfigError`, one line naming the file and the
key, before any episode runs. ``extends:`` may start a config from another one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from crowrow_env import config as loader
from crowrow_env.config import ConfigError
from crowrow_env.scenario import CONFIG_DIR, load_scenario

#: The repository's leaderboard config.
DEFAULT_CONFIG = CONFIG_DIR / "leaderboard.yaml"
#: The env keywords a track may set (the rest are the env's defaults or set per run).
ENV_KEYS = ("obs_type", "feature_source", "dynamics", "image_size", "action_type",
            "render_scale", "render_backend", "task")
#: The leaderboard configs' kind for :mod:`crowrow_env.config`.
KIND = loader.Kind("leaderboard config", CONFIG_DIR, ranges={
    "seeds": (1, 1_000_000, "seeds"),
    "quick.seeds": (1, 1_000_000, "seeds"),
    "quick.duration": (0.01, 3600.0, "s"),
})

#: The one config error class, under the leaderboard's name for it.
LeaderboardConfigError = ConfigError


@dataclass(frozen=True)
class Track:
    """One track: env kwargs shared by its scenarios, its policies, the reference
    policy of its paired differences (default: the first policy) and its metric set
    (a key of :data:`~crowrow_env.study.metric_sets.METRIC_SETS`: what it measures and
    ranks on, and how an episode runs; default ``row``)."""

    name: str
    env: dict[str, Any]
    scenarios: tuple[str, ...]
    policies: tuple[str, ...]
    description: str = ""
    reference: str = ""
    metrics: str = "row"


@dataclass(frozen=True)
class Quick:
    """``--quick``: the seeds, episode duration (s) and per-track scenarios of the smoke
    test (a track not named runs its first scenario), and per track the scenario
    overrides merged over ``duration`` (``overrides``: e.g. a shorter field with fewer
    rows and the duration that fits them)."""

    seeds: int = 2
    duration: float = 3.0
    scenarios: dict[str, tuple[str, ...]] = field(default_factory=dict)
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class LeaderboardConfig:
    """A validated ``leaderboard.yaml``: test seeds per (policy, scenario), the
    miscalibration mode of every track, the tracks and the quick subset."""

    seeds: int
    tracks: tuple[Track, ...]
    miscalibrate: Literal["belief", "camera"] = "camera"
    quick: Quick = field(default_factory=Quick)

    def __post_init__(self) -> None:
        _check(self)

    @property
    def quick_seeds(self) -> int:
        return self.quick.seeds

    @property
    def quick_duration(self) -> float:
        return self.quick.duration

    @property
    def quick_scenarios(self) -> dict[str, tuple[str, ...]]:
        return self.quick.scenarios

    def quick_overrides(self, track: str) -> dict[str, Any]:
        """The ``--quick`` scenario overrides of ``track``: the duration, then its own."""
        return loader.merge({"duration": self.quick.duration},
                            self.quick.overrides.get(track, {}))


def _check_names(values: tuple[str, ...], key: str) -> None:
    if not values:
        raise KIND.error(key, "must be a non-empty list of strings, got []")
    if len(set(values)) != len(values):
        raise KIND.error(key, f"lists a name twice: {list(values)!r}")


def _check(cfg: LeaderboardConfig) -> None:
    """The checks across keys: env keywords, scenario names and policy specs that
    resolve, the reference among the policies, the quick subset within the tracks."""
    from crowrow_env.study.metric_sets import METRIC_SETS
    from crowrow_env.study.specs import resolve_policy

    if not cfg.tracks:
        raise KIND.error("tracks", "must be a non-empty mapping of track names, got {}")
    for track in cfg.tracks:
        key = f"tracks.{track.name}"
        loader.check_env_kwargs(track.env, KIND, f"{key}.env", allowed=ENV_KEYS)
        if "image_size" in track.env:
            track.env["image_size"] = tuple(track.env["image_size"])
        _check_names(track.scenarios, f"{key}.scenarios")
        for i, sc in enumerate(track.scenarios):
            try:
                load_scenario(sc)
            except ValueError as exc:
                raise KIND.error(f"{key}.scenarios[{i}]", str(exc)) from exc
        _check_names(track.policies, f"{key}.policies")
        for i, spec in enumerate(track.policies):
            try:
                resolve_policy(spec)
            except ValueError as exc:
                raise KIND.error(f"{key}.policies[{i}]", str(exc)) from exc
        if track.metrics not in METRIC_SETS:
            raise KIND.error(f"{key}.metrics", f"{track.metrics!r} is not a metric set; "
                                               f"allowed: {list(METRIC_SETS)}")
        if not track.reference:
            object.__setattr__(track, "reference", track.policies[0])
        if track.reference not in track.policies:
            raise KIND.error(f"{key}.reference", f"{track.reference!r} is not one of its "
                                                 f"policies {list(track.policies)}")
    names = {t.name: t for t in cfg.tracks}
    for tname, scenarios in cfg.quick.scenarios.items():
        if tname not in names:
            raise KIND.error(f"quick.scenarios.{tname}",
                             f"unknown key; allowed: {list(names)}")
        _check_names(scenarios, f"quick.scenarios.{tname}")
        for i, sc in enumerate(scenarios):
            if sc not in names[tname].scenarios:
                raise KIND.error(f"quick.scenarios.{tname}[{i}]",
                                 f"{sc!r} is not a scenario of track {tname!r}")
    for tname in cfg.quick.overrides:
        if tname not in names:
            raise KIND.error(f"quick.overrides.{tname}",
                             f"unknown key; allowed: {list(names)}")
        for sc in cfg.quick.scenarios.get(tname, names[tname].scenarios[:1]):
            try:
                load_scenario(sc, cfg.quick_overrides(tname))
            except ValueError as exc:
                raise KIND.error(f"quick.overrides.{tname}", str(exc)) from exc


def load_config(path: str | Path | None = None) -> LeaderboardConfig:
    """Read and validate a leaderboard config (default :data:`DEFAULT_CONFIG`): keys,
    types, scenario names and policy specs (each resolved), before any episode runs."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    return loader.load_record(LeaderboardConfig, path, KIND)


def parse_config(data: Any) -> LeaderboardConfig:
    """Validate a config mapping (see :func:`load_config`)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{KIND.name} must be a mapping, got {type(data).__name__}")
    return loader.build(LeaderboardConfig, loader.extend(data, KIND), KIND)
