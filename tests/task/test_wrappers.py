"""The learning reward's scale and the learning wrappers (crowrow_env.rewards, .wrappers)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the ids)
from crowrow_env.rewards import TERMS, RewardWeights, reward_terms, tracking_gain
from crowrow_env.study.evaluation import make_policy
from crowrow_env.wrappers import (
    INVALID_SENTINEL,
    ActionRepeat,
    FeatureScaler,
    PreviousAction,
    ResetSeeds,
    ScaledFeatures,
    UnitAction,
    apply_wrappers,
    resolve_wrapper,
)

FEATURE_STACK = [{"ActionRepeat": {"repeat": 3}}, "UnitAction", "ScaledFeatures",
                 "TargetSpeed", "PreviousAction", {"FrameStackObservation": {"stack_size": 3}},
                 "FlattenObservation"]


def _env(**kw):
    return gym.make("crowrow_env:CropRow-Nominal-Features-v1",
                    **{"scenario": "paper", "dynamics": "kinematic", **kw})


# ---------------------------------------------------------------- reward
def test_reward_terms_scale_and_keys():
    w = RewardWeights()
    on_row = reward_terms(w, h=0.01, v_d=1.5, ds=0.015, ct=0.0, heading_error=0.0,
                          omega_norm=0.0, d_omega_cmd_norm=0.0, new_damage=0, failed=False)
    assert tuple(on_row) == TERMS
    assert on_row["tracking"] == pytest.approx(1.0)
    assert sum(on_row.values()) == pytest.approx(1.0)
    far = reward_terms(w, h=0.01, v_d=1.5, ds=0.015, ct=0.6, heading_error=0.0,
                       omega_norm=0.0, d_omega_cmd_norm=0.0, new_damage=0, failed=True)
    assert 0.0 < far["tracking"] < 0.2 and far["termination"] == -100.0
    backwards = reward_terms(w, h=0.01, v_d=1.5, ds=-0.01, ct=0.0, heading_error=0.0,
                             omega_norm=0.0, d_omega_cmd_norm=0.0, new_damage=0, failed=False)
    assert backwards["tracking"] == 0.0
    # g is monotone in |ct| and in [0, 1]
    g = [tracking_gain(w, c) for c in (0.0, 0.05, 0.1, 0.3, 0.6, 2.0)]
    assert g[0] == pytest.approx(1.0) and all(a > b for a, b in zip(g, g[1:])) and g[-1] >= 0


def test_reward_weights_reject_bad_values():
    with pytest.raises(ValueError, match="termination"):
        RewardWeights(termination=-1.0)
    with pytest.raises(ValueError, match="c_near"):
        RewardWeights(c_near=0.0)
    with pytest.raises(ValueError, match="far_share"):
        RewardWeights(far_share=1.5)
    with pytest.raises(ValueError, match="tracking"):
        RewardWeights(tracking=float("nan"))


def _discounted(env, policy, seed, gamma=0.99, k=3):
    """The discounted return at the decision rate (k control steps per decision)."""
    obs, _ = env.reset(seed=seed)
    pol = make_policy(policy, env) if isinstance(policy, str) else policy
    G, disc, acc, n, start, done = 0.0, 1.0, 0.0, 0, np.array([True]), False
    info = {}
    while not done:
        a, _ = pol.predict(obs, None, start, True)
        start = np.array([False])
        obs, r, te, tr, info = env.step(np.asarray(a, np.float32).reshape(1))
        done, acc, n = te or tr, acc + r, n + 1
        if n % k == 0 or done:
            G, disc, acc = G + disc * acc, disc * gamma, 0.0
    return G, info


class _ConstantOmega:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.array([0.5], np.float32), None


def test_discounted_return_separates_ribvs_from_a_failing_constant_omega():
    """From the paper start (0.6 m beside the row), rIBVS reaches and follows the row;
    a constant omega leaves the corridor within a second. With gamma = 0.99 per 33 Hz
    decision their discounted returns must differ by far more than their spread."""
    env = _env(dynamics="pybullet", split="train",
               scenario_overrides={"duration": 20.0, "miscalibrate": "camera"})
    try:
        for seed in (0, 1):
            g_ribvs, info_r = _discounted(env, "baselines:RIBVS", seed)
            g_const, info_c = _discounted(env, _ConstantOmega(), seed)
            assert info_r["t"] == pytest.approx(20.0) and info_c["t"] < 3.0
            assert g_ribvs > 60.0, g_ribvs
            assert g_const < -40.0, g_const
            assert g_ribvs - g_const > 100.0
    finally:
        env.close()


# ---------------------------------------------------------------- features
def test_feature_scaler_maps_valid_and_invalid_frames():
    sc = FeatureScaler()
    np.testing.assert_allclose(sc([0.0, 480.0, 0.0, 1.0]), [0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(sc([-320.0, 240.0, math.pi / 4, 1.0]), [-1.0, 0.0, 0.5, 1.0])
    np.testing.assert_allclose(sc([1e6, 0.0, 0.0, 1.0])[0], 4.0)  # clipped
    np.testing.assert_array_equal(sc([0.0, 0.0, 0.0, 0.0]), INVALID_SENTINEL)
    np.testing.assert_array_equal(sc([np.nan, 480.0, 0.0, 1.0]), INVALID_SENTINEL)
    # the sentinel differs from the on-row features, and lies in the Box
    assert not np.allclose(INVALID_SENTINEL, sc([0.0, 480.0, 0.0, 1.0]))
    assert sc.space.contains(INVALID_SENTINEL)
    with pytest.raises(ValueError, match="shape"):
        sc([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="width"):
        FeatureScaler(width=0.0)


def test_scaled_features_wrapper_applies_the_scaler():
    env = ScaledFeatures(_env())
    raw = env.unwrapped
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(obs, FeatureScaler()(raw._meas_obs))
    assert env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="1-D Box"):
        ScaledFeatures(_env(obs_type="rgb"))


# ---------------------------------------------------------------- action, repeat, history
def test_action_repeat_sums_rewards_over_the_control_steps():
    a = np.array([0.2], np.float32)
    ref = _env()
    ref.reset(seed=7)
    total, infos = 0.0, []
    for _ in range(3):
        _, r, *_, info = ref.step(a)
        total += r
        infos.append(info)
    env = ActionRepeat(_env(), repeat=3)
    env.reset(seed=7)
    _, r, te, tr, info = env.step(a)
    assert r == pytest.approx(total) and info["repeat_steps"] == 3
    assert info["t"] == pytest.approx(infos[-1]["t"])
    with pytest.raises(ValueError, match="repeat"):
        ActionRepeat(_env(), repeat=0)


def test_unit_action_rescales_to_rad_per_s():
    env = UnitAction(_env())
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    assert env.action_space.dtype == np.float32
    assert env.action(np.array([1.0], np.float32))[0] == pytest.approx(1.5)
    assert env.action(np.array([-0.5], np.float32))[0] == pytest.approx(-0.75)


def test_previous_action_is_appended_and_zero_at_reset():
    env = PreviousAction(UnitAction(_env()))
    obs, _ = env.reset(seed=1)
    assert obs.shape == (5,) and obs[-1] == 0.0
    obs, *_ = env.step(np.array([0.4], np.float32))
    assert obs[-1] == pytest.approx(0.4)
    obs, *_ = env.step(np.array([3.0], np.float32))  # clipped, as the env clips
    assert obs[-1] == pytest.approx(1.0)
    obs, _ = env.reset(seed=2)
    assert obs[-1] == 0.0


def test_feature_stack_passes_both_checkers_without_scaling_warnings():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = apply_wrappers(_env(split="train"), FEATURE_STACK)
    assert env.observation_space.shape == (18,)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check(env, warn=True)
        gym_check(env, skip_render_check=True)
    messages = [str(w.message) for w in caught
                if "different from the unwrapped version" not in str(w.message)]
    assert messages == []


def test_apply_wrappers_rejects_bad_specs():
    with pytest.raises(ValueError, match="unknown wrapper 'NoSuchWrapper'"):
        apply_wrappers(_env(), ["NoSuchWrapper"])
    with pytest.raises(ValueError, match="not a gymnasium.Wrapper"):
        resolve_wrapper("crowrow_env.wrappers:FeatureScaler")
    with pytest.raises(ValueError, match="bad arguments"):
        apply_wrappers(_env(), [{"ActionRepeat": {"repaet": 3}}])
    with pytest.raises(ValueError, match="one-key mapping"):
        apply_wrappers(_env(), [{"ActionRepeat": {}, "UnitAction": {}}])
    assert resolve_wrapper("gymnasium.wrappers:RescaleAction") is gym.wrappers.RescaleAction


# ---------------------------------------------------------------- seeds
def test_reset_seeds_draw_from_the_list_only():
    env = ResetSeeds(_env(split="train"), range(10, 20), order="random", rng_seed=0)
    seen = set()
    for i in range(30):
        env.reset(seed=5 if i == 0 else None)
        seen.add(env.last_seed)
    assert seen <= set(range(10, 20)) and len(seen) > 5
    # an explicit seed re-seeds the draw: the same sequence again
    env.reset(seed=5)
    first = env.last_seed
    env.reset(seed=5)
    assert env.last_seed == first

    cyc = ResetSeeds(_env(split="train"), [3, 4, 5], order="cycle")
    got = []
    for _ in range(4):
        cyc.reset()
        got.append(cyc.last_seed)
    cyc.restart()
    cyc.reset()
    assert got == [3, 4, 5, 3] and cyc.last_seed == 3
    with pytest.raises(ValueError, match="order"):
        ResetSeeds(_env(), [1], order="shuffled")


def test_feature_glitches_corrupt_some_frames_reproducibly():
    from crowrow_env.wrappers import FeatureGlitches

    def run(seed):
        env = FeatureGlitches(_env(), p_start=0.05, mean_steps=5, px=200.0, rad=0.3,
                              p_invalid=0.5)
        env.reset(seed=seed)
        out = []
        for _ in range(200):
            obs, *_ = env.step(np.zeros(1, np.float32))
            out.append((obs.copy(), env.unwrapped._meas_obs.copy()))
        return out

    a, b = run(4), run(4)
    glitched = [not np.allclose(o, m) for o, m in a]
    assert 5 < sum(glitched) < 150  # some frames, not all
    assert any(o[3] == 0.0 and m[3] == 1.0 for o, m in a)  # a lost row
    assert any(o[3] == 1.0 and abs(o[0] - m[0]) > 1.0 for o, m in a)  # a wrong line
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a, b))  # same seed, same faults
    with pytest.raises(ValueError, match="p_start"):
        FeatureGlitches(_env(), p_start=2.0)


def test_mirror_episodes_flip_the_image_and_negate_omega():
    """A mirrored episode shows the raw image flipped left-right and applies -omega; the
    draw is the same for the same reset seed; features envs are refused."""
    from crowrow_env.wrappers import MirrorEpisodes

    kw = {"obs_type": "rgb", "image_size": (48, 36), "dynamics": "kinematic",
          "scenario": "nominal"}
    env = MirrorEpisodes(gym.make("crowrow_env:CropRow-Nominal-Features-v1", **kw), p=1.0)
    raw = gym.make("crowrow_env:CropRow-Nominal-Features-v1", **kw)
    obs, _ = env.reset(seed=3)
    robs, _ = raw.reset(seed=3)
    assert env.mirrored and np.array_equal(obs, robs[:, ::-1])
    for w in (0.4, -0.2, 0.1):
        obs, *_, info = env.step(np.array([w], np.float32))
        robs, *_, rinfo = raw.step(np.array([-w], np.float32))
        assert np.array_equal(obs, robs[:, ::-1])
        assert info["omega"] == rinfo["omega"]
    half = MirrorEpisodes(gym.make("crowrow_env:CropRow-Nominal-Features-v1", **kw), p=0.5)
    draws = []
    for s in range(40):
        half.reset(seed=s)
        draws.append(half.mirrored)
    assert 5 < sum(draws) < 35  # both kinds occur
    again = []
    for s in range(40):
        half.reset(seed=s)
        again.append(half.mirrored)
    assert again == draws  # a function of the reset seed
    none = MirrorEpisodes(gym.make("crowrow_env:CropRow-Nominal-Features-v1", **kw), p=0.0)
    obs, _ = none.reset(seed=3)
    assert not none.mirrored and np.array_equal(obs, raw.reset(seed=3)[0])
    with pytest.raises(ValueError, match="rgb"):
        MirrorEpisodes(gym.make("crowrow_env:CropRow-Nominal-Features-v1", dynamics="kinematic"))
    with pytest.raises(ValueError, match="p must"):
        MirrorEpisodes(gym.make("crowrow_env:CropRow-Nominal-Features-v1", **kw), p=1.5)
