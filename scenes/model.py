"""The scene model: one frozen, validated description both renderers read.

Every default of the scene format lives here and nowhere else: they are OpenGL's
defaults (OpenGL 2.1 §2.14, table 6.9–6.11), or the format's own where OpenGL has
none. The loader (`scenes.loader`) fills these records from TOML; renderers only
read them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from . import checks
from .checks import setting

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

SHADINGS = ("flat", "smooth", "phong")
SHAPES = ("sphere", "cube", "plane", "cylinder", "cone", "torus", "teapot", "mesh")
SHADOWS = ("none", "map")
CULLS = ("none", "back", "front")
SPECULAR_FORMS = ("blinn", "phong")
LIGHT_SPACES = ("world", "camera")
BSDFS = ("physical", "gl")
MAX_LIGHTS = 8  # GL_MAX_LIGHTS in every fixed-function implementation
MAX_SHADOW_MAP = 16384
MAX_TESSELLATION = 2048


# -- the ranges of the render options --------------------------------------------
# One range per option a render may be given — in the scene file ([render],
# [reference]), on the command line or as a renderer's keyword — checked there
# against this table and said in one form: "<where>: <value> is out of range;
# allowed: <allowed>" (`Range.problem`).

MAX_SUPERSAMPLING = 16
MAX_SPP = 1 << 20
MAX_SEED = 2**31 - 1
MAX_DEPTH = 1024  # the reference's longest path, −1 (unbounded) aside


@dataclass(frozen=True)
class Range:
    lo: float | None  # None: no lower bound
    hi: float | None  # None: no upper bound
    integer: bool
    allowed: str
    lo_open: bool = False  # lo itself is not allowed
    excluded: tuple = ()  # values inside [lo, hi] that are not allowed

    def _typed(self, v) -> bool:
        if isinstance(v, (bool, np.bool_)):
            return False
        return isinstance(v, (int, np.integer)) if self.integer else \
            isinstance(v, (int, float, np.integer, np.floating)) and bool(np.isfinite(v))

    def contains(self, v) -> bool:
        if not self._typed(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return (self.hi is None or v <= self.hi) and v not in self.excluded

    def problem(self, v) -> str | None:
        """None when `v` is allowed, else what is wrong with it ("0 is out of range")."""
        if self.contains(v):
            return None
        if not self._typed(v):
            return f"expected {'an integer' if self.integer else 'a finite number'}, got {v!r}"
        return f"{v:g} is out of range"

    def check(self, name: str, v):
        """`v` when allowed; else ValueError "name: v is out of range; allowed: …"."""
        problem = self.problem(v)
        if problem:
            raise ValueError(f"{name}: {problem}; allowed: {self.allowed}")
        return v


RANGES = {
    "supersampling": Range(1, MAX_SUPERSAMPLING, True, f"an integer in [1, {MAX_SUPERSAMPLING}]"),
    "spp": Range(1, MAX_SPP, True, f"an integer in [1, {MAX_SPP}]"),
    "seed": Range(0, MAX_SEED, True, f"an integer in [0, {MAX_SEED}]"),
    "max_depth": Range(-1, MAX_DEPTH, True, f"-1 (unbounded) or a depth in [1, {MAX_DEPTH}]", excluded=(0,)),
    "target_error": Range(0.0, 1.0, False, "a relative error in (0, 1]", lo_open=True),
    "time_budget": Range(0.0, None, False, "a number of seconds > 0", lo_open=True),
}
CHOICES = {"shading": SHADINGS, "shadows": SHADOWS, "cull": CULLS, "bsdf": BSDFS}  # a render keyword's


def check_options(**options) -> None:
    """ValueError for the first render keyword (None: the scene's own) outside its
    choices (`CHOICES`) or range (`RANGES`), said as the loader says it:
    'shading: "gouraud" is not one of them; allowed: "flat", "smooth", "phong"'."""
    from .errors import did_you_mean

    for name, v in options.items():
        if v is None:
            continue
        if name in CHOICES and v not in CHOICES[name]:
            raise ValueError(f'{name}: "{v}" is not one of them{did_you_mean(str(v), CHOICES[name])}; allowed: '
                             + ", ".join(f'"{c}"' for c in CHOICES[name]))
        if name in RANGES:
            RANGES[name].check(name, v)


def look_at(eye, target, up) -> np.ndarray:
    """gluLookAt's 4×4 matrix: a rigid frame at `eye` looking down −z towards `target`."""
    eye = np.asarray(eye, float)
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, np.asarray(up, float))
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


@dataclass(frozen=True)
class Camera:
    """gluLookAt(eye, target, up) and gluPerspective(fov, w/h, near, far)."""

    eye: Vec3 = setting(checks.point, gl='`gluLookAt` eye')
    target: Vec3 = setting(checks.point, gl='`gluLookAt` center', doc='≠ `eye`')
    up: Vec3 = setting(checks.direction, (0.0, 1.0, 0.0), gl='`gluLookAt` up', doc='not parallel to `target − eye`')
    fov: float = setting(checks.number(0.0, 179.0, "a number of degrees in (0, 179]", lo_open=True), 40.0,
        gl='`gluPerspective` fovy',
        doc='vertical, in degrees')
    # width, height
    resolution: tuple[int, int] = setting(checks.resolution, (320, 240),
        gl='viewport',
        doc='aspect = width / height')
    near: float = setting(checks.number(0.0, None, "a number > 0", lo_open=True), 0.1,
        gl='`gluPerspective` zNear',
        doc='< `far`')
    far: float = setting(checks.number(0.0, None, "a number > 0", lo_open=True), 100.0, gl='`gluPerspective` zFar')
    # linear RGB
    background: Vec3 = setting(checks.color, (0.0, 0.0, 0.0),
        gl='`glClearColor`',
        doc='the linear RGB of a pixel that sees nothing (alpha 0), in both renderers')

    @property
    def width(self) -> int:
        return self.resolution[0]

    @property
    def height(self) -> int:
        return self.resolution[1]

    @property
    def aspect(self) -> float:
        return self.resolution[0] / self.resolution[1]

    def eye_from_world(self) -> np.ndarray:
        """The 4×4 view matrix of gluLookAt (camera at the origin looking down −z)."""
        return look_at(self.eye, self.target, self.up)

    def clip_from_eye(self) -> np.ndarray:
        """The 4×4 projection matrix of gluPerspective."""
        f = 1.0 / np.tan(np.radians(self.fov) / 2.0)
        n, fa = self.near, self.far
        m = np.zeros((4, 4))
        m[0, 0] = f / self.aspect
        m[1, 1] = f
        m[2, 2] = (fa + n) / (n - fa)
        m[2, 3] = 2.0 * fa * n / (n - fa)
        m[3, 2] = -1.0
        return m


@dataclass(frozen=True)
class LightModel:
    """glLightModel."""

    ambient: Vec3 = setting(checks.color, (0.2, 0.2, 0.2), gl='`GL_LIGHT_MODEL_AMBIENT`')  # GL_LIGHT_MODEL_AMBIENT
    # GL_LIGHT_MODEL_LOCAL_VIEWER
    local_viewer: bool = setting(checks.boolean, False,
        gl='`GL_LIGHT_MODEL_LOCAL_VIEWER`',
        doc='false: the half vector uses the view direction (0, 0, 1)')
    # GL_LIGHT_MODEL_TWO_SIDE
    two_side: bool = setting(checks.boolean, False,
        gl='`GL_LIGHT_MODEL_TWO_SIDE`',
        doc='back faces use the back material and −n')
    # GL_LIGHT_MODEL_COLOR_CONTROL = GL_SEPARATE_SPECULAR_COLOR
    separate_specular: bool = setting(checks.boolean, False,
        gl='`GL_LIGHT_MODEL_COLOR_CONTROL` = `GL_SEPARATE_SPECULAR_COLOR`')
    # n·h (OpenGL) or r·v (the lecture)
    specular: Literal["blinn", "phong"] = setting(checks.choice(SPECULAR_FORMS), "blinn",
        doc='`"blinn"`: (n·h)^s, which is what fixed-function OpenGL computes; `"phong"`: (r·v)^s, the lecture\'s form')


@dataclass(frozen=True)
class Light:
    """glLight. A light the scene declares shines: diffuse and specular default to 1
    (OpenGL's defaults for GL_LIGHT0)."""

    # w = 0: directional, xyz towards the light
    position: Vec4 = setting(checks.position, (0.0, 0.0, 1.0, 0.0),
        gl='`GL_POSITION`',
        doc='default: directional, from +z; see below')
    space: Literal["world", "camera"] = setting(checks.choice(LIGHT_SPACES), "world",
        doc=('when the light is set: after the view transform (`"world"`), or before it (`"camera"`: fixed to the '
             'camera, a headlight; position and spot direction are then in eye space)'))
    ambient: Vec3 = setting(checks.radiance, (0.0, 0.0, 0.0), gl='`GL_AMBIENT`')
    diffuse: Vec3 = setting(checks.radiance, (1.0, 1.0, 1.0), gl='`GL_DIFFUSE`')
    specular: Vec3 = setting(checks.radiance, (1.0, 1.0, 1.0), gl='`GL_SPECULAR`')
    attenuation: Vec3 = setting(checks.vector(3, lo=0.0, what="numbers (constant, linear, quadratic)"),
                                (1.0, 0.0, 0.0),  # kc, kl, kq
        gl='`GL_CONSTANT_ATTENUATION`, `GL_LINEAR_ATTENUATION`, `GL_QUADRATIC_ATTENUATION`',
        doc=('[kc, kl, kq]; the default is no fall-off; not all three 0 for a positional light '
             '(OpenGL would divide by zero)'))
    spot_direction: Vec3 = setting(checks.direction, (0.0, 0.0, -1.0), gl='`GL_SPOT_DIRECTION`')
    spot_exponent: float = setting(checks.number(0.0, 128.0), 0.0, gl='`GL_SPOT_EXPONENT`')
    spot_cutoff: float = setting(checks.spot_cutoff, 180.0, gl='`GL_SPOT_CUTOFF`', doc='180: not a spot light')
    # reference only: > 0 is a spherical area light of the same power
    radius: float = setting(checks.number(0.0), 0.0,
        doc='*reference only*: a radius > 0 makes a spherical area light of the same power (soft shadows)')
    # the local model's stand-in for an emissive object, which is the
    local_only: bool = setting(checks.boolean, False,
        doc=('*local model only*: the light stands in for an emissive object (say, a ceiling lamp drawn as an '
             'emissive quad): the reference leaves the light out and is lit by that object instead, while the local '
             'model, whose emission lights nothing, uses the light'))
    #                           reference's light: the reference leaves this light out
    spectra: tuple = ()  # (field, scenes.spectra.Spectrum) of colours given as spectra; the field holds its RGB

    def spectrum(self, name: str):
        """The spectrum the scene gave for colour `name`, or None (then the RGB is all)."""
        return dict(self.spectra).get(name)

    @property
    def directional(self) -> bool:
        return self.position[3] == 0.0

    @property
    def spot(self) -> bool:
        """A spot cutoff is set. OpenGL applies the spot factor to directional
        lights too (2.1 §2.14.1; Mesa does): then it is one constant factor."""
        return self.spot_cutoff != 180.0

    @property
    def attenuated(self) -> bool:
        return not self.directional and self.attenuation != (1.0, 0.0, 0.0)

    def position_in(self, eye_from_world: np.ndarray) -> np.ndarray:
        """The light's homogeneous position in eye space (glLightfv(GL_POSITION) is
        transformed by the modelview current when it is set)."""
        p = np.asarray(self.position, float)
        return p if self.space == "camera" else eye_from_world @ p

    def spot_direction_in(self, eye_from_world: np.ndarray) -> np.ndarray:
        d = np.asarray(self.spot_direction, float)
        return d if self.space == "camera" else eye_from_world[:3, :3] @ d


@dataclass(frozen=True)
class Material:
    """glMaterial, front (and back through `back`)."""

    name: str = "default"  # the key of its [materials.NAME] table
    ambient: Vec3 = setting(checks.reflectance, (0.2, 0.2, 0.2), gl='`GL_AMBIENT`')
    diffuse: Vec3 = setting(checks.reflectance, (0.8, 0.8, 0.8), gl='`GL_DIFFUSE`')
    specular: Vec3 = setting(checks.reflectance, (0.0, 0.0, 0.0), gl='`GL_SPECULAR`')
    emission: Vec3 = setting(checks.radiance, (0.0, 0.0, 0.0), gl='`GL_EMISSION`')
    shininess: float = setting(checks.number(0.0, 128.0), 0.0, gl='`GL_SHININESS`')
    alpha: float = setting(checks.number(0.0, 1.0), 1.0,
        gl='the alpha of `GL_DIFFUSE`',
        doc='below 1 the object is transparent: blended in the local model, an opacity mask in the reference')
    # name of the back-face material; None: itself
    back: str | None = setting(checks.one_line, None,
        gl='the `GL_BACK` material under two-sided lighting',
        doc='the name of a material in this file',
        default_text='the material itself')
    spectra: tuple = ()  # (field, scenes.spectra.Spectrum) of colours given as spectra; the field holds its RGB

    def spectrum(self, name: str):
        """The spectrum the scene gave for colour `name`, or None (then the RGB is all)."""
        return dict(self.spectra).get(name)

    @property
    def emissive(self) -> bool:
        return any(c > 0.0 for c in self.emission)

    @property
    def transparent(self) -> bool:
        return self.alpha < 1.0


DEFAULT_MATERIAL = Material()

# A bare OBJ file has no camera and no lights (scenes.obj infers them): the camera on
# the +z side of the bounding box, looking along −z with +y up, at the distance that
# frames the box's front with this margin at this vertical fov; and, when no material
# is emissive, this one light (directional, from the upper right behind the camera).
OBJ_FOV = 40.0
OBJ_MARGIN = 1.1
OBJ_RESOLUTION = (128, 96)  # modest: the suite's cornell-box.obj renders in every report


@dataclass(frozen=True)
class Object:
    """One drawable: a built-in shape, a mesh file or an inline mesh, with its
    modelling transform (glTranslate · glRotate steps · glScale)."""

    shape: str = setting(checks.choice(SHAPES), doc='a built-in shape (see below) or a mesh')
    # None: OpenGL's default material
    material: str | None = setting(checks.one_line, None,
        doc='a `[materials.NAME]` defined in this file',
        default_text="OpenGL's default material")
    # "objects[i]" unless given
    name: str = setting(checks.one_line, "",
        doc='*lightgap*: a label for reports',
        default_text='`"objects[i]"`')
    translate: Vec3 = setting(checks.point, (0.0, 0.0, 0.0), gl='`glTranslatef`')
    # glRotatef(angle_deg, x, y, z) steps, in order
    rotate: tuple[Vec4, ...] = setting(checks.rotations, (),
        gl='`glRotatef`',
        doc='steps, in the order written; one step may be written without the outer brackets; the axis is normalized')
    scale: Vec3 = setting(checks.scale, (1.0, 1.0, 1.0),
        gl='`glScalef`',
        doc='one number scales all three axes; negative mirrors',
        default_text='`1`')
    tessellation: int = setting(checks.integer(1, MAX_TESSELLATION), 32,
        doc='subdivisions of a built-in shape (see below); ignored for meshes')
    # "smooth" | "faceted" | crease angle; None: the shape's own
    normals: str | float | None = setting(checks.normals, None,
        doc='how vertex normals are made',
        default_text="the shape's natural normals (below)")
    # overrides [render].shading
    shading: str | None = setting(checks.choice(SHADINGS), None,
        doc="this object's shading mode",
        default_text='`[render].shading`')
    cast_shadows: bool = setting(checks.boolean, True,
        doc=("whether the object is drawn into the local model's shadow maps. The reference does not read it: every "
             'surface there blocks light'))
    # shape = "mesh": a file, absolute
    file: Path | None = setting(checks.text, None,
        doc='`shape = "mesh"` only: an OBJ, PLY or STL file, relative to the scene file\'s folder (or absolute)',
        default_text='—',
        allowed='an existing, readable file ending in `.obj`, `.ply` or `.stl` (any case)')
    # shape = "mesh": inline (checked with the object)
    vertices: tuple[Vec3, ...] | None = setting(None, None,
        doc='`shape = "mesh"` only: an inline mesh',
        default_text='—',
        type='array of points',
        allowed='non-empty')
    faces: tuple[tuple[int, ...], ...] | None = setting(None, None,
        doc='`shape = "mesh"` only: polygons of ≥ 3 indices into `vertices`, counter-clockwise seen from the front',
        default_text='—',
        type='array of index arrays',
        allowed='each index in [0, len(vertices) − 1]')
    # "file": an OBJ's own materials, one object per usemtl group (scenes.obj)
    materials: str | None = setting(checks.choice(("file",)), None,
        doc=('*lightgap*, `shape = "mesh"` with an `.obj` file only: the OBJ\'s own materials, one per `usemtl` group,'
             ' instead of one `material` (see [Wavefront OBJ](#wavefront-obj-and-mtl-lightgap))'),
        default_text='—')
    group: str | None = None  # the usemtl group this object draws ("" = faces before any usemtl); None: all

    @property
    def normal_mode(self) -> str | float:
        """How normals are made: the format's default is smooth for built-in shapes;
        a mesh file's own normals are kept unless `normals` is set."""
        if self.normals is not None:
            return self.normals
        return "file" if self.shape == "mesh" and self.file is not None else "smooth"

    def world_from_object(self) -> np.ndarray:
        """translate · rotate₁ · rotate₂ … · scale, as OpenGL composes it (the last
        call is applied to the vertices first)."""
        m = np.eye(4)
        m[:3, 3] = self.translate
        for angle, *axis in self.rotate:
            m = m @ rotation(angle, axis)
        return m @ np.diag([*self.scale, 1.0])


def rotation(angle_deg: float, axis) -> np.ndarray:
    """glRotatef's matrix (OpenGL 2.1 §2.11.2): counter-clockwise about `axis`."""
    a = np.asarray(axis, float)
    x, y, z = a / np.linalg.norm(a)
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    r = np.eye(4)
    r[:3, :3] = [
        [x * x * (1 - c) + c, x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, y * y * (1 - c) + c, y * z * (1 - c) - x * s],
        [x * z * (1 - c) - y * s, y * z * (1 - c) + x * s, z * z * (1 - c) + c],
    ]
    return r


@dataclass(frozen=True)
class Shader:
    """A GLSL program for the opengl renderer (`[render] shader`): the vertex and
    fragment shader files, resolved against the scene file's folder."""

    vertex: Path
    fragment: Path


@dataclass(frozen=True)
class Render:
    """The local model's settings; command-line options override them."""

    shading: Literal["flat", "smooth", "phong"] = setting(checks.choice(SHADINGS), "smooth",
        gl='`GL_FLAT`, `GL_SMOOTH`',
        doc='the lighting at the provoking vertex (flat), Gouraud (smooth), or per-pixel (phong)')
    shadows: Literal["none", "map"] = setting(checks.choice(SHADOWS), "none", doc='shadow maps (Williams 1978)')
    shadow_map_size: int = setting(checks.integer(1, MAX_SHADOW_MAP), 1024, doc='texels per side')
    # constant, light-space depth in [0, 1]
    shadow_bias: float = setting(checks.number(0.0), 0.0005,
        doc='constant bias, in light-space depth [0, 1]')
    # glPolygonOffset factor
    shadow_slope_bias: float = setting(checks.number(0.0), 1.0,
        gl='`glPolygonOffset` factor',
        doc='slope-scaled bias factor')
    # filter width in texels; 1 = none
    shadow_pcf: int = setting(checks.integer(1, 64), 1,
        doc='percentage-closer filter width in texels; 1 = none')
    # n × n samples per pixel
    supersampling: int = setting(checks.ranged(RANGES["supersampling"]), 1,
        doc='n × n samples per pixel')
    cull: Literal["none", "back", "front"] = setting(checks.choice(CULLS), "none",
        gl='`glCullFace`',
        doc='facing by the signed area in window coordinates, counter-clockwise = front')
    # the opengl renderer draws with this program instead
    shader: Shader | None = setting(checks.program(Shader), None,
        doc=('*lightgap*: a GLSL program the `opengl` renderer draws every object with (and `compare`/`report` grade '
             'against the local model). See [docs/shaders.md](shaders.md)'),
        default_text='—')


@dataclass(frozen=True)
class Reference:
    """The path tracer's settings; command-line options override them."""

    spp: int = setting(checks.ranged(RANGES["spp"]), 256,
        doc='samples per pixel (the most, when a target error or time budget stops earlier)')
    # -1: unbounded (Russian roulette); 2: direct light only
    max_depth: int = setting(checks.ranged(RANGES["max_depth"]), -1,
        doc='as Mitsuba counts: −1 unbounded (Russian roulette), 1 emitters only, 2 direct light only')
    bsdf: Literal["physical", "gl"] = setting(checks.choice(BSDFS), "physical",
        doc=('the energy-normalized BSDF, or the one that reproduces the local model under direct light ([lighting '
             'model](lighting-model.md))'))
    seed: int = setting(checks.ranged(RANGES["seed"]), 0, doc="the sampler's seed")
    # relative standard error of the mean; stop when met
    target_error: float | None = setting(checks.ranged(RANGES["target_error"]), None,
        doc='*lightgap*: stop once the relative standard error of the mean falls to this')
    # seconds; stop when spent
    time_budget: float | None = setting(checks.ranged(RANGES["time_budget"]), None,
        doc='*lightgap*: stop once this much time, in seconds, is spent')
    # render spectrally: "auto" when the scene gives a spectrum (scenes.spectra)
    spectral: str | bool = setting(checks.spectral_setting, "auto",
        doc=('*lightgap*: render spectrally (Mitsuba\'s `llvm_ad_spectral`, `cuda_ad_spectral` on a GPU); `"auto"`: '
             'when the scene gives any colour as a spectrum. `--spectral auto\\|on\\|off` overrides it'))


@dataclass(frozen=True)
class Sweep:
    """One parameter varied over values, for a stability curve in the report
    (`[[sweeps]]`). `key` is a key path of this scene (`render.shadow_bias`,
    `objects[0].tessellation`, `reference.spp`); each value makes a variant of the
    scene, validated like the file itself."""

    key: str
    values: tuple
    label: str = ""
    seeds: int = 1  # renders per value at different seeds: the spread band

    @property
    def title(self) -> str:
        return self.label or self.key


@dataclass(frozen=True)
class Scene:
    camera: Camera
    objects: tuple[Object, ...]
    name: str = "scene"
    description: str = ""
    light_model: LightModel = LightModel()
    lights: tuple[Light, ...] = ()
    materials: dict[str, Material] = field(default_factory=dict)
    render: Render = Render()
    reference: Reference = Reference()
    sweeps: tuple[Sweep, ...] = ()
    path: Path | None = None  # the file it came from
    source: str = ""  # the file's text, as written
    raw: dict = field(default_factory=dict, repr=False, compare=False)  # the parsed TOML this scene was made from

    def material_of(self, obj: Object) -> Material:
        return DEFAULT_MATERIAL if obj.material is None else self.materials[obj.material]

    def back_material_of(self, obj: Object) -> Material:
        """The material of back faces under two-sided lighting."""
        front = self.material_of(obj)
        return front if front.back is None else self.materials[front.back]

    def shading_of(self, obj: Object) -> str:
        return obj.shading or self.render.shading

    def replace(self, **changes) -> "Scene":
        """A copy with top-level fields replaced; nested records with
        `dataclasses.replace` (e.g. `scene.replace(render=replace(scene.render, ...))`)."""
        return dataclasses.replace(self, **changes)

    def __hash__(self) -> int:
        """By content, consistent with `==` (which compares every field but `raw`):
        the materials dict is hashed as its sorted items. Computed once."""
        h = self.__dict__.get("_hash")
        if h is None:
            fields = tuple(getattr(self, f.name) for f in dataclasses.fields(self)
                           if f.compare and f.name != "materials")
            h = hash(_hashable((fields, tuple(sorted(self.materials.items())))))
            object.__setattr__(self, "_hash", h)
        return h

    def __getstate__(self) -> dict:
        """Pickled without the remembered hash: string hashes differ between processes."""
        state = dict(self.__dict__)
        state.pop("_hash", None)
        return state


def _hashable(x):
    """`x` with lists (a sweep's values may be colours) as tuples, for hashing."""
    if isinstance(x, list):
        return tuple(_hashable(v) for v in x)
    if isinstance(x, tuple):
        return tuple(_hashable(v) for v in x)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        try:
            return hash(x)
        except TypeError:
            return (type(x).__name__,) + tuple(_hashable(getattr(x, f.name)) for f in dataclasses.fields(x) if f.compare)
    return x


def replace(record, **changes):
    """`dataclasses.replace`, re-exported for nested records."""
    return dataclasses.replace(record, **changes)


OBJ_DEFAULT_LIGHT = Light(position=(1.0, 1.0, 1.0, 0.0))  # see OBJ_FOV
