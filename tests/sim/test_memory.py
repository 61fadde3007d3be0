"""Memory of rgb episodes: PyBullet's reference leak on mesh lists is given back, and
RSS stays bounded over many rgb resets (docs/reliability.md, *Memory*)."""

from __future__ import annotations

import gc
import sys
import time

import cv2
import numpy as np
import pytest

from crowrow_env.env import CropRowEnv
from crowrow_env.sim.bullet import create_mesh_visual_shape, p
from crowrow_env.sim.meshes import soil_texture
from crowrow_env.vision.render import Appearance


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def _mesh() -> tuple[list, list, list, list]:
    verts = [[0.5, 0.0, 0.0], [1.5, 0.0, 0.0], [0.0, 1.5, 0.0], [1.5, 1.5, 0.25]]
    inds = [0, 1, 2, 1, 3, 2]
    normals = [[0.0, 0.0, 1.0]] * 4  # one row object repeated, as render.py's ground has
    uvs = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    return verts, inds, normals, uvs


def _refcounts(objs: list) -> list[int]:
    return [sys.getrefcount(o) for o in objs]


@pytest.fixture()
def client():  # noqa: ANN201
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(physicsClientId=cid)


def test_create_mesh_visual_shape_keeps_no_references(client: int) -> None:
    verts, inds, normals, uvs = _mesh()
    objs = [verts, inds, normals, uvs, *verts, normals[0], *uvs]
    kws = [{}, {"normals": normals}, {"normals": normals, "uvs": uvs}]  # (before counting)
    before = _refcounts(objs)
    for kw in kws:
        shape = create_mesh_visual_shape(client, verts, inds, **kw)
        assert shape >= 0
    assert _refcounts(objs) == before
    # the shape is usable: a body made from it is drawn
    body = p.createMultiBody(0, -1, shape, physicsClientId=client)
    assert body >= 0
    V = p.computeViewMatrix([0.75, 0.75, 3.0], [0.75, 0.75, 0.0], [0, 1, 0])
    P = p.computeProjectionMatrixFOV(60, 1.0, 0.1, 10.0)
    _, _, _, depth, seg = p.getCameraImage(16, 16, V, P, renderer=p.ER_TINY_RENDERER,
                                           physicsClientId=client)
    assert (np.asarray(seg) == body).any()


def test_create_mesh_visual_shape_takes_arrays(client: int) -> None:
    verts, inds, normals, _ = _mesh()
    a = np.array(verts)
    before = sys.getrefcount(a)
    assert create_mesh_visual_shape(client, a, np.array(inds), np.array(normals)) >= 0
    assert sys.getrefcount(a) == before


def test_pybullet_createVisualShape_still_leaks(client: int) -> None:
    """The upstream leak the helper works around: if a PyBullet release stops leaking,
    this skips (and the helper then releases nothing)."""
    verts, inds, normals, _ = _mesh()
    before = _refcounts([verts, inds, verts[0]])
    p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=inds, physicsClientId=client)
    extra = [a - b for a, b in zip(_refcounts([verts, inds, verts[0]]), before, strict=True)]
    if extra == [0, 0, 0]:
        pytest.skip("this PyBullet no longer leaks references in createVisualShape")
    assert min(extra) > 0


def test_rgb_resets_free_their_meshes() -> None:
    """The lists of each episode's plant meshes are freed with its renderer: the count of
    gc-tracked objects stays flat over 20 rgb resets (PyBullet's leak kept ~1500 lists a
    reset alive)."""
    env = CropRowEnv("nominal", obs_type="rgb", image_size=(16, 12), dynamics="kinematic")
    try:
        for seed in range(3):
            env.reset(seed=seed)
        gc.collect()
        n0 = len(gc.get_objects())
        for seed in range(20):
            env.reset(seed=100 + seed)
        gc.collect()
        grown = len(gc.get_objects()) - n0
    finally:
        env.close()
    assert grown < 500, f"{grown} more gc-tracked objects after 20 rgb resets"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_500_rgb_resets_bounded_rss() -> None:
    """500 rgb resets (16x12 images, kinematic dynamics, a new field each) after 10
    warm-up resets grow RSS by less than 20 MB (40 KB a reset; the leak grew it by
    ~300 KB a reset, 150 MB over 500)."""
    env = CropRowEnv("nominal", obs_type="rgb", image_size=(16, 12), dynamics="kinematic")
    try:
        for seed in range(10):
            env.reset(seed=seed)
        gc.collect()
        r0, t0 = _rss_mb(), time.perf_counter()
        for seed in range(500):
            env.reset(seed=1000 + seed)
        gc.collect()
        r1 = _rss_mb()
    finally:
        env.close()
    assert r1 - r0 < 20.0, (f"RSS {r0:.1f} -> {r1:.1f} MB over 500 rgb resets "
                            f"({time.perf_counter() - t0:.0f} s)")


def _soil_texture_tiled(app: Appearance, size: int = 512) -> np.ndarray:
    """The reference: each octave blurred on a 3 x 3 tiling of itself."""
    rng = np.random.default_rng(app.texture_seed)
    tex = np.zeros((size, size), np.float32)
    for sigma, w in ((1.0, 0.5), (4.0, 0.8), (16.0, 1.0)):
        n = rng.standard_normal((size, size)).astype(np.float32)
        n = cv2.GaussianBlur(np.tile(n, (3, 3)), (0, 0), sigma)[size:2 * size, size:2 * size]
        tex += w * n / max(float(n.std()), 1e-6)
    tex /= float(tex.std()) + 1e-6
    base = np.asarray(app.soil_rgb, np.float32)
    img = base[None, None, :] * (1.0 + app.soil_contrast * 0.5 * tex[..., None])
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", [0, 7])
def test_soil_texture_equals_tiled_blur(seed: int) -> None:
    """Blurring on the kernel-radius wrap padding gives the 3 x 3 tiling's texture, bit
    for bit (so rgb episodes are unchanged by the faster texture)."""
    app = Appearance(texture_seed=seed, soil_rgb=(130, 90, 60), soil_contrast=0.4)
    fast = soil_texture(app)
    assert fast.shape == (512, 512, 3) and fast.dtype == np.uint8
    np.testing.assert_array_equal(fast, _soil_texture_tiled(app))
    # and it tiles seamlessly: the wrap-around step is like any neighbour step
    step = np.abs(np.diff(fast.astype(int), axis=1)).mean()
    wrap = np.abs(fast[:, 0].astype(int) - fast[:, -1]).mean()
    assert wrap < 2 * step
