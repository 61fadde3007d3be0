"""A whole field: headlands, gaps, the outer boundary, the turning needs and the
``field`` / ``field_gaps`` scenarios' validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowrow_env.coverage import (
    body_reach,
    headland_needed,
    row_order,
    time_needed,
    turn_path,
    turn_reach,
)
from crowrow_env.scenario import ScenarioError, load_scenario
from crowrow_env.sim.field import FieldConfig, generate_field
from crowrow_env.sim.layout import FieldLayout, boundary, generate_layout_field
from crowrow_env.sim.robot import RobotSpec

CFG = FieldConfig(n_rows=6, followed="right", row_length=30.0, weed_density=0.5)


def test_a_layout_keeps_the_base_fields_plants_and_adds_headland_weeds() -> None:
    base = generate_field(CFG, np.random.default_rng(4))
    f, gaps = generate_layout_field(CFG, FieldLayout(headland=6.0), np.random.default_rng(4))
    assert all(len(g) == 0 for g in gaps)
    np.testing.assert_array_equal(f.plants.x, base.plants.x)
    np.testing.assert_array_equal(f.plants.y, base.plants.y)
    n0 = len(base.weeds)
    np.testing.assert_array_equal(f.weeds.x[:n0], base.weeds.x)  # the rows' weeds first
    extra = f.weeds.x[n0:]
    assert len(extra) > 20
    in_head = ((extra >= -6.0) & (extra <= 0.0)) | ((extra >= 30.0) & (extra <= 36.0))
    assert in_head.all()
    assert (extra < 0).any() and (extra > 30).any()  # both headlands
    # density like the rows': weeds per m^2 over the rows' band
    band = (f.row_offsets.max() - f.row_offsets.min()) + CFG.row_spacing
    expected = CFG.weed_density * 2 * 6.0 * band
    assert abs(len(extra) - expected) < 4 * math.sqrt(expected)
    # plants only along the rows, which end
    assert f.plants.x.min() >= 0.0 and f.plants.x.max() <= 30.0
    b = boundary(f, FieldLayout(headland=6.0))
    assert (b.x0, b.x1, b.y0, b.y1) == (-6.0, 36.0, -6.0, 5 * 0.75 + 6.0)
    x0, x1, y0, y1 = f.terrain.extent
    assert x0 <= b.x0 and x1 >= b.x1 and y0 <= b.y0 and y1 >= b.y1  # ground everywhere


def test_gaps_remove_the_plants_of_each_gap_and_nothing_else() -> None:
    lay = FieldLayout(headland=6.0, gap_length=1.0, gap_spacing=8.0)
    base = generate_field(CFG, np.random.default_rng(9))
    f, gaps = generate_layout_field(CFG, lay, np.random.default_rng(9))
    assert sum(len(g) for g in gaps) >= 6  # ~ 6 rows x 28 m / 8 m
    base_xy = {(round(x, 9), r) for x, r in zip(base.plants.x, base.plants.row)}
    kept = {(round(x, 9), r) for x, r in zip(f.plants.x, f.plants.row)}
    assert kept <= base_xy
    for (x, row) in base_xy - kept:  # each removed plant lies in a gap of its row
        g = gaps[row]
        assert ((g[:, 0] <= x) & (x < g[:, 1])).any()
    for row, g in enumerate(gaps):
        on = f.plants.row == row
        for a, b in g:
            assert b - a == pytest.approx(1.0)
            assert 1.0 <= a and b <= 29.0  # a row starts and ends with plants
            assert not ((f.plants.x[on] >= a) & (f.plants.x[on] < b)).any()
    # the same seed without gaps: the same plants
    f0, _ = generate_layout_field(CFG, FieldLayout(headland=6.0), np.random.default_rng(9))
    np.testing.assert_array_equal(f0.plants.x, base.plants.x)


def test_the_camera_sees_the_plants_stop_at_the_row_end() -> None:
    from crowrow_env.vision.camera import CameraModel
    from crowrow_env.vision.render import Renderer

    cfg = FieldConfig(n_rows=6, followed="right", row_length=30.0, weed_density=0.0)
    f, _ = generate_layout_field(cfg, FieldLayout(), np.random.default_rng(0))
    r = Renderer(f, CameraModel().with_resolution(160, 120))
    try:
        def green(x: float) -> tuple[float, float]:
            img = r.render_pose((x, 0.0, 0.0)).astype(int)
            g = img[:, :, 1] - img[:, :, 0] > 30
            return float(g[:60].mean()), float(g[60:].mean())

        far_mid, near_mid = green(10.0)
        far_end, near_end = green(28.0)  # the row ends ~1.5 m ahead of the camera
        assert far_mid > 0.05 and near_mid > 0.05
        assert far_end < 0.3 * far_mid and near_end > 0.05
        assert green(31.0) == (0.0, 0.0)  # in the headland: soil only
    finally:
        r.close()


def test_the_robot_drives_on_the_headland_ground() -> None:
    from crowrow_env.sim.world import World

    cfg = FieldConfig(n_rows=6, followed="right", row_length=30.0, terrain_roughness=0.03)
    f, _ = generate_layout_field(cfg, FieldLayout(), np.random.default_rng(1))
    w = World(f, terrain_window=3.0)
    try:
        w.reset((33.0, 2.0, math.pi / 2))
        for _ in range(400):  # 2 s at ~1 m/s across the headland
            w.apply_wheel_speeds(5.0, 5.0)
            w.step()
        (x, y, z), _ = w.base_position_orientation()
        assert 33.0 - 0.2 < x < 33.0 + 0.2 and y > 3.0  # drove along +y
        assert abs(z - f.height_at(x, y)) < 0.05  # on the ground, not fallen through
        assert not w.tipped_over()
    finally:
        w.close()


def _simulate_turn(w: float, R: float, dt: float = 1e-4) -> tuple[float, float, float]:
    """Max forward reach of the axle, path length and max reach of the body's corners
    (the default robot) of the omega (or U) turn of the module docstring, integrated as
    a unicycle at speed 1 (left switch: turn right, left, right)."""
    spec = RobotSpec()
    corners = [(a, b) for a in (spec.front_overhang, spec.front_overhang - spec.length)
               for b in (-spec.width / 2, spec.width / 2)]
    if w >= 2 * R:
        arcs = [(1, math.pi / 2), (0, w - 2 * R), (1, math.pi / 2)]
    else:
        x2 = math.sqrt(4 * R * R - (R + w / 2) ** 2)
        a = math.pi / 2 - math.atan2(R + w / 2, x2)
        arcs = [(-1, a), (1, math.pi + 2 * a), (-1, a)]
    x = y = th = 0.0
    reach = path = body = 0.0
    for sign, amount in arcs:
        length = amount * R if sign != 0 else amount
        n = int(round(length / dt))
        for _ in range(n):
            x += math.cos(th) * dt
            y += math.sin(th) * dt
            th += sign * dt / R
            reach = max(reach, x)
            c, s_ = math.cos(th), math.sin(th)
            body = max(body, max(x + c * a - s_ * b for a, b in corners))
        path += length
    assert abs(y - w) < 1e-3 and abs(x) < 1e-3  # back at the start's x, on the next row
    assert abs(math.cos(th) + 1) < 1e-6  # heading back
    return reach, path, body


@pytest.mark.parametrize(("w", "R"), [(0.75, 1.5), (1.5, 1.0), (0.75, 1.0), (3.5, 1.5)])
def test_turn_reach_and_path_are_those_of_the_turn(w: float, R: float) -> None:
    reach, path, body = _simulate_turn(w, R)
    assert turn_reach(w, R) == pytest.approx(reach, abs=2e-3)
    assert turn_path(w, R) == pytest.approx(path, abs=2e-3)
    assert body_reach(w, R, RobotSpec()) == pytest.approx(body, abs=2e-3)


def test_row_orders() -> None:
    assert row_order(6, 6, "next_row") == [0, 1, 2, 3, 4, 5]
    assert row_order(6, 6, "skip_one") == [0, 2, 4, 5, 3, 1]
    assert row_order(5, 5, "skip_one") == [0, 2, 4, 3, 1]
    assert row_order(6, 3, "skip_one") == [0, 2, 4]
    for n in range(1, 9):
        assert sorted(row_order(n, n, "skip_one")) == list(range(n))


def test_the_shipped_field_scenarios() -> None:
    f = load_scenario("field")
    g = load_scenario("field_gaps")
    assert f.field.n_rows == 6 and f.field.row_length == 30.0 and f.field.row_spacing == 0.75
    assert f.layout is not None and f.layout.headland == 6.0 and f.layout.gap_length == 0.0
    assert g.layout is not None and g.layout.gap_length == 1.0
    assert f.coverage is not None and f.coverage.rows is None
    need = headland_needed(6, 6, "next_row", 0.75, 1.5, 1.5)
    assert 5.0 < need < 6.0 and f.coverage.turn_omega == 1.5
    assert time_needed(6, 6, "next_row", 0.75, 30.0, 1.5, 1.5) < f.duration
    assert load_scenario("paper").layout is None and load_scenario("paper").coverage is None


@pytest.mark.parametrize(("overrides", "key"), [
    ({"layout": {"headland": 4.5}}, "layout.headland"),
    ({"v_d": 2.5}, "layout.headland"),  # a wider turn at the same yaw rate
    ({"coverage": {"rows": 7}}, "coverage.rows"),
    ({"field": {"row_length": 300.0}}, "field.row_length"),
    ({"duration": 100.0}, "field.row_length"),
    ({"field": {"followed": "middle"}}, "field.followed"),
    ({"field": {"shape": "arc"}}, "field.shape"),
    ({"field": {"margin": 3.0}}, "field.margin"),
    ({"coverage": {"pattern": "zigzag"}}, "coverage.pattern"),
    ({"coverage": None}, "coverage"),
    ({"layout": {"gap_length": 1.0, "gap_spacing": 1.0}}, "layout"),
])
def test_bad_field_input_names_the_key(overrides: dict, key: str) -> None:
    with pytest.raises(ScenarioError, match=f"scenario key '{key}'"):
        load_scenario("field", overrides)


def test_a_narrower_headland_fits_a_skip_one_pattern_of_three_rows() -> None:
    # K = 3 rows skipping one: every switch crosses 1.5 m, which needs less headland
    need = headland_needed(6, 3, "skip_one", 0.75, 1.5, 1.5)
    assert need < 4.9 < headland_needed(6, 6, "next_row", 0.75, 1.5, 1.5)
    sc = load_scenario("field", {"layout": {"headland": 4.9},
                                 "coverage": {"rows": 3, "pattern": "skip_one"}})
    assert sc.layout is not None and sc.layout.headland == 4.9 > need
    with pytest.raises(ScenarioError, match="layout.headland"):
        load_scenario("field", {"layout": {"headland": 4.9}})
