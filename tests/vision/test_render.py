"""The renderer puts 3-D points where CameraModel.project says, and composites the ground."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from crowrow_env.sim.field import FieldConfig, generate_field
from crowrow_env.vision.camera import CameraModel
from crowrow_env.vision.render import Appearance, Renderer, default_render_scale, top_down


@pytest.fixture(scope="module")
def bare_field():
    """A field with a single, far-away plant row (nothing near the markers)."""
    cfg = FieldConfig(n_rows=1, row_length=30.0, plant_spacing=1.0, gap_prob=0.0)
    return generate_field(cfg, np.random.default_rng(0))


MARKERS = [(1.5, 0.0), (2.5, 0.6), (3.5, -0.9), (4.5, 1.2), (2.0, -0.4)]


def _centroids(img_seg, ids):
    out = []
    for b in ids:
        rows, cols = np.nonzero(img_seg == b)
        assert rows.size > 0, f"marker {b} not drawn"
        out.append((cols.mean() + 0.5, rows.mean() + 0.5))  # pixel centres
    return np.array(out)


@pytest.mark.parametrize(
    "cam",
    [
        CameraModel(),
        CameraModel().with_resolution(160, 120),
        dataclasses.replace(CameraModel(), x_v0=23.0, y_v0=-17.0),
        dataclasses.replace(CameraModel(), x_v0=-11.0, y_v0=9.0).with_resolution(320, 240),
    ],
    ids=["640x480", "160x120", "640x480-pp", "320x240-pp"],
)
def test_markers_land_where_projected(bare_field, cam):
    r = Renderer(bare_field, cam)
    pose = (-20.0, 0.0, 0.0)  # the row starts 20 m ahead: only the markers are in view
    pts = np.array([[pose[0] + cam.t_x + a, pose[1] + b, 0.0] for a, b in MARKERS])
    # small spheres centred ON the ground points (their silhouette centroid is the point)
    radius = 0.03 * max(1.0, 640 / cam.W) ** 0.5
    ids = [r.add_marker(pt, radius=radius) for pt in pts]
    img, seg = r.render_pose(pose, segmentation=True)
    assert img.shape == (cam.H, cam.W, 3) and img.dtype == np.uint8
    got = _centroids(seg, ids)
    want = cam.project(pts, pose) + np.array([cam.W / 2, cam.H / 2])
    # the silhouette of a sphere is a conic whose centroid is the projected centre to
    # well under a pixel at these distances
    np.testing.assert_allclose(got, want, atol=1.0)
    assert np.all(np.abs((got - want).mean(axis=0)) < 0.25)  # no half-pixel bias
    r.close()


def test_ground_composite_fills_background(bare_field):
    cam = CameraModel().with_resolution(160, 120)
    app = Appearance(soil_rgb=(100, 80, 60), soil_contrast=0.0)
    r = Renderer(bare_field, cam, appearance=app)
    img, seg = r.render_pose((-20.0, 0.0, 0.0), segmentation=True)
    assert np.all(seg == -1)  # nothing rasterised
    assert np.abs(img.astype(int) - np.array([100, 80, 60])).max() <= 1
    # brightness is a gain on the final image
    r.set_appearance(dataclasses.replace(app, brightness=0.5))
    dim = r.render_pose((-20.0, 0.0, 0.0))
    assert np.abs(dim.astype(int) - np.array([50, 40, 30])).max() <= 1


def test_plants_visible_and_culled():
    f = generate_field(FieldConfig(row_length=40.0), np.random.default_rng(1))
    cam = CameraModel().with_resolution(160, 120)
    r = Renderer(f, cam)
    img, seg = r.render_pose((5.0, 0.0, 0.0), segmentation=True)
    frac = np.mean(seg >= 0)
    assert 0.05 < frac < 0.8
    # far fewer chunks present than exist
    assert 0 < len(r._active) < 0.2 * f.cfg.n_rows * r._grid.n_bins
    # plant pixels are green-dominant
    g = img[seg >= 0].astype(int)
    assert np.mean(g[:, 1] > g[:, 0]) > 0.9
    # the rasterised ground gives the same plant silhouettes (same camera matrices)
    r2 = Renderer(f, cam, rasterize_ground=True)
    _, seg2 = r2.render_pose((5.0, 0.0, 0.0), segmentation=True)
    plants2 = np.isin(seg2, [b for bs in r2._active.values() for b in bs])
    assert np.mean(plants2 != (seg >= 0)) < 0.01


def test_render_scale_and_detail():
    f = generate_field(FieldConfig(row_length=20.0), np.random.default_rng(2))
    cam = CameraModel()
    full = Renderer(f, cam).render_pose((3.0, 0.0, 0.0))
    half = Renderer(f, cam, render_scale=0.5).render_pose((3.0, 0.0, 0.0))
    assert half.shape == full.shape
    green_full = full[..., 1].astype(int) - full[..., 0] > 30
    green_half = half[..., 1].astype(int) - half[..., 0] > 30
    assert np.mean(green_full != green_half) < 0.05
    with pytest.raises(ValueError, match="render_scale"):
        Renderer(f, cam, render_scale=0.0)
    # defaults: 640x480 composed at 320x240, 160x120 at 120x90, tiny images at full size
    assert [default_render_scale(w) for w in (640, 160, 84)] == [0.5, 0.75, 1.0]
    small = Renderer(f, cam.with_resolution(160, 120))
    assert (small._raster_cam.W, small._raster_cam.H) == (120, 90) and small.detail == "low"
    assert small.render_pose((3.0, 0.0, 0.0)).shape == (120, 160, 3)


def test_top_down():
    f = generate_field(FieldConfig(row_length=20.0), np.random.default_rng(3))
    traj = np.array([[0.0, 0.0], [5.0, 0.1], [10.0, 0.0]])
    img = top_down(f, traj, W=200, H=300)
    assert img.shape == (300, 200, 3) and img.dtype == np.uint8
    assert (img == (255, 230, 0)).all(axis=2).any()  # the trajectory is drawn


def test_ground_homography_matches_projection(bare_field):
    cam = dataclasses.replace(CameraModel(), x_v0=7.0, y_v0=-5.0).with_resolution(320, 240)
    r = Renderer(bare_field, cam)
    pose = (2.0, 0.3, 0.2)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R_wr = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    centre = np.array([pose[0], pose[1], 0.0]) + R_wr @ cam.t_cr
    origin = (-3.0, 4.0)
    Hm = r.ground_homography(centre, cam.R_cr @ R_wr.T, origin)
    ground = np.array([[3.0, 0.5, 0.0], [5.0, -1.0, 0.0], [4.0, 1.5, 0.0]])
    res = r.appearance.texture_res
    tex = np.c_[(ground[:, 0] - origin[0]) / res, (ground[:, 1] - origin[1]) / res, np.ones(3)]
    img = (Hm @ tex.T).T
    img = img[:, :2] / img[:, 2:]
    want = cam.project(ground, pose) + np.array([cam.W / 2, cam.H / 2]) - 0.5  # pixel index
    np.testing.assert_allclose(img, want, atol=1e-6)


def test_unknown_backend_is_refused(bare_field):
    with pytest.raises(ValueError, match="backend"):
        Renderer(bare_field, backend="vulkan")


_EGL_SCRIPT = """
import ctypes.util, sys
import numpy as np
from crowrow_env.vision.camera import CameraModel
from crowrow_env.sim.field import FieldConfig, generate_field
from crowrow_env.vision.render import Renderer
f = generate_field(FieldConfig(row_length=20.0), np.random.default_rng(0))
cam = CameraModel().with_resolution(160, 120)
if ctypes.util.find_library("EGL") is None:
    try:
        Renderer(f, cam, backend="egl")
    except RuntimeError as exc:
        assert "libEGL" in str(exc), exc
        print("NO-EGL")
        sys.exit(0)
    sys.exit("no libEGL, yet no clear error")
imgs = [Renderer(f, cam, backend=b).render_pose((2.0, 0.05, 0.05)) for b in ("tiny", "egl")]
d = np.abs(imgs[0].astype(int) - imgs[1].astype(int)).max(axis=2)
print("DIFF", float((d > 40).mean()))
"""


def test_egl_backend_renders_like_tinyrenderer_or_refuses_clearly():
    # in a subprocess: the EGL plugin lives in native code. Measured with Mesa llvmpipe:
    # 2.8% of the pixels differ by more than 40 levels (plant edges and shading)
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _EGL_SCRIPT], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    if "NO-EGL" in out.stdout:
        pytest.skip("no libEGL on this machine: the clear RuntimeError was checked")
    frac = float(out.stdout.split("DIFF")[-1])
    assert frac < 0.08
