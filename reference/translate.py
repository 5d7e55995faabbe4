"""Scene → Mitsuba: the dictionary `mi.load_dict` takes, as docs/lighting-model.md §2 maps it.

| scene                       | Mitsuba                                                        |
|-----------------------------|----------------------------------------------------------------|
| camera                      | `perspective`, fov_axis = y, look_at(eye, target, up), near/far, hdrfilm W×H, box filter |
| objects (scenes.geometry)   | one `mi.Mesh` per object: world positions, vertex normals, CCW faces |
| material (d_m, s_m, s)      | `lightgap_gl` or `lightgap_physical` (reference.bsdfs); physical: d_m + s_m ≤ 1 per channel (`energy_conserving`) |
| alpha < 1                   | `mask` of opacity alpha around it                              |
| emission e_m                | `area` emitter of radiance e_m (one-sided: front faces)        |
| directional light, d_l      | `directional`, irradiance π·d_l, direction −position.xyz       |
| positional light, d_l       | `point`, intensity π·d_l (inverse-square fall-off)             |
| spot light                  | `lightgap_spot` (s^exponent, hard cutoff), intensity π·d_l     |
| radius > 0 (positional)     | `sphere` with an `area` emitter of the same power: L = d_l/r²  |
| space = "camera"            | the light's eye-space position through world_from_eye          |
| ambient terms               | dropped (indirect light stands in for them)                    |
| background                  | composited over coverage by reference.render (it lights nothing) |

`translate(scene, ...)` returns a `Translation`: the dictionary, the meshes (for the
XML export), the notes on what has no counterpart, and whether direct light alone
is exact for this scene (`direct_light_is_exact`), and the materials whose energy
the physical BSDF scales (`energy_scaled`: the frame's metadata["energy_scaled"]).
`Translation.digest()` is a hash of everything in it that determines the pixels.

Spectral (`translate(..., spectral=True)`, for a `*_spectral` variant): a colour the
scene gives as a spectrum (`scenes.spectra`) goes to Mitsuba as that spectrum, an
irregular `spectrum` of its samples over 360–830 nm — `diffuse_spectrum` /
`specular_spectrum` beside the RGB of the BSDFs, the `intensity` / `irradiance` /
`radiance` of the emitters (π·S(λ) for a light of spectrum S at luminance Y = its scale,
as π·d_l in RGB); every other colour stays RGB, which Mitsuba upsamples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import scenes.runtime
from scenes import geometry as scene_geometry
from scenes.model import RANGES, Material, Scene
from scenes.spot import spot_factor

mi = scenes.runtime.mitsuba()

from . import bsdfs as _bsdfs  # noqa: E402,F401  (registers the BSDF plugins)
from . import emitters as _emitters  # noqa: E402,F401  (registers lightgap_spot)
from . import integrator as _integrator  # noqa: E402,F401  (registers lightgap_path)

INTEGRATOR = "lightgap_path"
SAMPLER = "multijitter"
CONVEX_SHAPES = ("sphere", "cube", "cylinder", "cone", "plane")  # closed and convex, or flat


@dataclass
class MeshData:
    """One object's triangles as Mitsuba gets them."""

    id: str
    positions: np.ndarray  # (N, 3) float32, world
    normals: np.ndarray  # (N, 3) float32, world
    faces: np.ndarray  # (M, 3) uint32
    bsdf_key: str  # key into Translation.bsdfs
    emission: tuple[float, float, float] | None
    emission_spectrum: dict | None = None  # spectral: the emission's `spectrum` dictionary


@dataclass
class Translation:
    _scene_dict: dict | None
    meshes: list[MeshData]
    bsdfs: dict[str, dict]  # key → BSDF dictionary (plugin form)
    materials: dict[str, tuple[Material, Material]]  # key → (front, back)
    emitters: dict[str, dict]  # light id → emitter dictionary
    sensor: dict
    integrator: dict
    notes: list[str] = field(default_factory=list)
    direct_exact: bool = False
    direct_reason: str = ""
    max_depth: int = -1
    bsdf: str = "physical"
    energy_scaled: list[dict] = field(default_factory=list)  # `energy_conserving`, per material scaled
    background: tuple = (0.0, 0.0, 0.0)  # composited by reference.render
    spectral: bool = False  # for a spectral variant: the scene's spectra as Mitsuba spectra
    _digests: dict = field(default_factory=dict, repr=False)

    @property
    def scene_dict(self) -> dict:
        """The `mi.load_dict` dictionary (built on first use: it loads the BSDFs and meshes)."""
        if self._scene_dict is None:
            self._scene_dict = build_dict(self)
        return self._scene_dict

    def digest(self, *, sampler: bool = True) -> str:
        if sampler not in self._digests:
            self._digests[sampler] = self._digest(sampler)
        return self._digests[sampler]

    def _digest(self, sampler: bool) -> str:
        """SHA-256 of what determines the pixels: sensor (film, camera; the sampler's
        count and seed unless `sampler` is False), integrator, BSDFs, emitters, every
        mesh's arrays, the background. Names of files and descriptions are not in a
        translation, so they cannot change it."""
        import hashlib

        h = hashlib.sha256()
        sensor = dict(self.sensor)
        if not sampler:
            sensor.pop("sampler", None)
        for md in self.meshes:
            for a in (md.positions, md.normals, md.faces):
                h.update(str((a.dtype.str, a.shape)).encode())
                h.update(np.ascontiguousarray(a).tobytes())
        plain = {"sensor": sensor, "integrator": self.integrator, "bsdfs": self.bsdfs, "emitters": self.emitters,
                 "meshes": [(md.id, md.bsdf_key, md.emission) for md in self.meshes],
                 "background": self.background, "bsdf": self.bsdf}
        if self.spectral:  # (an RGB translation's digest is what it was before spectra)
            plain.update(spectral=True, emission_spectra=[md.emission_spectrum for md in self.meshes])
        h.update(repr(_canonical(plain)).encode())
        return h.hexdigest()


def _canonical(v):
    """Plain, ordered values for hashing (Mitsuba's scalar types as tuples of floats)."""
    if isinstance(v, dict):
        return tuple(sorted((str(k), _canonical(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_canonical(x) for x in v)
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, float):
        return float(v)
    if isinstance(v, mi.ScalarTransform4f):
        return tuple(float(c) for c in np.asarray(v.matrix).ravel())
    return tuple(float(c) for c in np.asarray(v).ravel())


# -- camera -------------------------------------------------------------------

def sensor_dict(scene: Scene, *, spp: int = 16, seed: int = 0) -> dict:
    """gluLookAt + gluPerspective as Mitsuba's perspective sensor (vertical fov)."""
    cam = scene.camera
    return {
        "type": "perspective",
        "fov_axis": "y",  # Mitsuba's default is x; gluPerspective's fovy is vertical
        "fov": float(cam.fov),
        "near_clip": float(cam.near),
        "far_clip": float(cam.far),
        "to_world": mi.ScalarTransform4f().look_at(origin=list(map(float, cam.eye)),
                                                    target=list(map(float, cam.target)),
                                                    up=list(map(float, cam.up))),
        "film": {"type": "hdrfilm", "width": int(cam.width), "height": int(cam.height),
                 "rfilter": {"type": "box"}, "pixel_format": "rgba", "sample_border": False},
        "sampler": {"type": SAMPLER, "sample_count": int(spp), "seed": int(seed)},
    }


# -- materials ----------------------------------------------------------------

def _rgb(c) -> dict:
    return {"type": "rgb", "value": [float(x) for x in c]}


def spectrum_of(record, name: str):
    """The spectrum the scene gave for colour `name` of a light or material, while the
    field still holds its RGB (a copy whose colour was changed, as an emission the
    chain turns off, has none); None otherwise."""
    sp = record.spectrum(name)
    return sp if sp is not None and tuple(sp.rgb) == tuple(getattr(record, name)) else None


def _spectrum(sp, k: float = 1.0) -> dict:
    """A `scenes.spectra.Spectrum` × k as Mitsuba's irregular spectrum (linear between samples)."""
    return {"type": "spectrum", "value": [(w, k * v) for w, v in sp.samples()]}


def energy_conserving(m: Material) -> tuple[tuple, tuple, float]:
    """(d_m, s_m, reflects) with d_m + s_m ≤ 1 per channel: the physical BSDF's
    albedo is at most d_m + s_m (reference.bsdfs), so a channel where d_m + s_m > 1
    reflects more than it receives, and it is scaled: d_m ← d_m/(d_m + s_m),
    s_m ← s_m/(d_m + s_m) (the lobes' shares kept, the sum 1). Other channels are
    kept. `reflects` = max over channels of d_m + s_m (1.7: 170% of what it receives)."""
    total = [d + s for d, s in zip(m.diffuse, m.specular)]
    k = [1.0 / t if t > 1.0 else 1.0 for t in total]
    d = tuple(float(c * f) for c, f in zip(m.diffuse, k))
    sp = tuple(float(c * f) for c, f in zip(m.specular, k))
    return d, sp, float(max(total))


def bsdf_dict(scene: Scene, front: Material, back: Material, mode: str, spectral: bool = False) -> dict:
    """A material pair as `lightgap_gl` / `lightgap_physical` (mask for alpha < 1);
    the physical BSDF gets `energy_conserving` colours (a spectrum scaled by 1/reflects
    where the material reflects more than it receives)."""
    lm = scene.light_model

    def colours(m: Material):
        return energy_conserving(m)[:2] if mode == "physical" else (m.diffuse, m.specular)
    (fd, fs), (bd, bs) = colours(front), colours(back)
    d = {"type": _bsdfs.PLUGINS[mode][0], "diffuse": _rgb(fd),
         "specular": _rgb(fs), "shininess": float(front.shininess),
         "form": lm.specular}
    if lm.two_side and back is not front:
        d.update(back_diffuse=_rgb(bd), back_specular=_rgb(bs),
                 back_shininess=float(back.shininess))
    for prefix, m in (("", front), ("back_", back if lm.two_side and back is not front else None)):
        reflects = energy_conserving(m)[2] if spectral and m is not None else 1.0
        for name in ("diffuse", "specular"):
            sp = spectrum_of(m, name) if spectral and m is not None else None
            if sp is not None:
                d[f"{prefix}{name}_spectrum"] = _spectrum(sp, 1.0 / reflects if mode == "physical" and reflects > 1.0 else 1.0)
    if mode == "gl":
        z_eye_world = np.asarray(scene.camera.eye_from_world()[2, :3])  # eye-space +z, in world
        d.update(viewer="local" if lm.local_viewer else "infinite",
                 view=mi.ScalarVector3f(*map(float, z_eye_world)), two_sided=bool(lm.two_side))
    if front.alpha < 1.0:
        d = {"type": "mask", "opacity": float(front.alpha), "bsdf": d}
    return d


# -- lights -------------------------------------------------------------------

def emitter_dicts(scene: Scene, notes: list[str], spectral: bool = False) -> dict[str, dict]:
    """Every light as a Mitsuba emitter; what has no counterpart goes to `notes`.
    `spectral`: a light whose diffuse colour is a spectrum emits that spectrum."""
    eye_from_world = scene.camera.eye_from_world()
    world_from_eye = np.linalg.inv(eye_from_world)
    out: dict[str, dict] = {}
    if any(any(c > 0 for c in l.ambient) for l in scene.lights) or any(c > 0 for c in scene.light_model.ambient):
        notes.append("ambient terms (global and per light) have no physical counterpart: "
                     "the reference drops them; indirect light is what they stand in for")
    for i, light in enumerate(scene.lights):
        key = f"lights[{i}]"
        d_l = np.asarray(light.diffuse, float)
        if light.local_only:
            if any(m.emissive for m in scene.materials.values()):
                notes.append(f"{key}: local_only — the local model's stand-in for an emissive object; "
                             "the reference lights the scene with that object instead")
            else:
                notes.append(f"{key}: local_only, but no material of the scene is emissive: the "
                             "reference has no light in its place")
            continue
        if tuple(light.specular) != tuple(light.diffuse):
            notes.append(f"{key}: specular {tuple(light.specular)} ≠ diffuse {tuple(light.diffuse)} has no "
                         "physical meaning: the reference uses the diffuse colour for both")
        if not d_l.any():
            continue
        p_world = world_from_eye @ light.position_in(eye_from_world)
        sp = spectrum_of(light, "diffuse") if spectral else None

        def colour(k, d_l=d_l, sp=sp):  # k·d_l: RGB, or k·S(λ) where the scene gives a spectrum
            return _rgb(k * d_l) if sp is None else _spectrum(sp, k)
        if light.directional:
            to_light = p_world[:3] / np.linalg.norm(p_world[:3])
            scale = 1.0
            if light.spot:  # OpenGL applies the spot factor to a directional light too: one constant
                axis = world_from_eye[:3, :3] @ light.spot_direction_in(eye_from_world)
                s = float(np.dot(-to_light, axis / np.linalg.norm(axis)))
                scale = float(spot_factor(s, light.spot_exponent, math.cos(math.radians(light.spot_cutoff))))
                notes.append(f"{key}: a spot cutoff on a directional light scales it by the constant "
                             f"spot factor {scale:.4g}, as OpenGL does")
            if scale == 0.0:
                continue
            out[f"light_{i}"] = {"type": "directional", "direction": mi.ScalarVector3f(*map(float, -to_light)),
                                 "irradiance": colour(math.pi * scale)}
            if light.radius > 0:
                notes.append(f"{key}: radius has no meaning for a directional light; ignored")
            continue
        position = p_world[:3] / p_world[3]
        if light.attenuation != (0.0, 0.0, 1.0):
            notes.append(f"{key}: OpenGL attenuation {tuple(light.attenuation)} vs the reference's "
                         "physical inverse-square fall-off: a real difference of the models "
                         "(the local model matches only with attenuation (0, 0, 1))")
        if light.spot:
            axis = world_from_eye[:3, :3] @ light.spot_direction_in(eye_from_world)
            out[f"light_{i}"] = {"type": "lightgap_spot", "intensity": _rgb(math.pi * d_l),
                                 **({"intensity_spectrum": colour(math.pi)} if sp is not None else {}),
                                 "position": mi.ScalarPoint3f(*map(float, position)),
                                 "direction": mi.ScalarVector3f(*map(float, axis)),
                                 "exponent": float(light.spot_exponent), "cutoff": float(light.spot_cutoff)}
            if light.radius > 0:
                notes.append(f"{key}: radius > 0 on a spot light is not modelled (no spherical "
                             "counterpart of the spot profile); a point spot is used")
        elif light.radius > 0:
            r = float(light.radius)
            # Same power as the point light: Φ = 4π·I = 4π·π·d_l = L·π·4πr² ⇒ L = d_l/r².
            out[f"light_{i}"] = {"type": "sphere", "center": mi.ScalarPoint3f(*map(float, position)),
                                 "radius": r, "emitter": {"type": "area", "radiance": colour(1.0 / r ** 2)},
                                 "bsdf": {"type": _bsdfs.PLUGINS["physical"][0], "diffuse": _rgb((0, 0, 0))}}
            notes.append(f"{key}: radius {r:g} → a spherical area light of the same power "
                         "(soft shadows; the sphere is visible to the camera)")
        else:
            out[f"light_{i}"] = {"type": "point", "position": mi.ScalarPoint3f(*map(float, position)),
                                 "intensity": colour(math.pi)}
    return out


# -- which integrator is exact ------------------------------------------------

def _reflects(m: Material) -> bool:
    return any(c > 0 for c in m.diffuse) or any(c > 0 for c in m.specular)


def _sees_itself(mesh) -> bool:
    """Can a point of this mesh receive light reflected by another point of it?

    No when the mesh is flat (every vertex in one plane), or convex and closed:
    every vertex behind or on every face's plane (the largest n·p over the vertices
    is the largest over the convex hull's vertices, so only those are tested) and
    every edge shared by two faces."""
    p, f = mesh.positions, mesh.faces
    if len(f) == 0:
        return False
    scale = float(np.ptp(p, axis=0).max()) or 1.0
    tol = 1e-6 * scale
    centred = p - p.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] <= tol * math.sqrt(len(p)):
        return False  # flat
    from scipy.spatial import ConvexHull

    hull_p = p[ConvexHull(p).vertices]
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    n = np.cross(b - a, c - a)
    keep = np.linalg.norm(n, axis=1) > 0
    n = n[keep] / np.linalg.norm(n[keep], axis=1, keepdims=True)
    offset = np.einsum("ij,ij->i", n, a[keep])
    for i in range(0, len(n), 4096):  # in chunks: a concave mesh usually fails in the first
        if ((hull_p @ n[i:i + 4096].T) - offset[i:i + 4096] > tol).any():
            return True  # some vertex in front of some face: concave (or inside out)
    # closed: weld positions, then every undirected edge belongs to exactly two faces
    _, weld = np.unique(np.round(p / (tol * 10)).astype(np.int64), axis=0, return_inverse=True)
    fw = weld.ravel()[f]
    edges = np.sort(np.concatenate([fw[:, [0, 1]], fw[:, [1, 2]], fw[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return not bool((counts == 2).all())


def direct_light_is_exact(scene: Scene, geom=None) -> tuple[bool, str]:
    """Is the indirect light of this scene exactly zero? Then direct lighting
    (max_depth = 2) is the exact, cheapest integrator. Indirect light needs a
    surface that reflects light onto a reflecting surface; it cannot exist when
    no surface reflects at all, or when one opaque object is the only reflector and
    it cannot see itself (closed convex, or flat)."""
    geom = geom or scene_geometry.build(scene)
    reflectors = [m for m in geom.meshes if _reflects(m.material) or _reflects(m.back_material)]
    if not reflectors:
        return True, "no surface reflects light (every diffuse and specular colour is black)"
    if len(reflectors) > 1:
        return False, f"{len(reflectors)} reflecting objects can light each other"
    (only,) = reflectors
    if only.material.alpha < 1.0:
        return False, "the one reflecting object is transparent (alpha < 1): it lights its own inside"
    if _sees_itself(only):
        return False, f"the one reflecting object ({only.obj.name or only.obj.shape}) can light itself"
    return True, (f"the one reflecting object ({only.obj.name or only.obj.shape}) is convex and "
                  "closed (or flat): it cannot light itself")


# -- the whole scene ----------------------------------------------------------

_RECENT: list = []  # (weakref to the scene, arguments, Translation), newest last
RECENT_KEPT = 4


def translate(scene: Scene, *, bsdf: str | None = None, max_depth: int | None = None,
              spp: int = 16, seed: int = 0, spectral: bool = False) -> Translation:
    """The scene as Mitsuba objects. `max_depth` None takes the scene's; −1 (or any
    depth > 2) becomes 2 when direct light is exact. The last few translations are
    kept for the same scene object (scenes are frozen): repeated renders of one
    scene translate it once."""
    import weakref

    args = (bsdf, max_depth, int(spp), int(seed), bool(spectral))
    for ref, a, t in _RECENT:
        if ref() is scene and a == args:
            return t
    t = _translate(scene, bsdf=bsdf, max_depth=max_depth, spp=spp, seed=seed, spectral=bool(spectral))
    for _, _, old in _RECENT:  # a built dictionary holds Python BSDFs: Dr.Jit traces every live one
        old._scene_dict = None
    _RECENT[:] = [r for r in _RECENT if r[0]() is not None][-(RECENT_KEPT - 1):] + [(weakref.ref(scene), args, t)]
    return t


def _translate(scene: Scene, *, bsdf, max_depth, spp, seed, spectral=False) -> Translation:
    mode = bsdf or scene.reference.bsdf
    if mode not in _bsdfs.PLUGINS:
        raise ValueError(f"bsdf = {mode!r}: allowed: {', '.join(_bsdfs.PLUGINS)}")
    requested = RANGES["max_depth"].check("max_depth", scene.reference.max_depth if max_depth is None
                                          else int(max_depth))
    geom = scene_geometry.build(scene)
    notes: list[str] = []
    exact, reason = direct_light_is_exact(scene, geom)
    depth = requested
    if requested == -1 or requested > 2:
        depth = 2 if exact else requested
    else:
        reason = f"max_depth = {requested} requested"
        exact = requested <= 2

    bsdfs: dict[str, dict] = {}
    materials: dict[str, tuple[Material, Material]] = {}
    meshes: list[MeshData] = []
    has_mask = False
    for m in geom.meshes:
        front = m.material
        back = m.back_material if scene.light_model.two_side else front
        key = f"{front.name}|{back.name}"
        if key not in bsdfs:
            bsdfs[key] = bsdf_dict(scene, front, back, mode, spectral)
            materials[key] = (front, back)
        has_mask |= front.alpha < 1.0
        if front.emissive:
            notes.append(f"{m.obj.name or f'objects[{m.index}]'}: emission is one-sided in the reference "
                         "(an area emitter lights from its front faces; OpenGL adds e_m on both sides)")
        meshes.append(MeshData(
            id=f"object_{m.index}",
            positions=np.ascontiguousarray(m.positions, np.float32),
            normals=np.ascontiguousarray(m.normals, np.float32),
            faces=np.ascontiguousarray(m.faces, np.uint32),
            bsdf_key=key,
            emission=tuple(map(float, front.emission)) if front.emissive else None,
            emission_spectrum=(_spectrum(spectrum_of(front, "emission"))
                               if spectral and front.emissive and spectrum_of(front, "emission") else None)))
    energy_scaled: list[dict] = []
    seen: set[str] = set()
    for front, back in materials.values():
        for m in (front, back):
            reflects = energy_conserving(m)[2]
            if mode != "physical" or reflects <= 1.0 or m.name in seen:
                continue
            seen.add(m.name)
            energy_scaled.append({"material": m.name, "reflects": round(reflects, 6),
                                  "scale": round(1.0 / reflects, 6)})
            notes.append(f"energy: material {m.name!r} reflects {reflects:.0%} of what it receives "
                         f"(diffuse + specular = {reflects:.4g} > 1); the reference scales it to 100% "
                         "(d_m and s_m divided by their sum in each channel above 1)")
    if mode == "gl" and depth not in (1, 2):
        notes.append("the gl BSDF is neither reciprocal nor energy conserving: it reproduces the local "
                     "model under direct light; its indirect light has no physical meaning")
    if has_mask:
        notes.append("alpha < 1 → an opacity mask (stochastic coverage; shadows see its transmission)")
    if scene.light_model.separate_specular:
        notes.append("separate_specular only changes the local model's clamping; the reference does not clamp")

    emitters = emitter_dicts(scene, notes, spectral)
    integrator = {"type": INTEGRATOR, "max_depth": int(depth), "masks": bool(has_mask)}
    sensor = sensor_dict(scene, spp=spp, seed=seed)
    return Translation(_scene_dict=None, meshes=meshes, bsdfs=bsdfs, materials=materials, emitters=emitters,
                       sensor=sensor, integrator=integrator, notes=notes, direct_exact=exact,
                       direct_reason=reason, max_depth=depth, bsdf=mode, energy_scaled=energy_scaled,
                       background=tuple(map(float, scene.camera.background)), spectral=spectral)


def build_dict(t: Translation) -> dict:
    """The `mi.load_dict` dictionary: meshes are built in memory (no files)."""
    loaded = {key: mi.load_dict(d) for key, d in t.bsdfs.items()}
    out: dict = {"type": "scene", "integrator": dict(t.integrator), "sensor": t.sensor}
    for md in t.meshes:
        out[md.id] = make_mesh(md, loaded[md.bsdf_key])
    out.update(t.emitters)
    return out


def make_mesh(md: MeshData, bsdf) -> "mi.Mesh":
    props = mi.Properties()
    props["bsdf"] = bsdf
    if md.emission is not None:
        props["emitter"] = mi.load_dict({"type": "area", "radiance": md.emission_spectrum or _rgb(md.emission)})
    mesh = mi.Mesh(md.id, len(md.positions), len(md.faces), props=props, has_vertex_normals=True)
    params = mi.traverse(mesh)
    # the buffers' own types: mi.Float in the JIT variants, a dynamic array in scalar ones
    for key, data in (("vertex_positions", md.positions), ("vertex_normals", md.normals), ("faces", md.faces)):
        params[key] = type(params[key])(np.ascontiguousarray(data.ravel()))
    params.update()
    return mesh
