"""``baselines.predictor``: one rule for batching and ``episode_start`` in the baselines,
the learned policies and the pixels pipeline."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from numpy.typing import NDArray

import crowrow_env  # noqa: F401  (registers the ids)
from agents import PPOFeatures
from agents.pipeline import PerceptionRIBVS
from agents.policy import LearnedPolicy
from baselines import RIBVS, UVC
from baselines.controller import FeatureController
from baselines.predictor import EnvHandle, Predictor, episode_starts
from crowrow_env.handle import PolicyHandle
from crowrow_env.vision.camera import CameraModel

KIN = {"scenario": "paper", "dynamics": "kinematic", "feature_source": "geometry"}


class Counter(Predictor[list[float]]):
    """A predictor whose state counts its env's steps and whose action is that count."""

    def __init__(self) -> None:
        super().__init__()
        self.syncs = 0

    def split(self, observation: Any) -> tuple[list[Any], bool]:
        obs = np.asarray(observation, float)
        return ([obs], True) if obs.ndim == 1 else (list(obs), False)

    def new_state(self) -> list[float]:
        return [0.0]

    def act(self, observation: Any, state: list[float], deterministic: bool) -> NDArray[Any]:
        state[0] += 1.0
        return np.array([state[0]])

    def sync(self, handle: EnvHandle) -> None:
        self.syncs += 1


def test_the_rule_batches_and_starts_per_index() -> None:
    p = Counter()
    a, state = p.predict(np.zeros(2))
    assert state is None and a.shape == (1,) and a.dtype == np.float32 and a[0] == 1.0
    a, _ = p.predict(np.zeros((3, 2)))  # index 0 goes on, 1 and 2 are new
    assert a.shape == (3, 1) and a[:, 0].tolist() == [2.0, 1.0, 1.0]
    a, _ = p.predict(np.zeros((3, 2)), episode_start=np.array([False, True, False]))
    assert a[:, 0].tolist() == [3.0, 1.0, 2.0]  # only index 1 starts afresh
    a, _ = p.predict(np.zeros((3, 2)), episode_start=np.array([True]))  # one flag for all
    assert a[:, 0].tolist() == [1.0, 1.0, 1.0]
    with pytest.raises(ValueError, match=r"one flag per observation \(3\).*got 2"):
        p.predict(np.zeros((3, 2)), episode_start=np.array([True, False]))
    p.reset()
    assert p.predict(np.zeros((2, 2)))[0][:, 0].tolist() == [1.0, 1.0]
    assert episode_starts(None, 2).tolist() == [False, False]
    assert episode_starts(True, 2).tolist() == [True, True]


def test_a_bound_predictor_serves_one_env_and_syncs_on_starts() -> None:
    env = gym.make("crowrow_env:CropRow-Paper-Features-v1", **KIN)
    p = Counter()
    p.bind(env.unwrapped.policy_handle())
    p.predict(np.zeros(2))
    assert p.syncs == 1  # the first call after binding
    p.predict(np.zeros(2), episode_start=np.array([False]))
    assert p.syncs == 1
    p.predict(np.zeros(2), episode_start=np.array([True]))
    assert p.syncs == 2
    p.reset()
    p.predict(np.zeros(2), episode_start=np.array([False]))
    assert p.syncs == 3  # re-read after reset
    with pytest.raises(ValueError, match="one observation per call, got a batch of 2"):
        p.predict(np.zeros((2, 2)))
    env.close()


def test_every_policy_kind_is_on_the_base() -> None:
    for cls in (FeatureController, RIBVS, UVC, PerceptionRIBVS, LearnedPolicy, PPOFeatures):
        assert issubclass(cls, Predictor)


def _frames(seed: int, n: int) -> list[NDArray[np.uint8]]:
    env = gym.make("crowrow_env:CropRow-Nominal-RGB-v1", dynamics="kinematic",
                   obs_type="rgb", image_size=(96, 72))
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n - 1):
        obs, *_ = env.step(np.array([0.2], np.float32))
        out.append(obs)
    env.close()
    return out


def test_the_pipeline_keeps_one_track_per_env() -> None:
    """A batch of two envs' images gives each env the actions of a pipeline of its own,
    and a start flag on env 1 only restarts env 1 (the pipeline used to read only the
    first flag)."""
    a, b = _frames(1, 12), _frames(7, 12)
    kw: dict[str, Any] = {"camera": CameraModel(), "image_size": (96, 72)}
    batched = PerceptionRIBVS(**kw)
    alone = [PerceptionRIBVS(**kw), PerceptionRIBVS(**kw)]
    for t in range(12):
        start = np.array([t == 0, t in (0, 6)])
        got, _ = batched.predict(np.stack([a[t], b[t]]), None, start, True)
        want = [alone[i].predict(img, None, np.array([start[i]]), True)[0]
                for i, img in enumerate((a[t], b[t]))]
        np.testing.assert_array_equal(got, np.stack(want))
    assert got.shape == (2, 1)
    assert not np.array_equal(got[0], got[1])  # the two envs' tracks differ


def test_a_learned_policy_keeps_one_replay_per_env() -> None:
    env = gym.make("crowrow_env:CropRow-Paper-Features-v1", **KIN)
    obs0, _ = env.reset(seed=3)
    obs1, _ = env.reset(seed=4)
    handle = PolicyHandle.of(env)
    batched = PPOFeatures(PPOFeatures.default_checkpoint, handle)
    alone = [PPOFeatures(PPOFeatures.default_checkpoint, handle) for _ in range(2)]
    batch = np.stack([obs0, obs1])
    for t in range(6):
        start = np.array([t == 0, t in (0, 4)])
        batch = batch + np.float32(t)  # new observations every step
        got, _ = batched.predict(batch, None, start, True)
        want = [alone[i].predict(batch[i], None, np.array([start[i]]), True)[0]
                for i in range(2)]
        np.testing.assert_array_equal(got, np.stack(want))
    assert got.shape == (2, 1)
    env.close()
