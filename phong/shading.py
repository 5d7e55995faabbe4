"""The local model's pipeline: visibility → shading → blending → the frame.

Flat, Gouraud and per-pixel shading are one switch (`STAGES`): the same lighting
function (`phong.lighting.light`) runs at each triangle's provoking vertex (the
last), at every vertex, or at every fragment; only what is interpolated differs.

=========  ====================================  ==========================================
shading    where `light` runs                     what a fragment gets
=========  ====================================  ==========================================
flat       provoking vertex (GL_FLAT: the last)   that vertex's clamped colour
smooth     every vertex (clamped there)           barycentric mix, perspective-correct
phong      every fragment                         interpolated position and normal, renormalized
=========  ====================================  ==========================================

With shadow maps the shadow test is per fragment in every mode. For flat and
smooth shading that is the classic multipass: an ambient + emission pass and one
additive pass per light, each clamped per vertex, the light passes masked by the
shadow test per fragment, the sum clamped.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from scenes import geometry
from scenes.frame import Frame
from scenes.model import SHADINGS, SHADOWS, Scene, replace
from scenes.runtime import mitsuba

from . import lighting, raster, shadowmap
from .lighting import EyeLight, Lit, MaterialTable, clamp01, light

F32 = np.float32


# -- what is fixed per scene ------------------------------------------------------------


@dataclass
class SceneState:
    """Everything a frame needs that does not change between frames of one Scene."""

    scene: Scene
    geom: object
    eye_from_world: np.ndarray
    p_eye: np.ndarray  # (V, 3) float32
    n_eye: np.ndarray  # (V, 3) float32
    pn_eye: np.ndarray  # (V, 6) float32: both, side by side
    facing_back: np.ndarray  # (M,) bool: clockwise in window coordinates
    vertex_object: np.ndarray  # (V,) int
    table: MaterialTable
    front_row: np.ndarray  # (objects,) row of each object's front material
    back_row: np.ndarray  # (objects,) row of its back material
    transparent: np.ndarray  # (objects,) bool
    lights: list[EyeLight]
    shadow_maps: dict = field(default_factory=dict)
    camera_rays: dict = field(default_factory=dict)  # n → (o_world, d_world, the same as Mitsuba arrays)

    def primary_rays(self, n: int):
        """The camera's rays for n × n supersampling, as numpy and as Mitsuba arrays."""
        if n not in self.camera_rays:
            mi = mitsuba()
            o_w, d_w, _ = raster.camera_rays(self.scene.camera, n)
            self.camera_rays[n] = (o_w, d_w, mi.Point3f(np.ascontiguousarray(o_w.T)),
                                   mi.Vector3f(np.ascontiguousarray(d_w.T)))
        return self.camera_rays[n]

    def rays(self, key: str) -> raster.RayScene | None:
        """The cached Mitsuba scene of 'opaque' / 'transparent' (the triangles the
        camera can see after culling) or 'casters' (shadow casters, unculled)."""
        g, fo = self.geom, self.geom.face_object
        cull = self.scene.render.cull
        kept = np.ones(len(fo), bool) if cull == "none" else (
            ~self.facing_back if cull == "back" else self.facing_back)
        if key == "opaque":
            sel = kept & ~self.transparent[fo]
        elif key == "transparent":
            sel = kept & self.transparent[fo]
        else:
            casts = np.array([o.cast_shadows for o in self.scene.objects])
            sel = casts[fo]
        return raster.ray_scene(g, np.flatnonzero(sel), key)

    def shadow_map(self, i: int):
        if i not in self.shadow_maps:
            li = self.scene.lights[i]
            world_from = np.eye(4) if li.space == "world" else np.linalg.inv(self.eye_from_world)
            self.shadow_maps[i] = shadowmap.build(li, world_from, self.rays("casters"), self.geom.bounds(),
                                                  self.scene.render, self.geom.positions, self.geom.faces)
        return self.shadow_maps[i]


_states: "weakref.WeakKeyDictionary[Scene, SceneState]" = weakref.WeakKeyDictionary()


def scene_state(scene: Scene) -> SceneState:
    st = _states.get(scene)
    if st is not None and st.scene is scene:
        return st
    g = geometry.build(scene)
    V = scene.camera.eye_from_world()
    p_eye = (g.positions @ V[:3, :3].T + V[:3, 3]).astype(F32)
    n_eye = (g.normals @ V[:3, :3].T).astype(F32)  # the view is rigid: its inverse transpose is itself
    materials: list = []
    for obj in scene.objects:
        for m in (scene.material_of(obj), scene.back_material_of(obj)):
            if not any(m is x for x in materials):
                materials.append(m)
    table = MaterialTable(tuple(materials))
    row = lambda m: next(k for k, x in enumerate(materials) if x is m)  # noqa: E731
    counts = [len(m.positions) for m in g.meshes]
    st = SceneState(
        scene=scene, geom=g, eye_from_world=V, p_eye=p_eye, n_eye=n_eye,
        pn_eye=np.ascontiguousarray(np.hstack([p_eye, n_eye])),
        facing_back=~raster.front_facing(g.positions, g.faces, scene.camera.eye),
        vertex_object=np.repeat(np.arange(len(counts)), counts),
        table=table,
        front_row=np.array([row(scene.material_of(o)) for o in scene.objects]),
        back_row=np.array([row(scene.back_material_of(o)) for o in scene.objects]),
        transparent=np.array([scene.material_of(o).transparent for o in scene.objects]),
        lights=[EyeLight.of(li, V) for li in scene.lights])
    _states[scene] = st
    return st


# -- fragments -----------------------------------------------------------------------------


@dataclass
class Shaded:
    """Per fragment: the colour (clamped), alpha and the unclamped terms."""

    color: np.ndarray
    alpha: np.ndarray
    emission: np.ndarray
    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray

    @classmethod
    def empty(cls, n: int) -> "Shaded":
        z = lambda: np.zeros((n, 3), F32)  # noqa: E731
        return cls(z(), np.zeros(n, F32), z(), z(), z(), z())

    def put(self, sel: np.ndarray, other: "Shaded"):
        for name in ("color", "alpha", "emission", "ambient", "diffuse", "specular"):
            getattr(self, name)[sel] = getattr(other, name)


def _interp(a: np.ndarray, idx: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ_c b_c·a[idx_c]: barycentric interpolation (perspective-correct, since the
    barycentrics are those along the ray). In place: np.take, no temporaries."""
    out = np.take(a, idx[:, 0], axis=0)
    out *= b[:, 0:1]
    tmp = np.take(a, idx[:, 1], axis=0)
    tmp *= b[:, 1:2]
    out += tmp
    np.take(a, idx[:, 2], axis=0, out=tmp)
    tmp *= b[:, 2:3]
    out += tmp
    return out


def _compact(ids: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(unique ids, position of each id in them) in O(size), without sorting."""
    mark = np.zeros(size, bool)
    mark[ids] = True
    uniq = np.flatnonzero(mark)
    pos = np.empty(size, np.int64)
    pos[uniq] = np.arange(len(uniq))
    return uniq, pos[ids]


def _finish(st: SceneState, lit: Lit, gather, shadow: list | None) -> Shaded:
    """Fragments from lighting done at vertices or faces (`gather` maps those
    results to fragments): interpolate the clamped colours, or with shadows
    recombine the per-light passes under the fragment's shadow test. Every
    attribute goes through one gather (stacked side by side)."""
    alpha = lit.alpha
    if shadow is None:
        g = gather(np.concatenate([lit.primary + lit.secondary, lit.emission, lit.ambient,
                                   lit.diffuse, lit.specular, alpha[:, None]], axis=1))
        return Shaded(clamp01(g[:, 0:3]), g[:, 15], g[:, 3:6], g[:, 6:9], g[:, 9:12], g[:, 12:15])
    cols = [clamp01(lit.emission + lit.ambient), lit.emission, lit.ambient, alpha[:, None]]
    for d_i, s_i in lit.per_light:
        cols += [clamp01(d_i + s_i), d_i, s_i]
    g = gather(np.concatenate(cols, axis=1))
    color, e, a = g[:, 0:3].copy(), g[:, 3:6], g[:, 6:9]
    d = np.zeros_like(e)
    s = np.zeros_like(e)
    for i, sh in enumerate(shadow):
        w = sh[:, None]
        k = 10 + 9 * i
        color += w * g[:, k:k + 3]
        d += w * g[:, k + 3:k + 6]
        s += w * g[:, k + 6:k + 9]
    return Shaded(clamp01(color), g[:, 9], e, a, d, s)


def stage_flat(st, face, bary, shadow, model) -> Shaded:
    """GL_FLAT: light each triangle once, at its provoking (last) vertex."""
    faces = st.geom.faces
    uf, inv = _compact(face, len(faces))
    v = faces[uf, 2]
    obj = st.geom.face_object[uf]
    lit = light(st.p_eye[v], st.n_eye[v], st.table, st.front_row[obj], st.back_row[obj],
                st.facing_back[uf], st.lights, model, per_light=shadow is not None)
    return _finish(st, lit, lambda x: x[inv], shadow)


def stage_smooth(st, face, bary, shadow, model) -> Shaded:
    """GL_SMOOTH (Gouraud): light every vertex (each side it is seen from), clamp
    there, interpolate the colours."""
    faces = st.geom.faces
    uf, inv = _compact(face, len(faces))
    side = st.facing_back[uf].astype(np.int64) if model.two_side else np.zeros(len(uf), np.int64)
    keys = 2 * faces[uf].astype(np.int64) + side[:, None]  # (vertex, side) of each corner
    uk, corner = _compact(keys.ravel(), 2 * len(st.p_eye))
    v, back = uk // 2, (uk % 2).astype(bool)
    obj = st.vertex_object[v]
    lit = light(st.p_eye[v], st.n_eye[v], st.table, st.front_row[obj], st.back_row[obj],
                back, st.lights, model, per_light=shadow is not None)
    idx = corner.reshape(-1, 3)[inv]
    return _finish(st, lit, lambda x: _interp(x, idx, bary), shadow)


def stage_phong(st, face, bary, shadow, model) -> Shaded:
    """Per-pixel: interpolate eye-space position and normal, light every fragment."""
    idx = st.geom.faces[face]
    obj = st.geom.face_object[face]
    pn = _interp(st.pn_eye, idx, bary)  # position and normal in one gather
    lit = light(pn[:, :3], pn[:, 3:], st.table,
                st.front_row[obj], st.back_row[obj], st.facing_back[face], st.lights, model, shadow=shadow)
    return Shaded(lit.color, lit.alpha, lit.emission, lit.ambient, lit.diffuse, lit.specular)


STAGES = {"flat": stage_flat, "smooth": stage_smooth, "phong": stage_phong}


def shade(st: SceneState, face: np.ndarray, bary: np.ndarray, mode_of_object: np.ndarray,
          shadows: bool) -> Shaded:
    """Colour every fragment (face, bary), each object in its own shading mode."""
    out = Shaded.empty(len(face))
    if len(face) == 0:
        return out
    model = st.scene.light_model
    obj = st.geom.face_object[face]
    shadow_all = None
    if shadows and st.lights:
        p_world = _interp(st.geom.positions, st.geom.faces[face], bary.astype(np.float64))
        pcf = int(st.scene.render.shadow_pcf)
        shadow_all = []
        for i in range(len(st.lights)):
            sm = st.shadow_map(i)
            shadow_all.append(np.ones(len(face), F32) if sm is None else sm.lit(p_world, pcf))
    modes = mode_of_object[obj]
    if (modes == modes[0]).all():  # one shading for every fragment: no scatter
        return STAGES[SHADINGS[modes[0]]](st, face, bary, shadow_all, model)
    for code, name in enumerate(SHADINGS):
        sel = np.flatnonzero(modes == code)
        if len(sel) == 0:
            continue
        sh = None if shadow_all is None else [s[sel] for s in shadow_all]
        out.put(sel, STAGES[name](st, face[sel], bary[sel], sh, model))
    return out


def _finite(x: np.ndarray) -> np.ndarray:
    return x if np.isfinite(x).all() else np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)


# -- the frame -----------------------------------------------------------------------------


def render(scene: Scene, *, shading: str | None = None, shadows: str | None = None,
           supersampling: int | None = None) -> Frame:
    """Render `scene` with the OpenGL fixed-function local model.

    Keyword options override the scene's [render] table (objects with a shading of
    their own keep it). Returns a linear `Frame`: RGBA (A = coverage) and the layers
    emission, ambient, diffuse, specular (RGB terms before clamping), depth (eye-space
    −z, 0 where nothing), normal (eye space) and object (index, −1 = background).
    """
    t_start = time.perf_counter()
    if shading is not None and shading not in SHADINGS:
        raise ValueError(f"shading={shading!r}: allowed: {', '.join(SHADINGS)}")
    if shadows is not None and shadows not in SHADOWS:
        raise ValueError(f"shadows={shadows!r}: allowed: {', '.join(SHADOWS)}")
    if supersampling is not None and (isinstance(supersampling, bool) or not isinstance(supersampling, int)
                                      or supersampling < 1):
        raise ValueError(f"supersampling={supersampling!r}: allowed: an integer ≥ 1")
    r = scene.render
    r = replace(r, **{k: v for k, v in dict(shading=shading, shadows=shadows,
                                              supersampling=supersampling).items() if v is not None})
    st = scene_state(scene)
    cam = scene.camera
    n = r.supersampling
    mode_of_object = np.array([SHADINGS.index(o.shading or r.shading) for o in scene.objects])
    use_shadows = r.shadows == "map"

    # -- visibility: opaque surfaces, nearest first ----------------------------------
    o_w, d_w, o_mi, d_mi = st.primary_rays(n)
    S = len(o_w)
    t_far = np.float32(cam.far - cam.near)
    opaque = st.rays("opaque")
    if opaque is not None:
        h = opaque.trace(o_mi, d_mi, t_far)
    else:
        h = raster.Hits(np.full(S, -1, np.int32), np.zeros((S, 3), F32), np.full(S, np.inf, F32))
    hit = np.flatnonzero(h.hit)
    frag = shade(st, h.face[hit], h.bary[hit], mode_of_object, use_shadows)

    bg = np.asarray(cam.background, F32)
    color = np.broadcast_to(bg, (S, 3)).copy()
    layers = {k: np.zeros((S, 3), F32) for k in ("emission", "ambient", "diffuse", "specular")}
    color[hit] = frag.color
    for k in layers:
        layers[k][hit] = getattr(frag, k)
    face = h.face.copy()
    bary = h.bary
    t_surface = h.t.copy()

    # -- transparency: in scene order over the opaque image, depth writes off ------------
    transparent = st.rays("transparent")
    if transparent is not None:
        t_max = np.minimum(h.t, t_far)
        ray, tf, tb, tt = raster.all_hits(transparent, o_w, d_w, t_max)
        if len(ray):
            order = np.lexsort((tf, ray))  # by ray, then by (object, triangle) = global face
            ray, tf, tb, tt = ray[order], tf[order], tb[order], tt[order]
            keep = np.r_[True, (ray[1:] != ray[:-1]) | (tf[1:] != tf[:-1])]  # a triangle hit twice
            ray, tf, tb, tt = ray[keep], tf[keep], tb[keep], tt[keep]
            tr = shade(st, tf, tb, mode_of_object, use_shadows)
            first = np.r_[0, np.flatnonzero(ray[1:] != ray[:-1]) + 1]
            rank = np.arange(len(ray)) - np.repeat(first, np.diff(np.r_[first, len(ray)]))
            for k in range(rank.max() + 1):
                s = rank == k
                rr, a = ray[s], tr.alpha[s][:, None]
                color[rr] = a * tr.color[s] + (1 - a) * color[rr]
                for name, layer in layers.items():
                    layer[rr] = a * getattr(tr, name)[s] + (1 - a) * layer[rr]
            # transparent-only samples take their depth / normal / object from the nearest hit
            near_first = np.lexsort((tt, ray))
            r_n = ray[near_first]
            lead = np.r_[True, r_n[1:] != r_n[:-1]]
            rn, fn, bn, tn = r_n[lead], tf[near_first][lead], tb[near_first][lead], tt[near_first][lead]
            only = face[rn] < 0
            face[rn[only]] = fn[only]
            bary = bary.copy()
            bary[rn[only]] = bn[only]
            t_surface[rn[only]] = tn[only]

    covered = face >= 0
    depth = np.where(covered, cam.near + t_surface, 0.0).astype(F32)
    normal = np.zeros((S, 3), F32)
    c = np.flatnonzero(covered)
    normal[c] = lighting.normalize(_interp(st.n_eye, st.geom.faces[face[c]], bary[c]))
    obj_index = np.where(covered, st.geom.face_object[np.maximum(face, 0)], -1).astype(F32)

    # -- resolve the n × n samples of each pixel (box filter) ----------------------------
    W, H = cam.width, cam.height
    if n == 1:
        rs = lambda x: x.reshape(H, W, *x.shape[1:])  # noqa: E731
        rgba = np.dstack([rs(color), rs(covered.astype(F32))])
        out_layers = {k: rs(v) for k, v in layers.items()}
        out_layers.update(depth=rs(depth), normal=rs(normal), object=rs(obj_index))
    else:
        blocks = lambda x: x.reshape(H, n, W, n, -1).transpose(0, 2, 1, 3, 4).reshape(H, W, n * n, -1)  # noqa: E731
        box = lambda x: blocks(x).mean(axis=2)  # noqa: E731
        cov = blocks(covered.astype(F32))
        ncov = cov.sum(axis=2)
        safe = np.maximum(ncov, 1.0)
        rgba = np.dstack([box(color), cov.mean(axis=2)[..., 0]])
        out_layers = {k: box(v) for k, v in layers.items()}
        out_layers["depth"] = ((blocks(depth) * cov).sum(axis=2) / safe)[..., 0]
        nrm = (blocks(normal) * cov).sum(axis=2) / safe
        out_layers["normal"] = lighting.normalize(nrm.reshape(-1, 3)).reshape(H, W, 3)
        d_blocks = np.where(blocks(covered)[..., 0], blocks(depth)[..., 0], np.inf)
        nearest = np.argmin(d_blocks, axis=2)
        out_layers["object"] = np.take_along_axis(blocks(obj_index)[..., 0], nearest[..., None], 2)[..., 0]
        out_layers["object"] = np.where(ncov[..., 0] > 0, out_layers["object"], -1.0)

    # Last line of defence (the lighting guards its inputs): nothing non-finite leaves.
    rgba = _finite(rgba)
    for k, v in out_layers.items():
        out_layers[k] = _finite(v.astype(F32, copy=False))
    meta = {"renderer": "phong", "shading": r.shading, "shadows": r.shadows, "supersampling": n,
            "cull": r.cull, "resolution": [W, H], "triangles": int(st.geom.triangle_count),
            "lights": len(st.lights), "time_s": time.perf_counter() - t_start}
    return Frame(rgba, out_layers, meta)
