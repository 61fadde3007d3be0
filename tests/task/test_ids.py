"""Every registered id: a short random episode, close twice, same-seed replay; the grammar
of the versioned ids and the deprecation of the v0 ids."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the ids)
from crowrow_env.env import RGB_IMAGE_SIZE
from crowrow_env.registration import ENV_IDS, OBSERVATIONS, V0_IDS, env_id, v1_kwargs

STEPS = 40  # a short episode: more than one camera frame (every 3-4 control steps)


def _make(name: str, **kwargs: Any) -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make(f"crowrow_env:{name}", **kwargs)


@pytest.fixture(params=list(ENV_IDS))
def env(request: pytest.FixtureRequest) -> Iterator[gym.Env]:
    e = _make(request.param, image_size=(48, 36)) if "Perception" in request.param \
        else _make(request.param)
    yield e
    e.close()


def _flat(obs: Any) -> np.ndarray:
    """An observation as one array (a Dict observation's entries, by key, raveled)."""
    if isinstance(obs, dict):
        return np.concatenate([np.asarray(obs[k], float).ravel() for k in sorted(obs)])
    return np.asarray(obs).copy()


def _rollout(env: gym.Env, seed: int) -> list[Any]:
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [_flat(obs), info["pose"]]
    assert env.observation_space.contains(obs)
    for _ in range(STEPS):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert np.isfinite(reward)
        out += [_flat(obs), reward, info["pose"]]
        if term or trunc:
            break
    return out


def _equal(a: list[Any], b: list[Any]) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_every_id_runs_replays_and_closes_twice(env: gym.Env) -> None:
    first = _rollout(env, 11)
    assert _equal(_rollout(env, 11), first)  # same seed, same episode
    assert not _equal(_rollout(env, 12), first)
    env.close()
    env.close()  # a second close is harmless


@pytest.mark.parametrize(("args", "name"), [
    (("nominal", "Features"), "CropRow-Nominal-Features-v1"),
    (("paper", "Perception"), "CropRow-Paper-Perception-v1"),
    (("wide_start", "Tracked"), "CropRow-WideStart-Tracked-v1"),
    (("nominal", "Features", "kinematic"), "CropRow-Nominal-Features-Kinematic-v1"),
    (("field", "RGB"), "CropRow-Field-RGB-v1"),
])
def test_the_id_grammar(args: tuple, name: str) -> None:
    assert env_id(*args) == name


def test_the_grammar_rejects_unknown_parts() -> None:
    with pytest.raises(ValueError, match="obs='Pixels' is not one of"):
        env_id("nominal", "Pixels")
    with pytest.raises(ValueError, match="dynamics='mujoco' is not one of"):
        env_id("nominal", "Features", "mujoco")


def test_v1_ids_follow_the_grammar_and_cover_the_v0_configurations() -> None:
    v1 = [i for i in ENV_IDS if i.endswith("-v1")]
    assert len([i for i in v1 if "-Field" not in i]) == len(V0_IDS) == 6
    for name in v1:
        scenario, obs, *dyn = name.split("-")[1:-1]
        assert obs in OBSERVATIONS
        kwargs = ENV_IDS[name]
        assert env_id(kwargs["scenario"], obs, kwargs.get("dynamics", "pybullet")) == name
        assert kwargs == v1_kwargs(kwargs["scenario"], obs, kwargs.get("dynamics", "pybullet"))
    for target, old in V0_IDS.values():
        assert target in v1
        defaults = {"scenario": "nominal", "obs_type": "features",
                    "feature_source": "geometry", "dynamics": "pybullet"}
        kept = {k: v for k, v in old.items() if k != "image_size"}  # only RGB-v0 sets it
        assert {**defaults, **kept} == {**defaults, **ENV_IDS[target]}


@pytest.mark.parametrize("v0", list(V0_IDS))
def test_v0_ids_warn_naming_their_v1(v0: str) -> None:
    with pytest.warns(DeprecationWarning, match=rf"{v0} is deprecated.*use {V0_IDS[v0][0]}"):
        e = gym.make(f"crowrow_env:{v0}")
    e.close()


def test_v1_ids_do_not_warn() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        gym.make("crowrow_env:CropRow-Nominal-Features-v1").close()


def test_the_rgb_default_size_is_one_value() -> None:
    assert RGB_IMAGE_SIZE == (160, 120)
    v1 = _make("CropRow-Nominal-RGB-v1")
    v0 = _make("CropRowRGB-v0")
    assert v1.observation_space.shape == (120, 160, 3)
    assert v0.observation_space.shape == (84, 84, 3)  # v0 as it was
    v1.close(), v0.close()


def test_a_v0_id_is_its_v1_env() -> None:
    a, b = _make("CropRowKinematic-v0"), _make("CropRow-Nominal-Features-Kinematic-v1")
    assert _equal(_rollout(a, 3), _rollout(b, 3))
    a.close(), b.close()
