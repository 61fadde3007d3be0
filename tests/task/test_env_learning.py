"""The env as a learning problem: fair miscalibration, the train/test split at every
reset, the reset ``info`` and the success rule."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from crowrow_env.scenario import ScenarioError, load_scenario
from crowrow_env.vision.camera import CameraModel

CAMERA = {"miscalibrate": "camera"}
DRAWN = ("f", "alpha_x", "alpha_y", "t_x", "t_z", "psi")


def _env(**kw):  # noqa: ANN003, ANN202
    kw.setdefault("dynamics", "kinematic")
    return gym.make("crowrow_env:CropRow-v0", **kw).unwrapped


# ------------------------------------------------------------------ miscalibration
def test_miscalibrate_key_is_validated_and_defaults_to_belief() -> None:
    assert load_scenario("paper").miscalibrate == "belief"
    assert load_scenario("paper", CAMERA).miscalibrate == "camera"
    with pytest.raises(ScenarioError, match=r"miscalibrate.*'belief', 'camera'"):
        load_scenario("paper", {"miscalibrate": "both"})


def test_camera_mode_draws_the_true_camera_and_believes_the_nominal() -> None:
    env = _env(scenario="paper", scenario_overrides=CAMERA)
    belief = _env(scenario="paper")
    nominal = CameraModel()
    seen = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        _, binfo = belief.reset(seed=seed)
        assert env.nominal_camera == nominal
        assert info["nominal_camera"] == dataclasses.asdict(nominal)
        assert info["true_camera"] == dataclasses.asdict(env.camera)
        cam = env.camera
        # every drawn parameter within +-20% of the nominal, the rest (principal point,
        # image size: the feature pixel convention) kept
        for name in DRAWN:
            k = getattr(cam, name) / getattr(nominal, name)
            assert 0.8 <= k <= 1.2 and k != 1.0, name
        assert (cam.x_v0, cam.y_v0, cam.W, cam.H) == (0.0, 0.0, 640, 480)
        # the same stream as the belief draw: the same factors, the roles swapped
        assert cam == belief.nominal_camera and belief.camera == nominal
        seen.append(cam)
    assert len(set(seen)) == len(seen)  # a new camera each episode
    # a seeded reset gives the same camera again
    env.reset(seed=2)
    assert env.camera == seen[2]
    env.close()
    belief.close()


def test_camera_mode_features_and_images_come_from_the_true_camera() -> None:
    # a frame at every step (camera_hz = control_hz), no noise: the measured features
    # are the true camera's exact projection at the step's pose
    over = {**CAMERA, "miscalibration": 0.2, "noise": {"px": 0, "rad": 0},
            "rates": {"camera_hz": 100.0}}
    env = _env(scenario="nominal", scenario_overrides=over)
    env.reset(seed=3)
    nominal = CameraModel()
    assert env.camera != nominal
    max_gap = 0.0
    for k in range(60):
        _, _, term, trunc, info = env.step(np.array([0.3 * np.sin(0.1 * k)], np.float32))
        assert info["features_true"][3] == 1.0  # the row in view
        pose = info["pose"]
        p, d = env.field.row_line(pose, t_x=env.camera.t_x)
        want = env.camera.line_features(pose, p, d).as_observation()
        np.testing.assert_allclose(info["features_true"], want, atol=1e-3)
        np.testing.assert_allclose(info["features_measured"], want, atol=1e-3)  # no noise
        pn, dn = env.field.row_line(pose, t_x=nominal.t_x)
        other = nominal.line_features(pose, pn, dn).as_observation()
        max_gap = max(max_gap, float(np.max(np.abs(other[:2] - want[:2]))))
        assert not (term or trunc)
    assert max_gap > 5.0  # the nominal camera would have seen the row elsewhere (px)
    env.close()
    rgb = _env(scenario="paper", scenario_overrides={**CAMERA, "duration": 0.1},
               obs_type="rgb", image_size=(80, 60))
    rgb.reset(seed=3)
    assert rgb._renderer.camera == rgb.camera.with_resolution(80, 60)
    assert rgb.camera != nominal
    rgb.close()


def test_belief_mode_keeps_the_true_camera_nominal() -> None:
    env = _env(scenario="paper")
    _, info = env.reset(seed=5)
    assert env.camera == CameraModel() and env.nominal_camera != CameraModel()
    assert info["true_camera"] == dataclasses.asdict(CameraModel())
    env.close()


# ------------------------------------------------------------------ the split
SHORT_ROW = {"field": {"row_length": 12.0}, "duration": 2.0}


def test_every_train_reset_lands_in_the_train_range_and_none_repeats() -> None:
    env = _env(scenario="nominal", split="train", scenario_overrides=SHORT_ROW)
    lo, hi = env.scenario.seeds.train
    tlo, thi = env.scenario.seeds.test
    _, info = env.reset(seed=7)
    assert info["episode_seed"] == 7 == env.episode_seed
    seeds = []
    for _ in range(200):  # SB3's later resets are seedless
        _, info = env.reset()
        seeds.append(info["episode_seed"])
    assert all(lo <= s <= hi for s in seeds)
    assert len(set(seeds)) == len(seeds) == 200  # a permutation: no field twice
    assert max(seeds) - min(seeds) > (hi - lo) // 2  # spread over the range
    # seeded resets map into the range too: a test seed never gives a test field
    for s in (tlo, tlo + 5, thi, 2**40 + 3):
        _, info = env.reset(seed=s)
        assert lo <= info["episode_seed"] <= hi
        for _ in range(3):
            _, info = env.reset()
            assert lo <= info["episode_seed"] <= hi
    env.close()


def test_seedless_resets_are_reproducible_and_follow_the_test_split() -> None:
    a = _env(scenario="paper", split="test", scenario_overrides=SHORT_ROW)
    b = _env(scenario="paper", split="test", scenario_overrides=SHORT_ROW)
    ref = _env(scenario="paper", scenario_overrides=SHORT_ROW)  # no split
    lo, hi = a.scenario.seeds.test
    a.reset(seed=3)
    b.reset(seed=3)
    for _ in range(5):
        _, ia = a.reset()
        _, ib = b.reset()
        assert ia["episode_seed"] == ib["episode_seed"]  # the same stream after seed 3
        assert lo <= ia["episode_seed"] <= hi
        # the seedless episode is the seeded episode of its seed
        _, ir = ref.reset(seed=ia["episode_seed"])
        np.testing.assert_array_equal(a.field.plants.x, ref.field.plants.x)
        assert ia["pose"] == ir["pose"] and ia["nominal_camera"] == ir["nominal_camera"]
        assert a.lag == ref.lag
    # a first reset without any seed is in the range as well
    c = _env(scenario="paper", split="test", scenario_overrides=SHORT_ROW)
    _, ic = c.reset()
    assert lo <= ic["episode_seed"] <= hi
    for e in (a, b, ref, c):
        e.close()


def test_seeded_reset_is_unchanged_by_earlier_seedless_resets() -> None:
    env = _env(scenario="paper", split="train", scenario_overrides=SHORT_ROW)
    _, i1 = env.reset(seed=42)
    x1 = env.field.plants.x.copy()
    env.reset()
    env.reset()
    _, i2 = env.reset(seed=42)
    assert i1["episode_seed"] == i2["episode_seed"] == 42 and i1["pose"] == i2["pose"]
    np.testing.assert_array_equal(x1, env.field.plants.x)
    env.close()


# ------------------------------------------------------------------ reset info
def test_reset_info_has_the_step_keys_and_zero_reward_terms() -> None:
    env = _env(scenario="paper", scenario_overrides=SHORT_ROW)
    _, info0 = env.reset(seed=1)
    _, _, _, _, info1 = env.step(np.array([0.1], np.float32))
    assert set(info1) <= set(info0)
    assert list(info0["reward_terms"]) == list(info1["reward_terms"])
    assert all(v == 0.0 for v in info0["reward_terms"].values())
    assert any(v != 0.0 for v in info1["reward_terms"].values())
    for k in ("nominal_camera", "true_camera", "lag", "episode_seed"):
        assert k in info0
    # the reset's heading error and arc length are the start pose's, not placeholders
    _, row_heading, s0 = env.field.track(info0["pose"])
    assert info0["heading_error"] == pytest.approx(info0["pose"][2] - row_heading)
    assert info0["arc_length"] == pytest.approx(s0)
    assert abs(info0["heading_error"]) > 0.2  # paper starts turned 0.25 rad off the row
    env.close()


# ------------------------------------------------------------------ the success rule
def _run_task(task, omega, ct, damage_every=0, v=1.5):  # noqa: ANN001, ANN202
    """Drive a RowTask for len(omega) steps at v (m/s); returns (terminated, truncated)."""
    dt = task.dt
    task.start(0.0, 0.0, 1000.0)
    dmg = 0
    for k, (w, c) in enumerate(zip(omega, ct)):
        if damage_every and k % damage_every == 0:
            dmg += 1
        out = task.update((k + 1) * dt, c, v * (k + 1) * dt, w, dmg, v * (k + 1) * dt, False)
    return out


def test_success_rule_fails_a_centred_limit_cycle_that_the_rms_bound_passes() -> None:
    from crowrow_env.row_task import RowTask

    sc = load_scenario("paper")
    task = RowTask(sc, sc.control_dt)
    n = int(sc.duration / sc.control_dt)
    t = np.arange(n) * sc.control_dt
    steady = 0.02 * np.sin(2 * np.pi * 0.7 * t)  # MAD ~0.013 rad/s
    cycle = 0.8 * np.sin(2 * np.pi * 0.5 * t)  # MAD ~0.51 rad/s
    small_ct = 0.05 * np.sin(2 * np.pi * 0.5 * t)  # RMS 0.035 m < 0.1 m
    assert _run_task(task, steady, small_ct) == (False, True)
    m = task.success_metrics()
    assert m["rms_cross_track"] < 0.1 and m["mad_omega"] < 0.02
    assert m["damage_per_100m"] == 0.0 and task.is_success()
    _run_task(task, cycle, small_ct)
    assert task.success_metrics()["mad_omega"] == pytest.approx(0.8 * 2 / np.pi, rel=0.02)
    assert not task.is_success()
    # damage: one plant every 0.2 s at 1.5 m/s is 1 per 0.3 m, ~333 per 100 m
    _run_task(task, steady, small_ct, damage_every=20)
    assert task.success_metrics()["damage_per_100m"] == pytest.approx(100 / 0.3, rel=0.01)
    assert not task.is_success()
    # a bound set to null is not checked
    off = load_scenario("paper", {"success": {"mad_omega": None, "damage_per_100m": None}})
    loose = RowTask(off, off.control_dt)
    _run_task(loose, cycle, small_ct, damage_every=20)
    assert loose.is_success()
    _run_task(loose, steady, 0.2 + 0 * t)  # RMS 0.2 m still fails
    assert not loose.is_success()


def test_success_window_counts_only_its_tail() -> None:
    from crowrow_env.row_task import RowTask

    sc = load_scenario("paper", {"success": {"window": 5.0}})
    task = RowTask(sc, sc.control_dt)
    n = int(sc.duration / sc.control_dt)
    omega = np.zeros(n)
    omega[: n - 600] = np.sign(np.sin(np.arange(n - 600) * 0.1))  # wild, then 6 s calm
    _run_task(task, omega, np.zeros(n))
    assert task.success_metrics()["mad_omega"] == 0.0 and task.is_success()
    task = RowTask(load_scenario("paper"), sc.control_dt)  # the 10 s window sees it
    _run_task(task, omega, np.zeros(n))
    assert task.success_metrics()["mad_omega"] > 0.2 and not task.is_success()


def test_success_block_is_validated() -> None:
    sc = load_scenario("paper")
    assert (sc.success.window, sc.success.rms_cross_track, sc.success.mad_omega,
            sc.success.damage_per_100m) == (10.0, 0.1, 0.2, 20.0)
    with pytest.raises(ScenarioError, match="success.window"):
        load_scenario("paper", {"success": {"window": 0}})
    with pytest.raises(ScenarioError, match="success.mad_omega"):
        load_scenario("paper", {"success": {"mad_omega": -1.0}})
    with pytest.raises(ScenarioError, match="success.damage_per_100m"):
        load_scenario("paper", {"success": {"damage_per_100m": "many"}})
    with pytest.raises(ScenarioError, match="success.rms"):
        load_scenario("paper", {"success": {"rms": 0.1}})


def test_limit_cycle_seed_fails_and_a_normal_seed_succeeds_with_ribvs() -> None:
    # paper, geometry features, PyBullet: rIBVS oscillates on seed 1000005 (its
    # miscalibration draw triples the loop gain) with RMS cross-track below 0.1 m
    from crowrow_env.study.evaluation import evaluate

    res = {r.seed: r for r in evaluate("baselines:RIBVS", seeds=(1_000_005, 1_000_000),
                                       env_kwargs={"scenario": "paper"})}
    cyc, ok = res[1_000_005], res[1_000_000]
    assert not cyc.terminated and ok.metrics["is_success"] == 1.0
    ct = cyc.trace["cross_track_error"][-1000:]
    assert float(np.sqrt(np.mean(ct ** 2))) < 0.1  # the old RMS-only rule passes it
    assert cyc.metrics["is_success"] == 0.0
    assert cyc.metrics["steady_mad_omega"] > 0.4


def test_sb3_vec_env_auto_resets_stay_in_the_train_split() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    kw = {"scenario": "paper", "dynamics": "kinematic", "split": "train",
          "scenario_overrides": {**SHORT_ROW, "duration": 0.05}}
    venv = make_vec_env("crowrow_env:CropRow-v0", n_envs=2, seed=0, env_kwargs=kw)
    lo, hi = venv.envs[0].unwrapped.scenario.seeds.train
    venv.reset()
    seeds = [i["episode_seed"] for i in venv.reset_infos]
    for _ in range(60):  # 5-step episodes: 12 auto-resets per env
        _, _, dones, _ = venv.step(np.zeros((2, 1), np.float32))
        seeds += [venv.reset_infos[k]["episode_seed"] for k in np.flatnonzero(dones)]
    assert len(seeds) == 2 + 24
    assert all(lo <= s <= hi for s in seeds) and len(set(seeds)) == len(seeds)
    venv.close()
