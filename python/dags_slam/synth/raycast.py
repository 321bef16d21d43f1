"""Vectorised ray casting against analytic primitives (the synthetic benchmark's renderer).

Every primitive answers ``intersect(origin, dirs)`` with the ray parameter ``t`` of the first hit
(``inf`` where the ray misses). Rays are ``origin + t * dir`` with ``dir = R_wc (x, y, 1)`` built
from the pixel's normalised camera coordinates, so ``t`` *is* the z-depth a depth camera reports
(not the Euclidean range). After the z-buffer is resolved, ``surface(origin, dirs, t)`` gives the
unit normal, the albedo (RGB in [0, 1]) and, for moving actors, the primitive-local coordinates of
the hit that ``world_from_local`` maps back to the world at another time (surface velocity).

Written here rather than taken from a library: the generator must be independent of the
project's Gaussian rasteriser, deterministic, dependency-light (numpy only) and must hand back
exact per-pixel primitive ids and surface coordinates, which general mesh renderers do not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

_EPS = 1e-6


@dataclass
class Texture:
    """A tiled RGB image on a surface: texel (i, j) covers ``texel_m`` metres; wraps around.

    ``image`` is (H, W, 3), uint8 (read as value / 255) or float in [0, 1]; surface coordinates
    (s, r) in metres map to the texel ``(floor(r / texel_m) mod H, floor(s / texel_m) mod W)``
    (nearest, no filtering, so a test can predict every pixel's colour exactly).
    """

    image: np.ndarray
    texel_m: float

    def sample(self, s: np.ndarray, r: np.ndarray) -> np.ndarray:
        h, w = self.image.shape[:2]
        col = np.floor(s / self.texel_m).astype(np.int64) % w
        row = np.floor(r / self.texel_m).astype(np.int64) % h
        texels = self.image[row, col]
        if texels.dtype == np.uint8:
            return texels.astype(np.float32) / 255.0
        return texels


def _mul(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``points @ matrix`` for (N, 3) x (3, 3) without BLAS (faster for tall-skinny products)."""
    return (
        points[:, 0:1] * matrix[0]
        + points[:, 1:2] * matrix[1]
        + points[:, 2:3] * matrix[2]
    )


def _dot3(d, v) -> np.ndarray:
    """Component-wise dot of SoA directions (dx, dy, dz) with a 3-vector."""
    return d[0] * v[0] + d[1] * v[1] + d[2] * v[2]


class Primitive:
    """Base class: a surface with bounding points for screen-space culling.

    ``intersect(origin, d)`` takes SoA ray directions ``d = (dx, dy, dz)`` (arrays of one shape)
    and returns ``t`` of that shape. ``surface`` takes (N, 3) directions of the pixels it won.
    """

    #: True for surfaces whose inside holds the camera (the room).
    encloses_camera = False

    def bounding_points(self) -> np.ndarray:
        """(K, 3) points whose convex hull contains the primitive."""
        raise NotImplementedError

    def intersect(self, origin: np.ndarray, d) -> np.ndarray:
        raise NotImplementedError

    def surface(
        self, origin: np.ndarray, dirs: np.ndarray, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(normals (N, 3), albedo (N, 3), local coordinates (N, 3)) at the hits ``t``."""
        raise NotImplementedError

    def world_from_local(self, local: np.ndarray) -> np.ndarray:
        raise NotImplementedError


_CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


class RoomBox(Primitive):
    """The inside of an axis-aligned box (floor, ceiling, four walls); the camera is inside.

    ``textures`` holds six textures in the order -x, +x, -y, +y, floor (-z), ceiling (+z).
    A wall's surface coordinates run left to right as seen from inside the room (s) and down from
    the ceiling (r), so pictures on it read upright; floor and ceiling use (x, y) from ``lo``.
    """

    encloses_camera = True

    def __init__(self, lo, hi, textures: list[Texture]):
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)
        if len(textures) != 6:
            raise ValueError("RoomBox needs six textures (-x, +x, -y, +y, floor, ceiling)")
        self.textures = textures

    def bounding_points(self):
        centre, half = (self.lo + self.hi) / 2, (self.hi - self.lo) / 2
        return centre + _CUBE * half

    def _exits(self, origin, d):
        with np.errstate(divide="ignore", invalid="ignore"):
            return [
                np.where(d[a] > 0, (self.hi[a] - origin[a]) / d[a], (self.lo[a] - origin[a]) / d[a])
                for a in range(3)
            ]

    def intersect(self, origin, d):
        tx, ty, tz = self._exits(origin, d)
        return np.minimum(np.minimum(tx, ty), tz)

    def face(self, origin, dirs):
        """Index 0..5 of the face each ray leaves through (-x, +x, -y, +y, -z, +z)."""
        tx, ty, tz = self._exits(origin, (dirs[:, 0], dirs[:, 1], dirs[:, 2]))
        axis = np.where((tx <= ty) & (tx <= tz), 0, np.where(ty <= tz, 1, 2))
        positive = np.take_along_axis(dirs, axis[:, None], axis=1)[:, 0] > 0
        return axis * 2 + positive.astype(np.int64)

    def surface(self, origin, dirs, t):
        face = self.face(origin, dirs)
        points = origin + dirs * t[:, None]
        normals = np.zeros_like(points)
        albedo = np.zeros_like(points)
        lo, hi = self.lo, self.hi
        for f in range(6):
            sel = face == f
            if not sel.any():
                continue
            axis = f // 2
            normals[sel, axis] = -1.0 if f % 2 else 1.0
            p = points[sel]
            down = hi[2] - p[:, 2]
            if f == 0:
                s, r = p[:, 1] - lo[1], down
            elif f == 1:
                s, r = hi[1] - p[:, 1], down
            elif f == 2:
                s, r = hi[0] - p[:, 0], down
            elif f == 3:
                s, r = p[:, 0] - lo[0], down
            else:
                s, r = p[:, 0] - lo[0], p[:, 1] - lo[1]
            albedo[sel] = self.textures[f].sample(s, r)
        return normals, albedo, points

    def world_from_local(self, local):
        return local


def _orthonormal(rotation) -> np.ndarray:
    rot = np.asarray(rotation, dtype=np.float64)
    if rot.shape != (3, 3):
        raise ValueError("rotation must be 3x3")
    return rot


class Box(Primitive):
    """An oriented box: centre, rotation (columns = box axes in the world) and half sizes.

    One texture covers all faces. A side face's surface coordinates run to the right and
    downwards as seen from outside (so text reads upright); the top and bottom faces use the local
    (x, y) measured from the box corner.
    """

    def __init__(self, centre, half, texture: Texture, rotation=None):
        self.centre = np.asarray(centre, dtype=np.float64)
        self.half = np.asarray(half, dtype=np.float64)
        self.rotation = np.eye(3) if rotation is None else _orthonormal(rotation)
        self.axis_aligned = bool(np.allclose(self.rotation, np.eye(3)))
        self.texture = texture

    def bounding_points(self):
        return self.centre + _mul(_CUBE * self.half, self.rotation.T)

    def _local_rays(self, origin, d):
        o = (origin - self.centre) @ self.rotation
        if self.axis_aligned:
            return o, d
        r = self.rotation
        return o, tuple(d[0] * r[0, i] + d[1] * r[1, i] + d[2] * r[2, i] for i in range(3))

    def intersect(self, origin, d):
        o, dl = self._local_rays(origin, d)
        t_in = t_out = None
        with np.errstate(divide="ignore", invalid="ignore"):
            for a in range(3):
                inv = 1.0 / dl[a]
                t1 = (-self.half[a] - o[a]) * inv
                t2 = (self.half[a] - o[a]) * inv
                near, far = np.minimum(t1, t2), np.maximum(t1, t2)
                t_in = near if t_in is None else np.maximum(t_in, near)
                t_out = far if t_out is None else np.minimum(t_out, far)
        hit = (t_in <= t_out) & (t_in > _EPS)
        return np.where(hit, t_in, np.inf)

    def surface(self, origin, dirs, t):
        points = origin + dirs * t[:, None]
        local = _mul(points - self.centre, self.rotation)
        # The face hit is the one the local point lies on (largest normalised coordinate).
        axis = np.abs(local / self.half).argmax(axis=1)
        sign = np.sign(np.take_along_axis(local, axis[:, None], axis=1)[:, 0])
        n_local = np.zeros_like(local)
        n_local[np.arange(len(axis)), axis] = sign
        normals = _mul(n_local, self.rotation.T)
        rel = local + self.half
        top_down = self.half[2] - local[:, 2]
        # Side faces read upright and unmirrored from outside (s to the viewer's right, r down);
        # the top and bottom faces use local (x, y).
        s = np.select(
            [(axis == 0) & (sign > 0), axis == 0, (axis == 1) & (sign > 0), axis == 1],
            [rel[:, 1], self.half[1] - local[:, 1], self.half[0] - local[:, 0], rel[:, 0]],
            rel[:, 0],
        )
        r = np.where(axis == 2, rel[:, 1], top_down)
        return normals, self.texture.sample(s, r), local

    def world_from_local(self, local):
        return self.centre + _mul(local, self.rotation.T)


class Ellipsoid(Primitive):
    """An ellipsoid: centre, rotation (columns = principal axes), radii.

    Its albedo comes from ``texture`` at longitude/latitude surface coordinates scaled to metres
    (``s = (lon + pi) * max(rx, ry)``, ``r = (pi/2 - lat) * rz``), so the pattern is fixed to the
    body and moves with it.
    """

    def __init__(self, centre, radii, texture: Texture, rotation=None):
        self.centre = np.asarray(centre, dtype=np.float64)
        self.radii = np.asarray(radii, dtype=np.float64)
        self.rotation = np.eye(3) if rotation is None else _orthonormal(rotation)
        self.texture = texture

    def bounding_points(self):
        return self.centre + _mul(_CUBE * self.radii, self.rotation.T)

    def intersect(self, origin, d):
        o = ((origin - self.centre) @ self.rotation) / self.radii
        r = self.rotation
        dl = [(d[0] * r[0, i] + d[1] * r[1, i] + d[2] * r[2, i]) / self.radii[i] for i in range(3)]
        a = dl[0] * dl[0] + dl[1] * dl[1] + dl[2] * dl[2]
        b = dl[0] * o[0] + dl[1] * o[1] + dl[2] * o[2]
        c = float(o @ o) - 1.0
        disc = b * b - a * c
        t = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        hit = (disc >= 0) & (t > _EPS)
        return np.where(hit, t, np.inf)

    def surface(self, origin, dirs, t):
        points = origin + dirs * t[:, None]
        unit = _mul(points - self.centre, self.rotation) / self.radii
        normals = _mul(unit / self.radii, self.rotation.T)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        lon = np.arctan2(unit[:, 1], unit[:, 0])
        lat = np.arcsin(np.clip(unit[:, 2], -1.0, 1.0))
        scale_xy = float(max(self.radii[0], self.radii[1]))
        albedo = self.texture.sample((lon + np.pi) * scale_xy, (np.pi / 2 - lat) * self.radii[2])
        return normals, albedo, unit

    def world_from_local(self, local):
        return self.centre + _mul(local * self.radii, self.rotation.T)


class Card(Primitive):
    """A flat rectangle with an RGBA picture; transparent texels (alpha < 0.5) are not hit.

    ``right`` and ``up`` are unit vectors spanning the card; ``size`` = (width, height) metres;
    ``rgba`` is float in [0, 1]. Local coordinates (a, b) in [0, 1]^2 run left to right and top
    to bottom of the picture.
    """

    def __init__(self, centre, right, up, size, rgba: np.ndarray):
        self.centre = np.asarray(centre, dtype=np.float64)
        self.right = np.asarray(right, dtype=np.float64)
        self.up = np.asarray(up, dtype=np.float64)
        self.normal = np.cross(self.right, self.up)
        self.size = (float(size[0]), float(size[1]))
        self.rgb = rgba[..., :3]
        self.opaque = rgba[..., 3] >= 0.5

    def bounding_points(self):
        w, h = self.size[0] / 2, self.size[1] / 2
        return np.array([self.centre + sx * w * self.right + sy * h * self.up
                         for sx in (-1, 1) for sy in (-1, 1)])

    def _texel(self, a, b):
        h, w = self.opaque.shape
        col = np.clip((a * w).astype(np.int64), 0, w - 1)
        row = np.clip((b * h).astype(np.int64), 0, h - 1)
        return row, col

    def intersect(self, origin, d):
        denom = _dot3(d, self.normal)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = float((self.centre - origin) @ self.normal) / denom
        rel = origin - self.centre
        a = (float(rel @ self.right) + t * _dot3(d, self.right)) / self.size[0] + 0.5
        b = 0.5 - (float(rel @ self.up) + t * _dot3(d, self.up)) / self.size[1]
        inside = (t > _EPS) & (a >= 0) & (a < 1) & (b >= 0) & (b < 1)
        row, col = self._texel(np.where(inside, a, 0), np.where(inside, b, 0))
        hit = inside & self.opaque[row, col]
        return np.where(hit, t, np.inf)

    def surface(self, origin, dirs, t):
        rel = origin + dirs * t[:, None] - self.centre
        a = rel @ self.right / self.size[0] + 0.5
        b = 0.5 - rel @ self.up / self.size[1]
        row, col = self._texel(a, b)
        facing = np.where((dirs @ self.normal) > 0, -1.0, 1.0)
        normals = facing[:, None] * self.normal[None, :]
        local = np.stack([a, b, np.zeros_like(a)], axis=1)
        return normals, self.rgb[row, col], local

    def world_from_local(self, local):
        return (
            self.centre
            + np.outer(local[:, 0] - 0.5, self.right) * self.size[0]
            - np.outer(local[:, 1] - 0.5, self.up) * self.size[1]
        )


@dataclass
class Camera:
    """Pinhole camera (SPEC conventions: OpenCV axes, pixel centres at integer coordinates)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def ray_dirs_camera(self) -> np.ndarray:
        """(H*W, 3) camera-frame directions (x, y, 1) in row-major pixel order."""
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        x = (u.ravel() - self.cx) / self.fx
        y = (v.ravel() - self.cy) / self.fy
        return np.stack([x, y, np.ones_like(x)], axis=1)

    def screen_rect(
        self, camera_from_world: np.ndarray, points: np.ndarray
    ) -> Optional[tuple[int, int, int, int]]:
        """Pixel rectangle (u0, v0, u1, v1), end-exclusive, holding the image of ``points``' hull.

        None when the hull is wholly behind the camera or off-screen; the full image when it
        reaches the near plane.
        """
        cam = _mul(points, camera_from_world[:3, :3].T) + camera_from_world[:3, 3]
        if (cam[:, 2] <= 0.02).all():
            return None
        if (cam[:, 2] <= 0.02).any():
            return 0, 0, self.width, self.height
        u = self.fx * cam[:, 0] / cam[:, 2] + self.cx
        v = self.fy * cam[:, 1] / cam[:, 2] + self.cy
        u0 = max(int(np.floor(u.min())), 0)
        v0 = max(int(np.floor(v.min())), 0)
        u1 = min(int(np.ceil(u.max())) + 1, self.width)
        v1 = min(int(np.ceil(v.max())) + 1, self.height)
        if u0 >= u1 or v0 >= v1:
            return None
        return u0, v0, u1, v1


@dataclass
class RenderBuffers:
    """Noise-free render of one view: z-depth, primitive id (-1 = none), normals, albedo."""

    depth: np.ndarray  # (H, W) float64 metres, inf where nothing is hit
    prim: np.ndarray  # (H, W) int32 index into the primitive list, -1 where nothing is hit
    normal: np.ndarray  # (H, W, 3)
    albedo: np.ndarray  # (H, W, 3) in [0, 1]
    local: np.ndarray  # (H, W, 3) primitive-local coordinates of the hit


def world_dirs(camera: Camera, world_from_camera: np.ndarray) -> tuple:
    """SoA world-frame ray directions (dx, dy, dz), each (H, W): R_wc (x, y, 1)."""
    x, y = _pixel_grid(camera)
    r = world_from_camera[:3, :3]
    return tuple(r[i, 0] * x + r[i, 1] * y + r[i, 2] for i in range(3))


def zbuffer(
    camera: Camera,
    world_from_camera: np.ndarray,
    primitives: list[Primitive],
    depth: Optional[np.ndarray] = None,
    prim: Optional[np.ndarray] = None,
    id_offset: int = 0,
    dirs: Optional[tuple] = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast ``primitives`` into a z-buffer (optionally continuing an existing one).

    Returns (depth (H, W), primitive index (H, W), -1 = none) with indices offset by
    ``id_offset``. A pixel takes a primitive only where it is strictly nearer, so the first-drawn
    surface wins ties. Each primitive is tested only inside the screen rectangle of its bounding
    points. ``dirs`` may pass precomputed ``world_dirs``.
    """
    shape = (camera.height, camera.width)
    if depth is None:
        depth = np.full(shape, np.inf)
        prim = np.full(shape, -1, dtype=np.int32)
    if prim is None:
        raise ValueError("zbuffer: `prim` is required when `depth` is given")
    origin = world_from_camera[:3, 3].astype(np.float64)
    d = dirs if dirs is not None else world_dirs(camera, world_from_camera)
    camera_from_world = np.linalg.inv(world_from_camera)
    for index, primitive in enumerate(primitives):
        if primitive.encloses_camera:
            rect = (0, 0, camera.width, camera.height)
        else:
            rect = camera.screen_rect(camera_from_world, primitive.bounding_points())
            if rect is None:
                continue
        u0, v0, u1, v1 = rect
        t = primitive.intersect(origin, tuple(c[v0:v1, u0:u1] for c in d))
        depth_view = depth[v0:v1, u0:u1]
        closer = t < depth_view
        np.copyto(depth_view, t, where=closer)
        np.copyto(prim[v0:v1, u0:u1], index + id_offset, where=closer)
    return depth, prim


_GRID: dict[tuple, tuple] = {}


def _pixel_grid(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    key = (camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height)
    if key not in _GRID:
        _GRID.clear()
        v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
        _GRID[key] = ((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy)
    return _GRID[key]


def resolve(
    camera: Camera,
    world_from_camera: np.ndarray,
    primitives: list[Primitive],
    depth: np.ndarray,
    prim: np.ndarray,
) -> RenderBuffers:
    """Normals, albedo and local coordinates for a resolved z-buffer."""
    shape = (camera.height, camera.width)
    n = shape[0] * shape[1]
    normal = np.zeros((n, 3))
    albedo = np.zeros((n, 3))
    local = np.zeros((n, 3))
    origin = world_from_camera[:3, 3].astype(np.float64)
    dirs = np.stack([c.ravel() for c in world_dirs(camera, world_from_camera)], axis=1)
    flat_prim, flat_depth = prim.ravel(), depth.ravel()
    for index, idx in group_pixels(flat_prim, len(primitives)):
        nrm, alb, loc = primitives[index].surface(origin, dirs[idx], flat_depth[idx])
        normal[idx] = nrm
        albedo[idx] = alb
        local[idx] = loc
    return RenderBuffers(
        depth=depth.reshape(shape),
        prim=prim.reshape(shape),
        normal=normal.reshape(shape + (3,)),
        albedo=albedo.reshape(shape + (3,)),
        local=local.reshape(shape + (3,)),
    )


def group_pixels(prim: np.ndarray, count: int, offset: int = 0):
    """Yield (primitive index, flat pixel indices) for ids ``offset .. offset + count - 1``."""
    ids = prim - offset
    valid = np.nonzero((ids >= 0) & (ids < count))[0]
    if not len(valid):
        return
    order = valid[np.argsort(ids[valid], kind="stable")]
    starts = np.searchsorted(ids[order], np.arange(count + 1))
    for k in range(count):
        lo, hi = starts[k], starts[k + 1]
        if lo < hi:
            yield k, order[lo:hi]


def render(
    camera: Camera, world_from_camera: np.ndarray, primitives: list[Primitive]
) -> RenderBuffers:
    """Noise-free ray-cast of ``primitives`` seen from ``world_from_camera``."""
    depth, prim = zbuffer(camera, world_from_camera, primitives)
    return resolve(camera, world_from_camera, primitives, depth, prim)
