"""Visibility as OpenGL rasterizes it, by casting one ray per sample.

A pixel centre covered by a triangle is the centre of a ray that hits it: one
primary ray through each sample point of gluPerspective's frustum gives the same
coverage, the same nearest surface (depth test GL_LESS) and, from `prim_uv`, the
barycentrics along the ray, which are the perspective-correct ones OpenGL
interpolates with. Rays start on the near plane and stop at the far plane (OpenGL
clips at those planes, not at spheres), and their direction has eye-space z = −1,
so the hit distance t is eye depth minus `near`.

Face culling uses the sign of each triangle's window-space area, which for a
perspective camera is the side of the triangle's plane the eye is on: a culled
triangle is simply left out of the Mitsuba scene the camera's rays see.

Mitsuba scenes (one mesh over a subset of the scene's triangles) are built once
per subset and cached with the geometry.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from scenes.runtime import mitsuba


@dataclass
class Hits:
    """The nearest hit of each ray: global face index (−1 = none), barycentrics
    (b0, b1, b2) of the face's vertices, and hit distance in units of the ray's
    direction."""

    face: np.ndarray  # (S,) int32
    bary: np.ndarray  # (S, 3) float32
    t: np.ndarray  # (S,) float32, inf where nothing was hit

    @property
    def hit(self) -> np.ndarray:
        return self.face >= 0


class RayScene:
    """One Mitsuba scene of a subset of the global triangles (`face_ids`)."""

    def __init__(self, positions: np.ndarray, faces: np.ndarray, face_ids: np.ndarray):
        mi = mitsuba()
        self.face_ids = np.asarray(face_ids, np.int32)
        sub = faces[self.face_ids]
        mark = np.zeros(len(positions), bool)
        mark[sub.ravel()] = True
        used = np.flatnonzero(mark)  # np.unique(sub), in O(V) without sorting
        remap = np.zeros(len(positions), np.uint32)
        remap[used] = np.arange(len(used), dtype=np.uint32)
        mesh = mi.Mesh("phong", len(used), len(sub), has_vertex_normals=False)
        params = mi.traverse(mesh)
        params["vertex_positions"] = mi.Float(np.ascontiguousarray(positions[used], np.float32).ravel())
        params["faces"] = mi.UInt32(np.ascontiguousarray(remap[sub]).ravel())
        params.update()
        self.scene = mi.load_dict({"type": "scene", "mesh": mesh})
        self._face_ids_jit = None

    def __len__(self) -> int:
        return len(self.face_ids)

    def trace(self, o, d, maxt) -> Hits:
        """Nearest hits of rays o + t·d, 0 ≤ t < maxt. o, d: Mitsuba Point3f/Vector3f
        or (S, 3) arrays; maxt: Mitsuba Float, (S,) array or a number."""
        import drjit as dr

        mi = mitsuba()
        if isinstance(o, np.ndarray):
            o = mi.Point3f(np.ascontiguousarray(o.T, np.float32))
        if isinstance(d, np.ndarray):
            d = mi.Vector3f(np.ascontiguousarray(d.T, np.float32))
        ray = mi.Ray3f(o, d)
        ray.maxt = mi.Float(np.ascontiguousarray(maxt, np.float32)) if isinstance(maxt, np.ndarray) \
            else mi.Float(float(maxt))
        pi = self.scene.ray_intersect_preliminary(ray, coherent=True)
        dr.eval(pi.t, pi.prim_index, pi.prim_uv)  # one kernel: read one by one, each traces the rays again
        t = pi.t.numpy()  # (views of Dr.Jit's memory: np.asarray copies element by element)
        hit = np.isfinite(t)
        local = pi.prim_index.numpy().astype(np.int64)
        face = np.where(hit, self.face_ids[np.where(hit, local, 0)], -1).astype(np.int32)
        uv = pi.prim_uv.numpy()
        bary = np.empty((len(t), 3), np.float32)
        bary[:, 1], bary[:, 2] = uv[0], uv[1]
        with np.errstate(invalid="ignore"):  # a missed ray's uv is not a number; zeroed below
            bary[:, 0] = 1.0 - uv[0] - uv[1]
        bary[~hit] = 0.0
        return Hits(face, bary, np.where(hit, t, np.inf).astype(np.float32))

    def trace_jit(self, o, d, maxt: float, active=True):
        """`trace` without leaving Dr.Jit (lazily: it fuses with what uses it):
        (global face UInt32, b1, b2, hit Bool, t) of rays o + t·d, 0 ≤ t < maxt;
        rays not `active` are not traced and hit nothing."""
        import drjit as dr

        mi = mitsuba()
        ray = mi.Ray3f(o, d)
        ray.maxt = mi.Float(float(maxt))
        pi = self.scene.ray_intersect_preliminary(ray, coherent=True, active=active)
        hit = pi.is_valid() & active
        face = dr.gather(mi.UInt32, self.face_ids_jit(), pi.prim_index, hit)
        return face, pi.prim_uv.x, pi.prim_uv.y, hit, pi.t

    def face_ids_jit(self):
        """`face_ids` as a Dr.Jit UInt32 (made once)."""
        if self._face_ids_jit is None:
            self._face_ids_jit = mitsuba().UInt32(self.face_ids.astype(np.uint32))
        return self._face_ids_jit


_cache: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def ray_scene(geom, face_ids: np.ndarray, key) -> RayScene | None:
    """The cached `RayScene` of `face_ids` of `geom` (None when there are none)."""
    per_geom = _cache.setdefault(geom, {})
    if key not in per_geom:
        per_geom[key] = RayScene(geom.positions, geom.faces, face_ids) if len(face_ids) else None
    return per_geom[key]


# -- the camera ----------------------------------------------------------------------

# A sample exactly on an edge shared by two triangles belongs to one of them in
# OpenGL (the fill rule); Embree's ray-triangle test is not watertight and can miss
# both, which leaves a crack along every edge a row of pixel centres lies on (a
# sphere's meridians seen pole-on, a plane's grid seen from straight ahead). Moving
# every sample by a fixed, irrational sliver of a pixel (≈1e-4) breaks those exact
# alignments; it acts as a consistent tie-break, like the fill rule, and is far below
# anything visible.
EDGE_NUDGE = ((2 ** 0.5 - 1) / 4096, (3 ** 0.5 - 1) / 8192)  # in pixels (x right, y down)


def sample_grid(width: int, height: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """NDC (x, y) of the n×n sample points of every pixel, row-major over the
    supersampled image (row 0 at the top): x = 2(i+½)/(nW) − 1, y = 1 − 2(j+½)/(nH)."""
    W, H = width * n, height * n
    x = (2.0 * (np.arange(W) + 0.5 + EDGE_NUDGE[0]) / W - 1.0).astype(np.float32)
    y = (1.0 - 2.0 * (np.arange(H) + 0.5 + EDGE_NUDGE[1]) / H).astype(np.float32)
    return np.broadcast_to(x[None, :], (H, W)).ravel(), np.broadcast_to(y[:, None], (H, W)).ravel()


def camera_rays(camera, n: int = 1):
    """Primary rays in world space, one per sample: origin on the near plane,
    direction with eye-space z = −1 (so t = depth − near), maxt = far − near.

    Returns (o_world (S,3), d_world (S,3), d_eye (S,3)) as float32 arrays."""
    x, y = sample_grid(camera.width, camera.height, n)
    tan_half = np.tan(np.radians(camera.fov) / 2.0)
    d_eye = np.empty((len(x), 3), np.float32)
    d_eye[:, 0] = x * np.float32(tan_half * camera.aspect)
    d_eye[:, 1] = y * np.float32(tan_half)
    d_eye[:, 2] = -1.0
    world_from_eye = np.linalg.inv(camera.eye_from_world())
    R = world_from_eye[:3, :3].astype(np.float32)
    d_world = d_eye @ R.T
    o_world = np.asarray(camera.eye, np.float32) + camera.near * d_world
    return o_world, d_world, d_eye


def covered_samples(p_eye: np.ndarray, faces: np.ndarray, clip_from_eye: np.ndarray, near: float, far: float,
                    width: int, height: int, tile: int) -> np.ndarray:
    """Indices (row-major, row 0 at the top, uint32) of the samples of a width × height
    grid in the tiles of `tile` × `tile` samples that the screen bounding box of some
    triangle touches: a superset of the samples whose primary ray can hit one.

    Conservative: the bounding box of a triangle in front of the eye contains its
    projection (widened by a sample for rounding); one that crosses the eye plane may
    cover anything and marks every tile; one wholly nearer than `near` or farther than
    `far` is left out, since no ray reaches it."""
    p = np.asarray(p_eye, np.float64)
    w_v = -p[:, 2]  # eye depth = clip w of each vertex
    depth = w_v[faces]  # (M, 3 corners)
    reach = (depth.max(axis=1) >= near * (1 - 1e-5)) & (depth.min(axis=1) <= far * (1 + 1e-5))
    ahead = reach & (depth.min(axis=1) > 0)
    tw, th = -(-width // tile), -(-height // tile)
    if (reach & ~ahead).any():  # through the eye plane: anywhere
        return np.arange(width * height, dtype=np.uint32)
    P = np.asarray(clip_from_eye, np.float64)
    # Sample i's centre is at NDC 2(i + ½ + nudge)/W − 1 (see `sample_grid`), row j's at
    # 1 − 2(j + ½ + nudge)/H. A vertex at the eye (w = 0) belongs to no triangle kept here.
    with np.errstate(divide="ignore", invalid="ignore"):
        u_v = ((p @ P[0, :3]) / w_v + 1.0) * (width / 2.0) - 0.5 - EDGE_NUDGE[0]
        v_v = (1.0 - (p @ P[1, :3]) / w_v) * (height / 2.0) - 0.5 - EDGE_NUDGE[1]
    u, v = u_v[faces[ahead]], v_v[faces[ahead]]
    i0 = np.clip(np.floor(u.min(axis=1)) - 1, 0, width - 1).astype(np.int64)
    i1 = np.clip(np.ceil(u.max(axis=1)) + 1, -1, width - 1).astype(np.int64)
    j0 = np.clip(np.floor(v.min(axis=1)) - 1, 0, height - 1).astype(np.int64)
    j1 = np.clip(np.ceil(v.max(axis=1)) + 1, -1, height - 1).astype(np.int64)
    on = (i1 >= i0) & (j1 >= j0) & (u.max(axis=1) >= -1) & (v.max(axis=1) >= -1) \
        & (u.min(axis=1) <= width) & (v.min(axis=1) <= height)
    x0, x1, y0, y1 = i0[on] // tile, i1[on] // tile + 1, j0[on] // tile, j1[on] // tile + 1
    # each tile rectangle as ±1 at its corners; the 2-D prefix sum counts the rectangles over a tile
    stride = tw + 1
    corners = np.concatenate([y0 * stride + x0, y0 * stride + x1, y1 * stride + x0, y1 * stride + x1])
    weights = np.repeat(np.array([1, -1, -1, 1], np.int64), len(x0))
    count = np.bincount(corners, weights, minlength=(th + 1) * stride).reshape(th + 1, stride)
    tiles = count.cumsum(axis=0).cumsum(axis=1)[:th, :tw] > 0.5
    mask = np.repeat(np.repeat(tiles, tile, axis=0), tile, axis=1)[:height, :width]
    return np.flatnonzero(mask).astype(np.uint32)


def front_facing(positions: np.ndarray, faces: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Counter-clockwise in window coordinates under a perspective camera at `eye`:
    the eye is on the positive side of the triangle's plane."""
    p0, p1, p2 = positions[faces[:, 0]], positions[faces[:, 1]], positions[faces[:, 2]]
    ng = np.cross(p1 - p0, p2 - p0)
    return np.einsum("ij,ij->i", ng, np.asarray(eye, float) - p0) > 0.0


def all_hits(rs: RayScene, o: np.ndarray, d: np.ndarray, t_max: np.ndarray, *, max_layers: int = 64):
    """Every hit of rays o + t·d with 0 ≤ t < t_max against `rs`, as flat arrays
    (ray index, face, bary, t), by repeated nearest-hit queries from just past each
    hit (depth peeling along the ray)."""
    import drjit as dr

    mi = mitsuba()
    rays = np.arange(len(o))
    t0 = np.zeros(len(o), np.float32)
    out_r, out_f, out_b, out_t = [], [], [], []
    # the rays in Dr.Jit once; each layer's origins are gathered there, in the tracing kernel
    o_j, d_j = mi.Point3f(np.ascontiguousarray(o.T, np.float32)), mi.Vector3f(np.ascontiguousarray(d.T, np.float32))
    for _ in range(max_layers):
        if len(rays) == 0:
            break
        i = mi.UInt32(rays.astype(np.uint32))
        t_i = mi.Float(t0[rays])
        d_i = dr.gather(mi.Vector3f, d_j, i)
        h = rs.trace(dr.gather(mi.Point3f, o_j, i) + t_i * d_i, d_i, np.maximum(t_max[rays] - t0[rays], 0.0))
        ok = h.hit
        if not ok.any():
            break
        r = rays[ok]
        t = t0[r] + h.t[ok]
        out_r.append(r); out_f.append(h.face[ok]); out_b.append(h.bary[ok]); out_t.append(t)
        # step just past the hit: a relative and an absolute epsilon
        t0[r] = t + np.maximum(np.abs(t) * 1e-5, 1e-6)
        rays = r
    if not out_r:
        return (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros((0, 3), np.float32),
                np.zeros(0, np.float32))
    return np.concatenate(out_r), np.concatenate(out_f), np.concatenate(out_b), np.concatenate(out_t)
