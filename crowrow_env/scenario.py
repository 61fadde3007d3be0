"""Scenarios: validated YAML descriptions of a field, its perturbations and its timing.

A scenario is chosen by name (a file ``configs/scenarios/<name>.yaml``, shipped in the
package, see :data:`SCENARIO_DIR`) or by a path to a YAML file. Every key is checked on
load: an unknown key, a wrong type or a bad value raises :class:`ScenarioError` naming
the key and the allowed keys or values.

Miscalibration. ``miscalibration`` (p, default 0) is the half-width of the relative
camera uncertainty: each of f, alpha_x, alpha_y, t_x, t_z and psi is scaled by a factor
drawn per episode in [1 - p, 1 + p] (the paper's 20%: p = 0.2; the principal point and the
640x480 image size are kept). ``miscalibrate`` says which camera is drawn:

* ``belief`` (default; the paper's Table I): the TRUE camera is the nominal one, and the
  controllers' belief (``nominal_camera``) is the drawn one;
* ``camera``: the TRUE camera (features, images, perception input) is the drawn one, and
  the controllers believe the nominal ``CameraModel()``; so a learned agent, which uses
  no camera model, meets the same uncertainty as the analytic laws.

Seeds. Training and test fields come from disjoint seed ranges (``seeds.train`` and
``seeds.test``); the env's ``split`` argument maps any reset seed into one of them, and
the evaluation harness draws its seeds from ``seeds.test`` only.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from crowrow_env.sim.field import FieldConfig


def _config_dir() -> Path:
    """The folder of the shipped configuration files.

    In a source checkout (and an editable install) it is the repository's ``configs/``,
    where these files are edited; an installed wheel holds a copy of it as the package
    data ``crowrow_env/configs/`` (see ``setup.py``).
    """
    package = Path(__file__).resolve().parent
    checkout = package.parent
    if (checkout / "pyproject.toml").is_file() and (checkout / "configs").is_dir():
        return checkout / "configs"
    return Path(str(importlib.resources.files("crowrow_env") / "configs"))


#: The shipped configuration files: ``scenarios/*.yaml`` and ``agents/*.yaml``.
CONFIG_DIR = _config_dir()
#: Where the named scenarios live (``configs/scenarios`` of the repository).
SCENARIO_DIR = CONFIG_DIR / "scenarios"


class ScenarioError(ValueError):
    """A scenario file or mapping is invalid; the message names the key."""


@dataclass(frozen=True)
class Rates:
    """Loop rates (Hz): physics >= 200, control 100 (h = 0.01 s), camera 30."""

    physics_hz: int = 200
    control_hz: int = 100
    camera_hz: float = 30.0


@dataclass(frozen=True)
class Noise:
    """Feature noise: P moves along its border by N(0, px), theta_v by N(0, rad)."""

    px: float = 0.0
    rad: float = 0.0


@dataclass(frozen=True)
class Start:
    """Start pose relative to the followed row's start (m, rad), with uniform jitter."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    jitter_y: float = 0.0
    jitter_theta: float = 0.0


@dataclass(frozen=True)
class AppearanceRandomization:
    """Per-episode appearance randomization of the rendered images (fractions)."""

    randomize: bool = False
    soil: float = 0.25
    plant: float = 0.2
    brightness: float = 0.3


@dataclass(frozen=True)
class Success:
    """The success rule's bounds (see :mod:`crowrow_env.task`), over the last ``window``
    seconds of an episode that was not terminated and reached the row. ``null`` turns
    a bound off.

    Attributes:
        window: the judged tail of the episode (s).
        rms_cross_track: bound on the RMS cross-track error (m).
        mad_omega: bound on the MAD about the mean of the applied omega (rad/s): a
            sustained oscillation (limit cycle) fails however well it is centred.
        damage_per_100m: bound on the plants damaged per 100 m driven.
    """

    window: float = 10.0
    rms_cross_track: float | None = 0.1
    mad_omega: float | None = 0.2
    damage_per_100m: float | None = 20.0


@dataclass(frozen=True)
class Seeds:
    """Disjoint inclusive seed ranges [lo, hi] for training and test fields."""

    train: tuple[int, int] = (0, 99_999)
    test: tuple[int, int] = (1_000_000, 1_000_999)


@dataclass(frozen=True)
class Scenario:
    """A complete scenario (see ``configs/scenarios/*.yaml``)."""

    name: str = "custom"
    description: str = ""
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    v_d: float = 1.5
    duration: float = 60.0
    rates: Rates = dataclasses.field(default_factory=Rates)
    miscalibration: float = 0.0
    miscalibrate: typing.Literal["belief", "camera"] = "belief"
    lag: tuple[float, float] = (0.0, 0.0)
    noise: Noise = dataclasses.field(default_factory=Noise)
    start: Start = dataclasses.field(default_factory=Start)
    appearance: AppearanceRandomization = dataclasses.field(default_factory=AppearanceRandomization)
    seeds: Seeds = dataclasses.field(default_factory=Seeds)
    end_margin: float = 6.0
    success: Success = dataclasses.field(default_factory=Success)

    def __post_init__(self) -> None:
        _check(self.v_d > 0, "v_d", self.v_d, "> 0 (m/s)")
        _check(self.duration > 0, "duration", self.duration, "> 0 (s)")
        _check(0.0 <= self.miscalibration < 1.0, "miscalibration", self.miscalibration,
               "in [0, 1)")
        lo, hi = self.lag
        _check(0.0 <= lo <= hi, "lag", self.lag, "[lo, hi] with 0 <= lo <= hi (s)")
        r = self.rates
        _check(r.physics_hz >= 200, "rates.physics_hz", r.physics_hz, ">= 200")
        _check(r.physics_hz % r.control_hz == 0, "rates.physics_hz", r.physics_hz,
               "a multiple of rates.control_hz")
        _check(0 < r.camera_hz <= r.control_hz, "rates.camera_hz", r.camera_hz,
               "in (0, control_hz]")
        _check(self.noise.px >= 0 and self.noise.rad >= 0, "noise", self.noise, ">= 0")
        tr, te = self.seeds.train, self.seeds.test
        _check(tr[0] <= tr[1] and te[0] <= te[1], "seeds", self.seeds, "ranges lo <= hi")
        _check(tr[1] < te[0] or te[1] < tr[0], "seeds", self.seeds,
               "disjoint train and test ranges")
        _check(self.end_margin >= 0, "end_margin", self.end_margin, ">= 0")
        ok = self.success
        _check(ok.window > 0, "success.window", ok.window, "> 0 (s)")
        for key in ("rms_cross_track", "mad_omega", "damage_per_100m"):
            bound = getattr(ok, key)
            _check(bound is None or bound > 0, f"success.{key}", bound, "> 0, or null (off)")

    @property
    def control_dt(self) -> float:
        return 1.0 / self.rates.control_hz


def _check(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ScenarioError(f"scenario key {key!r}: bad value {value!r}; allowed: {allowed}")


def _convert(tp: Any, value: Any, key: str) -> Any:
    """``value`` converted to the annotated type ``tp``, or a ScenarioError."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenarioError(f"scenario key {key!r} must be a mapping, got {value!r}")
        return build(tp, value, key)  # type: ignore[arg-type]
    if origin is tuple:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value, value]
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ScenarioError(f"scenario key {key!r} must be a list of {len(args)}, "
                                f"got {value!r}")
        return tuple(_convert(a, v, key) for a, v in zip(args, value))
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ScenarioError(f"scenario key {key!r}: bad value {value!r}; "
                                f"allowed: {list(allowed)}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None and len(args) < len(typing.get_args(tp)):
            return None  # an optional key set to null
        if len(args) == 1:
            return _convert(args[0], value, key)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"scenario key {key!r} must be true/false, got {value!r}")
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"scenario key {key!r} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(f"scenario key {key!r} must be finite, got {value!r}")
        if tp is int and int(value) != value:
            raise ScenarioError(f"scenario key {key!r} must be an integer, got {value!r}")
        return tp(value)
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"scenario key {key!r} must be a string, got {value!r}")
        return value
    return value


def build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Instantiate dataclass ``cls`` from ``data``, rejecting unknown keys by name."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            raise ScenarioError(f"unknown scenario key {full!r}; allowed keys"
                                f"{' under ' + repr(prefix) if prefix else ''}: {names}")
        kwargs[key] = _convert(hints[key], value, full)
    try:
        return cls(**kwargs)
    except ScenarioError:
        raise
    except ValueError as exc:  # FieldConfig's own validation names its field
        raise ScenarioError(f"scenario key {prefix or cls.__name__!r}: {exc}") from exc


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``configs/scenarios``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(scenario: str | Path | dict[str, Any] | Scenario,
                  overrides: dict[str, Any] | None = None) -> Scenario:
    """A validated :class:`Scenario` from a name, a YAML path, a mapping or a Scenario.

    ``overrides`` (a nested mapping, e.g. ``{"v_d": 2.0, "field": {"gap_prob": 0.3}}``)
    is merged over the file before validation.
    """
    if isinstance(scenario, Scenario) and not overrides:
        return scenario
    if isinstance(scenario, Scenario):
        data: dict[str, Any] = dataclasses.asdict(scenario)
    elif isinstance(scenario, dict):
        data = dict(scenario)
    else:
        path = Path(scenario)
        if path.suffix not in (".yaml", ".yml"):
            named = SCENARIO_DIR / f"{scenario}.yaml"
            if not named.exists():
                raise ScenarioError(f"unknown scenario {str(scenario)!r}; available: "
                                    f"{available_scenarios()} (or a path to a .yaml file)")
            path = named
        if not path.exists():
            raise ScenarioError(f"scenario file not found: {path}")
        with open(path, encoding="utf-8") as fh:
            loaded = yaml.safe_load(fh) or {}
        if not isinstance(loaded, dict):
            raise ScenarioError(f"scenario file {path} must hold a mapping")
        data = loaded
        data.setdefault("name", path.stem)
    if overrides:
        data = _merge(data, overrides)
    return build(Scenario, data)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
