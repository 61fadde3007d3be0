"""Field generation, validation and geometric queries."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from crowrow_env.sim.field import FieldConfig, generate_field
from crowrow_env.vision.camera import CameraModel


def test_seeded_determinism():
    cfg = FieldConfig(weed_density=1.0, terrain_roughness=0.05, shape="sinusoid")
    a = generate_field(cfg, np.random.default_rng(7))
    b = generate_field(cfg, np.random.default_rng(7))
    c = generate_field(cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a.plants.x, b.plants.x)
    np.testing.assert_array_equal(a.weeds.y, b.weeds.y)
    np.testing.assert_array_equal(a.terrain.heights, b.terrain.heights)
    assert len(a.plants) != len(c.plants) or not np.array_equal(a.plants.x, c.plants.x)


def test_rows_and_plant_statistics():
    cfg = FieldConfig(n_rows=5, gap_prob=0.2, plant_spacing=0.25, plant_spacing_jitter=0.2,
                      lateral_jitter=0.03)
    f = generate_field(cfg, np.random.default_rng(0))
    mid = f.followed_row
    assert mid == 2
    np.testing.assert_allclose(f.row_offsets, [-1.5, -0.75, 0.0, 0.75, 1.5])
    np.testing.assert_allclose(f.centerlines[mid][0], [0.0, 0.0])
    per_row = np.bincount(f.plants.row, minlength=5)
    expected = cfg.row_length / cfg.plant_spacing * (1 - cfg.gap_prob)
    assert np.all(np.abs(per_row - expected) < 0.1 * expected)
    lat = f.plants.y - f.row_offsets[f.plants.row]
    assert abs(lat.std() - 0.03) < 0.004 and abs(lat.mean()) < 0.004
    assert np.all((f.plants.s >= 0) & (f.plants.s <= cfg.row_length))
    assert np.all(f.plants.z == 0.0)  # flat terrain
    # no gaps and no jitter: a regular lattice
    reg = generate_field(FieldConfig(gap_prob=0.0, plant_spacing_jitter=0.0),
                         np.random.default_rng(0))
    s = np.sort(reg.plants.s[reg.plants.row == 0])
    np.testing.assert_allclose(np.diff(s), 0.25, atol=1e-9)


def test_weeds_and_terrain():
    cfg = FieldConfig(weed_density=2.0, terrain_roughness=0.04, terrain_wavelength=2.0)
    f = generate_field(cfg, np.random.default_rng(0))
    area = cfg.row_length * cfg.n_rows * cfg.row_spacing
    assert abs(len(f.weeds) - 2.0 * area) < 5 * math.sqrt(2.0 * area)
    assert np.all(f.weeds.row == -1)
    assert abs(np.abs(f.terrain.heights).max() - 0.04) < 0.005
    assert abs(f.height_at(0.0, 0.0)) < 1e-12
    np.testing.assert_allclose(f.plants.z, f.terrain.heights_at(f.plants.x, f.plants.y))
    x, y = 12.34, -0.56
    assert abs(f.height_at(x, y) - f.terrain.heights_at([x], [y])[0]) < 1e-12


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(n_rows=0), "n_rows"),
        (dict(row_spacing=-1.0), "row_spacing"),
        (dict(gap_prob=1.0), "gap_prob"),
        (dict(plant_spacing=0.0), "plant_spacing"),
        (dict(shape="zigzag"), "shape"),
        (dict(shape="arc", curvature=1.0), "curvature"),
        (dict(shape="arc", curvature=0.1, row_length=100.0), "curvature"),
        (dict(shape="sinusoid", sine_amplitude=5.0, sine_wavelength=10.0), "sine_amplitude"),
        (dict(terrain_roughness=-0.1), "terrain_roughness"),
        (dict(lateral_jitter=float("nan")), "lateral_jitter"),
    ],
)
def test_config_validation(kwargs, name):
    with pytest.raises(ValueError, match=f"FieldConfig.{name}"):
        FieldConfig(**kwargs)


def test_track_straight():
    f = generate_field(FieldConfig(row_length=20.0), np.random.default_rng(0))
    ct, head, s = f.track((3.0, 0.2))
    assert (ct, head, s) == (0.2, 0.0, 3.0)  # left of the row: positive
    assert f.track((3.0, -0.1))[0] == pytest.approx(-0.1)
    assert f.track((3.0, 0.8), row=3)[0] == pytest.approx(0.05)
    t0 = time.perf_counter()
    for _ in range(20000):
        f.track((3.0, 0.2))
    assert (time.perf_counter() - t0) / 20000 < 20e-6
    assert not f.end_of_row(19.9) and f.end_of_row(20.0)


@pytest.mark.parametrize("k", [0.05, -0.05])
def test_track_arc(k):
    f = generate_field(FieldConfig(shape="arc", curvature=k, row_length=40.0),
                       np.random.default_rng(0))
    R = 1.0 / k
    for s in (0.0, 5.0, 23.0):
        h = k * s
        p = np.array([math.sin(h) / k, (1 - math.cos(h)) / k])
        n = np.array([-math.sin(h), math.cos(h)])  # left normal
        ct, head, s_got = f.track(p + 0.3 * n)
        assert ct == pytest.approx(0.3, abs=1e-9)
        assert head == pytest.approx(h, abs=1e-9)
        assert s_got == pytest.approx(s, abs=1e-9)
        # the dense polyline agrees
        i = int(round(s / 0.05))
        np.testing.assert_allclose(f.centerlines[f.followed_row][i], p, atol=1e-6)
    assert abs(R) == pytest.approx(20.0)


def test_track_sinusoid_matches_polyline():
    cfg = FieldConfig(shape="sinusoid", sine_amplitude=1.0, sine_wavelength=30.0)
    f = generate_field(cfg, np.random.default_rng(0))
    line = f.centerlines[f.followed_row]
    for i in (10, 400, 1500):
        h = f.headings[i]
        n = np.array([-math.sin(h), math.cos(h)])
        ct, head, s = f.track(line[i] - 0.25 * n)
        assert ct == pytest.approx(-0.25, abs=2e-3)
        assert head == pytest.approx(h, abs=0.02)
        assert s == pytest.approx(f.s_samples[i], abs=5e-3)
    # arc length of the polyline is its parameter
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    assert seg == pytest.approx(cfg.row_length, rel=1e-3)


def test_row_line_straight_is_the_row():
    f = generate_field(FieldConfig(row_length=20.0), np.random.default_rng(0))
    pt, d = f.row_line((3.0, 0.2, 0.3))
    assert pt[1] == 0.0 and tuple(d) == (1.0, 0.0)
    pt, d = f.row_line((3.0, 0.2, 0.3), row=1)
    assert pt[1] == pytest.approx(-0.75)
    feats = CameraModel().line_features((0.0, 0.0, 0.0), pt * 0 + [0, 0], d)
    assert feats.valid and feats.x_v == pytest.approx(0.0, abs=1e-9)
    assert feats.theta_v == pytest.approx(0.0, abs=1e-9)


def test_row_line_arc_direction_and_fit():
    k = 0.1
    f = generate_field(FieldConfig(shape="arc", curvature=k, row_length=30.0),
                       np.random.default_rng(0))
    pt, d = f.row_line((0.0, 0.0, 0.0))
    assert d[0] > 0.9 and d[1] > 0  # forward, leaning left along the arc
    # the chord direction of the arc between ~0.56 and ~5.66 m ahead
    assert math.atan2(d[1], d[0]) == pytest.approx(k * (0.56 + 5.66) / 2, abs=0.05)
    # the centroid of the samples lies inside the arc, within the chord's sagitta
    ct, _, _ = f.track(pt)
    assert 0.0 < ct < 5.1**2 / (8 * 10.0)
    # past the end of the row: falls back to the tangent
    pt, d = f.row_line((40.0, 0.0, 0.0))
    assert np.isfinite(pt).all() and abs(np.linalg.norm(d) - 1) < 1e-9


def test_track_sinusoid_against_brute_force():
    f = generate_field(FieldConfig(shape="sinusoid"), np.random.default_rng(0))
    line = f.centerlines[f.followed_row]
    A, E = line[:-1], line[1:] - line[:-1]
    rng = np.random.default_rng(1)
    q = np.array([5.0, 0.0])
    for k in range(400):  # alternate jumps (global search) and small moves (local walk)
        q = np.array([rng.uniform(1, 99), rng.uniform(-1.5, 1.5)]) if k % 2 else (
            q + rng.normal(0, 0.3, 2))
        ct, _, s = f.track(q)
        t = np.clip(((q - A) * E).sum(1) / (E * E).sum(1), 0, 1)
        d = np.hypot(*(A + t[:, None] * E - q).T).min()
        if 0 < s < f.row_length:
            assert abs(ct) == pytest.approx(d, abs=1e-5)


@pytest.mark.parametrize("followed, index", [("middle", 2), ("left", 4), ("right", 0)])
def test_followed_row_choice(followed: str, index: int) -> None:
    cfg = FieldConfig(n_rows=5, followed=followed, row_length=10.0)
    f = generate_field(cfg, np.random.default_rng(0))
    assert f.followed_row == index
    assert f.row_offsets[index] == 0.0  # the followed row is the world's y = 0 line
    assert np.allclose(np.diff(f.row_offsets), cfg.row_spacing)  # row j + 1 is left of j
    if followed == "left":  # a robot on its left is outside the field
        assert f.row_offsets.max() == 0.0
        assert np.all(f.plants.y[f.plants.row != index] < -0.5)
    ct, _, _ = f.track((3.0, 0.6))
    assert ct == pytest.approx(0.6)
    with pytest.raises(ValueError, match="followed"):
        FieldConfig(followed="centre")
