"""The learnable ids (``CropRowLearn-v1``, ``CropRowLearn-Fast-v1``) are the feature
configs' problem: the same observations as ``crowrow train``'s env stack on the same seed,
and the same observations as a config-trained checkpoint's predictor replays on the raw env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents.policy as policy_module
import crowrow_env  # noqa: F401  (registers the ids)
from agents.config import load_config
from agents.policy import CHECKPOINT_DIR, LearnedPolicy, load_checkpoint
from agents.training import make_env
from crowrow_env.env import CropRowEnv
from crowrow_env.learnable import LEARN_IDS, learner_kwargs, learner_wrappers

DECISIONS = 250


def _steer(obs: np.ndarray) -> np.ndarray:
    """A proportional law on the newest scaled features (x_v, theta_v): it follows the
    row long enough for the detector faults to fire."""
    x, theta = float(obs[-6]), float(obs[-4])
    return np.array([np.clip(-0.8 * x - 1.2 * theta, -1.0, 1.0)], np.float32)


def _rollout(env: gym.Env, seed: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(DECISIONS):
        obs, _, term, trunc, _ = env.step(_steer(obs))
        out.append(obs)
        if term or trunc:
            break
    return out


@pytest.mark.parametrize(("name", "rank"), [("CropRowLearn-v1", 0), ("CropRowLearn-Fast-v1", 1)])
def test_the_id_observes_what_the_configs_stack_observes(name: str, rank: int) -> None:
    cfg = load_config("ppo_features")
    assert LEARN_IDS[name] == cfg.env_kwargs_for(rank)["scenario"]
    assert learner_wrappers() == cfg.wrappers == load_config("sac_features").wrappers
    seed = 8  # a fault fires in its first 250 decisions
    ours = gym.make(f"crowrow_env:{name}", train_wrappers=cfg.train_wrappers)
    theirs = make_env(cfg, rank, [seed], "cycle", 0, monitor=False)  # with its faults
    a, b = _rollout(ours, seed), _rollout(theirs, seed)
    assert len(a) == len(b) > 100
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert ours.observation_space == theirs.observation_space
    assert ours.unwrapped.split == "train" and ours.unwrapped.scenario.name == LEARN_IDS[name]
    clean = _rollout(gym.make(f"crowrow_env:{name}"), seed)  # the id alone: no faults
    assert any(not np.array_equal(x, y) for x, y in zip(a, clean))  # so the faults fired


def test_keywords_deep_merge_over_the_defaults() -> None:
    env = gym.make("crowrow_env:CropRowLearn-v1", scenario_overrides={"duration": 2.0})
    sc = env.unwrapped.scenario
    assert sc.duration == 2.0 and sc.miscalibrate == "camera"
    assert learner_kwargs("fast")["scenario"] == "fast"
    with pytest.raises(ValueError, match="obs_type"):
        gym.make("crowrow_env:CropRowLearn-v1", obs_type="banana")


def test_a_config_trained_checkpoint_replayed_on_the_raw_env_sees_the_ids_observations(
        monkeypatch: pytest.MonkeyPatch) -> None:
    path = CHECKPOINT_DIR / "ppo_features" / "run0" / "ppo_features.zip"  # run 0 of the set
    _, meta, _ = load_checkpoint(path)
    assert meta["config"]["wrappers"] == learner_wrappers()
    seed = 7
    learn = gym.make("crowrow_env:CropRowLearn-v1")
    raw = CropRowEnv(**learner_kwargs("paper"))
    pol = LearnedPolicy(path, raw)
    seen: list[np.ndarray] = []
    predict = pol.model.predict
    greedy = policy_module.greedy_action

    def recording(policy, obs):  # type: ignore[no-untyped-def]
        seen.append(np.array(obs))
        return greedy(policy, obs)

    monkeypatch.setattr(policy_module, "greedy_action", recording)
    obs, _ = learn.reset(seed=seed)
    raw_obs, _ = raw.reset(seed=seed)
    start = True
    for k in range(120):
        action, _ = predict(obs, deterministic=True)  # the model itself, unrecorded
        for _ in range(3):
            ra, _ = pol.predict(raw_obs, None, np.array([start]), True)
            start = False
            raw_obs, _, rterm, rtrunc, _ = raw.step(ra)
            if rterm or rtrunc:
                break
        np.testing.assert_array_equal(seen[k], obs)  # the replay's view == the id's
        np.testing.assert_allclose(ra, 1.5 * np.clip(action, -1, 1), atol=1e-6)
        obs, _, term, trunc, _ = learn.step(action)
        if term or trunc:
            break
    assert len(seen) >= 100
