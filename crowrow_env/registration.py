"""Gymnasium registration of the versioned ids, ``CropRow-{Scenario}-{Obs}[-{Dynamics}]-v1``.

The grammar (:func:`env_id`):

* ``{Scenario}``: the scenario's name in CamelCase (``nominal`` -> ``Nominal``,
  ``wide_start`` -> ``WideStart``);
* ``{Obs}``: what the policy observes, one of :data:`OBSERVATIONS`: ``Features``
  (geometry features), ``Perception`` (features detected in the rendered image, frame by
  frame), ``Tracked`` (those features through the row tracker), ``RGB`` (the camera
  image, :data:`crowrow_env.env.RGB_IMAGE_SIZE`) or ``Dict`` (geometry features and the
  image);
* ``[-{Dynamics}]``: absent for PyBullet (the default), ``Kinematic`` for the kinematic
  model;
* ``-v1``: the version: the reward of :mod:`crowrow_env.rewards` and the success rule of
  :mod:`crowrow_env.row_task` (forward progress included). A change to either is a new
  version.

Every id takes every :class:`~crowrow_env.env.CropRowEnv` keyword; an id only sets the
defaults. The ``-v0`` ids of the previous naming stay registered for one release: each
makes the env of its v1 id with the v0 defaults (``CropRowRGB-v0`` renders 84x84) and
emits a ``DeprecationWarning`` naming its v1 id (:data:`V0_IDS`).

Beside them, :func:`register_envs` registers the learnable ids (``CropRowLearn-v1``,
``CropRowLearn-Fast-v1``, :mod:`crowrow_env.learnable`): the shipped feature agents'
wrapper stack on the raw env, not in :data:`ENV_IDS` (a config's ``env_id`` names a raw
env and stacks its own wrappers).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym

ENTRY_POINT = "crowrow_env.env:CropRowEnv"
VERSION = 1

#: The ``{Obs}`` part of an id -> its keywords.
OBSERVATIONS: dict[str, dict[str, str]] = {
    "Features": {"obs_type": "features", "feature_source": "geometry"},
    "Perception": {"obs_type": "features", "feature_source": "perception"},
    "Tracked": {"obs_type": "features", "feature_source": "tracked"},
    "RGB": {"obs_type": "rgb"},
    "Dict": {"obs_type": "dict"},
}
#: The whole-field scenarios (docs/field.md): their ids run ``task="field"``, and their
#: ``{Obs}`` parts add the wheel odometry and the row-end flag
#: (:mod:`crowrow_env.field_observations`): ``Features``, ``Perception`` and ``Tracked``
#: observe ``field_features`` from their source, ``RGB`` observes ``field_rgb``.
FIELD_SCENARIOS = ("field", "field_gaps")
FIELD_OBSERVATIONS: dict[str, dict[str, str]] = {
    "Features": {"obs_type": "field_features", "feature_source": "geometry"},
    "Perception": {"obs_type": "field_features", "feature_source": "perception"},
    "Tracked": {"obs_type": "field_features", "feature_source": "tracked"},
    "RGB": {"obs_type": "field_rgb"},
}
#: The ``[-{Dynamics}]`` part of an id -> the ``dynamics`` keyword ("" for PyBullet).
DYNAMICS_PARTS: dict[str, str] = {"": "pybullet", "Kinematic": "kinematic"}


def env_id(scenario: str, obs: str, dynamics: str = "pybullet") -> str:
    """The versioned id of ``scenario`` (a name), ``obs`` (a key of :data:`OBSERVATIONS`)
    and ``dynamics`` (a ``dynamics`` keyword value), by the module's grammar."""
    if obs not in OBSERVATIONS:
        raise ValueError(f"obs={obs!r} is not one of {list(OBSERVATIONS)}")
    part = {v: k for k, v in DYNAMICS_PARTS.items()}.get(dynamics)
    if part is None:
        raise ValueError(f"dynamics={dynamics!r} is not one of {list(DYNAMICS_PARTS.values())}")
    name = "".join(w.capitalize() for w in scenario.split("_"))
    return "-".join(["CropRow", name, obs, *([part] if part else []), f"v{VERSION}"])


def v1_kwargs(scenario: str, obs: str, dynamics: str = "pybullet") -> dict[str, Any]:
    """The default keywords of :func:`env_id` ``(scenario, obs, dynamics)``."""
    if scenario in FIELD_SCENARIOS:
        return {"scenario": scenario, "task": "field", **FIELD_OBSERVATIONS[obs],
                **({} if dynamics == "pybullet" else {"dynamics": dynamics})}
    return {"scenario": scenario, **OBSERVATIONS[obs],
            **({} if dynamics == "pybullet" else {"dynamics": dynamics})}


#: The registered versioned ids: (scenario, obs, dynamics) of each.
V1: tuple[tuple[str, str, str], ...] = (
    ("nominal", "Features", "pybullet"),
    ("paper", "Features", "pybullet"),
    ("paper", "Perception", "pybullet"),
    ("curved", "Features", "pybullet"),
    ("nominal", "Features", "kinematic"),
    ("nominal", "RGB", "pybullet"),
    ("field", "Features", "pybullet"),
    ("field", "Perception", "pybullet"),
    ("field", "RGB", "pybullet"),
    ("field_gaps", "Features", "pybullet"),
    ("field_gaps", "Perception", "pybullet"),
)
#: Each deprecated v0 id -> (its v1 id, its own default keywords, kept as they were).
V0_IDS: dict[str, tuple[str, dict[str, Any]]] = {
    "CropRow-v0": ("CropRow-Nominal-Features-v1", {}),
    "CropRowPaper-v0": ("CropRow-Paper-Features-v1", {"scenario": "paper"}),
    "CropRowPaperPerception-v0": ("CropRow-Paper-Perception-v1",
                                  {"scenario": "paper", "feature_source": "perception"}),
    "CropRowCurved-v0": ("CropRow-Curved-Features-v1", {"scenario": "curved"}),
    "CropRowKinematic-v0": ("CropRow-Nominal-Features-Kinematic-v1",
                            {"scenario": "nominal", "dynamics": "kinematic"}),
    "CropRowRGB-v0": ("CropRow-Nominal-RGB-v1",
                      {"scenario": "nominal", "obs_type": "rgb", "image_size": (84, 84)}),
}
#: Every registered id -> its default keyword arguments (v1 first, then the v0 ids).
ENV_IDS: dict[str, dict[str, Any]] = {
    **{env_id(*k): v1_kwargs(*k) for k in V1},
    **{v0: kwargs for v0, (_, kwargs) in V0_IDS.items()},
}


def _entry_name(v0: str) -> str:
    return "make_" + v0.replace("-", "_")


def _deprecated(v0: str, v1: str, defaults: dict[str, Any]) -> Callable[..., Any]:
    size = defaults.get("image_size")
    extra = f" with image_size={size}" if size else ""

    def make(**kwargs: Any) -> Any:
        from crowrow_env.env import CropRowEnv

        warnings.warn(f"{v0} is deprecated and will be removed in the next release; use "
                      f"{v1}{extra}", DeprecationWarning, stacklevel=3)
        return CropRowEnv(**kwargs)

    make.__name__ = make.__qualname__ = _entry_name(v0)
    make.__doc__ = f"Make the deprecated {v0} (warns; use {v1})."
    return make


for _v0, (_v1, _kw) in V0_IDS.items():  # one entry point per v0 id, importable by name
    globals()[_entry_name(_v0)] = _deprecated(_v0, _v1, _kw)


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` and the learnable ids of
    :mod:`crowrow_env.learnable` (idempotent)."""
    from crowrow_env.learnable import register_learnable

    for name, kwargs in ENV_IDS.items():
        if name in gym.registry:
            continue
        entry = f"{__name__}:{_entry_name(name)}" if name in V0_IDS else ENTRY_POINT
        gym.register(id=name, entry_point=entry, kwargs=dict(kwargs), max_episode_steps=None)
    register_learnable()
