"""The learnable ids: ``CropRowLearn-v1`` (scenario ``paper``) and ``CropRowLearn-Fast-v1``.

Each is the learning problem of the shipped line-feature agents as one registered id:
the env keywords of ``configs/agents/base/features.yaml`` (geometry features, PyBullet,
an omega action, the true camera off by up to 20%, ``split="train"``) with one of its
variants, under its ``wrappers``: one decision per camera frame (``ActionRepeat``),
actions in [-1, 1], scaled features, v_d and the previous action, 3 frames of history,
flattened (18 values). The stack is read from that file, the one definition that
``crowrow train`` applies to its envs and :class:`agents.policy.LearnedPolicy` replays on
the raw env, so an agent trained on the id runs through the same predictor.

So any Gymnasium learner (rl-zoo3 with its default hyperparameters, a CleanRL-style loop
on ``gymnasium.vector``) trains on the decision-rate, scaled problem rather than on the
raw 100 Hz env in pixels and rad/s::

    gymnasium.make("crowrow_env:CropRowLearn-v1")

Keywords are the env's, deep-merged over the defaults (``scenario_overrides={"duration":
5.0}`` keeps the miscalibration), plus ``train_wrappers``: wrapper specs on the raw env,
under the stack, for training-time faults (``[{"FeatureGlitches": {...}}]``, as
``configs/agents/ppo_features.yaml``'s ``train_wrappers``).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from crowrow_env import config as loader
from crowrow_env.scenario import CONFIG_DIR

#: The config whose env keywords, variants and wrappers the learnable ids are.
LEARN_CONFIG = CONFIG_DIR / "agents" / "base" / "features.yaml"
_KIND = loader.Kind("agent config", CONFIG_DIR / "agents")
ENTRY_POINT = "crowrow_env.learnable:make_learnable"

#: Each learnable id -> its scenario (a variant of :data:`LEARN_CONFIG`).
LEARN_IDS: dict[str, str] = {"CropRowLearn-v1": "paper", "CropRowLearn-Fast-v1": "fast"}


@functools.cache
def _problem() -> dict[str, Any]:
    return loader.load_file(LEARN_CONFIG, _KIND)


def learner_wrappers() -> list[Any]:
    """The wrapper specs of :data:`LEARN_CONFIG` (innermost first), a fresh copy."""
    return copy.deepcopy(list(_problem()["wrappers"]))


def learner_kwargs(scenario: str = "paper") -> dict[str, Any]:
    """The env keywords of the learnable problem on ``scenario``: the config's
    ``env_kwargs``, its variant of that scenario merged in (if it has one), and
    ``split="train"`` (as ``crowrow train`` forces)."""
    data = _problem()
    kw = loader.merge(data.get("env_kwargs") or {}, {"scenario": scenario})
    for variant in data.get("env_variants") or []:
        if variant.get("scenario") == scenario:
            kw = loader.merge(kw, variant)
    return {**kw, "split": "train"}


def make_learnable(scenario: str = "paper", train_wrappers: Sequence[Any] | None = None,
                   **kwargs: Any) -> gym.Env:
    """A learnable env: ``CropRowEnv(**learner_kwargs(scenario) deep-merged with kwargs)``,
    ``train_wrappers`` on it, then :func:`learner_wrappers`."""
    from crowrow_env.env import CropRowEnv
    from crowrow_env.wrapper_stack import apply_wrappers

    env: gym.Env = CropRowEnv(**loader.merge(learner_kwargs(scenario), kwargs))
    env = apply_wrappers(env, train_wrappers)
    return apply_wrappers(env, learner_wrappers())


def register_learnable() -> None:
    """Register every id in :data:`LEARN_IDS` (idempotent)."""
    for name, scenario in LEARN_IDS.items():
        if name not in gym.registry:
            gym.register(id=name, entry_point=ENTRY_POINT, kwargs={"scenario": scenario},
                         max_episode_steps=None)
