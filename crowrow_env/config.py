"""One typed loader for the YAML configs: scenarios, agent configs, leaderboard configs.

A config file is read into a frozen dataclass (its *record*) by :func:`load_record`:

* the file is read safely (:func:`read_yaml`): a regular UTF-8 file of at most
  :data:`MAX_FILE_BYTES`, YAML 1.2 numbers (``1e9`` is a float), no aliases (so no
  "billion laughs" expansion), no key given twice in one mapping, nesting at most
  :data:`MAX_DEPTH` deep;
* ``extends: NAME`` (or a path relative to the file) inherits another file of the same
  kind: its mapping is merged under this one (:func:`merge`: nested mappings merged key by
  key, every other value replaced), so a file says only what differs;
* :func:`build` converts the mapping to the record by the record's type hints: nested
  records, ``Literal`` choices, ``bool``, ``int``, ``float`` (finite, in the kind's range
  table), ``str``, ``tuple``, ``list``, ``dict`` and optional (``X | None``) values; an
  unknown key, a missing required key, a wrong type or a value out of range is a
  :class:`ConfigError`, one line naming the file, the key path and what is allowed.

A :class:`Kind` names a family of files (``scenario``, ``agent config``, ``leaderboard
config``), the folder its named files live in, and its range and choice tables.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import stat
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")

#: The largest config file read (bytes): configs are a few kB.
MAX_FILE_BYTES = 1 << 20
#: The deepest nesting of mappings and lists in a config file.
MAX_DEPTH = 64
#: The longest ``extends:`` chain.
MAX_EXTENDS = 16


class ConfigError(ValueError):
    """A config file or mapping is invalid; the message names the file (where there is
    one), the key path, and the allowed values or range."""


@dataclass(frozen=True)
class Kind:
    """A family of config files.

    Attributes:
        name: how messages name it (``"scenario"``: "scenario key 'v_d' ...").
        folder: where the files named without a path live (``extends: paper``).
        ranges: ``key path: (lo, hi, unit)`` of its numbers, both ends included.
        choices: ``key path: allowed strings`` of its ``str`` keys.
    """

    name: str
    folder: Path | None = None
    ranges: Mapping[str, tuple[float, float, str]] = dataclasses.field(default_factory=dict)
    choices: Mapping[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)

    def error(self, key: str, message: str) -> ConfigError:
        """``<kind> key '<key>': <message>``."""
        return ConfigError(f"{self.name} key {key!r}: {message}")


# ------------------------------------------------------------------------- reading YAML
class _Loader(yaml.SafeLoader):  # type: ignore[misc]  # where PyYAML has no stubs
    """``yaml.SafeLoader`` reading ``1e9`` and ``-2.5E-3`` as floats (YAML 1.2), refusing
    aliases and duplicate keys, and bounding the nesting depth."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.constructor.ConstructorError(
                None, None, "aliases (*name) are not allowed in a config", mark)
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.constructor.ConstructorError(
                    None, None, f"nested more than {MAX_DEPTH} levels deep",
                    self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, typing.Hashable) and key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} is given twice in one mapping",
                    key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))

_NOT_A_FILE = ((stat.S_ISDIR, "is a folder"), (stat.S_ISFIFO, "is a FIFO (named pipe)"),
               (stat.S_ISSOCK, "is a socket"), (stat.S_ISCHR, "is a character device"),
               (stat.S_ISBLK, "is a block device"))


def check_file(path: Path, kind: Kind) -> None:
    """A ConfigError unless ``path`` is a regular file (never opened otherwise: opening a
    FIFO would wait for a writer)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ConfigError(f"{kind.name} file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"{kind.name} file {path}: cannot be read "
                          f"({exc.strerror or exc})") from exc
    for test, what in _NOT_A_FILE:
        if test(mode):
            raise ConfigError(f"{kind.name} file {path}: {what}, not a YAML file")


def read_yaml(path: Path, kind: Kind) -> dict[str, Any]:
    """The mapping in YAML file ``path``, or a ConfigError naming the file (and the line,
    for malformed YAML). An empty file is an empty mapping."""
    check_file(path, kind)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{kind.name} file {path}: cannot be read "
                          f"({exc.strerror or exc})") from exc
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(f"{kind.name} file {path}: larger than {MAX_FILE_BYTES} bytes; "
                          f"expected a YAML config")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{kind.name} file {path}: not a UTF-8 text file "
                          f"(byte {exc.start}); expected YAML") from exc
    try:
        loaded = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{kind.name} file {path}: malformed YAML{where}: {problem}") \
            from exc
    except RecursionError as exc:  # a parser limit below MAX_DEPTH: still one line
        raise ConfigError(f"{kind.name} file {path}: nested too deeply") from exc
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{kind.name} file {path} must hold a mapping of {kind.name} "
                          f"keys, got {type(loaded).__name__}")
    return loaded


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` merged in: nested mappings merged key by key, every other
    value (lists included) replaced; neither input is modified."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve_path(name: str | Path, kind: Kind, relative_to: Path | None = None) -> Path:
    """The file of ``name``: a path (``.yaml``/``.yml``, relative to ``relative_to``'s
    folder where given), or a name in ``kind.folder``."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml"):
        return path if relative_to is None or path.is_absolute() \
            else relative_to.parent / path
    named = kind.folder / f"{name}.yaml" if kind.folder is not None else None
    if not str(name) or named is None or not named.is_file():
        available = sorted(p.stem for p in kind.folder.glob("*.yaml")) if kind.folder else []
        raise ConfigError(f"unknown {kind.name} {str(name)!r}; available: {available} "
                          f"(or a path to a .yaml file)")
    return named


def load_file(path: Path, kind: Kind, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The mapping of config file ``path`` with its ``extends:`` chain merged in."""
    return extend(read_yaml(path, kind), kind, path, _chain)


def extend(data: Mapping[str, Any], kind: Kind, origin: Path | None = None,
           _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """``data`` merged over the file its ``extends:`` names (recursively), without the
    ``extends`` key. The file is a name in ``kind.folder`` or a ``.yaml`` path relative
    to ``origin``'s folder (to ``kind.folder`` for a mapping with no file)."""
    data = dict(data)
    if "extends" not in data:
        return data
    parent = data.pop("extends")
    where = f"{kind.name} file {origin}: " if origin is not None else ""
    if not isinstance(parent, str) or not parent:
        raise ConfigError(f"{where}{kind.name} key 'extends' must be the name or path of "
                          f"another {kind.name} file, got {parent!r}")
    base = origin if origin is not None else (
        kind.folder / "_" if kind.folder is not None else None)
    try:
        parent_path = resolve_path(parent, kind, relative_to=base)
        check_file(parent_path, kind)
    except ConfigError as exc:
        raise ConfigError(f"{where}{kind.name} key 'extends': {exc}") from exc
    chain = (*_chain, origin.resolve()) if origin is not None else _chain
    if parent_path.resolve() in chain:
        raise ConfigError(f"{where}{kind.name} key 'extends' makes a cycle: "
                          f"{' -> '.join(p.name for p in (*chain, parent_path))}")
    if len(chain) > MAX_EXTENDS:
        raise ConfigError(f"{where}more than {MAX_EXTENDS} files in its 'extends' chain")
    return merge(load_file(parent_path, kind, chain), data)


def load_record(cls: type[T], path: Path, kind: Kind, defaults: Mapping[str, Any] | None = None,
                overrides: Mapping[str, Any] | None = None) -> T:
    """Record ``cls`` from file ``path`` (``extends:`` resolved), ``defaults`` under it and
    ``overrides`` over it; a ConfigError names the file."""
    data = load_file(path, kind)
    if defaults:
        data = merge(defaults, data)
    if overrides:
        data = merge(data, overrides)
    try:
        return build(cls, data, kind)
    except ConfigError as exc:
        raise ConfigError(f"{kind.name} file {path}: {exc}") from exc


# ------------------------------------------------------------------------- to records
def build(cls: type[T], data: Any, kind: Kind, prefix: str = "") -> T:
    """Record ``cls`` (a dataclass) from mapping ``data``, every key converted by its
    type hint (see the module docstring); unknown keys are rejected by name."""
    if not isinstance(data, dict):
        raise ConfigError(f"{kind.name}{' key ' + repr(prefix) if prefix else ''} must be "
                          f"a mapping, got {type(data).__name__} {data!r:.60}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(typing.cast(Any, cls)) if f.init]
    names = [f.name for f in fields]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            raise ConfigError(f"unknown {kind.name} key {full!r}; allowed keys"
                              f"{' under ' + repr(prefix) if prefix else ''}: {names}")
        kwargs[key] = convert(hints[key], value, kind, full)
    for f in fields:
        if (f.name not in kwargs and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING):
            raise kind.error(f"{prefix}.{f.name}" if prefix else f.name, "required")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError, ArithmeticError) as exc:  # a record names its field
        raise kind.error(prefix or cls.__name__, str(exc)) from exc


def convert(tp: Any, value: Any, kind: Kind, key: str) -> Any:
    """``value`` converted to the annotated type ``tp``, or a ConfigError naming ``key``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{kind.name} key {key!r} must be a mapping, got {value!r}")
        return build(typing.cast(Any, tp), value, kind, key)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            if (isinstance(value, dict) and dataclasses.is_dataclass(args[0])
                    and "name" in {f.name for f in dataclasses.fields(args[0])}):
                # a mapping ``name: record`` for a tuple of named records
                return tuple(convert(args[0], {"name": n, **v} if isinstance(v, dict) else v,
                                     kind, f"{key}.{n}") for n, v in value.items())
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"{kind.name} key {key!r} must be a list, got {value!r}")
            return tuple(convert(args[0], v, kind, f"{key}[{i}]") for i, v in enumerate(value))
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * len(args)  # a number for a pair: [x, x]
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{kind.name} key {key!r} must be a list of {len(args)}, "
                              f"got {value!r}")
        return tuple(convert(a, v, kind, key) for a, v in zip(args, value))
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{kind.name} key {key!r} must be a list, got {value!r}")
        return [convert(args[0] if args else Any, v, kind, f"{key}[{i}]")
                for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{kind.name} key {key!r} must be a mapping, got {value!r}")
        sub = args[1] if args else Any
        return {k: convert(sub, v, kind, f"{key}.{k}") for k, v in value.items()}
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{kind.name} key {key!r}: bad value {value!r}; "
                              f"allowed: {list(args)}")
        return value
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        if value is None and len(rest) < len(args):
            return None  # an optional key set to null
        if len(rest) == 1:
            return convert(rest[0], value, kind, key)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{kind.name} key {key!r} must be true/false, got {value!r}")
        return value
    if tp in (int, float):
        return _number(tp, value, kind, key)
    if tp is str:
        choices = kind.choices.get(key)
        allowed = f"; allowed: {list(choices)}" if choices else ""
        if not isinstance(value, str):
            raise ConfigError(f"{kind.name} key {key!r} must be a string{allowed}, "
                              f"got {value!r}")
        if choices and value not in choices:
            raise ConfigError(f"{kind.name} key {key!r}: bad value {value!r}{allowed}")
        return value
    return value


def _number(tp: type, value: Any, kind: Kind, key: str) -> int | float:
    rng = kind.ranges.get(key)
    where = f" in [{rng[0]:g}, {rng[1]:g}] {rng[2]}" if rng else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{kind.name} key {key!r} must be a number{where}, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{kind.name} key {key!r} must be finite{where}, got {value!r}")
    if tp is int and int(value) != value:
        raise ConfigError(f"{kind.name} key {key!r} must be an integer{where}, got {value!r}")
    if rng and not rng[0] <= value <= rng[1]:
        raise ConfigError(f"{kind.name} key {key!r}: {value!r} is out of range; "
                          f"allowed:{where}")
    return tp(value)  # type: ignore[no-any-return]  # tp is int or float


# ------------------------------------------------------------------------- env keywords
#: The env keywords with a fixed set of values, and the ``crowrow_env.env`` constant
#: that lists them (read at check time, so the env's tables stay the one source).
ENV_CHOICES = {"obs_type": "OBS_TYPES", "feature_source": "FEATURE_SOURCES",
               "action_type": "ACTION_TYPES", "dynamics": "DYNAMICS", "split": "SPLITS",
               "task": "TASKS"}


def check_env_kwargs(kwargs: Mapping[str, Any], kind: Kind, key: str,
                     allowed: tuple[str, ...] | None = None) -> None:
    """ConfigError unless ``kwargs`` are keywords of ``CropRowEnv`` (or of ``allowed``)
    with valid values: the choices of :data:`ENV_CHOICES`, an ``image_size`` of two
    integers in [8, MAX_IMAGE_SIDE], and a scenario (with its overrides) that loads. No
    env is built."""
    import inspect

    from crowrow_env import env as env_module
    from crowrow_env.scenario import load_scenario

    signature = inspect.signature(env_module.CropRowEnv.__init__).parameters
    params = [p for p in signature if p != "self"]
    names = list(allowed) if allowed is not None else params
    for k, v in kwargs.items():
        if k not in names:
            raise kind.error(f"{key}.{k}", f"not a keyword of the env; allowed: {names}")
        table = getattr(env_module, ENV_CHOICES.get(k, ""), None)
        if table is not None and v not in table:
            raise kind.error(f"{key}.{k}", f"bad value {v!r}; allowed: {list(table)}")
    if "image_size" in kwargs and kwargs["image_size"] is not None:
        side = getattr(env_module, "MAX_IMAGE_SIDE", 4096)
        size = kwargs["image_size"]
        if (not isinstance(size, (list, tuple)) or len(size) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and 8 <= v <= side
                           for v in size)):
            raise kind.error(f"{key}.image_size",
                             f"must be [W, H], integers in [8, {side}], got {size!r}")
    if "scenario" in kwargs or "scenario_overrides" in kwargs:
        try:
            load_scenario(kwargs.get("scenario", signature["scenario"].default),
                          kwargs.get("scenario_overrides"))
        except ValueError as exc:
            raise kind.error(f"{key}.scenario", str(exc)) from exc
