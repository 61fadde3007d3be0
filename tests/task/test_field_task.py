"""The whole-field task (crowrow_env.field_task), its observations, the row-end flag and
the analytic switcher (baselines.row_switch)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from baselines.row_switch import RowSwitcher
from crowrow_env.env import CropRowEnv

STILL = {"start": {"jitter_y": 0.0, "jitter_theta": 0.0}, "lag": [0.0, 0.0],
         "miscalibration": 0.0}


def _field_env(**overrides: Any) -> CropRowEnv:
    return CropRowEnv(scenario="field", task="field", obs_type="field_features",
                      dynamics="kinematic", scenario_overrides=overrides or None)


def _run(env: CropRowEnv, policy: Any, seed: int) -> tuple[dict, list[tuple]]:
    """Run one episode; the final info and the (phase, row, rows_completed) sequence."""
    obs, info = env.reset(seed=seed)
    seq = [(info["phase"], info["row"], info["rows_completed"])]
    start = True
    while True:
        action = policy(obs, start)
        start = False
        obs, reward, term, trunc, info = env.step(action)
        assert np.isfinite(reward) and env.observation_space.contains(obs)
        key = (info["phase"], info["row"], info["rows_completed"])
        if key != seq[-1]:
            seq.append(key)
        if term or trunc:
            return info, seq


def test_the_switcher_covers_a_validation_field_in_serpentine_order() -> None:
    env = _field_env(miscalibrate="camera")
    pol = RowSwitcher.from_env(env)
    info, seq = _run(env, lambda o, s: pol.predict(o, episode_start=s)[0], 99_000)
    m = info["success_metrics"]
    assert info["is_success"] and m["covered"] and m["rows_completed"] == 6
    assert m["failure"] is None and info["failure"] is None
    assert len(m["switch_times"]) == 5 and all(5.0 < t < 20.0 for t in m["switch_times"])
    assert len(m["entry_damages"]) == 6 and np.mean(m["entry_damages"]) <= 1.0
    assert max(m["headland_overruns"]) < 1.0
    assert m["rms_cross_track"] < 0.05 and m["in_row_distance"] > 6 * 25.0
    # the phases: enter row 0, drive it, turn, enter row 1, ... (the serpentine order)
    expected = [("entering", 0, 0), ("in_row", 0, 0)]
    for k in range(1, 6):
        expected += [("headland", k, k), ("entering", k, k), ("in_row", k, k)]
    assert seq == [*expected, ("in_row", 5, 6)]  # the last row completed: done
    # the even rows are driven along +x, the odd ones back along -x: the end is x ~ 0
    assert info["pose"][0] < 1.0 and info["pose"][1] == pytest.approx(5 * 0.75, abs=0.1)
    env.close()


def test_driving_straight_out_of_the_headland_leaves_the_boundary() -> None:
    env = _field_env(**STILL)
    info, seq = _run(env, lambda o, s: np.zeros(1, np.float32), 3)
    assert info["failure"] == "boundary" and not info["is_success"]
    assert info["rows_completed"] == 1 and seq[-1][0] == "headland"
    # the axle left the headland's outer edge (36 m) grown by the margin (2 m)
    assert 38.0 < info["pose"][0] < 38.1
    assert info["headland_overrun"] > 2.0  # the body, well past the edge
    assert info["reward_terms"]["termination"] < 0
    env.close()


def test_driving_beside_the_first_row_misses_it() -> None:
    env = _field_env(**{**STILL, "start": {"y": -0.45, "jitter_y": 0.0, "jitter_theta": 0.0},
                        "coverage": {"damage_per_entry": 1000}})
    info, _ = _run(env, lambda o, s: np.zeros(1, np.float32), 3)
    assert info["failure"] == "missed_row" and info["phase"] == "entering"
    assert info["pose"][0] == pytest.approx(3.0, abs=0.05)  # at the entry's end
    env.close()


def test_driving_a_wheel_over_the_row_is_entry_damage() -> None:
    env = _field_env(**{**STILL, "start": {"y": 0.375, "jitter_y": 0.0,
                                           "jitter_theta": 0.0}})
    info, _ = _run(env, lambda o, s: np.zeros(1, np.float32), 3)
    assert info["failure"] == "entry_damage" and info["entry_damage"] == 6  # > 5
    assert info["pose"][0] < 3.0
    env.close()


def test_the_row_end_flag_and_odometry_of_the_observation() -> None:
    env = _field_env(**STILL)
    obs, info = env.reset(seed=5)
    assert obs.shape == (7,) and obs[3] == 1.0 and obs[6] == 0.0  # row 0 ahead
    flags, valid = [], []
    for _ in range(2200):  # to x ~ 32: past the row's end, into the headland
        obs, _, term, trunc, info = env.step(np.zeros(1, np.float32))
        flags.append((info["pose"][0], obs[6]))
        valid.append((info["pose"][0], obs[3]))
        assert obs[4] == pytest.approx(1.5 * env.dt, rel=1e-6) and obs[5] == 0.0
        if term or trunc:
            break
    on = [x for x, f in flags if f == 1.0]
    assert on and 23.0 < min(on) < 27.0  # the far end comes into view ~5 m ahead
    assert all(f == 0.0 for x, f in flags if x < 22.0)
    last_valid = max(x for x, v in valid if v == 1.0)
    assert 29.0 < last_valid < 30.0  # the features end as the last plants leave view
    env.close()


def test_the_row_end_detector_sees_the_plants_stop() -> None:
    from crowrow_env.scenario import load_scenario
    from crowrow_env.sim.layout import generate_layout_field
    from crowrow_env.vision.camera import CameraModel
    from crowrow_env.vision.perception import RowDetector
    from crowrow_env.vision.render import Renderer
    from crowrow_env.vision.row_end import RowEndDetector

    sc = load_scenario("field", {"field": {"weed_density": 0.0, "gap_prob": 0.0}})
    assert sc.layout is not None
    fld, _ = generate_layout_field(sc.field, sc.layout, np.random.default_rng(2))
    cam = CameraModel().with_resolution(160, 120)
    r = Renderer(fld, cam)
    det = RowDetector(camera=cam, plant_height=0.15)
    ends = RowEndDetector()
    seen = []
    try:
        for x in np.arange(5.0, 29.6, 0.25):
            img = r.render_pose((float(x), 0.0, 0.0))
            f = det.detect(img)
            seen.append((float(x), ends.update(img, det.debug.roi, det.debug.mask), f.valid))
    finally:
        r.close()
    assert all(valid for x, _, valid in seen if x < 27.0)
    assert not any(flag for x, flag, _ in seen if x < 20.0)  # mid-row: no end
    on = [x for x, flag, _ in seen if flag]
    assert on and 22.0 < min(on) < 28.5
    # hysteresis: once seen it stays seen to the end
    assert all(flag for x, flag, _ in seen if x >= min(on))


def test_the_switcher_covers_a_skip_one_field() -> None:
    env = _field_env(miscalibrate="camera", coverage={"pattern": "skip_one", "rows": 4})
    pol = RowSwitcher.from_env(env)
    info, seq = _run(env, lambda o, s: pol.predict(o, episode_start=s)[0], 99_001)
    assert info["is_success"] and info["rows_completed"] == 4
    assert [row for phase, row, done in seq if phase == "in_row" and done < 4] == [0, 2, 4, 5]
    env.close()
