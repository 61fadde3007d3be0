"""A wrapper stack from its YAML form: a list of ``{"module:Class": kwargs}`` mappings or
bare names (``configs/agents/*.yaml``), resolved in :data:`WRAPPER_MODULES`, so a
learned policy's predictor replays the very same wrapper objects on the raw env."""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

#: Where bare wrapper names in :func:`apply_wrappers` are looked up, in order.
WRAPPER_MODULES = ("crowrow_env.wrappers", "gymnasium.wrappers")


def resolve_wrapper(name: str) -> type[gym.Wrapper]:
    """The wrapper class named ``"module:Class"`` or a bare ``Class`` of
    :data:`WRAPPER_MODULES`; ValueError naming it otherwise."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a wrapper name must be a non-empty string, got {name!r}")
    if ":" in name:
        module_name, _, attr = name.partition(":")
        candidates = [(module_name, attr)]
    else:
        candidates = [(m, name) for m in WRAPPER_MODULES]
    for module_name, attr in candidates:
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ValueError(f"wrapper {name!r}: cannot import {module_name!r}: {exc}") from exc
        cls = getattr(module, attr, None)
        if cls is not None:
            if not (isinstance(cls, type) and issubclass(cls, gym.Wrapper)):
                raise ValueError(f"wrapper {name!r} is not a gymnasium.Wrapper subclass")
            return cls
    raise ValueError(f"unknown wrapper {name!r} (looked in {[m for m, _ in candidates]})")


def wrapper_specs(specs: Sequence[Any] | None) -> list[tuple[str, dict[str, Any]]]:
    """Normalise a wrapper list: each item a name or a one-key mapping
    ``{name: kwargs}`` (kwargs a mapping or null). ValueError for any other shape."""
    out: list[tuple[str, dict[str, Any]]] = []
    for i, item in enumerate(specs or []):
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, Mapping) and len(item) == 1:
            (name, kwargs), = item.items()
            if kwargs is None:
                kwargs = {}
            if not isinstance(kwargs, Mapping):
                raise ValueError(f"wrappers[{i}] ({name!r}): its arguments must be a mapping, "
                                 f"got {kwargs!r}")
            out.append((str(name), dict(kwargs)))
        else:
            raise ValueError(f"wrappers[{i}] must be a name or a one-key mapping "
                             f"{{name: {{kwargs}}}}, got {item!r}")
    return out


def apply_wrappers(env: gym.Env, specs: Sequence[Any] | None) -> gym.Env:
    """``env`` wrapped by each spec in turn (the first is innermost). A list argument
    (YAML has no tuples) is passed as a tuple, e.g. ``ResizeObservation: {shape: [60, 80]}``."""
    for name, kwargs in wrapper_specs(specs):
        cls = resolve_wrapper(name)
        kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
        try:
            env = cls(env, **kwargs)
        except TypeError as exc:
            raise ValueError(f"wrapper {name!r}: bad arguments {kwargs!r}: {exc}") from exc
    return env
