"""``agents.policy``: checkpoints that are truncated or whose metadata points outside
their folder are refused naming the path; a learned policy built by ``from_env``
pickles with cloudpickle (as Ray and SubprocVecEnv ship it) and acts the same after."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the ids)
from agents import PPOFeatures
from agents.policy import load_checkpoint
from baselines import RIBVS

SRC = PPOFeatures.default_checkpoint  # run 0 of the shipped run set
KIN = {"scenario": "paper", "dynamics": "kinematic", "feature_source": "geometry",
       "scenario_overrides": {"duration": 0.5}}


def _copy(tmp: Path, name: str, meta_edit: dict | None = None) -> Path:
    """The shipped PPOFeatures checkpoint copied to ``tmp/name.zip`` with its statistics,
    its metadata changed by ``meta_edit``."""
    dest = tmp / f"{name}.zip"
    shutil.copy(SRC, dest)
    meta = json.loads(SRC.with_suffix(".json").read_text())
    shutil.copy(SRC.parent / meta["vecnormalize"], tmp / meta["vecnormalize"])
    meta.update(meta_edit or {})
    dest.with_suffix(".json").write_text(json.dumps(meta))
    return dest


@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_a_truncated_checkpoint_is_a_value_error_naming_it(tmp_path: Path,
                                                           fraction: float) -> None:
    path = _copy(tmp_path, "cut")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(ValueError, match=r"cut.zip: not a readable SB3 PPO checkpoint"):
        load_checkpoint(path)


@pytest.mark.parametrize("value", [5, ["a.pkl"], {"path": "a.pkl"}, 1.5])
def test_a_vecnormalize_that_is_no_file_name_is_refused(tmp_path: Path, value: object) -> None:
    path = _copy(tmp_path, "odd", {"vecnormalize": value})
    with pytest.raises(ValueError, match=r"odd.zip: metadata odd.json: vecnormalize must "
                                         r"be a file name beside the checkpoint"):
        load_checkpoint(path)


def test_a_vecnormalize_outside_the_folder_is_never_opened(tmp_path: Path) -> None:
    inner = tmp_path / "ckpt"
    inner.mkdir()
    meta = json.loads(SRC.with_suffix(".json").read_text())
    outside = tmp_path / "evil.pkl"
    outside.write_bytes(b"\x80\x04 not a pickle that may be opened")
    for name in ("../evil.pkl", str(outside)):
        path = _copy(inner, "escape", {"vecnormalize": name})
        with pytest.raises(ValueError, match=r"escape.zip: metadata escape.json: its "
                                             r"vecnormalize file .*evil.pkl lies outside "
                                             r"the checkpoint's folder"):
            load_checkpoint(path)
    link = inner / "link.pkl"
    link.symlink_to(outside)
    path = _copy(inner, "linked", {"vecnormalize": "link.pkl"})
    with pytest.raises(ValueError, match="lies outside the checkpoint's folder"):
        load_checkpoint(path)
    missing = _copy(inner, "missing", {"vecnormalize": "gone.pkl"})
    with pytest.raises(ValueError, match=r"missing.zip: its VecNormalize statistics .*gone.pkl"):
        load_checkpoint(missing)
    assert meta["vecnormalize"]  # the shipped one does normalise: the tests load it


def _actions(pol: object, env: gym.Env, n: int = 20) -> np.ndarray:
    obs, _ = env.reset(seed=7)
    out, start = [], True
    for _ in range(n):
        a, _ = pol.predict(obs, None, np.array([start]), True)  # type: ignore[attr-defined]
        start = False
        out.append(a)
        obs, *_ = env.step(a)
    return np.array(out)


def test_a_learned_policy_from_env_pickles_like_the_baselines() -> None:
    """Mid-episode too: the copy goes on from the same per-env state."""
    dumps = cloudpickle.dumps
    env = gym.make("crowrow_env:CropRow-Paper-Features-v1", **KIN)
    env.reset(seed=7)
    for pol in (PPOFeatures.from_env(env), RIBVS.from_env(env)):
        want = _actions(pol, env)
        copy = pickle.loads(dumps(pol))
        again = pickle.loads(dumps(copy))  # an unpickled policy pickles again
        np.testing.assert_array_equal(_actions(copy, env), want)
        np.testing.assert_array_equal(_actions(again, env), want)
        obs, _ = env.reset(seed=8)
        pol.predict(obs, None, np.array([True]), True)
        mid = pickle.loads(dumps(pol))
        for _ in range(5):
            a, _ = pol.predict(obs, None, np.array([False]), True)
            b, _ = mid.predict(obs, None, np.array([False]), True)
            np.testing.assert_array_equal(a, b)
            obs, *_ = env.step(a)
    env.close()


@pytest.mark.parametrize("name", ["PPOFeatures", "PPOGeneralist", "SACFeatures",
                                  "TQCFeatures", "PPOPixels"])
def test_the_greedy_action_is_sb3s_deterministic_predict_bit_for_bit(name: str) -> None:
    import agents
    from agents.policy import greedy_action

    cls = getattr(agents, name)
    model, _, _ = load_checkpoint(cls.checkpoints()[0])
    space = model.observation_space
    space.seed(0)
    for _ in range(20):
        obs = space.sample()
        want, _ = model.predict(obs, deterministic=True)
        got = greedy_action(model.policy, obs)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert np.array_equal(got, want)
        batch = np.stack([obs, space.sample()])
        assert np.array_equal(greedy_action(model.policy, batch),
                              model.predict(batch, deterministic=True)[0])
