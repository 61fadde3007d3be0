"""The Gymnasium env: registration, checkers, spaces, bad input, determinism, baselines."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import crowrow_env
from crowrow_env.scenario import ScenarioError, available_scenarios, load_scenario
from crowrow_env.study.evaluation import make_policy, resolve, run_episode
from crowrow_env.vision.camera import camera_pose_from_base

SHORT = {"duration": 2.0}
#: A whole field's rows must fit its duration (a ScenarioError otherwise): one 3 m row.
SHORT_FIELD = {"duration": 2.5, "field": {"row_length": 3.0}, "coverage": {"rows": 1}}


@pytest.mark.parametrize("env_id", sorted(crowrow_env.ENV_IDS))
def test_checkers_pass_on_every_registered_id(env_id: str) -> None:
    short = SHORT_FIELD if "-Field" in env_id else SHORT
    env = gym.make(f"crowrow_env:{env_id}", scenario_overrides=short)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_make_with_module_prefix_and_kwargs() -> None:
    env = gym.make("crowrow_env:CropRow-v0", scenario="curved", dynamics="kinematic",
                   action_type="wheels")
    assert env.action_space.shape == (2,)
    obs, info = env.reset(seed=3)
    assert obs.shape == (4,) and obs.dtype == np.float32
    assert "nominal_camera" in info
    env.close()


INFO_KEYS = ("cross_track_error", "heading_error", "features_true", "features_measured",
             "primitive", "wheel_speeds", "v", "omega", "plants_damaged", "distance")


def test_info_contract_and_is_success_at_end() -> None:
    env = gym.make("crowrow_env:CropRow-v0", dynamics="kinematic", scenario_overrides=SHORT)
    env.reset(seed=0)
    done = False
    while not done:
        _, r, term, trunc, info = env.step(np.array([0.0], np.float32))
        for k in INFO_KEYS:
            assert k in info, k
        assert info["primitive"] in ("row", "column")
        assert np.isclose(r, sum(info["reward_terms"].values()))
        done = term or trunc
    assert "is_success" in info and trunc and not term
    env.close()


@pytest.mark.parametrize("bad", [np.array([np.nan]), np.array([np.inf]), np.array([1.0, 2.0])])
def test_bad_actions_raise_clear_errors(bad: np.ndarray) -> None:
    env = gym.make("crowrow_env:CropRow-v0", dynamics="kinematic")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    env.close()


def test_out_of_bounds_action_is_clipped_and_reported() -> None:
    env = gym.make("crowrow_env:CropRow-v0", dynamics="kinematic", omega_max=1.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([50.0], np.float32))
    assert info["action_clipped"]
    wl, wr = info["wheel_commands"]
    assert np.isclose((wr - wl) * 0.2 / 0.75, 1.0)  # omega clipped to omega_max
    env.close()


def test_bad_env_arguments_name_the_allowed_values() -> None:
    with pytest.raises(ValueError, match="obs_type"):
        gym.make("crowrow_env:CropRow-v0", obs_type="lidar")
    with pytest.raises(ValueError, match="render_backend"):
        gym.make("crowrow_env:CropRow-v0", obs_type="rgb", render_backend="gl")
    with pytest.raises(ValueError, match="render_scale"):
        gym.make("crowrow_env:CropRow-v0", obs_type="rgb", render_scale=0.0)
    with pytest.raises(ScenarioError, match="available"):
        gym.make("crowrow_env:CropRow-v0", scenario="moon")
    with pytest.raises(ScenarioError, match="field.gap_probability"):
        gym.make("crowrow_env:CropRow-v0", scenario_overrides={"field": {"gap_probability": 1}})


def test_every_shipped_scenario_loads() -> None:
    names = available_scenarios()
    for required in ("paper", "nominal", "curved", "sparse", "rough", "weedy", "fast"):
        assert required in names
    paper = load_scenario("paper")
    assert paper.v_d == 1.5 and paper.duration == 60.0 and paper.miscalibration == 0.2
    assert paper.lag == (0.1, 0.5)
    assert load_scenario("fast").v_d == 2.5


def test_the_four_seed_blocks_give_disjoint_fields() -> None:
    blocks = ("train", "validation", "dev", "test")
    fields = {}
    for b in blocks:
        env = gym.make("crowrow_env:CropRow-v0", split=b, dynamics="kinematic").unwrapped
        lo, hi = env.seed_range()
        fields[b] = {env.field_seed(s) for s in range(0, 10**6, 997)}
        assert all(lo <= f <= hi for f in fields[b])
        assert env.field_seed(lo) == lo and env.field_seed(hi) == hi  # own seeds: identity
        env.close()
    for i, a in enumerate(blocks):
        for b in blocks[i + 1:]:
            assert not fields[a] & fields[b], (a, b)
    sc = load_scenario("paper").seeds
    assert (sc.train, sc.validation, sc.dev, sc.test) == (
        (0, 98_999), (99_000, 99_999), (1_000_000, 1_000_499), (1_000_500, 1_000_999))


@pytest.mark.parametrize("seeds, key", [
    ({"validation": [98_000, 99_500]}, "seeds.validation"),  # overlaps train
    ({"test": [1_000_400, 1_000_999]}, "seeds.test"),  # overlaps dev
    ({"dev": [5, 4]}, "seeds.dev"),
])
def test_overlapping_or_reversed_seed_blocks_are_refused(seeds: dict, key: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(key)):
        load_scenario("paper", {"seeds": seeds})


def _rollout(dynamics: str, n: int = 500) -> list:
    env = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics=dynamics)
    obs, info = env.reset(seed=11)
    out = [obs.tolist()]
    pol = make_policy("baselines:RIBVS", env)
    for _ in range(n):
        a, _ = pol.predict(obs)
        obs, r, term, trunc, info = env.step(a)
        out.append([obs.tolist(), r, info["cross_track_error"], info["features_true"].tolist(),
                    info["plants_damaged"]])
        if term or trunc:
            break
    env.close()
    return out


@pytest.mark.parametrize("dynamics", ["kinematic", "pybullet"])
def test_same_seed_same_rollout_also_across_processes(dynamics: str) -> None:
    a = _rollout(dynamics)
    assert a == _rollout(dynamics)
    code = ("import json,sys; sys.path.insert(0, '.'); from tests.task.test_env import _rollout; "
            f"print(json.dumps(_rollout({dynamics!r})))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout.strip().splitlines()[-1]
    assert json.loads(json.dumps(a)) == json.loads(other)


def test_policy_specs_resolve_and_bad_specs_fail_clearly() -> None:
    from baselines import RIBVS

    assert resolve("baselines:RIBVS") is RIBVS
    with pytest.raises(ValueError, match="package.module:Name"):
        resolve("RIBVS")
    with pytest.raises(ValueError, match="has no"):
        resolve("baselines:Nope")


@pytest.mark.parametrize("spec", ["baselines:IBVS", "baselines:RIBVS", "baselines:UVC"])
def test_baselines_follow_the_row_on_nominal(spec: str) -> None:
    env = gym.make("crowrow_env:CropRow-v0", scenario="nominal", dynamics="kinematic",
                   scenario_overrides={"duration": 30.0})
    res = run_episode(env, spec, seed=5)
    last = res.trace["t"] >= 20.0
    assert not res.terminated and res.metrics["is_success"] == 1.0
    assert np.max(np.abs(res.trace["cross_track_error"][last])) < 0.02
    assert np.max(np.abs(res.trace["features_true"][last, 0])) < 5.0
    env.close()


@pytest.mark.parametrize("spec", ["baselines:IBVS", "baselines:RIBVS", "baselines:UVC"])
def test_baselines_follow_the_row_on_nominal_pybullet(spec: str) -> None:
    # measured (seeds 5, 6): max |cross-track| over the last 10 s 0.0001-0.0019 m,
    # max |x_v| 0.06-0.83 px, max |theta_v| <= 0.0013 rad
    env = gym.make("crowrow_env:CropRow-v0", scenario="nominal", dynamics="pybullet",
                   scenario_overrides={"duration": 30.0})
    res = run_episode(env, spec, seed=5)
    last = res.trace["t"] >= 20.0
    assert not res.terminated and res.metrics["is_success"] == 1.0
    assert np.max(np.abs(res.trace["cross_track_error"][last])) < 0.005
    assert np.max(np.abs(res.trace["features_true"][last, 0])) < 2.0
    assert np.max(np.abs(res.trace["features_true"][last, 2])) < 0.003
    env.close()


@pytest.mark.parametrize("dynamics", ["kinematic", "pybullet"])
@pytest.mark.parametrize("spec", ["baselines:RIBVS", "baselines:UVC"])
def test_robust_baselines_follow_the_row_on_paper(spec: str, dynamics: str) -> None:
    # start outside the field, rough terrain (pybullet), 20% miscalibration, noise, lag.
    # Measured on test seeds 1,000,000-1,000,004 (both succeed on all five): max
    # |cross-track| over the last 20 s 0.0027-0.0068 m, max |x_v| 2.1-4.6 px, max
    # |theta_v| <= 0.013 rad, except UVC pybullet seed 1,000,003 (0.058 m, 48 px)
    env = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics=dynamics)
    res = run_episode(env, spec, seed=1_000_000)
    last = res.trace["t"] >= 40.0
    assert res.trace["features_measured"][0, 0] == pytest.approx(320.0)  # P on a column
    assert res.trace["primitive"][0] == "column" and res.trace["primitive"][-1] == "row"
    assert not res.terminated and res.metrics["is_success"] == 1.0
    assert np.max(np.abs(res.trace["cross_track_error"][last])) < 0.01
    assert np.max(np.abs(res.trace["features_true"][last, 0])) < 5.0
    assert np.max(np.abs(res.trace["features_true"][last, 2])) < 0.015
    env.close()


def test_rgb_and_dict_observations_and_render() -> None:
    env = gym.make("crowrow_env:CropRow-v0", obs_type="dict", image_size=(84, 84),
                   render_mode="rgb_array", scenario_overrides=SHORT)
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (84, 84, 3) and obs["rgb"].dtype == np.uint8
    assert obs["features"].shape == (4,)
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.shape[2] == 3
    assert env.metadata["render_fps"] == 100
    env.close()


def test_render_scale_reaches_the_renderer() -> None:
    env = gym.make("crowrow_env:CropRow-v0", obs_type="rgb", image_size=(640, 480),
                   scenario_overrides=SHORT)
    env.reset(seed=0)
    assert env.unwrapped._renderer.render_scale == 0.5  # the default above 400 px
    env.close()
    env = gym.make("crowrow_env:CropRow-v0", obs_type="rgb", image_size=(640, 480),
                   render_scale=1.0, scenario_overrides=SHORT)
    obs, _ = env.reset(seed=0)
    assert env.unwrapped._renderer.render_scale == 1.0 and obs.shape == (480, 640, 3)
    env.close()


def test_fixing_one_random_part_leaves_the_others_unchanged() -> None:
    a = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics="kinematic").unwrapped
    b = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics="kinematic",
                 scenario_overrides={"lag": [0.3, 0.3]}).unwrapped
    _, ia = a.reset(seed=11)
    _, ib = b.reset(seed=11)
    assert b.lag == 0.3 and a.lag != 0.3
    assert ia["nominal_camera"] == ib["nominal_camera"]  # the same miscalibration draw
    assert ia["pose"] == ib["pose"]  # the same start jitter
    np.testing.assert_array_equal(a.field.plants.x, b.field.plants.x)
    _, ic = a.reset(seed=12)
    assert ic["nominal_camera"] != ia["nominal_camera"]
    a.close()
    b.close()


def test_record_video_writes_an_mp4(tmp_path) -> None:  # noqa: ANN001
    from gymnasium.wrappers import RecordVideo

    env = gym.make("crowrow_env:CropRow-v0", render_mode="rgb_array", image_size=(160, 120),
                   scenario_overrides={"duration": 0.3})
    env = RecordVideo(env, str(tmp_path), episode_trigger=lambda ep: True,
                      disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(1, np.float32))
        done = term or trunc
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_world_plain_float_reads_match_pybullet_and_numpy() -> None:
    # World.planar_state / camera_pose_from_base use plain floats on the hot path; check them
    # against PyBullet's Euler angles and the numpy form of the mount transform
    env = gym.make("crowrow_env:CropRow-v0", scenario="rough").unwrapped
    env.reset(seed=3)
    for _ in range(150):
        env.step(np.array([0.4], np.float32))
    world = env.plant.world
    centre, R_cw = map(np.array, camera_pose_from_base(*world.base_position_orientation(),
                                                       env.camera))
    pos, R_wb = world.base_pose_3d()
    np.testing.assert_allclose(centre, pos + R_wb @ env.camera.t_cr, atol=1e-12)
    np.testing.assert_allclose(R_cw, env.camera.R_cr @ R_wb.T, atol=1e-12)
    assert np.max(np.abs(R_cw - env.camera.R_cr)) > 1e-3  # the turn and the terrain tilt it
    pose, wheels, tipped = env.plant.state()
    full = world.full_state()
    np.testing.assert_allclose(pose, (*full.position[:2], full.rpy[2]), atol=1e-12)
    assert wheels == full.wheel_speeds
    roll, pitch = full.rpy[0], full.rpy[1]
    for limit in (0.5 * max(abs(roll), abs(pitch)), math.radians(45)):
        assert world.planar_state(limit)[2] == (abs(roll) > limit or abs(pitch) > limit)
        assert world.tipped_over(limit) == world.planar_state(limit)[2]
    assert not tipped
    # the dynamics' once-per-step read is the world's state now
    assert env.plant.state() == world.planar_state()
    c2, R2 = env.plant.camera_pose(env.camera, as_arrays=False)
    np.testing.assert_allclose(c2, centre, atol=1e-12)
    np.testing.assert_allclose(R2, R_cw, atol=1e-12)
    env.close()


def test_pybullet_dynamics_damage_on_its_own_read_matches_the_world() -> None:
    # PyBulletDynamics runs the damage sweep on the pose it reads once per control step;
    # the same commands through World.step's own periodic check must damage the same plants
    from crowrow_env.dynamics import PyBulletDynamics
    from crowrow_env.sim.field import FieldConfig, generate_field
    from crowrow_env.sim.robot import RobotSpec

    field = generate_field(FieldConfig(row_length=20.0), np.random.default_rng(4))
    a, b = (PyBulletDynamics(RobotSpec(), 200, 100) for _ in range(2))
    pose, w0 = (0.0, 0.3, 0.35), (7.5, 7.5)  # heading across the rows
    for dyn in (a, b):
        dyn.new_episode(field, 0.0, pose, w0)
    for k in range(300):
        wl, wr = 7.5 - 0.5 * math.sin(0.02 * k), 7.5 + 0.5 * math.sin(0.02 * k)
        state = a.step(wl, wr)
        b.world.apply_wheel_speeds(wl, wr)
        b.world.step(b.substeps)  # World.step's own damage check
    assert state == a.state() == b.world.planar_state()
    assert a.plants_damaged >= 3
    assert a.plants_damaged == b.plants_damaged
    np.testing.assert_array_equal(a.damaged, b.damaged)
    a.close(), b.close()


def test_subproc_vec_env_with_spawn() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("crowrow_env:CropRow-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "spawn"},
                        env_kwargs={"dynamics": "kinematic", "scenario_overrides": SHORT})
    obs = venv.reset()
    assert obs.shape == (2, 4)
    obs, rew, done, infos = venv.step(np.zeros((2, 1), np.float32))
    assert obs.shape == (2, 4) and rew.shape == (2,) and "cross_track_error" in infos[0]
    venv.close()
