"""Rendering the robot camera view, and a top-down view of the field.

The camera image is composited from two parts:

* the plants and weeds, rasterised by PyBullet's TinyRenderer in a private visual-only
  DIRECT client. Plants are merged into one mesh per row and ``chunk_length`` metres of
  arc length (plants and weeds as two meshes); only the chunks whose bounding box meets
  the camera's ground footprint (the view frustum between z = 0 and the highest plant
  top, cut at ``max_range``) are present as bodies, so the rasteriser never sees the
  rest of the field;
* the ground, NOT rasterised: a tiling soil texture is mapped onto the plane z = 0 by
  the exact ground-to-image homography ``K [r1 r2 t]`` with ``cv2.warpPerspective``
  (BORDER_WRAP tiles it), and fills every pixel the rasteriser left empty (depth 1).
  Pixels whose ray misses the ground (above the horizon) get the sky colour.

The view and projection matrices are built from :class:`~crowrow_env.camera.CameraModel`
so that a 3-D point lands where ``CameraModel.project`` puts it (non-square pixels and
the principal point included). ``rasterize_ground=True`` instead adds the ground as
textured mesh tiles, for the cost comparison in ``benchmarks/bench_world.py``.

Ground-plane caveat: the composite uses z = 0, so on rough terrain the soil texture is
drawn on the mean plane while plants stand on the true terrain height (a few cm).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from crowrow_env.camera import CameraModel
from crowrow_env.field import Field, Plants


@dataclass(frozen=True)
class Appearance:
    """Randomisable appearance inputs of the renderer (RGB in 0..255).

    Attributes:
        soil_rgb: mean soil colour.
        soil_contrast: relative amplitude of the soil texture (0 = uniform).
        plant_rgb, weed_rgb: base colours of crop plants and weeds.
        sky_rgb: colour above the horizon.
        brightness: global gain applied to the final image.
        light_direction: direction TO the light (world).
        ambient, diffuse: TinyRenderer lighting coefficients for plants.
        texture_seed: seed of the soil texture.
        texture_res: soil texture resolution (m per texel).
    """

    soil_rgb: tuple[int, int, int] = (120, 92, 66)
    soil_contrast: float = 0.25
    plant_rgb: tuple[int, int, int] = (62, 140, 48)
    weed_rgb: tuple[int, int, int] = (110, 160, 60)
    sky_rgb: tuple[int, int, int] = (190, 205, 230)
    brightness: float = 1.0
    light_direction: tuple[float, float, float] = (0.4, 0.3, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.5
    texture_seed: int = 0
    texture_res: float = 0.01


def soil_texture(app: Appearance, size: int = 512) -> NDArray[np.uint8]:
    """A seamlessly tiling (size x size x 3) RGB soil texture."""
    rng = np.random.default_rng(app.texture_seed)
    tex = np.zeros((size, size), np.float32)
    for sigma, w in ((1.0, 0.5), (4.0, 0.8), (16.0, 1.0)):
        n = rng.standard_normal((size, size)).astype(np.float32)
        # blur on a wrapped canvas so the tile stays seamless
        big = np.tile(n, (3, 3))
        big = cv2.GaussianBlur(big, (0, 0), sigma)
        n = big[size:2 * size, size:2 * size]
        tex += w * n / max(float(n.std()), 1e-6)
    tex /= float(tex.std()) + 1e-6
    base = np.asarray(app.soil_rgb, np.float32)
    img = base[None, None, :] * (1.0 + app.soil_contrast * 0.5 * tex[..., None])
    return np.clip(img, 0, 255).astype(np.uint8)


def _bush_template(k: int = 6, two_rings: bool = True) -> tuple[NDArray, NDArray]:
    """Unit bush: a centre-bottom vertex, one or two rings of k and a top vertex; no
    underside (never seen from above). (k=6, two rings): 24 triangles; (4, one): 8."""
    ang = np.arange(k) * 2 * np.pi / k
    levels = ((0.45, 1.0), (0.8, 0.65)) if two_rings else ((0.5, 1.0),)
    rings = [np.stack([rf * np.cos(ang + zf), rf * np.sin(ang + zf), np.full(k, zf)], axis=1)
             for zf, rf in levels]
    v = np.concatenate([[[0.0, 0.0, 0.02]], *rings, [[0.0, 0.0, 1.0]]])
    top = len(v) - 1
    tri = []
    for j in range(k):
        j1 = (j + 1) % k
        tri += [(0, 1 + j1, 1 + j)]  # lower cone, seen from low cameras
        if two_rings:
            tri += [(1 + j, 1 + j1, 1 + k + j1), (1 + j, 1 + k + j1, 1 + k + j)]
        last = 1 + (k if two_rings else 0)
        tri += [(last + j, last + j1, top)]
    return v, np.array(tri, dtype=np.int64)


#: Bush meshes by level of detail: "high" for images wider than 200 px, else "low".
BUSHES = {"high": _bush_template(6, True), "low": _bush_template(5, False)}


def _plant_mesh(pl: Plants, idx: NDArray[np.int64], seed: int,
                detail: str = "high") -> tuple[list, list, list]:
    """(vertices, indices, normals) of low-poly bushes, one per plant in ``idx``."""
    bush_v, bush_t = BUSHES[detail]
    if len(idx) == 0:
        return [], [], []
    rng = np.random.default_rng(seed)
    a0 = rng.uniform(0, 2 * np.pi, len(idx))
    ca, sa = np.cos(a0)[:, None], np.sin(a0)[:, None]
    bx, by, bz = bush_v[None, :, 0], bush_v[None, :, 1], bush_v[None, :, 2]
    r, h = pl.radius[idx, None], pl.height[idx, None]
    v = np.stack([pl.x[idx, None] + r * (ca * bx - sa * by),
                  pl.y[idx, None] + r * (sa * bx + ca * by),
                  pl.z[idx, None] + h * bz], axis=2)  # (n, nv, 3)
    centre = np.stack([pl.x[idx], pl.y[idx], pl.z[idx] + 0.5 * pl.height[idx]], axis=1)
    nrm = v - centre[:, None, :]
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True) + 1e-9
    nv = bush_v.shape[0]
    ind = (bush_t[None] + nv * np.arange(len(idx))[:, None, None]).reshape(-1)
    return v.reshape(-1, 3).tolist(), ind.tolist(), nrm.reshape(-1, 3).tolist()


class Renderer:
    """Renders the robot camera view of a field (see the module docstring).

    Args:
        field: the field to draw.
        camera: the camera model (its resolution is the image size).
        appearance: colours and lighting.
        chunk_length: row arc length (m) per merged plant mesh (one mesh per row).
        max_range: plants farther than this (horizontally) from the camera are culled.
        rasterize_ground: draw the ground with TinyRenderer instead of compositing it.
        render_scale: rasterise the plants at this fraction of the resolution and upscale
            (0.5 is ~3x faster at 640x480; plant edges get softer). The ground is always
            composited at full resolution.
        detail: plant mesh detail, "high" (24 triangles) or "low" (10); default "high"
            for images wider than 200 px.
    """

    def __init__(
        self,
        field: Field,
        camera: CameraModel | None = None,
        appearance: Appearance | None = None,
        chunk_length: float = 1.0,
        max_range: float = 9.0,
        rasterize_ground: bool = False,
        render_scale: float = 1.0,
        detail: str | None = None,
    ) -> None:
        self.field = field
        self.camera = camera or CameraModel()
        self.chunk_length = float(chunk_length)
        self.max_range = float(max_range)
        self.rasterize_ground = rasterize_ground
        if not (0.0 < render_scale <= 1.0):
            raise ValueError(f"render_scale must lie in (0, 1], got {render_scale!r}")
        self.render_scale = float(render_scale)
        self.detail = detail or ("high" if self.camera.W > 200 else "low")
        if self.detail not in BUSHES:
            raise ValueError(f"detail must be one of {sorted(BUSHES)}, got {detail!r}")
        self._raster_cam = self.camera if render_scale == 1.0 else self.camera.with_resolution(
            max(int(round(self.camera.W * render_scale)), 1),
            max(int(round(self.camera.H * render_scale)), 1))
        self.near, self.far = 0.05, 20.0
        self._cid = p.connect(p.DIRECT)
        self._shapes: dict[int, list[int]] = {}  # chunk -> visual shape ids (lazy)
        self._active: dict[int, list[int]] = {}  # chunk -> body ids present
        self._ground_bodies: list[int] = []
        self._markers: list[int] = []
        self._setup_chunks()
        self._hint = 0
        self.set_appearance(appearance or Appearance())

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
        vs = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=inds, uvs=uvs,
                                 normals=[[0, 0, 1]] * len(verts), physicsClientId=self._cid)
        body = p.createMultiBody(0, -1, vs, physicsClientId=self._cid)
        p.changeVisualShape(body, -1, textureUniqueId=tex_id, rgbaColor=[1, 1, 1, 1],
                            physicsClientId=self._cid)
        self._ground_bodies.append(body)

    # ------------------------------------------------------------------ chunks
    def _setup_chunks(self) -> None:
        """Assign plants and weeds to (row, arc-length bin) chunks with xy bounding boxes."""
        fld = self.field
        n_bins = int(math.ceil(fld.row_length / self.chunk_length)) + 1
        self._n_bins = n_bins
        self._chunk_of: dict[str, NDArray[np.int64]] = {}
        for kind in ("plants", "weeds"):
            pl: Plants = getattr(fld, kind)
            row = np.rint(pl.lateral / fld.cfg.row_spacing).astype(int) + fld.followed_row
            row = np.clip(row, 0, fld.cfg.n_rows - 1)
            b = np.clip((pl.s // self.chunk_length).astype(int), 0, n_bins - 1)
            self._chunk_of[kind] = row * n_bins + b
        n = fld.cfg.n_rows * n_bins
        box = np.empty((n, 4))
        box[:, :2], box[:, 2:] = np.inf, -np.inf  # xmin, ymin, xmax, ymax
        self._chunk_s = (np.arange(n) % n_bins) * self.chunk_length
        for kind in ("plants", "weeds"):
            pl = getattr(fld, kind)
            ch = self._chunk_of[kind]
            np.minimum.at(box[:, 0], ch, pl.x - pl.radius)
            np.minimum.at(box[:, 1], ch, pl.y - pl.radius)
            np.maximum.at(box[:, 2], ch, pl.x + pl.radius)
            np.maximum.at(box[:, 3], ch, pl.y + pl.radius)
        self._chunk_box = box
        self._chunk_nonempty = np.isfinite(box[:, 0])
        tops = [getattr(fld, k).z + getattr(fld, k).height for k in ("plants", "weeds")]
        self._z_top = float(max([t.max() for t in tops if len(t)] + [0.0]))

    def _chunk_shapes(self, chunk: int) -> list[int]:
        if chunk not in self._shapes:
            ids = []
            for kind in ("plants", "weeds"):
                pl: Plants = getattr(self.field, kind)
                idx = np.flatnonzero(self._chunk_of[kind] == chunk)
                v, ind, nrm = _plant_mesh(pl, idx, chunk * 2 + (kind == "weeds"), self.detail)
                ids.append(p.createVisualShape(p.GEOM_MESH, vertices=v, indices=ind, normals=nrm,
                                               physicsClientId=self._cid) if v else -1)
            self._shapes[chunk] = ids
        return self._shapes[chunk]

    def footprint(self, centre: NDArray[np.float64], R: NDArray[np.float64]) -> NDArray:
        """(n, 2) convex polygon containing every ground point between z = 0 and the
        highest plant top that the camera sees, cut at ``max_range``."""
        cam = self.camera
        Kinv = np.linalg.inv(cam.K)
        px = np.array([[0, 0, 1], [cam.W, 0, 1], [cam.W, cam.H, 1], [0, cam.H, 1]], float)
        rays = (R.T @ (Kinv @ px.T)).T  # world directions of the corner rays
        pts = []
        for d in rays:
            horiz = math.hypot(d[0], d[1])
            for z in (0.0, self._z_top):
                t = (z - centre[2]) / d[2] if d[2] < -1e-9 else np.inf
                t = min(t, self.max_range / max(horiz, 1e-9))
                pts.append(centre[:2] + t * d[:2])
        pts.append(centre[:2])
        return np.array(pts)

    def _update_chunks(self, centre: NDArray[np.float64], R: NDArray[np.float64]) -> None:
        """Keep only the chunks whose bounding box meets the view footprint."""
        pts = self.footprint(centre, R)
        cx, cy = pts.mean(axis=0)
        _, _, sc, self._hint = self.field.project(float(cx), float(cy), self._hint)
        rad = float(np.max(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)))
        box = self._chunk_box
        cand = self._chunk_nonempty & (self._chunk_s > sc - rad - 2 * self.chunk_length) & (
            self._chunk_s < sc + rad + self.chunk_length)
        cand &= (box[:, 0] <= pts[:, 0].max()) & (box[:, 2] >= pts[:, 0].min())
        cand &= (box[:, 1] <= pts[:, 1].max()) & (box[:, 3] >= pts[:, 1].min())
        idx = np.flatnonzero(cand)
        if len(idx) and len(pts) >= 3:
            hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(float)
            corners = np.stack([box[idx][:, [0, 1]], box[idx][:, [2, 1]],
                                box[idx][:, [2, 3]], box[idx][:, [0, 3]]], axis=1)
            keep = np.ones(len(idx), bool)
            nxt = np.roll(hull, -1, axis=0)
            area = np.sum(hull[:, 0] * nxt[:, 1] - nxt[:, 0] * hull[:, 1])
            for a_, b_ in zip(hull, nxt, strict=True):
                e = b_ - a_
                # outward normal of a convex polygon with signed area 'area'
                nrm = np.array([e[1], -e[0]]) * (1.0 if area > 0 else -1.0)
                keep &= np.any((corners - a_) @ nrm <= 0, axis=1)
            idx = idx[keep]
        want = set(idx.tolist())
        for chunk in list(self._active):
            if chunk not in want:
                for b in self._active.pop(chunk):
                    if b >= 0:
                        p.removeBody(b, physicsClientId=self._cid)
        for chunk in want - self._active.keys():
            bodies = []
            for vs, kind in zip(self._chunk_shapes(chunk), ("plants", "weeds"), strict=True):
                if vs < 0:
                    bodies.append(-1)
                    continue
                b = p.createMultiBody(0, -1, vs, physicsClientId=self._cid)
                p.changeVisualShape(b, -1, rgbaColor=self._rgba(kind), physicsClientId=self._cid)
                bodies.append(b)
            self._active[chunk] = bodies

    # ------------------------------------------------------------------ markers
    def add_marker(self, xyz: ArrayLike, radius: float = 0.02,
                   rgb: tuple[int, int, int] = (255, 0, 255)) -> int:
        """A small sphere at ``xyz`` (always drawn); returns its body id (seg value)."""
        vs = p.createVisualShape(p.GEOM_SPHERE, radius=radius,
                                 rgbaColor=[c / 255 for c in rgb] + [1], physicsClientId=self._cid)
        b = p.createMultiBody(0, -1, vs, basePosition=list(map(float, xyz)),  # type: ignore
                              physicsClientId=self._cid)
        self._markers.append(b)
        return b

    # ------------------------------------------------------------------ matrices
    def matrices(self, centre: ArrayLike, R_cw: ArrayLike,
                 camera: CameraModel | None = None) -> tuple[list[float], list[float]]:
        """(view, projection) matrices, column-major as PyBullet expects."""
        cam = camera or self.camera
        c = np.asarray(centre, dtype=float)
        R = np.diag([1.0, -1.0, -1.0]) @ np.asarray(R_cw, dtype=float)  # camera -> OpenGL eye
        V = np.eye(4)
        V[:3, :3] = R
        V[:3, 3] = -R @ c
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
        return V.T.reshape(-1).tolist(), P.T.reshape(-1).tolist()

    def ground_homography(self, centre: ArrayLike, R_cw: ArrayLike,
                          origin: tuple[float, float] = (0.0, 0.0)) -> NDArray[np.float64]:
        """3x3 map from soil-texture texel (col, row) to image pixel (col, row) for the
        plane z = 0 (pixel centres at integer coordinates); texel (0, 0) lies at ground
        point ``origin``."""
        R = np.asarray(R_cw, dtype=float)
        t = -R @ np.asarray(centre, dtype=float)
        K = self.camera.K.copy()
        K[0, 2] -= 0.5
        K[1, 2] -= 0.5
        H_img_ground = K @ np.stack([R[:, 0], R[:, 1], t], axis=1)
        res = self.appearance.texture_res
        G = np.array([[res, 0.0, origin[0]], [0.0, res, origin[1]], [0.0, 0.0, 1.0]])
        return H_img_ground @ G

    # ------------------------------------------------------------------ render
    def render(self, centre: ArrayLike, R_cw: ArrayLike,
               segmentation: bool = False) -> NDArray[np.uint8] | tuple[NDArray, NDArray]:
        """The HxWx3 uint8 camera image for camera centre ``centre`` and rotation
        ``R_cw`` (world -> camera, as :meth:`World.camera_pose_world` returns). With
        ``segmentation`` also return the PyBullet body-id mask (-1 = ground/sky)."""
        cam, app = self.camera, self.appearance
        c = np.asarray(centre, dtype=float)
        R = np.asarray(R_cw, dtype=float)
        self._update_chunks(c, R)
        rc = self._raster_cam
        V, P = self.matrices(c, R, rc)
        ld = app.light_direction
        flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth, seg = p.getCameraImage(
            rc.W, rc.H, V, P, renderer=p.ER_TINY_RENDERER, flags=flags, shadow=0,
            lightDirection=ld, lightAmbientCoeff=app.ambient, lightDiffuseCoeff=app.diffuse,
            lightSpecularCoeff=0.0, physicsClientId=self._cid)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(rc.H, rc.W, 4)
        empty = np.asarray(depth).reshape(rc.H, rc.W) >= 1.0
        if rc is not cam:
            size = (cam.W, cam.H)
            rgba = cv2.resize(rgba, size, interpolation=cv2.INTER_LINEAR)
            empty = cv2.resize(empty.view(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
            seg = cv2.resize(np.asarray(seg, np.int32).reshape(rc.H, rc.W), size,
                             interpolation=cv2.INTER_NEAREST) if segmentation else seg
        if self.rasterize_ground:
            img = np.ascontiguousarray(rgba[..., :3])
            img[empty] = app.sky_rgb
        else:
            img = self._ground(c, R)
            np.copyto(img, rgba[..., :3], where=~empty[..., None])
        if app.brightness != 1.0:
            img = cv2.convertScaleAbs(img, alpha=app.brightness)
        if segmentation:
            return img, np.asarray(seg).reshape(cam.H, cam.W)
        return img

    def _ground(self, c: NDArray[np.float64], R: NDArray[np.float64]) -> NDArray[np.uint8]:
        """The composited ground (and sky) image."""
        cam = self.camera
        res = self.appearance.texture_res
        period = self.texture.shape[0] * res
        half = 0.5 * self._big_texture.shape[0] * res
        # anchor the big texture (a whole number of periods) on the view's ground centre
        ax, ay = c[0] + 2.5 * R[2, 0], c[1] + 2.5 * R[2, 1]
        origin = (period * round(ax / period) - half, period * round(ay / period) - half)
        Hm = self.ground_homography(c, R, origin)
        img = cv2.warpPerspective(self._big_texture, np.linalg.inv(Hm), (cam.W, cam.H),
                                  flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                  borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=tuple(int(v) for v in self.appearance.soil_rgb))
        # world-z of the pixel rays: linear in (col, row); sky where it is not < 0
        Kinv = np.linalg.inv(self.camera.K)
        a = (R.T @ Kinv)[2]  # dz = a . (col + 0.5, row + 0.5, 1)
        corners = np.array([[0.5, 0.5, 1], [cam.W - 0.5, 0.5, 1], [0.5, cam.H - 0.5, 1],
                            [cam.W - 0.5, cam.H - 0.5, 1]]) @ a
        if np.all(corners < -1e-6):
            return img
        u = np.arange(cam.W) + 0.5
        v = np.arange(cam.H) + 0.5
        dz = a[0] * u[None, :] + a[1] * v[:, None] + a[2]
        # far ground (beyond the far plane) is also hidden as sky
        img[dz > -c[2] / self.far] = self.appearance.sky_rgb
        return img

    def render_pose(self, pose: ArrayLike, segmentation: bool = False):  # noqa: ANN201
        """Render from the flat, level robot pose (x, y, theta) with the camera model's
        mount (as ``CameraModel.project`` assumes)."""
        x, y, th = (float(v) for v in pose)  # type: ignore[union-attr]
        cz, sz = math.cos(th), math.sin(th)
        R_wr = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
        centre = np.array([x, y, 0.0]) + R_wr @ self.camera.t_cr
        return self.render(centre, self.camera.R_cr @ R_wr.T, segmentation=segmentation)

    def close(self) -> None:
        """Disconnect the render client (idempotent)."""
        if self._cid >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:
                pass
            self._cid = -1

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def top_down(
    field: Field,
    trajectory: ArrayLike | None = None,
    W: int = 400,
    H: int = 600,
    window: tuple[float, float, float, float] | None = None,
    damaged: NDArray[np.bool_] | None = None,
) -> NDArray[np.uint8]:
    """An HxWx3 uint8 top-down view: soil, row centre-lines, plants (damaged ones red),
    weeds and the (N, 2+) ``trajectory``. The field's x axis points UP in the image.
    ``window`` = (x_min, x_max, y_min, y_max) defaults to the rows' bounding box."""
    if window is None:
        pts = np.concatenate(field.centerlines)
        pad = field.cfg.row_spacing
        window = (pts[:, 0].min() - 1, pts[:, 0].max() + 1, pts[:, 1].min() - pad,
                  pts[:, 1].max() + pad)
    x0, x1, y0, y1 = window
    scale = min(H / (x1 - x0), W / (y1 - y0))

    def px(xy: NDArray[np.float64]) -> NDArray[np.int32]:
        col = W / 2 - (xy[:, 1] - (y0 + y1) / 2) * scale  # +y (left) is image-left
        row = H - (xy[:, 0] - x0) * scale
        return np.stack([col, row], axis=1).round().astype(np.int32)

    img = np.full((H, W, 3), (120, 92, 66), np.uint8)
    for line in field.centerlines:
        cv2.polylines(img, [px(line)], False, (150, 120, 90), 1, cv2.LINE_AA)
    for pl, colour in ((field.weeds, (110, 160, 60)), (field.plants, (40, 170, 40))):
        if len(pl) == 0:
            continue
        c = px(pl.xy)
        r = np.maximum((pl.radius * scale).round().astype(int), 1)
        ok = (c[:, 0] >= -5) & (c[:, 0] < W + 5) & (c[:, 1] >= -5) & (c[:, 1] < H + 5)
        for i in np.flatnonzero(ok):
            col = colour
            if damaged is not None and pl is field.plants and damaged[i]:
                col = (220, 30, 30)
            cv2.circle(img, (int(c[i, 0]), int(c[i, 1])), int(r[i]), col, -1)
    if trajectory is not None:
        tr = np.asarray(trajectory, dtype=float)
        if tr.ndim == 2 and tr.shape[0] >= 2:
            cv2.polylines(img, [px(tr[:, :2])], False, (255, 230, 0), 2, cv2.LINE_AA)
        if tr.ndim == 2 and tr.shape[0] >= 1:
            cv2.circle(img, tuple(int(v) for v in px(tr[-1:, :2])[0]), 4, (255, 255, 255), -1)
    return img
