"""The PyBullet world: driving, crop damage, tip-over, camera pose, determinism."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from crowrow_env.sim.field import FieldConfig, Plants, generate_field
from crowrow_env.sim.robot import RobotSpec, urdf_string
from crowrow_env.sim.world import World
from crowrow_env.vision.camera import CameraModel, camera_pose_from_base

SPEC = RobotSpec()


def _field_with(plants_xy, radius=0.05, rows=None):
    f = generate_field(FieldConfig(n_rows=3, row_length=12.0), np.random.default_rng(0))
    xy = np.asarray(plants_xy, dtype=float)
    n = len(xy)
    rows = np.full(n, f.followed_row) if rows is None else np.asarray(rows)
    f.plants = Plants(xy[:, 0], xy[:, 1], np.zeros(n), np.full(n, radius), np.full(n, 0.3),
                      rows, xy[:, 0].copy(), xy[:, 1].copy())
    return f


def _drive(w, wl, wr, steps):
    for _ in range(steps):
        w.apply_wheel_speeds(wl, wr)
        w.step()


def test_drive_straight():
    w = World(_field_with([[50.0, 5.0]]))
    for k in range(1, 51):  # a 0.5 s ramp from standstill: no wheel-spin at the start
        _drive(w, 0.1 * k, 0.1 * k, 2)
    _drive(w, 5.0, 5.0, 300)  # then 1.5 s at r * 5 = 1 m/s
    x, y, th = w.pose()
    assert 1.5 < x < 1.85
    assert abs(y) < 0.01 and abs(th) < 0.01
    st = w.full_state()
    assert st.wheel_speeds == pytest.approx((5.0, 5.0), abs=0.1)
    assert st.linear_velocity[0] == pytest.approx(1.0, abs=0.03)
    w.close()


def test_turn_sign_and_rate():
    w = World(_field_with([[50.0, 5.0]]))
    wl, wr = 4.0, 6.0
    _drive(w, wl, wr, 200)
    th0 = w.pose()[2]
    _drive(w, wl, wr, 200)
    rate = (w.pose()[2] - th0) / 1.0
    expected = SPEC.wheel_radius * (wr - wl) / SPEC.track  # docs/math.md: omega = r(wR - wL)/d
    assert rate > 0
    assert rate == pytest.approx(expected, rel=0.05)
    w.close()


def test_wheel_speed_limit():
    w = World(_field_with([[50.0, 5.0]]))
    _drive(w, 100.0, 100.0, 400)
    assert max(w.full_state().wheel_speeds) <= SPEC.wheel_speed_limit + 0.2
    w.close()


def test_damage_counted_once_under_a_wheel():
    d2 = SPEC.track / 2
    # plant 0 in the left wheel's track, plant 1 between the wheels, plant 2 in the
    # right track but beyond where the robot stops
    f = _field_with([[2.0, d2], [2.5, 0.0], [9.0, -d2]])
    w = World(f)
    _drive(w, 5.0, 5.0, 800)  # ~3.8 m: drive wheels and castors both pass plant 0
    assert w.pose()[0] > 3.5
    assert w.plants_damaged == 1
    assert w.damaged.tolist() == [True, False, False]
    _drive(w, 0.0, 0.0, 100)
    assert w.plants_damaged == 1
    w.reset((0.0, 0.0, 0.0))
    assert w.plants_damaged == 0


def test_damage_off_row_plant_and_castor():
    # a plant filed under another row (far from its row) is still found; reached by the
    # castor only when the robot starts past it
    d2 = SPEC.track / 2
    f = _field_with([[1.0, -d2]], rows=[0])
    w = World(f)
    w.reset((1.5, 0.0, 0.0))
    _drive(w, 5.0, 5.0, 300)
    assert w.plants_damaged == 1
    w.close()


def test_tipped_over():
    w = World(_field_with([[50.0, 5.0]]))
    assert not w.tipped_over()
    q = p.getQuaternionFromEuler([math.radians(60), 0.0, 0.3])
    p.resetBasePositionAndOrientation(w.robot_id, [0, 0, 0.6], q, physicsClientId=w.client_id)
    assert w.tipped_over()
    _drive(w, 0.0, 0.0, 200)
    assert w.tipped_over()  # it fell on its side
    w.close()


def test_camera_pose_level():
    cam = CameraModel()
    w = World(_field_with([[50.0, 5.0]]))
    pose = (1.0, -0.5, 0.7)
    w.reset(pose)
    centre, R_cw = map(np.array, camera_pose_from_base(*w.base_position_orientation(), cam))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    R_wr = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    want_c = np.array([pose[0], pose[1], 0.0]) + R_wr @ cam.t_cr
    np.testing.assert_allclose(centre, want_c, atol=5e-3)
    np.testing.assert_allclose(R_cw, cam.R_cr @ R_wr.T, atol=1e-9)
    assert w.pose() == pytest.approx(pose, abs=1e-9)
    w.close()


def test_rough_terrain_reset_and_drive():
    f = generate_field(FieldConfig(row_length=20.0, terrain_roughness=0.04),
                       np.random.default_rng(3))
    w = World(f)
    w.reset((2.0, 0.0, 0.0))
    _drive(w, 0.0, 0.0, 100)
    x, y, z = w.full_state().position
    assert abs(z - f.height_at(x, y)) < 0.02  # the axle point rests on the ground
    _drive(w, 5.0, 5.0, 400)
    assert w.pose()[0] > 3.5 and not w.tipped_over()
    w.close()


def test_terrain_corridor_is_the_same_ground_cropped():
    # a corridor crops the physics heightfield on its grid: inside it, the ground is the
    # full terrain's to float precision; the crop is much narrower than the field
    f = generate_field(FieldConfig(row_length=20.0, terrain_roughness=0.04),
                       np.random.default_rng(5))
    full, band = World(f), World(f, terrain_corridor=2.0)
    i0, i1, j0, j1 = band._terrain_window()
    nx, ny = f.terrain.shape
    assert (j1 - j0 + 1) * f.terrain.res < 4.0 + 3 * f.terrain.res < 0.5 * ny * f.terrain.res
    rng = np.random.default_rng(0)
    xs = rng.uniform(0.0, 20.0, 100)
    ys = f.row_offsets[f.followed_row] + rng.uniform(-1.9, 1.9, 100)

    def ground(w):
        p.resetBasePositionAndOrientation(w.robot_id, [0, 0, 50], [0, 0, 0, 1],
                                          physicsClientId=w.client_id)  # off the rays
        res = p.rayTestBatch([[x, y, 1.0] for x, y in zip(xs, ys)],
                             [[x, y, -1.0] for x, y in zip(xs, ys)],
                             physicsClientId=w.client_id)
        assert all(r[0] == w.terrain_id for r in res)
        return np.array([r[3][2] for r in res])

    np.testing.assert_allclose(ground(band), ground(full), atol=1e-8)
    np.testing.assert_allclose(ground(band), f.terrain.heights_at(xs, ys), atol=2e-3)
    # outside the corridor there is no ground
    y_out = f.row_offsets[f.followed_row] + 3.0
    out = p.rayTest([5.0, y_out, 1.0], [5.0, y_out, -1.0],
                    physicsClientId=band.client_id)[0]
    assert out[0] == -1
    with pytest.raises(ValueError, match="terrain_corridor"):
        World(f, terrain_corridor=0.0)
    full.close(), band.close()


def test_determinism_and_isolation():
    f = generate_field(FieldConfig(row_length=20.0, terrain_roughness=0.03),
                       np.random.default_rng(1))
    a, b = World(f), World(f)
    poses_a, poses_b = [], []
    for k in range(200):
        wl, wr = 5.0 + math.sin(k / 20), 5.0 - math.sin(k / 20)
        a.apply_wheel_speeds(wl, wr)
        b.apply_wheel_speeds(wl, wr)
        a.step()
        b.step()
        poses_a.append(a.pose())
        poses_b.append(b.pose())
    assert poses_a == poses_b
    assert a.client_id != b.client_id
    a.close()
    b.close()


def test_validation_and_asset():
    f = _field_with([[50.0, 5.0]])
    with pytest.raises(ValueError, match="physics_hz"):
        World(f, physics_hz=100)
    with pytest.raises(ValueError, match="RobotSpec.track"):
        RobotSpec(track=1.2)
    from crowrow_env.sim.robot import ASSETS

    assert (ASSETS / "soybot.urdf").read_text() == urdf_string(RobotSpec())


def test_damage_when_crossing_rows():
    d2 = SPEC.track / 2
    f = _field_with([[2.0 + d2, 0.0], [2.0, 0.0]])
    w = World(f)
    w.reset((2.0, -1.0, math.pi / 2))  # across the rows, +y
    _drive(w, 10.0, 10.0, 300)
    assert w.pose()[1] > 1.0
    # the right wheel and right castor run over plant 0; plant 1 passes between wheels
    assert w.damaged.tolist() == [True, False]
    w.close()


# ---------------------------------------------------------------- rough ground, suspension
def _bump_field(height=0.04, x0=1.5, y0=None, sigma=0.3):
    """A flat heightfield with one smooth bump under the left wheel track."""
    f = generate_field(FieldConfig(n_rows=3, row_length=10.0, margin=2.0,
                                   terrain_roughness=0.01), np.random.default_rng(0))
    t = f.terrain
    nx, ny = t.shape
    X = t.x0 + np.arange(nx)[:, None] * t.res
    Y = t.y0 + np.arange(ny)[None, :] * t.res
    y0 = SPEC.track / 2 if y0 is None else y0
    t.heights = height * np.exp(-((X - x0) ** 2 + (Y - y0) ** 2) / (2 * sigma**2))
    return f


def _drive_logging(w, speed, steps, ramp=50):
    loads, pivot = [], []
    for k in range(steps):
        s = speed * min(1.0, (k + 1) / ramp)
        w.apply_wheel_speeds(s, s)
        w.step()
        loads.append(w.wheel_loads())
        pivot.append(w.pivot_angle())
    return np.array(loads), np.degrees(pivot)


def test_bump_under_one_side_keeps_all_wheels_loaded():
    # 4 cm bump under the left track at x = 1.5 m: the drive wheel climbs it at ~1.5 s,
    # the left castor at ~3 s (1 m/s)
    w = World(_bump_field())
    loads, pivot = _drive_logging(w, 5.0, 900)
    assert w.pose()[0] > 4.0 and not w.tipped_over()
    loads = loads[60:]  # after the start transient
    all_down = (loads > 0).all(axis=1).mean()
    assert all_down > 0.98  # measured 0.996
    assert loads.mean(axis=0) == pytest.approx([475, 475, 110, 110], rel=0.1)
    # the beam rocks one way under the front wheel's climb, the other way under the
    # castor's, and stays inside its limit
    lim = math.degrees(SPEC.pivot_limit)
    assert pivot[:450].min() < -2.0 and pivot[450:].max() > 2.0  # measured -3.0, +3.0
    assert np.abs(pivot).max() < min(4.0, lim)
    w.close()
    # the rigid chassis on the same bump stands on three wheels much of the time
    w = World(_bump_field(), RobotSpec(rear_pivot=False))
    loads, pivot = _drive_logging(w, 5.0, 900)
    assert (loads[60:] > 0).all(axis=1).mean() < 0.8  # measured 0.63
    assert not pivot.any()
    w.close()


def test_rough_field_drive_keeps_contact():
    f = generate_field(FieldConfig(row_length=20.0, margin=2.0, terrain_roughness=0.03,
                                   terrain_wavelength=2.0), np.random.default_rng(5))
    w = World(f)
    w.reset((1.0, 0.0, 0.0))
    loads, pivot = [], []
    for k in range(800):  # 4 s at up to 1.5 m/s, weaving
        s = 7.5 * min(1.0, (k + 1) / 100)
        dw = 1.0 * math.sin(k / 60)
        w.apply_wheel_speeds(s - dw, s + dw)
        w.step()
        loads.append(w.wheel_loads())
        pivot.append(w.pivot_angle())
    loads = np.array(loads[100:])
    assert w.pose()[0] > 5.0 and not w.tipped_over()
    assert (loads > 0).mean(axis=0).min() > 0.985  # measured 0.996
    assert (loads > 0).all(axis=1).mean() > 0.98  # measured 0.994
    assert np.ptp(np.degrees(pivot)) > 2.5  # the beam follows the ground (measured 3.9)
    w.close()


def test_reset_settled_on_rough_ground():
    f = generate_field(FieldConfig(row_length=20.0, margin=2.0, terrain_roughness=0.05,
                                   terrain_wavelength=1.5), np.random.default_rng(2))
    w = World(f)
    for pose in ((3.0, 0.1, 0.2), (8.0, -0.3, -0.5)):
        w.reset(pose)
        z0, rpy0, a0 = w.full_state().position[2], w.full_state().rpy, w.pivot_angle()
        w.step()
        assert min(w.wheel_loads()) > 0  # all four wheels touch at once
        _drive(w, 0.0, 0.0, 100)
        st = w.full_state()
        # it rises ~5 mm: on a heightfield a tyre touches 3-4 triangles (stiffer)
        assert abs(st.position[2] - z0) < 0.008  # measured 5.0, 5.5 mm
        assert np.abs(np.subtract(st.rpy[:2], rpy0[:2])).max() < math.radians(0.3)
        assert abs(w.pivot_angle() - a0) < math.radians(0.3)  # measured 0.15, 0.04 deg
        assert abs(a0) > math.radians(1.5)  # the reset fitted the beam to the ground
        assert min(w.wheel_loads()) > 30
    w.close()


def test_flat_ground_static_equilibrium():
    w = World(_field_with([[50.0, 5.0]]))
    _drive(w, 0.0, 0.0, 200)
    st = w.full_state()
    assert abs(st.position[2]) < 5e-4  # the loaded wheels stand the base on the ground
    assert abs(st.rpy[0]) < 1e-3 and abs(st.rpy[1]) < 1e-3
    f_t, f_c = SPEC.static_loads()
    assert w.wheel_loads() == pytest.approx([f_t, f_t, f_c, f_c], rel=0.1)
    assert sum(w.wheel_loads()) == pytest.approx(SPEC.mass * 9.81, rel=0.01)
    w.close()


def test_suspension_spec_validation():
    with pytest.raises(ValueError, match="tyre_stiffness and tyre_damping"):
        RobotSpec(tyre_damping=0.0)
    with pytest.raises(ValueError, match="pivot_friction"):
        RobotSpec(pivot_friction=-1.0)
    with pytest.raises(ValueError, match="rear_pivot"):
        RobotSpec(rear_pivot=1)
    assert "rear_pivot_joint" in urdf_string(SPEC)
    assert "rear_axle" not in urdf_string(RobotSpec(rear_pivot=False))
