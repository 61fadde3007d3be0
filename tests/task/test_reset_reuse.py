"""One PyBullet world per env: a reused world gives, for reset(seed=s), the episode a fresh
env gives, bit for bit; the ground window follows the robot and is the terrain's own
heights."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from crowrow_env.env import CropRowEnv
from crowrow_env.sim.field import FieldConfig, generate_field
from crowrow_env.sim.world import WINDOW_KEEP, World


def _follow(info: dict) -> np.ndarray:
    """A P law on the true cross-track and heading errors: stays on the row."""
    w = -1.0 * info["cross_track_error"] - 2.0 * info["heading_error"]
    return np.array([min(max(w, -1.5), 1.5)], np.float32)


def _episode(env: CropRowEnv, seed: int, steps: int = 300) -> list:
    """Everything an episode shows: observations, poses, cross-track, rewards, flags."""
    obs, info = env.reset(seed=seed)
    out = [obs.tolist(), info["pose"], info["cross_track_error"]]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(_follow(info))
        out.append((obs.tolist(), info["pose"], info["cross_track_error"], r,
                    info["plants_damaged"], term, trunc))
        if term or trunc:
            break
    return out


def _run_off(env: CropRowEnv, seed: int) -> dict:
    """An episode that drives off the row until it is terminated."""
    env.reset(seed=seed)
    for _ in range(3000):
        _, _, term, trunc, info = env.step(np.array([1.5], np.float32))
        if term or trunc:
            break
    assert term
    return info


@pytest.mark.parametrize("scenario", ["paper", "rough"])
def test_reused_world_gives_the_fresh_envs_episode_bitwise(scenario: str) -> None:
    fresh = CropRowEnv(scenario=scenario)
    want = _episode(fresh, 7)
    fresh.close()
    assert len(want) == 303  # 300 steps on the row: the windows were rebuilt on the way
    env = CropRowEnv(scenario=scenario)
    _episode(env, 3, 150)
    world = env.plant.world
    info = _run_off(env, 4)  # a terminated episode: the robot far off its row
    assert abs(info["cross_track_error"]) > 0.3
    assert env.plant.world is world  # the same PyBullet world throughout
    assert _episode(env, 7) == want
    assert _episode(env, 7) == want  # and again, right after itself
    env.close()


def test_the_window_follows_the_robot_and_is_rebuilt_at_reset() -> None:
    env = CropRowEnv(scenario="paper")
    _, info = env.reset(seed=2)
    world = env.plant.world
    builds = world.terrain_builds
    x0, x1, _, _ = world.ground_box
    assert x1 - x0 < 8.0  # a window, not the 100 m row
    for _ in range(600):  # 6 s at 1.5 m/s: ~9 m, past two window lengths
        _, _, term, trunc, info = env.step(_follow(info))
        assert not (term or trunc)
        x, y, th = info["pose"]
        gx0, gx1, gy0, gy1 = world.ground_box
        assert gx0 < x - 1.4 and x + 0.2 < gx1 and gy0 < y - 0.4 and y + 0.4 < gy1
    assert world.terrain_builds >= builds + 2
    env.reset(seed=2)
    assert world.ground_box[0] == x0  # back at the start window
    env.close()


def test_window_ground_is_the_terrains_heights() -> None:
    f = generate_field(FieldConfig(row_length=20.0, terrain_roughness=0.04),
                       np.random.default_rng(5))
    full, win = World(f), World(f, terrain_window=3.0)
    win.reset((4.0, 0.0, 0.1))
    gx0, gx1, gy0, gy1 = win.ground_box
    assert 3.0 < gx1 - gx0 < 7.0 and gy1 - gy0 < 3.0
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(gx0 + 0.05, gx1 - 0.05, 60), rng.uniform(gy0 + 0.05, gy1 - 0.05, 60)

    def ground(w: World) -> np.ndarray:
        p.resetBasePositionAndOrientation(w.robot_id, [0, 0, 50], [0, 0, 0, 1],
                                          physicsClientId=w.client_id)  # off the rays
        res = p.rayTestBatch([[x, y, 1.0] for x, y in zip(xs, ys)],
                             [[x, y, -1.0] for x, y in zip(xs, ys)],
                             physicsClientId=w.client_id)
        assert all(r[0] == w.terrain_id for r in res)
        return np.array([r[3][2] for r in res])

    np.testing.assert_allclose(ground(win), ground(full), atol=1e-6)
    # no ground beyond the window
    out = p.rayTest([gx1 + 1.0, 0.0, 1.0], [gx1 + 1.0, 0.0, -1.0],
                    physicsClientId=win.client_id)[0]
    assert out[0] == -1
    # follow: inside the keep margin nothing happens; beyond it the window moves
    builds = win.terrain_builds
    assert not win.follow(4.0, 0.0, 0.1)
    assert win.follow(gx1 - WINDOW_KEEP + 0.01 - 0.2, 0.0, 0.0)  # the wheel front past it
    assert win.terrain_builds == builds + 1 and win.ground_box[0] > gx0
    with pytest.raises(ValueError, match="terrain_window"):
        World(f, terrain_window=-1.0)
    full.close(), win.close()


def test_windowed_ground_drives_as_the_cropped_one_does() -> None:
    # Cropping the heightfield (a corridor) already changes the float rounding of the
    # contacts, and the rocking robot amplifies it: centimetres in 10 s. A window, also
    # rebuilt under the robot (its contact cache dropped for one step), stays as close
    # to the whole heightfield's trajectory as the corridor does.
    f = generate_field(FieldConfig(row_length=30.0, terrain_roughness=0.03,
                                   terrain_wavelength=2.0), np.random.default_rng(1))
    worlds = (World(f), World(f, terrain_corridor=3.0),
              World(f, terrain_corridor=3.0, terrain_window=4.0))
    full, band, win = worlds
    for w in worlds:
        w.reset((0.0, 0.1, 0.05))
    builds = win.terrain_builds
    worst = [0.0, 0.0]
    for k in range(2000):  # 10 s, up to 1 m/s
        wl = wr = min(5.0, 0.05 * (k + 1))
        turn = 0.5 * math.sin(k / 150)
        for w in worlds:
            w.apply_wheel_speeds(wl - turn, wr + turn)
            w.step()
        a = full.pose()
        for i, w in enumerate((band, win)):
            b = w.pose()
            worst[i] = max(worst[i], math.hypot(a[0] - b[0], a[1] - b[1]))
    assert win.terrain_builds >= builds + 2 and full.pose()[0] > 8.0
    assert 0.0 < worst[0] < 0.1  # the corridor: measured 5.3 cm
    assert worst[1] < 2.0 * worst[0] + 0.005, worst  # the window: measured 4.2 cm
    for w in worlds:
        w.close()


def test_rgb_env_reuses_its_world_and_repeats_the_episode() -> None:
    env = CropRowEnv(scenario="paper", obs_type="rgb")
    first, _ = env.reset(seed=5)
    frames = [env.step(np.zeros(1, np.float32))[0] for _ in range(10)]
    env.reset(seed=6)
    env.step(np.zeros(1, np.float32))
    again, _ = env.reset(seed=5)
    assert again.shape == (120, 160, 3) and np.array_equal(again, first)
    for f in frames:
        assert np.array_equal(env.step(np.zeros(1, np.float32))[0], f)
    env.close()
