"""Baselines bound to an env by ``from_env``: wrapped envs, plain loops and SB3's
``evaluate_policy`` (each episode with its own nominal camera), against the harness."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import crowrow_env  # noqa: F401  (registers the ids)
from baselines import IBVS, RIBVS, UVC
from crowrow_env.scenario import load_scenario
from crowrow_env.study import evaluation

FAST = {"scenario": "paper", "scenario_overrides": {"duration": 3.0},
        "dynamics": "kinematic", "feature_source": "geometry"}


class SeedList(gym.Wrapper):
    """Reset with the next seed of ``seeds`` where the caller passes none (as a VecEnv's
    automatic reset does), so that a VecEnv's episodes run on the harness's seeds."""

    def __init__(self, env: gym.Env, seeds: list[int]) -> None:
        super().__init__(env)
        self._seeds = list(seeds)

    def reset(self, *, seed=None, options=None):  # noqa: ANN001, ANN201
        if seed is None and self._seeds:
            seed = self._seeds.pop(0)
        return self.env.reset(seed=seed, options=options)


@pytest.mark.parametrize("cls", [IBVS, RIBVS, UVC])
def test_from_env_accepts_a_wrapped_env(cls) -> None:  # noqa: ANN001
    env = gym.make("crowrow_env:CropRow-v0", **FAST)
    try:
        assert not hasattr(env, "nominal_camera")  # gym.make wraps it
        env.reset(seed=3)
        ctrl = cls.from_env(env)
        assert ctrl.camera == env.unwrapped.nominal_camera
        assert ctrl.dt == env.unwrapped.dt and ctrl.v_d == env.unwrapped.scenario.v_d
        vec = DummyVecEnv([lambda: env])
        assert cls.from_env(vec).camera == env.unwrapped.nominal_camera
    finally:
        env.close()
    with pytest.raises(ValueError, match="nominal_camera"):
        cls.from_env(object())


def test_bound_controller_rereads_the_camera_on_episode_start() -> None:
    env = gym.make("crowrow_env:CropRow-v0", **FAST)
    try:
        obs, _ = env.reset(seed=1)
        first = env.unwrapped.nominal_camera
        ctrl = RIBVS.from_env(env, K_row=0.03)
        ctrl.predict(obs, None, np.array([True]), True)
        obs, _ = env.reset(seed=2)
        second = env.unwrapped.nominal_camera
        assert second != first  # each episode draws its own miscalibration
        ctrl.predict(obs, None, np.array([False]), True)
        assert ctrl.camera == first  # mid-episode: unchanged
        ctrl.predict(obs, None, np.array([True]), True)
        assert ctrl.camera == second
        assert ctrl.K["row"][0] == pytest.approx(0.03)  # the override is kept
        fixed = RIBVS.from_env(env, camera=first)  # an overridden camera stays fixed
        fixed.predict(obs, None, np.array([True]), True)
        assert fixed.camera == first
        # A bound controller read as a fresh one, built after this reset: same actions.
        fresh = RIBVS.from_env(env.unwrapped, K_row=0.03)
        a, _ = ctrl.predict(obs, None, np.array([True]), True)
        b, _ = fresh.predict(obs, None, np.array([True]), True)
        assert a == pytest.approx(b)
        with pytest.raises(ValueError, match="batch of 2"):
            ctrl.predict(np.stack([obs, obs]), None, np.array([True, True]))
    finally:
        env.close()


@pytest.mark.parametrize("spec,cls", [("baselines:RIBVS", RIBVS), ("baselines:IBVS", IBVS)])
def test_evaluate_policy_matches_the_harness(spec: str, cls) -> None:  # noqa: ANN001
    seeds = evaluation.block_seeds(load_scenario("paper"), 3, "dev")
    harness = evaluation.evaluate(spec, seeds=seeds, env_kwargs=FAST)
    env = SeedList(Monitor(gym.make("crowrow_env:CropRow-v0", **FAST)), seeds)
    venv = DummyVecEnv([lambda: env])
    policy = cls.from_env(venv)  # built once, before any reset
    rewards, lengths = evaluate_policy(policy, venv, n_eval_episodes=3, deterministic=True,
                                       return_episode_rewards=True)
    venv.close()
    assert lengths == [r.steps for r in harness]
    # Monitor rounds each episode's return to 6 decimals.
    assert rewards == pytest.approx([r.episode_return for r in harness], rel=0, abs=2e-6)
    # The cameras differ between the seeds, so a controller that kept its first camera
    # would not match: check that the test can tell.
    stale = SeedList(Monitor(gym.make("crowrow_env:CropRow-v0", **FAST)), seeds)
    svenv = DummyVecEnv([lambda: stale])
    stale.reset(seed=seeds[0])
    frozen = cls(camera=stale.unwrapped.nominal_camera, dt=stale.unwrapped.dt,
                 v_d=stale.unwrapped.scenario.v_d)
    stale_rewards, _ = evaluate_policy(frozen, svenv, n_eval_episodes=3, deterministic=True,
                                       return_episode_rewards=True)
    svenv.close()
    assert stale_rewards[0] == pytest.approx(rewards[0], rel=0, abs=2e-6)
    assert all(abs(s - r) > 1e-4 for s, r in zip(stale_rewards[1:], rewards[1:]))
