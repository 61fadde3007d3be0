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

Seeds. Every scenario has four disjoint seed blocks (:class:`Seeds`): ``seeds.train``
(training fields), ``seeds.validation`` (checkpoint selection, early stopping and every
look during development), ``seeds.dev`` (docs, tests and ``crowrow reproduce``'s
Table I) and ``seeds.test`` (the leaderboard's published results; nothing else reads
it). The env's ``split`` argument maps any reset seed into one of them.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

from crowrow_env import config
from crowrow_env.config import ConfigError
from crowrow_env.coverage import Coverage, coverage_problem
from crowrow_env.sim.field import FOLLOWED, MAX_CURVATURE, FieldConfig
from crowrow_env.sim.layout import FieldLayout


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


_T = TypeVar("_T")

#: The shipped configuration files: ``scenarios/*.yaml`` and ``agents/*.yaml``.
CONFIG_DIR = _config_dir()
#: Where the named scenarios live (``configs/scenarios`` of the repository).
SCENARIO_DIR = CONFIG_DIR / "scenarios"


#: A scenario file or mapping is invalid; the message names the file (where there is
#: one), the key, and the allowed values or range. The config loader's one error class.
ScenarioError = ConfigError


#: The allowed range of every numeric scenario key: ``key: (lo, hi, unit)``, both ends
#: included (the few open ends, e.g. ``v_d > 0``, are checked again by the dataclasses).
#: Checked on load, before anything is built; documented in docs/env.md. The bounds are
#: physical: a field a robot can drive (rows 0.2-5 m apart, at most 101 of them, rows up
#: to 5 km), speeds a field robot reaches, episodes up to an hour.
RANGES: dict[str, tuple[float, float, str]] = {
    "v_d": (0.01, 5.0, "m/s"),
    "duration": (0.01, 3600.0, "s"),
    "miscalibration": (0.0, 0.99, "fraction"),
    "lag": (0.0, 2.0, "s"),
    "end_margin": (0.0, 100.0, "m"),
    "rates.physics_hz": (200, 10_000, "Hz"),
    "rates.control_hz": (1, 1000, "Hz"),
    "rates.camera_hz": (0.1, 1000.0, "Hz"),
    "noise.px": (0.0, 100.0, "px"),
    "noise.rad": (0.0, math.pi, "rad"),
    "start.x": (-50.0, 50.0, "m"),
    "start.y": (-10.0, 10.0, "m"),
    "start.theta": (-math.pi, math.pi, "rad"),
    "start.jitter_y": (0.0, 5.0, "m"),
    "start.jitter_theta": (0.0, math.pi, "rad"),
    "appearance.soil": (0.0, 1.0, "fraction"),
    "appearance.plant": (0.0, 1.0, "fraction"),
    "appearance.brightness": (0.0, 1.0, "fraction"),
    "seeds.train": (0, 2**31 - 1, "seed"),
    "seeds.validation": (0, 2**31 - 1, "seed"),
    "seeds.dev": (0, 2**31 - 1, "seed"),
    "seeds.test": (0, 2**31 - 1, "seed"),
    "success.window": (0.01, 3600.0, "s"),
    "success.rms_cross_track": (1e-6, 10.0, "m"),
    "success.mad_omega": (1e-6, 100.0, "rad/s"),
    "success.damage_per_100m": (1e-6, 1e6, "plants per 100 m"),
    "field.n_rows": (1, 101, "rows"),
    "field.row_spacing": (0.2, 5.0, "m"),
    "field.row_length": (1.0, 5000.0, "m"),
    "field.curvature": (-MAX_CURVATURE, MAX_CURVATURE, "1/m"),
    "field.sine_amplitude": (0.0, 50.0, "m"),
    "field.sine_wavelength": (1.0, 1000.0, "m"),
    "field.plant_spacing": (0.02, 10.0, "m"),
    "field.plant_spacing_jitter": (0.0, 0.99, "fraction"),
    "field.gap_prob": (0.0, 0.99, "fraction"),
    "field.lateral_jitter": (0.0, 0.5, "m"),
    "field.plant_size": (0.01, 2.0, "m"),
    "field.plant_height": (0.01, 3.0, "m"),
    "field.size_variation": (0.0, 0.99, "fraction"),
    "field.weed_density": (0.0, 10.0, "weeds/m^2"),
    "field.weed_size": (0.005, 1.0, "m"),
    "field.terrain_roughness": (0.0, 1.0, "m"),
    "field.terrain_wavelength": (0.2, 100.0, "m"),
    "field.margin": (0.0, 50.0, "m"),
    "layout.headland": (0.5, 50.0, "m"),
    "layout.gap_length": (0.0, 10.0, "m"),
    "layout.gap_spacing": (0.5, 1000.0, "m"),
    "coverage.rows": (1, 101, "rows"),
    "coverage.damage_per_entry": (0, 10_000, "plants"),
    "coverage.entry_length": (0.0, 50.0, "m"),
    "coverage.turn_omega": (0.05, 10.0, "rad/s"),
    "coverage.boundary_margin": (0.0, 20.0, "m"),
}
#: The most plants (rows x row length / plant spacing) and weeds (density x field area)
#: a field may hold: each is a mesh instance and a collision body.
MAX_PLANTS = 200_000
MAX_WEEDS = 100_000
#: String keys with a fixed set of values (the Literal-typed keys name theirs too).
CHOICES: dict[str, tuple[str, ...]] = {"field.followed": FOLLOWED}
#: The scenario files' kind for :mod:`crowrow_env.config`: named files in
#: :data:`SCENARIO_DIR`, :data:`RANGES` and :data:`CHOICES`.
KIND = config.Kind("scenario", SCENARIO_DIR, RANGES, CHOICES)


@dataclass(frozen=True)
class Rates:
    """Loop rates (Hz): physics >= 200, control 100 (h = 0.01 s), camera 30."""

    physics_hz: int = 200
    control_hz: int = 100
    camera_hz: float = 30.0


@dataclass(frozen=True)
class Noise:
    """Feature noise (:mod:`crowrow_env.vision.sensing`): P moves by N(0, px) along its
    border (``mode: along_border``, the default) or in x_v and y_v each, off its border
    (``mode: isotropic``); theta_v turns by N(0, rad)."""

    px: float = 0.0
    rad: float = 0.0
    mode: Literal["along_border", "isotropic"] = "along_border"


@dataclass(frozen=True)
class Start:
    """Start pose relative to the followed row's start (m, rad), with uniform jitter:
    y in y +- jitter_y (m, +y to the row's left), theta in theta +- jitter_theta (rad).

    ``both_sides``: mirror the drawn start across the row (y -> -y, theta -> -theta)
    with probability 1/2. ``in_view``: redraw the start (at most 1000 times) until the
    true camera, on flat ground, sees the followed row.
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    jitter_y: float = 0.0
    jitter_theta: float = 0.0
    both_sides: bool = False
    in_view: bool = False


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


#: The names of a scenario's seed blocks (:class:`Seeds`), in the order of their ranges.
SEED_BLOCKS = ("train", "validation", "dev", "test")


@dataclass(frozen=True)
class Seeds:
    """Four disjoint inclusive seed blocks [lo, hi] of a scenario's fields.

    ``train``: training; ``validation``: checkpoint selection, early stopping and
    development looks; ``dev``: docs, tests and ``crowrow reproduce``; ``test``: the
    leaderboard's published results only.
    """

    train: tuple[int, int] = (0, 98_999)
    validation: tuple[int, int] = (99_000, 99_999)
    dev: tuple[int, int] = (1_000_000, 1_000_499)
    test: tuple[int, int] = (1_000_500, 1_000_999)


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
    #: a whole field (:mod:`crowrow_env.coverage`): headlands and gaps, and the rows to
    #: cover; both None for a row-following scenario
    layout: FieldLayout | None = None
    coverage: Coverage | None = None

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
        _check(self.start.jitter_y >= 0, "start.jitter_y", self.start.jitter_y, ">= 0 (m)")
        _check(self.start.jitter_theta >= 0, "start.jitter_theta", self.start.jitter_theta,
               ">= 0 (rad)")
        blocks = {b: getattr(self.seeds, b) for b in SEED_BLOCKS}
        for b, (lo, hi) in blocks.items():
            _check(lo <= hi, f"seeds.{b}", [lo, hi], "a range [lo, hi] with lo <= hi")
        names = list(blocks)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                (alo, ahi), (blo, bhi) = blocks[a], blocks[b]
                _check(ahi < blo or bhi < alo, f"seeds.{b}", [blo, bhi],
                       f"disjoint from seeds.{a} {[alo, ahi]}")
        _check(self.end_margin >= 0, "end_margin", self.end_margin, ">= 0")
        ok = self.success
        _check(ok.window > 0, "success.window", ok.window, "> 0 (s)")
        for key in ("rms_cross_track", "mad_omega", "damage_per_100m"):
            bound = getattr(ok, key)
            _check(bound is None or bound > 0, f"success.{key}", bound, "> 0, or null (off)")
        _check_field_size(self.field, "field")
        problem = coverage_problem(self)
        if problem is not None:
            raise ScenarioError(f"scenario key {problem[0]!r}: {problem[1]}")

    @property
    def control_dt(self) -> float:
        return 1.0 / self.rates.control_hz


def _check(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ScenarioError(f"scenario key {key!r}: bad value {value!r}; allowed: {allowed}")


def build(cls: type[_T], data: dict[str, Any], prefix: str = "") -> _T:
    """Instantiate record ``cls`` from ``data`` (:func:`crowrow_env.config.build` with the
    scenario's ranges), rejecting unknown keys by name."""
    return config.build(cls, data, KIND, prefix)


def _check_field_size(fc: FieldConfig, prefix: str) -> None:
    """Bound the plants and weeds of a field (:data:`MAX_PLANTS`, :data:`MAX_WEEDS`): a
    field of a million plants would not be built in minutes."""
    plants = fc.n_rows * fc.row_length / fc.plant_spacing
    if plants > MAX_PLANTS:
        raise ScenarioError(
            f"scenario key {prefix + '.' if prefix else ''}n_rows x row_length / "
            f"plant_spacing: {plants:.0f} plants; allowed: <= {MAX_PLANTS}")
    area = (fc.row_length + 2 * fc.margin) * ((fc.n_rows - 1) * fc.row_spacing + 2 * fc.margin)
    if fc.weed_density * area > MAX_WEEDS:
        raise ScenarioError(
            f"scenario key {prefix + '.' if prefix else ''}weed_density: "
            f"{fc.weed_density * area:.0f} weeds over {area:.0f} m^2; allowed: <= {MAX_WEEDS}")


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``configs/scenarios``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(scenario: str | Path | dict[str, Any] | Scenario,
                  overrides: dict[str, Any] | None = None) -> Scenario:
    """A validated :class:`Scenario` from a name, a YAML path, a mapping or a Scenario.

    A file may start from another scenario with ``extends: NAME`` (or a path relative to
    it) and give only the keys that differ (:func:`crowrow_env.config.load_file`).
    ``overrides`` (a nested mapping, e.g. ``{"v_d": 2.0, "field": {"gap_prob": 0.3}}``)
    is merged over the file before validation. Any bad input (an unknown name, a file
    that is missing, a folder, a FIFO, binary or malformed YAML, an alias or a key given
    twice, a value of the wrong type or out of :data:`RANGES`) raises
    :class:`ScenarioError`, naming the file and the key.
    """
    if overrides is not None and not isinstance(overrides, dict):
        raise ScenarioError(f"scenario_overrides must be a mapping (e.g. {{'v_d': 2.0}}), "
                            f"got {type(overrides).__name__} {overrides!r:.60}")
    if isinstance(scenario, Scenario) and not overrides:
        return scenario
    if isinstance(scenario, (str, Path)):
        path = config.resolve_path(scenario, KIND)
        return config.load_record(Scenario, path, KIND, defaults={"name": path.stem},
                                  overrides=overrides)
    if isinstance(scenario, Scenario):
        data: dict[str, Any] = dataclasses.asdict(scenario)
    elif isinstance(scenario, dict):
        data = dict(scenario)
    else:
        raise ScenarioError(f"scenario must be a name ({', '.join(available_scenarios())}), "
                            f"a .yaml path, a mapping or a Scenario; got "
                            f"{type(scenario).__name__} {scenario!r:.60}")
    return build(Scenario, config.merge(data, overrides) if overrides else data)
