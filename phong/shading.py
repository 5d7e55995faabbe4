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

Visibility of opaque scenes is scan conversion (`phong.scanline`): per frame the
triangles' edges, the spans of samples they cover, a depth test per sample (none
where no sample has two fragments); with transparent objects it is one ray a sample
through Mitsuba's BVH (`phong.raster`), which also finds every transparent layer
(`VISIBILITY = "rays"` uses rays for opaque scenes too; the tests hold the two to the
same frames). Scan conversion hands the fragments their point and normal, and the
vertex stage's values, through each triangle's planes (`Fragments.p_eye`, `n_eye`,
`planes`); rays hand over barycentrics, and the corners' attributes are gathered.

The stages run in Dr.Jit (`phong.lighting.jit_ops`): the fragments' interpolation,
the lighting and the frame's layers are one kernel on the LLVM backend, and the
frame comes back to NumPy once. Smooth shading adds one kernel before it, the vertex
stage (every vertex, each side it can be seen from); flat shading a face stage (every triangle's provoking vertex) when there are
fewer triangles than samples. The shadow-map lookups (light-space projection in
double, the depth compare, PCF) are part of the same kernel; the maps themselves are
the scene's, rendered on its first shadowed frame. Transparency (depth peeling) stays
in NumPy.

Per frame only what the frame needs runs: nothing per pixel is kept between frames,
per-pixel shading and shadow lookups run on the covered samples alone (found this
frame: the fragments that won the depth test, or a scan of the coverage; every
sample where nearly all are covered), and a layer nobody asked for
(`render(layers=…)`) is neither computed nor stored. (With rays, only samples in
screen tiles that some visible triangle's bounding box touches are traced; those
tiles are found once per scene, like the BVH.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from scenes import geometry
from scenes.frame import Frame
from scenes.model import SHADINGS, Scene, check_options, replace
from scenes.runtime import mitsuba

from . import lighting, raster, scanline, shadowmap
from .lighting import EyeLight, MaterialTable, jit_ops, light

F32 = np.float32
LAYERS = ("emission", "ambient", "diffuse", "specular", "depth", "normal", "object")  # all, by default
TERMS = ("emission", "ambient", "diffuse", "specular")  # the lighting terms before clamping
VISIBILITY = "scanline"  # opaque scenes: "scanline" (`phong.scanline`) or "rays" (one ray a sample, `phong.raster`)
TILE = 8  # side, in samples, of the screen tiles that decide which samples are traced
COMPACT_BELOW = 0.9  # trace a subset of the samples only when it is smaller than this share …
COMPACT_MAX = 1 << 20  # … and the frame has at most this many samples: a subset is shaded into arrays
# of its own before the frame takes them (up to 84 more bytes a traced sample); a bigger
# frame is traced whole, so that its peak memory is what its layers need.
# GL_FLAT by scan conversion: lit vertices (each side lit) per shown face up to which a face
# takes its provoking vertex's light from the vertex stage rather than being lit itself
FLAT_FROM_VERTICES = 2.0


# -- what is fixed per scene ------------------------------------------------------------


@dataclass
class SceneState:
    """Everything a frame needs that does not change between frames of one Scene."""

    scene: Scene
    geom: object
    eye_from_world: np.ndarray
    p_eye: np.ndarray  # (V, 3) float32
    n_eye: np.ndarray  # (V, 3) float32
    facing_back: np.ndarray  # (M,) bool: clockwise in window coordinates
    vertex_object: np.ndarray  # (V,) int
    table: MaterialTable
    front_row: np.ndarray  # (objects,) row of each object's front material
    back_row: np.ndarray  # (objects,) row of its back material
    transparent: np.ndarray  # (objects,) bool
    lights: list[EyeLight]
    shadow_maps: dict = field(default_factory=dict)
    sample_sets: dict = field(default_factory=dict)  # (n, cull) → traced sample indices (NumPy, Dr.Jit) | None
    _jit: dict = field(default_factory=dict)
    _constants: dict = field(default_factory=dict)  # small per-scene Dr.Jit arrays made from NumPy
    _ray_scenes: dict = field(default_factory=dict)  # rays()' answers
    _frozen: dict = field(default_factory=dict)  # key → (frozen function, its inputs), or False
    _scanlines: dict = field(default_factory=dict)  # (n, cull) → scanline.Scanline
    _closed: np.ndarray | None = None
    fitted: set = field(default_factory=set)  # (supersampling, shadows) options whose frame fit the memory budget

    def constant_array(self, values: np.ndarray):
        """`values` (small non-negative integers) as a Dr.Jit UInt32, made once."""
        key = tuple(np.asarray(values).tolist())
        if key not in self._constants:
            self._constants[key] = jit_ops().UInt32(np.asarray(values, np.uint32))
        return self._constants[key]

    def replayed(self, key, body, extra: dict) -> dict:
        """`body()` — a dict of evaluated Dr.Jit arrays — recorded by `dr.freeze` on the
        first call with `key` and replayed, kernels only, without tracing, after that.
        To record it, it first runs as it is once (its result dropped), so that every
        constant, kernel and BVH it uses exists; then everything it reads that exists
        before it runs goes in as the frozen function's input: this scene's arrays,
        the material table, the constants and `extra` (the visibility's own arrays: the
        rasterizer's triangle list, or the ray scene). The first frame pays one
        warm frame more; every later one is a replay. Where Dr.Jit cannot record it,
        `body` runs as it is every time."""
        entry = self._frozen.get(key)
        if entry is False:
            return body()
        xp = jit_ops()
        if entry is None:
            body()
            consts = dict(xp._consts)  # a snapshot: the frozen function's inputs keep one layout
            inputs = dict(j=self.jit(), table=self.table.jit(xp), consts=consts, mine=dict(self._constants),
                          extra=extra, maps=[m.jit(xp) for m in self.shadow_maps.values() if m is not None])
            # no warning when Dr.Jit records again (a dry run that fails): that is only slower
            entry = (xp.dr.freeze(lambda _inputs: body(), limit=2, warn_after=1 << 30), inputs)
            self._frozen[key] = entry
        try:
            return entry[0](entry[1])
        except RuntimeError:  # something in it Dr.Jit cannot record: trace it every frame
            self._frozen[key] = False
            return body()

    def primary_rays(self, n: int):
        """The camera's rays for n × n supersampling as NumPy arrays (o_world, d_world),
        for the transparent layers (made when asked, not kept)."""
        o_w, d_w, _ = raster.camera_rays(self.scene.camera, n)
        return o_w, d_w

    def face_ids(self, key: str, cull: str) -> np.ndarray:
        """Global indices of the triangles of 'opaque' / 'transparent' (those the
        camera can see after culling) or 'casters' (shadow casters, unculled)."""
        fo = self.geom.face_object
        if key == "casters":
            casts = np.array([o.cast_shadows for o in self.scene.objects])
            return np.flatnonzero(casts[fo])
        kept = np.ones(len(fo), bool) if cull == "none" else (
            ~self.facing_back if cull == "back" else self.facing_back)
        return np.flatnonzero(kept & (self.transparent[fo] if key == "transparent" else ~self.transparent[fo]))

    def back_faces_hidden(self) -> np.ndarray:
        """Per object: its back faces are never the nearest surface — its mesh is closed
        (`scanline.closed_objects`) and wholly beyond the near plane — so culling them
        leaves the image as it is (what OpenGL's GL_CULL_FACE would do for it)."""
        if self._closed is None:
            beyond = np.ones(len(self.scene.objects), bool)
            np.logical_and.at(beyond, self.vertex_object, -self.p_eye[:, 2] > self.scene.camera.near)
            self._closed = beyond & scanline.closed_objects(self.geom, self.scene.objects)
        return self._closed

    def visible_faces(self, cull: str) -> np.ndarray:
        """`face_ids("opaque", cull)` less the back faces that are never seen
        (`back_faces_hidden`)."""
        ids = self.face_ids("opaque", cull)
        if cull != "none" or not len(ids):
            return ids
        hidden = self.back_faces_hidden()[self.geom.face_object[ids]] & self.facing_back[ids]
        return ids[~hidden]

    def scanline(self, n: int, cull: str) -> scanline.Scanline:
        """The rasterizer of the opaque triangles for n × n supersampling (made once)."""
        if (n, cull) not in self._scanlines:
            self._scanlines[(n, cull)] = scanline.Scanline(self, self.visible_faces(cull), n)
        return self._scanlines[(n, cull)]

    def rays(self, key: str, cull: str | None = None) -> raster.RayScene | None:
        """The Mitsuba scene of the triangles `face_ids(key, cull)` (made once)."""
        cull = self.scene.render.cull if cull is None else cull
        k = key if key == "casters" else (key, cull)
        if k not in self._ray_scenes:
            self._ray_scenes[k] = raster.ray_scene(self.geom, self.face_ids(key, cull), k)
        return self._ray_scenes[k]

    def samples(self, n: int, cull: str):
        """The samples worth tracing against the opaque triangles: (indices as NumPy
        uint32, the same as a Dr.Jit UInt32, per sample its place among them or
        0xFFFFFFFF as a Dr.Jit UInt32, and whether it is one as a Dr.Jit Bool), or
        None for all of them (most are). Made once."""
        key = (n, cull)
        if key not in self.sample_sets:
            cam = self.scene.camera
            S = cam.width * cam.height * n * n
            idx = None if S > COMPACT_MAX else raster.covered_samples(
                self.p_eye, self.geom.faces[self.face_ids("opaque", cull)], cam.clip_from_eye(), cam.near, cam.far,
                cam.width * n, cam.height * n, TILE)
            if idx is None or len(idx) >= COMPACT_BELOW * S:
                self.sample_sets[key] = None
            else:
                slot = np.full(S, 0xFFFFFFFF, np.uint32)
                slot[idx] = np.arange(len(idx), dtype=np.uint32)
                xp = jit_ops()
                self.sample_sets[key] = (idx, xp.UInt32(idx), xp.UInt32(slot), xp.Bool(slot != 0xFFFFFFFF))
        return self.sample_sets[key]

    def shadow_map(self, i: int):
        if i not in self.shadow_maps:
            li = self.scene.lights[i]
            world_from = np.eye(4) if li.space == "world" else np.linalg.inv(self.eye_from_world)
            self.shadow_maps[i] = shadowmap.build(li, world_from, self.rays("casters"), self.geom.bounds(),
                                                  self.scene.render, self.positions64(), self.jit()["faces"])
        return self.shadow_maps[i]

    def positions64(self):
        """The world vertex positions as a Dr.Jit Array3f64 (made once, for the shadow maps)."""
        j = self.jit()
        if "positions64" not in j:
            j["positions64"] = jit_ops().Array3f64(np.ascontiguousarray(self.geom.positions.T, np.float64))
        return j["positions64"]

    def jit(self) -> dict:
        """The per-scene arrays as Dr.Jit arrays (made once)."""
        if not self._jit:
            xp = jit_ops()
            g = self.geom
            self._jit.update(
                p_eye=xp.Vector3f(np.ascontiguousarray(self.p_eye.T)),
                n_eye=xp.Vector3f(np.ascontiguousarray(self.n_eye.T)),
                # the same, a vertex's numbers side by side in a row of 4 (x, y, z, 0): a
                # triangle's corner read with one packet load, not three gathers
                p_eye_rows=xp.Float(np.pad(self.p_eye, ((0, 0), (0, 1))).astype(F32).ravel()),
                n_eye_rows=xp.Float(np.pad(self.n_eye, ((0, 0), (0, 1))).astype(F32).ravel()),
                faces=xp.UInt32(np.ascontiguousarray(g.faces, np.uint32).ravel()),
                face_object=xp.UInt32(g.face_object.astype(np.uint32)),
                facing_back=xp.Bool(self.facing_back),
                vertex_object=xp.UInt32(self.vertex_object.astype(np.uint32)),
                front_row=xp.UInt32(self.front_row.astype(np.uint32)),
                back_row=xp.UInt32(self.back_row.astype(np.uint32)))
        return self._jit


# By identity, not by the scene's content: a state holds compiled and recorded kernels,
# and replacing one of an equal scene's would free them while Dr.Jit may still use them.
# The state holds its scene, so the id stays that scene's.
_states: dict[int, SceneState] = {}


def known_state(scene: Scene) -> SceneState | None:
    """The state of `scene` if it has one already (nothing is made)."""
    st = _states.get(id(scene))
    return st if st is not None and st.scene is scene else None


def scene_state(scene: Scene) -> SceneState:
    st = known_state(scene)
    if st is not None:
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
        facing_back=~raster.front_facing(g.positions, g.faces, scene.camera.eye),
        vertex_object=np.repeat(np.arange(len(counts)), counts),
        table=table,
        front_row=np.array([row(scene.material_of(o)) for o in scene.objects]),
        back_row=np.array([row(scene.back_material_of(o)) for o in scene.objects]),
        transparent=np.array([scene.material_of(o).transparent for o in scene.objects]),
        lights=[EyeLight.of(li, V) for li in scene.lights])
    _states[id(scene)] = st
    return st


# -- fragments (Dr.Jit) ----------------------------------------------------------------------


@dataclass
class Fragments:
    """Samples that may cover a triangle: global face index, barycentrics along the ray
    (b1, b2; b0 = 1 − b1 − b2) and which of them do (`active`). Dr.Jit arrays."""

    face: object  # UInt32
    b1: object  # Float
    b2: object
    active: object  # Bool
    p_eye: object = None  # Vector3f, the eye-space point, where the visibility has it
    n_eye: object = None  # Vector3f, the interpolated normal (any length), where it has it
    # (values, two_side) → the per-vertex arrays `values` interpolated at the fragments
    # through their triangles' planes (`Scanline.through_planes`), where the visibility can
    planes: object = None
    # Where the fragments are those of runs along spans, worked out one sample of every
    # run at a time in a loop (`_runs_frame`): `take` reads a triangle's own data (what
    # `gather` does), `made` makes a frame's evaluated inputs (what `make` does), each
    # once, before the loop
    take: object = None
    made: object = None
    # Where the visibility can: the faces it can show (UInt32, global indices) and a
    # function, values over those faces (in that order) → those of each fragment's face,
    # read as one packed row of its triangle (`Scanline.of_faces`); else a gather a number
    shown: object = None
    provoking: object = None  # each shown face's provoking (last) vertex, where `shown` is
    faces: object = None
    # where the visibility can say: two_side → the vertex-stage entries its triangles read
    # (UInt32, sorted; `Scanline.vertices_read`), the only ones the vertex stage lights
    read: object = None
    # the opaque surfaces alone, whose frame's alpha is its coverage: the surfaces' own
    # alpha is not interpolated (None)
    opaque: bool = False

    def gather(self, T, array, index):
        """array[index] (type T) where `index` is the fragment's triangle's own (its face,
        object, corners, material rows): the same for every fragment of a run."""
        if self.take is not None:
            return self.take(T, array, index)
        return jit_ops().dr.gather(T, array, index, self.active)

    def make(self, key, make):
        """`make()` (evaluated Dr.Jit arrays the fragments read: lit faces or vertices,
        the triangles' planes), once per frame for `key`."""
        return make() if self.made is None else self.made(key, make)

    def corners(self, st: SceneState):
        """Vertex indices (i0, i1, i2) of each fragment's triangle."""
        xp, faces = jit_ops(), st.jit()["faces"]
        return tuple(self.gather(xp.UInt32, faces, 3 * self.face + k) for k in range(3))

    def interp(self, values, idx):
        """Σ_c b_c·values[i_c]: barycentric interpolation (perspective-correct, since the
        barycentrics are those along the ray)."""
        T = type(values)
        a = [self.gather(T, values, i) for i in idx]
        return a[0] * (1.0 - self.b1 - self.b2) + a[1] * self.b1 + a[2] * self.b2


@dataclass
class Shaded:
    """Per fragment: the colour (clamped), alpha and the unclamped terms (Dr.Jit; the
    terms are None when no layer needs them)."""

    color: object
    alpha: object
    emission: object = None
    ambient: object = None
    diffuse: object = None
    specular: object = None

    NAMES = ("color", "alpha", "emission", "ambient", "diffuse", "specular")

    def select(self, m, other: "Shaded") -> "Shaded":
        dr = jit_ops().dr
        return Shaded(*(None if getattr(self, k) is None or getattr(other, k) is None
                        else dr.select(m, getattr(other, k), getattr(self, k)) for k in self.NAMES))


def _object_rows(st: SceneState, face, gather):
    """Object, front row, back row and back-facing flag of each fragment's triangle
    (`gather(T, array, index)`: `Fragments.gather`, or Dr.Jit's own)."""
    xp, j = jit_ops(), st.jit()
    obj = gather(xp.UInt32, j["face_object"], face)
    return (obj, gather(xp.UInt32, j["front_row"], obj), gather(xp.UInt32, j["back_row"], obj),
            gather(xp.Bool, j["facing_back"], face))


def _finish(xp, values: list, gather, shadow: list | None, terms: bool) -> Shaded:
    """Fragments from lighting done at vertices or faces (`values` there, as
    `_lit_values` lays them out; `gather` maps the list of them to fragments):
    interpolate the clamped colours, or with shadows recombine the per-light passes
    under the fragment's shadow test."""
    g = gather(values)
    color, alpha = g[0], g[1]
    if shadow is None:
        return Shaded(xp.clamp01(color), alpha, *(g[2:6] if terms else ()))
    e, a = g[2:4] if terms else (None, None)
    per = g[4:] if terms else g[2:]
    step = 3 if terms else 1
    d = s = 0.0
    for i, sh in enumerate(shadow):
        color = color + sh * per[step * i]
        if terms:
            d = d + sh * per[step * i + 1]
            s = s + sh * per[step * i + 2]
    if not terms:
        return Shaded(xp.clamp01(color), alpha)
    if not shadow:
        d = s = xp.zeros3(xp.size(e))
    return Shaded(xp.clamp01(color), alpha, e, a, d, s)


def _lit_values(xp, lit, shadows: bool, terms: bool) -> list:
    """What the vertex (or face) stage hands to the fragments (see `_finish`): the
    colour and alpha, then — when a layer needs them — the terms; with shadows the
    unshadowed part and per light its clamped pass (and its two terms)."""
    if not shadows:
        return [lit.primary + lit.secondary, lit.alpha] + (
            [lit.emission, lit.ambient, lit.diffuse, lit.specular] if terms else [])
    out = [xp.clamp01(lit.emission + lit.ambient), lit.alpha] + ([lit.emission, lit.ambient] if terms else [])
    for d_i, s_i in lit.per_light:
        out += [xp.clamp01(d_i + s_i), d_i, s_i] if terms else [xp.clamp01(d_i + s_i)]
    return out


def _light_faces(st, face, gather, model, shadows: bool, terms: bool) -> list:
    """The light at the provoking (last) vertex of triangles `face`, as `_lit_values`
    (`gather` as `_object_rows` has it)."""
    xp, j = jit_ops(), st.jit()
    v = gather(xp.UInt32, j["faces"], 3 * face + 2)
    _, front, back, facing = _object_rows(st, face, gather)
    lit = light(gather(xp.Vector3f, j["p_eye"], v), gather(xp.Vector3f, j["n_eye"], v),
                st.table, front, back, facing, st.lights, model, per_light=shadows, xp=xp, gather=gather)
    return _lit_values(xp, lit, shadows, terms)


def stage_flat(st, fr: Fragments, shadow, model, terms: bool = True) -> Shaded:
    """GL_FLAT: the triangle's colour is the light at its provoking (last) vertex.
    With fewer triangles than fragments that is a face stage: the triangles the
    visibility can show lit once where it says which (`Fragments.shown`), else every
    triangle, evaluated, then gathered; otherwise each fragment is lit from that
    vertex's attributes, which gives the same value."""
    xp, dr = jit_ops(), jit_ops().dr
    shadows = shadow is not None
    if fr.faces is not None and dr.width(fr.shown) < dr.width(fr.face):
        # The faces the visibility can show, their values packed for the fragments
        # (`Fragments.faces`; the opaque surfaces' alpha, coverage in their frame, left
        # out). A face's light is its provoking vertex's, as GL_SMOOTH's vertex stage
        # lights it on the side the face shows: where that stage lights no more than
        # FLAT_FROM_VERTICES vertices a face, it is the cheaper (every vertex in order,
        # measured 2–3× faster a vertex than a face whose point, normal and material
        # are gathered), and the faces gather their vertex's values.
        read = None if fr.read is None else fr.read(model.two_side)
        lit_count = (2 if model.two_side else 1) * len(st.p_eye) if read is None else dr.width(read)
        if lit_count <= FLAT_FROM_VERTICES * dr.width(fr.shown):
            lit = fr.make(("vertices", shadows, terms), lambda: vertex_stage(st, model, shadows, terms, read))
            v = fr.provoking
            if model.two_side:
                facing = dr.gather(xp.Bool, st.jit()["facing_back"], fr.shown)
                v = v + dr.select(facing, xp.UInt32(len(st.p_eye)), 0)
            values = [dr.gather(type(x), x, v) for x in lit]
        else:
            values = _light_faces(st, fr.shown, lambda T, a, i: dr.gather(T, a, i), model, shadows, terms)
        if fr.opaque:
            values[1] = None
        return _finish(xp, values, fr.faces, shadow, terms)
    m = int(st.geom.triangle_count)
    if m < dr.width(fr.face) or fr.take is not None:  # (a run's fragments share their face)
        def faces():
            values = _light_faces(st, dr.arange(xp.UInt32, m), lambda T, a, i: dr.gather(T, a, i), model,
                                  shadows, terms)
            dr.eval(*values)
            return values

        values = fr.make(("faces", shadows, terms), faces)
        return _finish(xp, values, lambda vs: [fr.gather(type(x), x, fr.face) for x in vs], shadow, terms)
    return _finish(xp, _light_faces(st, fr.face, fr.gather, model, shadows, terms), lambda vs: vs, shadow, terms)


def vertex_stage(st, model, shadows: bool, terms: bool = True, read=None) -> list:
    """GL_SMOOTH's vertex stage: light every vertex on its front side and, with
    two-sided lighting, on its back side too (entries V … 2V−1); evaluated. With
    `read` (UInt32, the entries the fragments read: `Fragments.read`) only those are
    lit, each in its place; the others are left undefined."""
    xp, dr, j = jit_ops(), jit_ops().dr, st.jit()
    nv = len(st.p_eye)
    sides = 2 if model.two_side else 1
    k = dr.arange(xp.UInt32, sides * nv) if read is None else read
    back = k >= nv
    v = dr.select(back, k - nv, k)
    obj = dr.gather(xp.UInt32, j["vertex_object"], v)
    lit = light(scanline.vector_of(j["p_eye_rows"], v), scanline.vector_of(j["n_eye_rows"], v), st.table,
                dr.gather(xp.UInt32, j["front_row"], obj), dr.gather(xp.UInt32, j["back_row"], obj), back,
                st.lights, model, per_light=shadows, xp=xp)
    values = _lit_values(xp, lit, shadows, terms)
    if read is not None:
        placed = [dr.empty(type(x), sides * nv) for x in values]
        for into, x in zip(placed, values):
            dr.scatter(into, x, read)
        values = placed
    dr.eval(*values)
    return values


def stage_smooth(st, fr: Fragments, shadow, model, terms: bool = True) -> Shaded:
    """GL_SMOOTH (Gouraud): light every vertex (each side it is seen from), clamp
    there, interpolate the colours."""
    xp, dr = jit_ops(), jit_ops().dr
    shadows = shadow is not None
    read = None if fr.read is None else fr.read(model.two_side)
    values = fr.make(("vertices", shadows, terms), lambda: vertex_stage(st, model, shadows, terms, read))
    if fr.planes is not None:
        if fr.opaque:  # (no planes made nor read for it)
            values = [None if k == 1 else v for k, v in enumerate(values)]
        return _finish(xp, values, lambda vs: fr.planes(vs, model.two_side), shadow, terms)
    idx = fr.corners(st)
    if model.two_side:
        facing = _object_rows(st, fr.face, fr.gather)[3]
        off = dr.select(facing, xp.UInt32(len(st.p_eye)), xp.UInt32(0))
        idx = tuple(i + off for i in idx)
    return _finish(xp, values, lambda vs: [fr.interp(x, idx) for x in vs], shadow, terms)


def stage_phong(st, fr: Fragments, shadow, model, terms: bool = True) -> Shaded:
    """Per-pixel: interpolate eye-space position and normal (or take those the visibility
    worked out from the triangle's planes), light every fragment."""
    xp, j = jit_ops(), st.jit()
    idx = fr.corners(st)
    _, front, back, facing = _object_rows(st, fr.face, fr.gather)
    p = fr.interp(j["p_eye"], idx) if fr.p_eye is None else fr.p_eye
    n = fr.interp(j["n_eye"], idx) if fr.n_eye is None else fr.n_eye
    lit = light(p, n, st.table, front, back, facing, st.lights, model, shadow=shadow, xp=xp, gather=fr.gather)
    if not terms:
        return Shaded(lit.color, lit.alpha)
    return Shaded(lit.color, lit.alpha, lit.emission, lit.ambient, lit.diffuse, lit.specular)


STAGES = {"flat": stage_flat, "smooth": stage_smooth, "phong": stage_phong}


def shadow_factors(st: SceneState, fr: Fragments) -> list:
    """Per light, the shadow-map test (1 = lit) of each fragment: a Dr.Jit Float, or
    1.0 for a light whose map nothing casts into. The fragment's world position is
    interpolated in double from the world vertices, as the map's projection is."""
    xp = jit_ops()
    F64 = xp.Float64
    pos = st.positions64()
    b = [F64(1.0 - fr.b1 - fr.b2), F64(fr.b1), F64(fr.b2)]
    idx = fr.corners(st)
    p = [None] * 3
    for c in range(3):
        g = fr.gather(xp.Array3f64, pos, idx[c])
        p = [g[k] * b[c] if p[k] is None else p[k] + g[k] * b[c] for k in range(3)]
    pcf = int(st.scene.render.shadow_pcf)
    maps = [st.shadow_map(i) for i in range(len(st.lights))]
    return [1.0 if sm is None else sm.lit_jit(xp, p, pcf, fr.active) for sm in maps]


def shade(st: SceneState, fr: Fragments, mode_of_object: np.ndarray, shadow: list | None,
          terms: bool = True) -> Shaded:
    """Colour every fragment, each object in its own shading mode (Dr.Jit, lazily);
    the unclamped terms only when `terms`."""
    xp = jit_ops()
    model = st.scene.light_model
    present = sorted(set(mode_of_object.tolist()))
    out = None
    if len(present) > 1:
        obj = _object_rows(st, fr.face, fr.gather)[0]
        mode = fr.gather(xp.UInt32, st.constant_array(mode_of_object), obj)
    for code in present:
        sh = STAGES[SHADINGS[code]](st, fr, shadow, model, terms)
        out = sh if out is None else out.select(mode == code, sh)
    return out


def _interp(a: np.ndarray, idx: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ_c b_c·a[idx_c] in NumPy (world positions for the shadow test, normals)."""
    out = np.take(a, idx[:, 0], axis=0)
    out *= b[:, 0:1]
    tmp = np.take(a, idx[:, 1], axis=0)
    tmp *= b[:, 1:2]
    out += tmp
    np.take(a, idx[:, 2], axis=0, out=tmp)
    tmp *= b[:, 2:3]
    out += tmp
    return out


def _finite(x: np.ndarray) -> np.ndarray:
    return x if np.isfinite(x).all() else np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)


def _numpy_vectors(x) -> np.ndarray:
    """An Array3f as an (N, 3) float32 NumPy array."""
    return jit_ops().dr.ravel(x, order="F").numpy().reshape(-1, 3)


# -- the frame -----------------------------------------------------------------------------


def render(scene: Scene, *, shading: str | None = None, shadows: str | None = None,
           supersampling: int | None = None, cull: str | None = None, layers=None) -> Frame:
    """Render `scene` with the OpenGL fixed-function local model.

    Keyword options override the scene's [render] table; an explicit `shading`
    applies to every object (as `phong.opengl.render` does), otherwise an object's own
    `shading` beats `[render].shading`. Returns a linear `Frame`: RGBA (A = coverage)
    and the layers emission, ambient, diffuse, specular (RGB terms before clamping),
    depth (eye-space −z, 0 where nothing), normal (eye space) and object (index,
    −1 = background).

    `layers` names the layers to make (any of `LAYERS`; default: all of them);
    ``layers=()`` gives the RGBA image alone, which is cheaper in time and in memory
    (16 bytes a pixel instead of 84): a layer not asked for is not computed.
    """
    t_start = time.perf_counter()
    check_options(shading=shading, shadows=shadows, cull=cull, supersampling=supersampling)
    wanted = _wanted_layers(layers)
    r = scene.render
    r = replace(r, **{k: v for k, v in dict(shading=shading, shadows=shadows, supersampling=supersampling,
                                              cull=cull).items() if v is not None})
    st = scene_state(scene)
    dr = jit_ops().dr
    cam = scene.camera
    n = r.supersampling
    mode_of_object = np.array([SHADINGS.index(shading or scene.shading_of(o)) for o in scene.objects])
    use_shadows = r.shadows == "map" and bool(st.lights)

    # -- visibility: opaque surfaces, nearest first ----------------------------------
    S = cam.width * cam.height * n * n
    t_far = np.float32(cam.far - cam.near)
    transparent = st.rays("transparent", r.cull)
    modes = tuple(mode_of_object.tolist())
    if use_shadows:  # the maps are the scene's: made on its first shadowed frame, outside the recording
        for i in range(len(st.lights)):
            st.shadow_map(i)
    if transparent is None and VISIBILITY == "scanline":
        sl = st.scanline(n, r.cull)
        if sl.covered:
            def scanline_frame():
                return _scanline_frame(st, sl, mode_of_object, wanted, S, use_shadows)

            key = ("scanline", n, r.cull, modes, wanted, use_shadows)
            a = {k: v.numpy() for k, v in st.replayed(key, scanline_frame, sl.inputs()).items()}
            return _frame_of(st, r, a, wanted, S, t_start)
        return _assemble_numpy(st, r, S, np.full(S, -1, np.int32), np.zeros((S, 3), F32),
                               np.full(S, np.inf, F32), None, mode_of_object, use_shadows, wanted, t_start)
    opaque = st.rays("opaque", r.cull)
    # Without transparency only the samples some opaque triangle may cover are traced.
    subset = st.samples(n, r.cull) if opaque is not None and transparent is None else None
    if subset is not None and not len(subset[0]):
        opaque = None
    if opaque is not None and transparent is None:
        # -- the whole frame in Dr.Jit (two or three kernels, replayed from the third frame), to NumPy once --
        def frame_jit():
            return _opaque_frame(st, opaque, n, t_far, subset, mode_of_object, wanted, S, use_shadows)

        key = ("frame", n, r.cull, modes, wanted, use_shadows)
        extra = dict(faces=opaque.face_ids_jit(), scene=opaque.scene, subset=subset[1:] if subset else None)
        a = {k: v.numpy() for k, v in st.replayed(key, frame_jit, extra).items()}
        return _frame_of(st, r, a, wanted, S, t_start)
    if transparent is None:  # nothing opaque in view
        return _assemble_numpy(st, r, S, np.full(S, -1, np.int32), np.zeros((S, 3), F32),
                               np.full(S, np.inf, F32), None, mode_of_object, use_shadows, wanted, t_start)

    # -- with transparency: the opaque image in NumPy, then the transparent layers --------------
    if opaque is not None:
        o, d = _camera_rays(cam, n, None)
        face_j, b1_j, b2_j, hit_j, t = opaque.trace_jit(o, d, t_far)
        fr = Fragments(face_j, b1_j, b2_j, hit_j)
        frag = shade(st, fr, mode_of_object, shadow_factors(st, fr) if use_shadows else None,
                     any(k in TERMS for k in wanted))
        dr.eval(fr.face, fr.b1, fr.b2, fr.active, t)
        hit = fr.active.numpy()
        face = np.where(hit, fr.face.numpy().astype(np.int32), -1)
        b1, b2 = np.where(hit, fr.b1.numpy(), 0.0), np.where(hit, fr.b2.numpy(), 0.0)  # a miss's are undefined
        bary = np.where(hit[:, None], np.stack([1.0 - b1 - b2, b1, b2], axis=1), 0.0).astype(F32)
        t_np = np.where(hit, t.numpy(), np.inf).astype(F32)
    else:
        face, bary, t_np, frag = np.full(S, -1, np.int32), np.zeros((S, 3), F32), np.full(S, np.inf, F32), None
    return _assemble_numpy(st, r, S, face, bary, t_np, frag, mode_of_object, use_shadows, wanted, t_start)


def _opaque_frame(st, opaque, n: int, t_far, subset, mode_of_object, wanted, S: int, shadows: bool) -> dict:
    """Opaque surfaces: trace, the shadow-map lookups when `shadows`, shade, the frame's
    flat arrays (Dr.Jit).

    With a subset of the samples worth tracing, per-pixel shading and shadow-map
    lookups (costly per sample) run on that subset alone and a second kernel spreads
    it over the frame; flat and smooth shading without them (cheap per sample) run
    over every sample in one kernel, the samples outside the subset masked out of
    the trace."""
    compact = subset is not None and (shadows or SHADINGS.index("phong") in mode_of_object)
    o, d = _camera_rays(st.scene.camera, n, subset[1] if compact else None)
    face_j, b1_j, b2_j, hit_j, t = opaque.trace_jit(o, d, t_far, True if subset is None or compact else subset[3])
    fr = Fragments(face_j, b1_j, b2_j, hit_j)
    frag = shade(st, fr, mode_of_object, shadow_factors(st, fr) if shadows else None,
                 any(k in TERMS for k in wanted))
    return _frame_arrays(st, fr, frag, t, wanted, n, S, subset[2] if compact else None)


def _scanline_frame(st, sl, mode_of_object, wanted, S: int, shadows: bool) -> dict:
    """Opaque surfaces by scan conversion (`phong.scanline`): their fragments, the
    shadow-map lookups when `shadows`, shade, the frame's flat arrays (Dr.Jit). Per-pixel
    shading and shadow-map lookups (costly per sample) run on the covered samples alone
    (`Scanline.fragments`: the winning fragments, their values scattered to their
    samples, or the covered samples of a scan, spread by a second kernel); flat and
    smooth shading without them run over every sample in one kernel (on the fragments
    where those are disjoint and the RGBA image is all the frame makes; for that image
    alone, along the fragments' runs where spans are long: `_runs_frame`)."""
    per_pixel = SHADINGS.index("phong") in mode_of_object
    gouraud = bool(np.all(mode_of_object == SHADINGS.index("smooth")))
    if not wanted and not shadows and (sl.in_runs or (sl.in_turn and not per_pixel and (sl.turn_long or gouraud))):
        # (per-pixel lighting, costly a fragment, is not made for the fragments of the
        # objects behind: in turn only flat and smooth, flat only on long spans —
        # `Scanline.in_turn`)
        return _runs_frame(st, sl, mode_of_object, S, per_pixel, in_turn=not sl.in_runs)
    compact = shadows or per_pixel
    f = sl.fragments(compact, normals=per_pixel, rgba_only=not wanted)
    fr = Fragments(f["face"], f["b1"], f["b2"], f["hit"], f["p"], f.get("n"), f["planes"], shown=f["shown"],
                   provoking=f["provoking"], faces=f["faces"], read=sl.vertices_read, opaque=True)
    t, slot, at = f["t"], f["slot"], f["at"]
    frag = shade(st, fr, mode_of_object, shadow_factors(st, fr) if shadows else None,
                 any(k in TERMS for k in wanted))
    return _frame_arrays(st, fr, frag, t, wanted, sl.n, S, slot, at)


def _runs_frame(st, sl, mode_of_object, S: int, per_pixel: bool, in_turn: bool = False) -> dict:
    """The RGBA image alone, its fragments shaded along their runs (`Scanline.runs`):
    a loop over the runs, each step one sample of every run. Everything a fragment
    reads of its triangle (its face, object and material rows, corners, planes, lit
    face or vertex values) is the same along a run: `shade` is traced once outside the
    loop, its gathers kept as they come (on any sample: they do not depend on it), and
    once inside, each gather answered by the one it made outside, in the same order;
    the evaluated inputs it makes (lit vertices, planes) made that first time alone.
    With `in_turn`, there is no depth test: the objects are shaded as the painter's
    order writes them (`Scanline.runs_in_turn`), far to near, a loop an object, each
    fragment's colour written — the last written at a sample is its nearest."""
    xp, dr = jit_ops(), jit_ops().dr
    if in_turn:
        objects = sl.runs_in_turn(normals=per_pixel)
    else:
        objects = [(*sl.runs(normals=per_pixel, depth_test=not sl.disjoint), None)]
    # (where one of the objects covers every sample, each is written: no background first)
    full = in_turn and sl.first_full
    rgba = dr.empty(xp.Float, 4 * S) if full else _filled(xp, [*st.scene.camera.background, 0.0], S)
    made = {}

    def make(key, make):
        if key not in made:
            made[key] = make()
        return made[key]

    for count, at, into in objects:
        taken = []

        def take(T, array, index, **kw):  # outside the loop: the gather, kept
            v = dr.gather(T, array, index, **kw)
            taken.append((array, v))
            return v

        def shaded(c, gather, make, at=at):
            f = at(c, gather, make)
            fr = Fragments(f["face"], f["b1"], f["b2"], f["hit"], f["p"], f.get("n"), f["planes"], take=gather,
                           made=make, read=sl.vertices_read, opaque=True)
            return f, shade(st, fr, mode_of_object, None, False)

        shaded(dr.zeros(xp.UInt32, dr.width(count)), take, make)

        def step(c, taken=taken, shaded=shaded):
            kept = iter(taken)

            def again(T, array, index, **kw):  # inside: the one made outside, the same array in the same order
                a, v = next(kept, (None, None))
                if a is not array:
                    raise RuntimeError("shading along runs: the loop's gathers are not those made before it")
                return v

            f, frag = shaded(c, again, lambda key, make: made[key])
            if next(kept, None) is not None:
                raise RuntimeError("shading along runs: the loop made fewer gathers than before it")
            dr.scatter(rgba, _rgba(frag), f["at"], f["hit"])  # a vector's channels side by side: [4·at + c]
            if into is not None:  # (in turn, the 1/depth the other depth buffer's objects are tested against)
                dr.scatter(into, f["inv_bits"], f["at"], f["inside"])
            return (c + 1,)

        dr.while_loop((dr.zeros(xp.UInt32, dr.width(count)),), lambda c: c < count, step, label="shading runs")
        dr.eval(rgba, *(() if into is None else (into,)))
    return {"rgba": rgba}


def _rgba(frag: Shaded):
    """The fragments' RGBA (A = 1: covered). (Nothing non-finite: the colour is clamped,
    and Dr.Jit's clamp, `select(x > lo, x, lo)` then `select(x < hi, x, hi)`, makes NaN 0.)"""
    xp = jit_ops()
    return xp.Vector4f(frag.color.x, frag.color.y, frag.color.z, 1.0)


def _frame_of(st, r, a: dict, wanted, S: int, t_start) -> Frame:
    """The Frame of the flat per-sample arrays `a` (RGBA and the wanted layers)."""
    cam = st.scene.camera
    vectors = ("emission", "ambient", "diffuse", "specular", "normal")
    if r.supersampling == 1:  # the samples are the pixels
        H, W = cam.height, cam.width
        layers = {k: a[k].reshape(H, W, -1) if k in vectors else a[k].reshape(H, W) for k in wanted}
        return Frame(a["rgba"].reshape(H, W, 4), layers, _metadata(st, r, t_start))
    rgba = a.pop("rgba").reshape(S, 4)
    samples = {k: (v.reshape(S, 3) if k in vectors else v) for k, v in a.items()}
    return _resolve(st, r, rgba[:, :3], rgba[:, 3], samples, wanted, t_start)


def _wanted_layers(layers) -> tuple[str, ...]:
    """`render(layers=…)` checked: the names, in `LAYERS` order."""
    if layers is None:
        return LAYERS
    if isinstance(layers, str) or not all(isinstance(k, str) for k in layers):
        raise ValueError(f"layers={layers!r}: allowed: a tuple of layer names out of {', '.join(LAYERS)}")
    unknown = [k for k in layers if k not in LAYERS]
    if unknown:
        raise ValueError(f"layers: {', '.join(map(repr, unknown))} unknown; allowed: {', '.join(LAYERS)}")
    return tuple(k for k in LAYERS if k in layers)


def _camera_rays(cam, n: int, idx):
    """The primary rays of samples `idx` (UInt32; None: all), made inside the kernel
    as `raster.camera_rays` makes them: origin on the near plane, eye-space z = −1.
    The camera's numbers are opaque, so one compiled kernel serves every camera."""
    xp = jit_ops()
    dr, mi = xp.dr, mitsuba()
    W, H = cam.width * n, cam.height * n
    i = dr.arange(xp.UInt32, W * H) if idx is None else idx
    row, col = xp.row_col(i, W)
    e = scanline.eye_direction(cam, n, col, row)
    R = np.linalg.inv(cam.eye_from_world())[:3, :3].astype(F32)
    d = xp.vec(R[:, 0]) * e.x + xp.vec(R[:, 1]) * e.y - xp.vec(R[:, 2])
    o = xp.vec(np.asarray(cam.eye, F32)) + xp.scalar(cam.near) * d
    return mi.Point3f(o), mi.Vector3f(d)


def _frame_arrays(st, fr: Fragments, frag: Shaded, t, wanted, n: int, S: int, slot, at=None) -> dict:
    """The RGBA and the `wanted` layers of the S samples as flat Dr.Jit arrays (evaluated), from
    one kernel. `fr` covers all samples in order (`slot` and `at` None) or a subset of
    them: then either `slot` (UInt32, per sample) is each one's place in it, 0xFFFFFFFF
    for those left out, which are background (a second kernel gathers), or `at` (UInt32,
    per fragment) is its sample: the active fragments' values are scattered there (one
    sample each), into arrays filled with the background."""
    xp, dr = jit_ops(), jit_ops().dr
    cam = st.scene.camera
    covered = fr.active
    fin = lambda x: dr.select(dr.isfinite(x), x, 0.0)  # noqa: E731  (nothing non-finite leaves)
    bg = np.asarray(cam.background, F32)
    out = {"rgba": (_rgba(frag), [*bg, 0.0])}
    for k in TERMS:
        if k in wanted:
            out[k] = (fin(getattr(frag, k)), [0.0] * 3)
    if "normal" in wanted:
        n_eye = st.jit()["n_eye"]
        nrm = fr.interp(n_eye, fr.corners(st)) if fr.planes is None else fr.planes([n_eye], False)[0]
        out["normal"] = (fin(nrm * xp.safe_rcp(dr.sqrt(dr.dot(nrm, nrm)))), [0.0] * 3)
    if "depth" in wanted or ("object" in wanted and n > 1):  # the nearest sample names a pixel's object
        out["depth"] = (fin(xp.scalar(cam.near) + t), [0.0])
    if "object" in wanted:
        out["object"] = (xp.Float(_object_rows(st, fr.face, fr.gather)[0]), [-1.0])
    if at is not None:
        flat = {}
        for k, (v, fill) in out.items():
            flat[k] = _filled(xp, fill, S)
            dr.scatter(flat[k], v, at, covered)  # a vector's channels side by side: [k·at + c]
        dr.eval(*flat.values())
        return flat
    channels = {k: [v] if len(fill) == 1 else [v[c] for c in range(len(fill))] for k, (v, fill) in out.items()}
    flat = {}
    for k, (v, fill) in out.items():  # the traced samples: what they see, or the background
        sel = [dr.select(covered, ch, f) for ch, f in zip(channels[k], fill)]
        flat[k] = sel[0] if len(sel) == 1 else type(v)(*sel)
    if slot is not None:  # a subset was traced (one kernel); then every sample takes its value (a second)
        dr.eval(*flat.values())
        traced = slot != 0xFFFFFFFF
        for k, (v, fill) in out.items():
            if len(fill) == 1:
                flat[k] = dr.select(traced, dr.gather(xp.Float, flat[k], slot, traced), fill[0])
            else:
                g = dr.gather(type(flat[k]), flat[k], slot, traced)
                flat[k] = type(flat[k])(*(dr.select(traced, g[c], f) for c, f in enumerate(fill)))
    flat = {k: (v if len(out[k][1]) == 1 else dr.ravel(v, order="F")) for k, v in flat.items()}
    dr.eval(*flat.values())
    return flat


def _filled(xp, fill, S: int):
    """A flat Float of S samples of len(fill) channels each, channel c = fill[c]."""
    dr = xp.dr
    if all(f == fill[0] for f in fill):
        return dr.full(xp.Float, float(fill[0]), S * len(fill))
    c = dr.arange(xp.UInt32, S * len(fill)) % len(fill)
    out = xp.scalar(fill[-1])
    for k in range(len(fill) - 2, -1, -1):
        out = dr.select(c == k, xp.scalar(fill[k]), out)
    return out


def _shade_numpy(st, face: np.ndarray, bary: np.ndarray, mode_of_object, use_shadows) -> dict:
    """`shade` on fragments given as NumPy arrays; the result as NumPy arrays."""
    xp, dr = jit_ops(), jit_ops().dr
    fr = Fragments(xp.UInt32(face.astype(np.uint32)), xp.Float(bary[:, 1]), xp.Float(bary[:, 2]),
                   dr.full(xp.Bool, True, len(face)))
    sh = shade(st, fr, mode_of_object, shadow_factors(st, fr) if use_shadows else None)
    vals = {k: getattr(sh, k) for k in Shaded.NAMES}
    flat = {k: (v if k == "alpha" else dr.ravel(v, order="F")) for k, v in vals.items()}
    dr.eval(*flat.values())
    return {k: (v.numpy() if k == "alpha" else v.numpy().reshape(-1, 3)) for k, v in flat.items()}


def _assemble_numpy(st, r, S, face, bary, t_surface, frag, mode_of_object, use_shadows, wanted,
                    t_start) -> Frame:
    """The frame with transparent objects: opaque image, then the transparent ones in
    scene order over it, depth writes off (NumPy)."""
    cam = st.scene.camera
    dr = jit_ops().dr
    t_far = np.float32(cam.far - cam.near)
    bg = np.asarray(cam.background, F32)
    hit = face >= 0
    color = np.broadcast_to(bg, (S, 3)).copy()
    layers = {k: np.zeros((S, 3), F32) for k in TERMS if k in wanted}  # (composited like the colour)
    if frag is not None:
        flat = {k: dr.ravel(getattr(frag, k), order="F") for k in ("color", *layers)}
        dr.eval(*flat.values())
        color[hit] = flat["color"].numpy().reshape(-1, 3)[hit]
        for k in layers:
            layers[k][hit] = flat[k].numpy().reshape(-1, 3)[hit]
    face = face.copy()
    t_surface = t_surface.copy()

    transparent = st.rays("transparent", r.cull)
    if transparent is not None:
        t_max = np.minimum(t_surface, t_far)
        ray, tf, tb, tt = raster.all_hits(transparent, *st.primary_rays(r.supersampling), t_max)
        if len(ray):
            order = np.lexsort((tf, ray))  # by ray, then by (object, triangle) = global face
            ray, tf, tb, tt = ray[order], tf[order], tb[order], tt[order]
            keep = np.r_[True, (ray[1:] != ray[:-1]) | (tf[1:] != tf[:-1])]  # a triangle hit twice
            ray, tf, tb, tt = ray[keep], tf[keep], tb[keep], tt[keep]
            tr = _shade_numpy(st, tf, tb, mode_of_object, use_shadows)
            first = np.r_[0, np.flatnonzero(ray[1:] != ray[:-1]) + 1]
            rank = np.arange(len(ray)) - np.repeat(first, np.diff(np.r_[first, len(ray)]))
            for k in range(rank.max() + 1):
                s = rank == k
                rr, a = ray[s], tr["alpha"][s][:, None]
                color[rr] = a * tr["color"][s] + (1 - a) * color[rr]
                for name, layer in layers.items():
                    layer[rr] = a * tr[name][s] + (1 - a) * layer[rr]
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
    if "depth" in wanted or "object" in wanted:  # (the nearest sample names a pixel's object)
        layers["depth"] = np.where(covered, cam.near + t_surface, 0.0).astype(F32)
    if "normal" in wanted:
        normal = np.zeros((S, 3), F32)
        c = np.flatnonzero(covered)
        normal[c] = lighting.normalize(_interp(st.n_eye, st.geom.faces[face[c]], bary[c]))
        layers["normal"] = normal
    if "object" in wanted:
        layers["object"] = np.where(covered, st.geom.face_object[np.maximum(face, 0)], -1).astype(F32)
    return _resolve(st, r, color, covered.astype(F32), layers, wanted, t_start)


def _resolve(st, r, color, coverage, layers: dict, wanted, t_start) -> Frame:
    """Resolve the n × n samples of each pixel (box filter) and make the frame of the
    `wanted` layers (`layers`: per sample; depth is there too when the object is wanted)."""
    cam = st.scene.camera
    n = r.supersampling
    W, H = cam.width, cam.height
    if n == 1:
        rs = lambda x: x.reshape(H, W, *x.shape[1:])  # noqa: E731
        rgba = np.empty((H, W, 4), F32)
        rgba[..., :3] = rs(color)
        rgba[..., 3] = rs(coverage)
        out_layers = {k: rs(layers[k]) for k in wanted}
    else:
        covered = coverage > 0
        blocks = lambda x: x.reshape(H, n, W, n, -1).transpose(0, 2, 1, 3, 4).reshape(H, W, n * n, -1)  # noqa: E731
        box = lambda x: blocks(x).mean(axis=2)  # noqa: E731
        cov = blocks(covered.astype(F32))
        ncov = cov.sum(axis=2)
        safe = np.maximum(ncov, 1.0)
        rgba = np.dstack([box(color), cov.mean(axis=2)[..., 0]])
        out_layers = {k: box(layers[k]) for k in TERMS if k in wanted}
        if "depth" in wanted:
            out_layers["depth"] = ((blocks(layers["depth"]) * cov).sum(axis=2) / safe)[..., 0]
        if "normal" in wanted:
            nrm = (blocks(layers["normal"]) * cov).sum(axis=2) / safe
            out_layers["normal"] = lighting.normalize(nrm.reshape(-1, 3)).reshape(H, W, 3)
        if "object" in wanted:
            d_blocks = np.where(blocks(covered)[..., 0], blocks(layers["depth"])[..., 0], np.inf)
            nearest = np.argmin(d_blocks, axis=2)
            out_layers["object"] = np.take_along_axis(blocks(layers["object"])[..., 0], nearest[..., None], 2)[..., 0]
            out_layers["object"] = np.where(ncov[..., 0] > 0, out_layers["object"], -1.0)

    # Last line of defence (the lighting guards its inputs): nothing non-finite leaves.
    rgba = _finite(rgba)
    for k, v in out_layers.items():
        out_layers[k] = _finite(v.astype(F32, copy=False))
    return Frame(rgba, out_layers, _metadata(st, r, t_start))


def _metadata(st, r, t_start) -> dict:
    cam = st.scene.camera
    return {"renderer": "phong", "shading": r.shading, "shadows": r.shadows, "supersampling": r.supersampling,
            "cull": r.cull, "resolution": [cam.width, cam.height], "triangles": int(st.geom.triangle_count),
            "lights": len(st.lights), "time_s": time.perf_counter() - t_start}
