"""Rendering the robot camera view, and a top-down view of the field.

The camera image is composited from two parts:

* the plants and weeds, rasterised by PyBullet's TinyRenderer in a private visual-only
  DIRECT client, merged into one mesh per row and ``chunk_length`` metres of arc length;
  only the chunks that meet the camera's ground footprint are drawn
  (:mod:`crowrow_env.vision.culling`), created on first sight and hidden, not removed,
  when they leave the view (TinyRenderer skips transparent bodies);
* the ground, NOT rasterised: a tiling soil texture mapped onto the plane z = 0 by the
  exact ground-to-image homography, with the sky above the horizon
  (:mod:`crowrow_env.vision.ground_image`): it fills every pixel the rasteriser left
  empty (depth 1).

The frame is composed at ``render_scale`` x the camera's resolution (default 0.5 for
images wider than 400 px, so 640x480 is composed at 320x240, and 0.75 from 101 to 400
px, so 160x120 is composed at 120x90: TinyRenderer costs ~200 ns per plant pixel, and
~25 ns per pixel even for an empty scene) and upscaled once. Meshes and the soil
texture are built by :mod:`crowrow_env.sim.meshes`; :func:`top_down` lives in
:mod:`crowrow_env.vision.topdown` and is re-exported here.

The view and projection matrices are built from :class:`~crowrow_env.vision.camera.CameraModel`
so that a 3-D point lands where ``CameraModel.project`` puts it (non-square pixels and
the principal point included). ``rasterize_ground=True`` instead adds the ground as
textured mesh tiles, for the cost comparison in ``benchmarks/perf/bench_world.py``.

Ground-plane caveat: the composite uses z = 0, so on rough terrain the soil texture is
drawn on the mean plane while plants stand on the true terrain height (a few cm).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from crowrow_env.sim.bullet import BulletClient, create_mesh_visual_shape, p
from crowrow_env.sim.field import Field, Plants
from crowrow_env.sim.meshes import BUSHES, plant_mesh, soil_texture
from crowrow_env.vision.appearance import BACKENDS, Appearance, default_render_scale
from crowrow_env.vision.camera import CameraModel
from crowrow_env.vision.culling import ChunkGrid
from crowrow_env.vision.ground_image import composite_ground, texel_homography
from crowrow_env.vision.topdown import top_down

__all__ = ["BACKENDS", "BUSHES", "Appearance", "Renderer", "default_render_scale", "soil_texture",
           "top_down"]


_GL_FLIP = np.array([[1.0], [-1.0], [-1.0]])  # diag(1, -1, -1) as a row scaling


class Renderer(BulletClient):
    """Renders the robot camera view of a field (see the module docstring).

    Args:
        field: the field to draw.
        camera: the camera model (its resolution is the image size).
        appearance: colours and lighting.
        chunk_length: row arc length (m) per merged plant mesh (one mesh per row).
        max_range: plants farther than this (horizontally) from the camera are culled.
        rasterize_ground: draw the ground with TinyRenderer instead of compositing it.
        render_scale: compose the frame at this fraction of the resolution and upscale
            it once; None (default) picks :func:`default_render_scale` (0.5 for images
            wider than 400 px, 0.75 above 100 px: TinyRenderer's cost grows with the
            pixel count, and the perception works at 320 px wide anyway).
        detail: plant mesh detail, "high" (24 triangles) or "low" (10); default "high"
            when the raster is wider than 200 px.
        backend: ``"tiny"`` (TinyRenderer, the default: needs nothing) or ``"egl"``
            (PyBullet's EGL plugin, hardware OpenGL or Mesa llvmpipe, where the machine
            has libEGL; a clear RuntimeError where it cannot be loaded).
    """

    def __init__(
        self,
        field: Field,
        camera: CameraModel | None = None,
        appearance: Appearance | None = None,
        chunk_length: float = 1.0,
        max_range: float = 9.0,
        rasterize_ground: bool = False,
        render_scale: float | None = None,
        detail: str | None = None,
        backend: str = "tiny",
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        self.field = field
        self.camera = camera or CameraModel()
        self.chunk_length = float(chunk_length)
        self.max_range = float(max_range)
        self.rasterize_ground = rasterize_ground
        self._detail_arg = detail
        self.set_render_scale(render_scale)
        self.near, self.far = 0.05, 20.0
        self._connect()
        self.backend = backend
        self._renderer_flag = (p.ER_BULLET_HARDWARE_OPENGL if backend == "egl"
                               else p.ER_TINY_RENDERER)
        if backend == "egl":
            self._load_egl()
            self._mesh_dir = tempfile.TemporaryDirectory(prefix="crowrow-egl-")
            self._n_meshes = 0
        self._shapes: dict[int, list[int]] = {}  # chunk -> visual shape ids (lazy)
        self._bodies: dict[int, list[int]] = {}  # chunk -> body ids (created lazily)
        self._active: dict[int, list[int]] = {}  # chunk -> body ids drawn (visible)
        self._ground_bodies: list[int] = []
        self._markers: list[int] = []
        self._proj_cache: dict[int, tuple[CameraModel, list[float]]] = {}
        self._kinv_cache: dict[int, tuple[CameraModel, NDArray[np.float64]]] = {}
        self._grid = ChunkGrid(field, self.chunk_length)
        self.set_appearance(appearance or Appearance())

    def _load_egl(self) -> None:
        """Load PyBullet's EGL renderer plugin into this client, or raise clearly (libEGL
        is checked first, so that a machine without it never reaches the plugin)."""
        import ctypes.util

        try:
            if ctypes.util.find_library("EGL") is None:
                raise p.error("libEGL not found")
            import importlib.util

            spec = importlib.util.find_spec("eglRenderer")  # shipped with pybullet
            path = spec.origin if spec is not None and spec.origin else ""
            plugin = p.loadPlugin(path, "_eglRendererPlugin", physicsClientId=self._cid) \
                if path else -1
        except p.error:
            plugin = -1
        if plugin < 0:
            self.close()
            raise RuntimeError("backend='egl': PyBullet's EGL renderer plugin could not be "
                               "loaded (is libEGL installed? e.g. apt-get install libegl1 "
                               "libegl-mesa0 libgl1-mesa-dri); use backend='tiny'")

    def set_render_scale(self, render_scale: float | None) -> None:
        """Change the raster resolution (see the class docstring); drops built meshes
        when the default level of detail changes with it."""
        if render_scale is None:
            render_scale = default_render_scale(self.camera.W)
        if not (0.0 < render_scale <= 1.0):
            raise ValueError(f"render_scale must lie in (0, 1], got {render_scale!r}")
        self.render_scale = float(render_scale)
        cam = self.camera
        self._raster_cam = cam if render_scale == 1.0 else cam.with_resolution(
            max(int(round(cam.W * render_scale)), 1), max(int(round(cam.H * render_scale)), 1))
        detail = self._detail_arg or ("high" if self._raster_cam.W > 200 else "low")
        if detail not in BUSHES:
            raise ValueError(f"detail must be one of {sorted(BUSHES)}, got {detail!r}")
        if getattr(self, "detail", detail) != detail:
            self._drop_chunks()
        self.detail = detail

    def _drop_chunks(self) -> None:
        for bodies in self._bodies.values():
            for b in bodies:
                if b >= 0:
                    p.removeBody(b, physicsClientId=self._cid)
        self._bodies.clear()
        self._active.clear()
        self._shapes.clear()

    # ------------------------------------------------------------------ appearance
    def set_appearance(self, app: Appearance) -> None:
        """Change colours / lighting (the soil texture is regenerated if needed)."""
        old = getattr(self, "appearance", None)
        self.appearance = app
        if old is None or (old.soil_rgb, old.soil_contrast, old.texture_seed) != (
                app.soil_rgb, app.soil_contrast, app.texture_seed):
            self.texture = soil_texture(app)
            # a 4 x 4 tiling, re-anchored on the view each frame: warps with a constant
            # border are ~10x faster than with BORDER_WRAP
            self._big_texture = np.ascontiguousarray(np.tile(self.texture, (4, 4, 1)))
        for bodies in self._active.values():
            for body, kind in zip(bodies, ("plants", "weeds"), strict=True):
                if body >= 0:
                    p.changeVisualShape(body, -1, rgbaColor=self._rgba(kind),
                                        physicsClientId=self._cid)
        if self.rasterize_ground:
            self._make_ground()

    def _rgba(self, kind: str) -> list[float]:
        rgb = self.appearance.plant_rgb if kind == "plants" else self.appearance.weed_rgb
        return [c / 255.0 for c in rgb] + [1.0]

    def _make_ground(self) -> None:
        """Textured ground tiles (only for ``rasterize_ground``)."""
        for b in self._ground_bodies:
            p.removeBody(b, physicsClientId=self._cid)
        self._ground_bodies = []
        path = os.path.join(tempfile.gettempdir(), f"crowrow_soil_{os.getpid()}_{id(self)}.png")
        cv2.imwrite(path, cv2.cvtColor(self.texture, cv2.COLOR_RGB2BGR))
        tex_id = p.loadTexture(path, physicsClientId=self._cid)
        os.remove(path)
        size = self.texture.shape[0] * self.appearance.texture_res
        x0, x1, y0, y1 = self.field.terrain.extent
        verts, uvs, inds = [], [], []
        for i in range(int(math.floor(x0 / size)), int(math.ceil(x1 / size))):
            for j in range(int(math.floor(y0 / size)), int(math.ceil(y1 / size))):
                b = len(verts)
                verts += [[i * size, j * size, 0], [(i + 1) * size, j * size, 0],
                          [(i + 1) * size, (j + 1) * size, 0], [i * size, (j + 1) * size, 0]]
                uvs += [[0, 0], [1, 0], [1, 1], [0, 1]]
                inds += [b, b + 1, b + 2, b, b + 2, b + 3]
        vs = self._mesh_shape(verts, inds, [[0, 0, 1]] * len(verts), uvs)
        body = p.createMultiBody(0, -1, vs, physicsClientId=self._cid)
        p.changeVisualShape(body, -1, textureUniqueId=tex_id, rgbaColor=[1, 1, 1, 1],
                            physicsClientId=self._cid)
        self._ground_bodies.append(body)

    def _mesh_shape(self, verts: list, inds: list, normals: list,
                    uvs: list | None = None) -> int:
        """A visual mesh shape. TinyRenderer takes the arrays (through
        :func:`~crowrow_env.sim.bullet.create_mesh_visual_shape`, which gives back the
        references PyBullet keeps to them); the EGL plugin only reads mesh files (it
        crashes on array meshes), so for it the mesh is written as OBJ."""
        if self.backend == "tiny":  # (PyBullet's reference leak on the lists worked around)
            return create_mesh_visual_shape(self._cid, verts, inds, normals, uvs)
        self._n_meshes += 1
        path = Path(self._mesh_dir.name) / f"mesh{self._n_meshes}.obj"
        lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
        if uvs is not None:
            lines += [f"vt {u:.6f} {v:.6f}" for u, v in uvs]

        def corner(k: int) -> str:  # OBJ is 1-based: v/vt/vn
            return f"{k + 1}/{k + 1 if uvs is not None else ''}/{k + 1}"

        lines += [f"f {corner(a)} {corner(b)} {corner(c)}"
                  for a, b, c in zip(inds[0::3], inds[1::3], inds[2::3])]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return p.createVisualShape(p.GEOM_MESH, fileName=str(path), physicsClientId=self._cid)

    # ------------------------------------------------------------------ chunks
    def _chunk_shapes(self, chunk: int) -> list[int]:
        if chunk not in self._shapes:
            ids = []
            for kind in ("plants", "weeds"):
                pl: Plants = getattr(self.field, kind)
                idx = np.flatnonzero(self._grid.chunk_of[kind] == chunk)
                v, ind, nrm = plant_mesh(pl, idx, chunk * 2 + (kind == "weeds"), self.detail)
                ids.append(self._mesh_shape(v, ind, nrm) if v else -1)
            self._shapes[chunk] = ids
        return self._shapes[chunk]

    def footprint(self, centre: NDArray[np.float64], R: NDArray[np.float64]) -> NDArray:
        """The camera's ground footprint
        (:meth:`~crowrow_env.vision.culling.ChunkGrid.footprint`)."""
        return self._grid.footprint(self.camera, centre, R, self.max_range)

    def _update_chunks(self, centre: NDArray[np.float64], R: NDArray[np.float64]) -> None:
        """Draw only the chunks that the view footprint meets."""
        want = self._grid.visible(self.footprint(centre, R))
        for chunk in [c for c in self._active if c not in want]:
            self._hide(chunk)
        for chunk in want.difference(self._active):
            self._show(chunk)

    def _show(self, chunk: int) -> None:
        """Make a chunk's bodies visible, creating them on first use."""
        bodies = self._bodies.get(chunk)
        if bodies is None:
            bodies = []
            for vs in self._chunk_shapes(chunk):
                bodies.append(p.createMultiBody(0, -1, vs, physicsClientId=self._cid)
                              if vs >= 0 else -1)
            self._bodies[chunk] = bodies
        for b, kind in zip(bodies, ("plants", "weeds"), strict=True):
            if b >= 0:
                p.changeVisualShape(b, -1, rgbaColor=self._rgba(kind), physicsClientId=self._cid)
        self._active[chunk] = bodies

    def _hide(self, chunk: int) -> None:
        """Take a chunk out of the picture. TinyRenderer skips a body whose alpha is 0
        (it costs nothing, and it is absent from the segmentation mask), and toggling the
        colour costs ~10 us where creating a body costs ~200 us; the EGL plugin would
        still rasterise it, so there the bodies are removed."""
        bodies = self._active.pop(chunk)
        for b in bodies:
            if b >= 0:
                if self.backend == "tiny":
                    p.changeVisualShape(b, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0],
                                        physicsClientId=self._cid)
                else:
                    p.removeBody(b, physicsClientId=self._cid)
        if self.backend != "tiny":
            del self._bodies[chunk]

    # ------------------------------------------------------------------ markers
    def add_marker(self, xyz: ArrayLike, radius: float = 0.02,
                   rgb: tuple[int, int, int] = (255, 0, 255)) -> int:
        """A small sphere at ``xyz`` (always drawn); returns its body id (seg value)."""
        vs = p.createVisualShape(p.GEOM_SPHERE, radius=radius,
                                 rgbaColor=[c / 255 for c in rgb] + [1], physicsClientId=self._cid)
        b = p.createMultiBody(0, -1, vs, basePosition=list(map(float, xyz)),  # type: ignore[arg-type]  # ArrayLike: 3 floats
                              physicsClientId=self._cid)
        self._markers.append(b)
        return b

    # ------------------------------------------------------------------ matrices
    def matrices(self, centre: ArrayLike, R_cw: ArrayLike,
                 camera: CameraModel | None = None) -> tuple[list[float], list[float]]:
        """(view, projection) matrices, column-major as PyBullet expects."""
        cam = camera or self.camera
        c = np.asarray(centre, dtype=float)
        R = np.asarray(R_cw, dtype=float) * _GL_FLIP  # camera -> OpenGL eye: y, z negated
        V = np.eye(4)
        V[:3, :3] = R
        V[:3, 3] = -R @ c
        cached = self._proj_cache.get(id(cam))
        if cached is None or cached[0] is not cam:
            cached = self._proj_cache[id(cam)] = (cam, self._projection(cam))
        return V.T.reshape(-1).tolist(), cached[1]

    def _projection(self, cam: CameraModel) -> list[float]:
        """The OpenGL projection matrix of ``cam`` (column-major list)."""
        W, H = cam.W, cam.H
        # TinyRenderer samples pixel (col j, row i) at (j, i + 1) of the continuous image;
        # shift by half a pixel so that it samples at the pixel centre (j + 0.5, i + 0.5)
        cx, cy = W / 2 + cam.x_v0 - 0.5, H / 2 + cam.y_v0 + 0.5
        n, f = self.near, self.far
        P = np.array([
            [2 * cam.fx / W, 0.0, 1 - 2 * cx / W, 0.0],
            [0.0, 2 * cam.fy / H, 2 * cy / H - 1, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ])
        return P.T.reshape(-1).tolist()

    def ground_homography(self, centre: ArrayLike, R_cw: ArrayLike,
                          origin: tuple[float, float] = (0.0, 0.0),
                          camera: CameraModel | None = None) -> NDArray[np.float64]:
        """:func:`~crowrow_env.vision.ground_image.texel_homography` of this view."""
        return texel_homography(centre, R_cw, (camera or self.camera).K,
                                self.appearance.texture_res, origin)

    # ------------------------------------------------------------------ render
    def render(self, centre: ArrayLike, R_cw: ArrayLike,
               segmentation: bool = False) -> NDArray[np.uint8] | tuple[NDArray, NDArray]:
        """The HxWx3 uint8 camera image for camera centre ``centre`` and rotation
        ``R_cw`` (world -> camera, as :meth:`World.camera_pose_world` returns). With
        ``segmentation`` also return the PyBullet body-id mask (-1 = ground/sky).

        The frame is composed at the raster resolution (``render_scale``) and, if that
        is lower, upscaled once (INTER_LINEAR) to the camera's resolution."""
        cam, app, rc = self.camera, self.appearance, self._raster_cam
        c = np.asarray(centre, dtype=float)
        R = np.asarray(R_cw, dtype=float)
        self._update_chunks(c, R)
        V, P = self.matrices(c, R, rc)
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth, seg = p.getCameraImage(
            rc.W, rc.H, V, P, renderer=self._renderer_flag, flags=flags, shadow=0,
            lightDirection=app.light_direction, lightAmbientCoeff=app.ambient,
            lightDiffuseCoeff=app.diffuse, lightSpecularCoeff=0.0, physicsClientId=self._cid)
        rgb = cv2.cvtColor(np.asarray(rgba, dtype=np.uint8).reshape(rc.H, rc.W, 4),
                           cv2.COLOR_RGBA2RGB)
        drawn = (np.asarray(depth, dtype=np.float32).reshape(rc.H, rc.W) < 1.0).view(np.uint8)
        if self.rasterize_ground:
            img = rgb
            img[drawn == 0] = app.sky_rgb
        else:
            img = self._ground(c, R, rc)
            cv2.copyTo(rgb, drawn, img)
        if app.brightness != 1.0:
            img = cv2.convertScaleAbs(img, alpha=app.brightness)
        if rc is not cam:
            img = cv2.resize(img, (cam.W, cam.H), interpolation=cv2.INTER_LINEAR)
        if segmentation:
            seg = np.asarray(seg, np.int32).reshape(rc.H, rc.W)
            if rc is not cam:
                # pixel-centre aligned (INTER_NEAREST is biased by up to half a raster
                # pixel at non-integer scales; the two agree at 0.5)
                seg = cv2.resize(seg, (cam.W, cam.H), interpolation=cv2.INTER_NEAREST_EXACT)
            return img, seg
        return img

    def _ground(self, c: NDArray[np.float64], R: NDArray[np.float64],
                cam: CameraModel) -> NDArray[np.uint8]:
        """The composited ground (and sky) image at ``cam``'s resolution."""
        return composite_ground(self._big_texture, self.texture.shape[0], self.appearance,
                                c, R, cam, self._K_inv(cam), self.far)

    def _K_inv(self, cam: CameraModel) -> NDArray[np.float64]:
        """K^-1 of ``cam``, cached (cameras are immutable)."""
        cached = self._kinv_cache.get(id(cam))
        if cached is None or cached[0] is not cam:
            cached = self._kinv_cache[id(cam)] = (cam, np.linalg.inv(cam.K))
        return cached[1]

    def render_pose(self, pose: ArrayLike, segmentation: bool = False):  # noqa: ANN201
        """Render from the flat, level robot pose (x, y, theta) with the camera model's
        mount (as ``CameraModel.project`` assumes)."""
        centre, R_cw = self.camera.flat_pose(pose)
        return self.render(centre, R_cw, segmentation=segmentation)
