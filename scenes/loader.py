"""TOML → `Scene`: parse, check every key against the format, fill nothing the
scene model does not default itself.

Each table has a schema: key → a checker that turns the TOML value into the model's
type or raises `SceneError` with the key path and what is allowed. Keys that are
left out are left out of the record's constructor, so the model's defaults apply.
"""

from __future__ import annotations

import math
import reprlib
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import SceneError, did_you_mean
from .model import (
    BSDFS, CULLS, LIGHT_SPACES, MAX_LIGHTS, RANGES, SHADINGS, SHADOWS, SHAPES, SPECULAR_FORMS,
    Camera, Light, LightModel, Material, Object, Reference, Render, Scene, Shader, Sweep, replace,
)

MAX_RESOLUTION = 16384  # per side; more is surely a typo
MAX_SHADOW_MAP = 16384
MAX_TESSELLATION = 2048
MAX_SWEEP_VALUES = 64
SINGLE_MAX = 1e38  # about the largest single-precision number (3.4e38)
MAX_DEPTH_RATIO = 1e30  # far / near: Mitsuba's projection and its inverse stay finite in single precision
COORD_MAX = 1e19  # what a derived number may reach: its square stays finite in single precision
#                   (the renderers' precision: Mitsuba, OpenGL)

_repr = reprlib.Repr()  # a value in a message: short, whatever it is (deep, long, huge)
_repr.maxlevel, _repr.maxstring, _repr.maxother, _repr.maxlong, _repr.maxlist = 3, 60, 60, 40, 6


class _Ctx:
    """Where we are: the file and the key path, for error messages."""

    def __init__(self, file: Path | None):
        self.file = file

    def error(self, key: str, problem: str, allowed: str = "") -> SceneError:
        return SceneError(problem, file=self.file, key=key, allowed=allowed)


Checker = Callable[[_Ctx, str, Any], Any]


def _type_name(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def show(v: Any) -> str:
    """A value as a message shows it: its repr, shortened (nested arrays, long strings)."""
    try:
        return _repr.repr(v)
    except (RecursionError, ValueError):
        return f"<{_type_name(v)}>"


def _key_name(k: str) -> str:
    """A key as a message names it: an empty or odd key quoted, so it is seen."""
    import re

    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else f'"{k}"'


def _number(ctx: _Ctx, key: str, v: Any, *, lo=None, hi=None, allowed="a number") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ctx.error(key, f"expected a number, got {_type_name(v)} {show(v)}", allowed)
    try:
        v = float(v)
    except OverflowError:  # an integer beyond the largest float (10**400)
        raise ctx.error(key, f"{show(v)} is too large to be a number", allowed) from None
    if not math.isfinite(v):
        raise ctx.error(key, f"{v} is not a finite number", allowed)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ctx.error(key, f"{v:g} is out of range", allowed)
    return v


def number(lo=None, hi=None, allowed=None, *, lo_open=False) -> Checker:
    text = allowed or (
        f"a number {'>' if lo_open else '≥'} {lo:g}" if hi is None and lo is not None
        else f"a number in [{lo:g}, {hi:g}]" if lo is not None else "a finite number")

    def check(ctx, key, v):
        x = _number(ctx, key, v, lo=lo, hi=hi, allowed=text)
        if lo_open and x <= lo:
            raise ctx.error(key, f"{x:g} is out of range", text)
        return x
    return check


def integer(lo: int, hi: int, allowed=None) -> Checker:
    text = allowed or f"an integer in [{lo}, {hi}]"

    def check(ctx, key, v):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ctx.error(key, f"expected an integer, got {_type_name(v)} {show(v)}", text)
        if not lo <= v <= hi:
            raise ctx.error(key, f"{v} is out of range", text)
        return v
    return check


def boolean(ctx, key, v):
    if not isinstance(v, bool):
        raise ctx.error(key, f"expected true or false, got {_type_name(v)} {show(v)}", "true, false")
    return v


def text(ctx, key, v):
    if not isinstance(v, str):
        raise ctx.error(key, f"expected a string, got {_type_name(v)} {show(v)}", "a string")
    return v


def one_line(ctx, key, v):
    """A name: a string with no control characters (no newline, no escape sequence),
    since names are printed on the terminal and on pages."""
    v = text(ctx, key, v)
    if not v.isprintable():
        raise ctx.error(key, f"{show(v)} contains control characters (a newline, tab or escape)",
                        "a name on one line, without control characters")
    return v


def choice(options) -> Checker:
    allowed = ", ".join(f'"{o}"' for o in options)

    def check(ctx, key, v):
        if not isinstance(v, str):
            raise ctx.error(key, f"expected a string, got {_type_name(v)} {show(v)}", allowed)
        if v not in options:
            raise ctx.error(key, f'"{v}" is not one of them{did_you_mean(v, options)}', allowed)
        return v
    return check


def vector(n: int | tuple[int, ...], *, lo=None, what="numbers") -> Checker:
    lengths = (n,) if isinstance(n, int) else n
    allowed = " or ".join(str(k) for k in lengths) + f" {what}"
    if lo is not None:
        allowed += f", each ≥ {lo:g}"

    def check(ctx, key, v):
        if not isinstance(v, list):
            raise ctx.error(key, f"expected an array, got {_type_name(v)} {show(v)}", allowed)
        if len(v) not in lengths:
            raise ctx.error(key, f"has {len(v)} elements", allowed)
        out = []
        for i, x in enumerate(v):
            x = _number(ctx, f"{key}[{i}]", x, allowed=allowed)
            if lo is not None and x < lo:
                raise ctx.error(f"{key}[{i}]", f"{x:g} is negative" if lo == 0 else
                                f"{x:g} is out of range", allowed)
            out.append(x)
        return tuple(out)
    return check


color = vector(3, lo=0.0, what="non-negative numbers (linear RGB)")


def spectrum_or(kind: str) -> Checker:
    """A colour: an RGB triple, or a spectrum table (`scenes.spectra`: a reflectance or
    a light's) whose RGB `spectra.split` puts in the field."""
    def check(ctx, key, v):
        if not isinstance(v, dict):
            return color(ctx, key, v)
        from . import spectra

        return spectra.parse(v, kind=kind, key=key, scene_file=ctx.file)
    return check


reflectance = spectrum_or("reflectance")
radiance = spectrum_or("light")


def spectral_setting(ctx, key, v):
    if isinstance(v, bool) or v == "auto":
        return v
    raise ctx.error(key, f"expected true, false or \"auto\", got {show(v)}", 'true, false, "auto" (when the scene gives a spectrum)')
point = vector(3)


def position(ctx, key, v):
    p = vector((3, 4))(ctx, key, v)
    if len(p) == 3:
        p = (*p, 1.0)
    if p[3] not in (0.0, 1.0):
        # OpenGL accepts any w; the format keeps the two cases it names, and a
        # homogeneous point is divided out here so the renderers see w ∈ {0, 1}.
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            p = tuple(float(x) for x in np.divide(p[:3], p[3])) + (1.0,)
        _single(ctx, key, p[:3], "the position divided by w",
                "a light position whose xyz / w is finite in single precision (|w| not tiny)")
    if p[3] == 0.0 and p[:3] == (0.0, 0.0, 0.0):
        raise ctx.error(key, "a directional light needs a direction (xyz is zero)",
                        "a non-zero xyz when w = 0")
    return p


def _single(ctx: _Ctx, key: str, values, what: str, allowed: str) -> None:
    """SceneError unless every value is finite in single precision (what the
    renderers compute in: an input can be finite and its result overflow there)."""
    a = np.asarray(values, np.float64)
    if not np.all(np.abs(a) <= COORD_MAX):  # NaN fails too
        raise ctx.error(key, f"{what} is not finite in single precision ({show(a.tolist())})",
                        allowed + f" (magnitudes ≤ {COORD_MAX:.0e})")


def direction(ctx, key, v):
    d = point(ctx, key, v)
    if d == (0.0, 0.0, 0.0):
        raise ctx.error(key, "is the zero vector", "a non-zero direction")
    return d


def spot_cutoff(ctx, key, v):
    c = _number(ctx, key, v, allowed="a number in [0, 90], or 180")
    if not (0.0 <= c <= 90.0 or c == 180.0):
        raise ctx.error(key, f"{c:g} is out of range (OpenGL raises GL_INVALID_VALUE)",
                        "a number in [0, 90], or 180 (not a spot light)")
    return c


def resolution(ctx, key, v):
    allowed = f"two integers [width, height], each in [1, {MAX_RESOLUTION}]"
    if not isinstance(v, list) or len(v) != 2:
        raise ctx.error(key, f"expected [width, height], got {show(v)}", allowed)
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, int):
            raise ctx.error(f"{key}[{i}]", f"expected an integer, got {_type_name(x)} {show(x)}", allowed)
        if not 1 <= x <= MAX_RESOLUTION:
            raise ctx.error(f"{key}[{i}]", f"{x} is out of range", allowed)
    return (v[0], v[1])


def scale(ctx, key, v):
    allowed = "one number or three, none zero"
    s = (_number(ctx, key, v, allowed=allowed),) * 3 if not isinstance(v, list) else \
        vector(3, what="numbers, none zero")(ctx, key, v)
    if any(x == 0.0 for x in s):
        raise ctx.error(key, "a zero scale flattens the object (its normals are undefined)", allowed)
    return s


def rotations(ctx, key, v):
    allowed = "an array of [angle, x, y, z] steps (glRotatef), with a non-zero axis"
    if not isinstance(v, list):
        raise ctx.error(key, f"expected an array, got {_type_name(v)} {show(v)}", allowed)
    if len(v) == 4 and all(not isinstance(x, list) for x in v):
        v = [v]  # a single step written without the outer brackets
    steps = []
    for i, step in enumerate(v):
        r = vector(4)(ctx, f"{key}[{i}]", step)
        if r[1:] == (0.0, 0.0, 0.0):
            raise ctx.error(f"{key}[{i}]", "the rotation axis is zero", allowed)
        steps.append(r)
    return tuple(steps)


def ranged(name: str) -> Checker:
    """The checker of a render option whose range is `scenes.model.RANGES[name]` (the
    command line and the renderers check the same range)."""
    r = RANGES[name]
    if not r.integer:
        return number(r.lo, r.hi, r.allowed, lo_open=r.lo_open)
    within = integer(r.lo, r.hi, r.allowed)

    def check(ctx, key, v):
        v = within(ctx, key, v)
        if v in r.excluded:  # max_depth 0: Mitsuba's renders nothing; the reference's integrator refuses it
            raise ctx.error(key, r.problem(v), r.allowed)
        return v
    return check


def shader(ctx, key, v):
    """`{ vertex = "x.vert", fragment = "x.frag" }`, files relative to the scene's folder."""
    allowed = '{ vertex = "FILE.vert", fragment = "FILE.frag" }, paths relative to the scene file'
    if not isinstance(v, dict):
        raise ctx.error(key, f"expected a table, got {_type_name(v)} {v!r}", allowed)
    for k in v:
        if k not in ("vertex", "fragment"):
            raise ctx.error(f"{key}.{k}", f"unknown key{did_you_mean(k, ('vertex', 'fragment'))}", "vertex, fragment")
    base = ctx.file.parent if ctx.file is not None else Path.cwd()
    paths = {}
    for stage in ("vertex", "fragment"):
        if stage not in v:
            raise ctx.error(f"{key}.{stage}", "is required", allowed)
        path = base / text(ctx, f"{key}.{stage}", v[stage])
        if not path.is_file():
            raise ctx.error(f"{key}.{stage}", f'"{v[stage]}" is not a file (looked for {path})',
                            "a GLSL file, relative to the scene file")
        paths[stage] = path
    return Shader(**paths)


def normals(ctx, key, v):
    allowed = '"smooth", "faceted", or a crease angle in degrees in [0, 180]'
    if isinstance(v, str):
        if v not in ("smooth", "faceted"):
            raise ctx.error(key, f'"{v}" is not one of them{did_you_mean(v, ("smooth", "faceted"))}', allowed)
        return v
    return _number(ctx, key, v, lo=0.0, hi=180.0, allowed=allowed)


SCHEMAS: dict[str, dict[str, Checker]] = {
    "camera": {
        "eye": point, "target": point, "up": direction,
        "fov": number(0.0, 179.0, "a number of degrees in (0, 179]", lo_open=True),
        "resolution": resolution,
        "near": number(0.0, None, "a number > 0", lo_open=True),
        "far": number(0.0, None, "a number > 0", lo_open=True),
        "background": color,
    },
    "light_model": {
        "ambient": color, "local_viewer": boolean, "two_side": boolean,
        "separate_specular": boolean, "specular": choice(SPECULAR_FORMS),
    },
    "lights": {
        "position": position, "space": choice(LIGHT_SPACES),
        "ambient": radiance, "diffuse": radiance, "specular": radiance,
        "attenuation": vector(3, lo=0.0, what="numbers (constant, linear, quadratic)"),
        "spot_direction": direction,
        "spot_exponent": number(0.0, 128.0),
        "spot_cutoff": spot_cutoff,
        "radius": number(0.0),
        "local_only": boolean,
    },
    "materials": {
        "ambient": reflectance, "diffuse": reflectance, "specular": reflectance, "emission": radiance,
        "shininess": number(0.0, 128.0),
        "alpha": number(0.0, 1.0),
        "back": one_line,
    },
    "objects": {
        "shape": choice(SHAPES), "material": one_line, "name": one_line,
        "translate": point, "rotate": rotations, "scale": scale,
        "tessellation": integer(1, MAX_TESSELLATION),
        "normals": normals, "shading": choice(SHADINGS), "cast_shadows": boolean,
        "file": text, "vertices": None, "faces": None,  # checked with the object
        "materials": choice(("file",)),  # an OBJ's own materials per usemtl group (scenes.obj)
    },
    "render": {
        "shading": choice(SHADINGS), "shadows": choice(SHADOWS),
        "shadow_map_size": integer(1, MAX_SHADOW_MAP),
        "shadow_bias": number(0.0), "shadow_slope_bias": number(0.0),
        "shadow_pcf": integer(1, 64),
        "supersampling": ranged("supersampling"),
        "cull": choice(CULLS),
        "shader": shader,
    },
    "reference": {
        "spp": ranged("spp"),
        "max_depth": ranged("max_depth"),
        "bsdf": choice(BSDFS),
        "seed": ranged("seed"),
        "target_error": ranged("target_error"),
        "time_budget": ranged("time_budget"),
        "spectral": spectral_setting,
    },
}
TOP_LEVEL = ("name", "description", "camera", "light_model", "lights", "materials",
             "objects", "render", "reference", "sweeps")
SWEEP_KEYS = ("key", "values", "label", "seeds")


def _table(ctx: _Ctx, key: str, value: Any, schema: dict[str, Checker],
           required: tuple[str, ...] = ()) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ctx.error(key, f"expected a table, got {_type_name(value)} {show(value)}",
                        f"a table with keys {', '.join(schema)}")
    out = {}
    for k, v in value.items():
        path = f"{key}.{_key_name(k)}" if key else _key_name(k)
        if k not in schema:
            raise ctx.error(path, _unknown(k, schema), ", ".join(schema))
        if schema[k] is not None:
            out[k] = schema[k](ctx, path, v)
    for k in required:
        if k not in value:
            raise ctx.error(f"{key}.{k}", "is required", "")
    return out


def _unknown(k: str, choices) -> str:
    """The problem of a key the format does not have (an empty one said as such)."""
    return 'unknown key: an empty key ("")' if k == "" else f"unknown key{did_you_mean(k, choices)}"


def _array_of_tables(ctx: _Ctx, key: str, value: Any) -> list:
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise ctx.error(key, f"expected an array of tables ([[{key}]]), got {_type_name(value)}",
                        f"[[{key}]] tables")
    return value


def _inline_mesh(ctx: _Ctx, key: str, raw: dict) -> tuple[tuple, tuple]:
    if "vertices" not in raw or "faces" not in raw:
        raise ctx.error(key, "an inline mesh needs both vertices and faces", "vertices = [[x, y, z], ...], faces = [[i, j, k], ...]")
    vs, fs = raw["vertices"], raw["faces"]
    if not isinstance(vs, list) or not vs:
        raise ctx.error(f"{key}.vertices", "expected a non-empty array of [x, y, z]", "[[x, y, z], ...]")
    vertices = tuple(point(ctx, f"{key}.vertices[{i}]", v) for i, v in enumerate(vs))
    if not isinstance(fs, list) or not fs:
        raise ctx.error(f"{key}.faces", "a mesh with no triangles", "a non-empty array of faces [i, j, k, ...]")
    faces = []
    allowed = f"arrays of at least 3 vertex indices in [0, {len(vertices) - 1}]"
    for i, f in enumerate(fs):
        path = f"{key}.faces[{i}]"
        if not isinstance(f, list) or len(f) < 3:
            raise ctx.error(path, f"expected a polygon of ≥ 3 indices, got {show(f)}", allowed)
        for j, idx in enumerate(f):
            if isinstance(idx, bool) or not isinstance(idx, int):
                raise ctx.error(f"{path}[{j}]", f"expected an integer index, got {show(idx)}", allowed)
            if not 0 <= idx < len(vertices):
                raise ctx.error(f"{path}[{j}]", f"index {idx} is outside the {len(vertices)} vertices", allowed)
        faces.append(tuple(f))
    return vertices, tuple(faces)


def _mesh_file(ctx: _Ctx, key: str, name: str, base: Path) -> Path:
    import os

    from .files import MAX_MESH_BYTES, open_regular

    if "\0" in name:
        raise ctx.error(key, f"the file name {show(name)} contains a NUL character", "a file name without NUL")
    path = (base / name).resolve() if not Path(name).is_absolute() else Path(name)
    if Path(name).suffix.lower() not in (".obj", ".ply", ".stl"):  # as named, not where a link points
        raise ctx.error(key, f'"{name}" is not a mesh file', "a .obj, .ply or .stl file")
    if not os.path.lexists(path):
        raise ctx.error(key, f'mesh file "{name}" not found (looked for {path})', "an existing .obj, .ply or .stl file, relative to the scene file")
    fd, _ = open_regular(path, limit=MAX_MESH_BYTES, what=f'mesh file "{name}"', scene_file=ctx.file, key=key)
    os.close(fd)
    return path


def _object(ctx: _Ctx, key: str, raw: dict, base: Path, index: int) -> Object:
    d = _table(ctx, key, raw, SCHEMAS["objects"], required=("shape",))
    d.setdefault("name", f"objects[{index}]")
    if d["shape"] == "mesh":
        has_file, has_inline = "file" in d, "vertices" in raw or "faces" in raw
        if has_file == has_inline:
            raise ctx.error(key, "a mesh object needs either file or vertices and faces (not both)",
                            'file = "mesh.ply", or vertices = [...] with faces = [...]')
        if has_file:
            d["file"] = _mesh_file(ctx, f"{key}.file", d["file"], base)
            from .geometry import read_mesh_file  # a file that is no mesh fails here, at load

            read_mesh_file(d["file"], key=f"{key}.file", scene_file=ctx.file)
        else:
            d["vertices"], d["faces"] = _inline_mesh(ctx, key, raw)
    else:
        for k in ("file", "vertices", "faces"):
            if k in raw:
                raise ctx.error(f"{key}.{k}", f'only a "mesh" object has {k}', 'shape = "mesh"')
    if "materials" in d and (d.get("file") is None or d["file"].suffix.lower() != ".obj"):
        raise ctx.error(f"{key}.materials", "takes the materials of an OBJ file's MTL libraries",
                        'materials = "file" only on shape = "mesh" with an .obj file')
    return Object(**d)


def _check_camera(ctx: _Ctx, cam: Camera) -> None:
    with np.errstate(over="ignore", invalid="ignore"):
        view = np.subtract(cam.target, cam.eye)
    _single(ctx, "camera.target", view, "target − eye",
            "an eye and a target whose difference is finite in single precision")
    if not np.linalg.norm(view) > 0:
        raise ctx.error("camera.target", "equals camera.eye: the camera looks nowhere",
                        "a target different from the eye")
    cross = np.linalg.norm(np.cross(view / np.linalg.norm(view), np.asarray(cam.up) / np.linalg.norm(cam.up)))
    if cross < 1e-6:
        raise ctx.error("camera.up", "is parallel to the view direction (target − eye)",
                        "an up vector not parallel to target − eye")
    if cam.near >= cam.far:
        raise ctx.error("camera.near", f"near = {cam.near:g} is not less than far = {cam.far:g}",
                        "0 < near < far")
    if cam.far > SINGLE_MAX:  # Mitsuba's far clip is a float: larger is infinite, the image blank
        raise ctx.error("camera.far", f"far = {cam.far:g} is beyond single precision",
                        f"a far plane ≤ {SINGLE_MAX:.0e}")
    if cam.far / cam.near > MAX_DEPTH_RATIO:
        raise ctx.error("camera.near", f"far / near = {cam.far / cam.near:.3g} overflows single precision "
                        "in the renderers' projections", f"far / near ≤ {MAX_DEPTH_RATIO:.0e}")
    with np.errstate(all="ignore"):
        view_m, proj = cam.eye_from_world(), cam.clip_from_eye()
    _single(ctx, "camera.eye", view_m, "the view matrix (gluLookAt)",
            "an eye and a target whose coordinates are finite in single precision")
    _matrix(ctx, "camera", proj, "the projection (gluPerspective of fov, near, far)",
            "a fov, near and far whose projection is finite and invertible in single precision "
            "(fov not tiny, far not near the largest number, near/far not below ~1e-30)")


def _matrix(ctx: _Ctx, key: str, m: np.ndarray, what: str, allowed: str) -> None:
    """SceneError unless the matrix is finite and invertible in single precision
    (the determinant taken from its logarithm, which cannot underflow)."""
    _single(ctx, key, m, what, allowed)
    with np.errstate(under="ignore"):
        sign, _ = np.linalg.slogdet(m.astype(np.float32).astype(np.float64))
    if sign == 0:
        raise ctx.error(key, f"{what} is singular in single precision", allowed)


def _check_derived(ctx: _Ctx, cam: Camera, lights, objects) -> None:
    """What the inputs turn into, not only the inputs: each object's transform and each
    light's position in eye space finite (and the transform invertible) in single precision."""
    for i, o in enumerate(objects):
        with np.errstate(all="ignore"):
            m = o.world_from_object()
        _matrix(ctx, f"objects[{i}]", m, "the transform (translate · rotate · scale)",
                "translate, rotate and scale whose product is finite and invertible in single precision "
                "(each scale ≥ ~1e-30 in size)")
    eye_from_world = cam.eye_from_world()
    for i, light in enumerate(lights):
        with np.errstate(all="ignore"):
            p = light.position_in(eye_from_world)
        _single(ctx, f"lights[{i}].position", p, "the position in eye space",
                "a position finite in single precision once in eye space")


def _deepest_line(text_: str) -> int:
    """The line with the most opening brackets: where a too-deep nesting is."""
    counts = [line.count("[") + line.count("{") for line in text_.splitlines()] or [0]
    return counts.index(max(counts)) + 1


def _long_number_line(text_: str) -> int | None:
    import re

    m = re.search(r"[0-9_]{4000,}", text_)
    return text_.count("\n", 0, m.start()) + 1 if m else None


def _toml(text_: str, file: Path | None) -> dict:
    if text_.startswith("\ufeff"):  # a UTF-8 byte-order mark, as some editors write
        text_ = text_[1:]
    try:
        return tomllib.loads(text_)
    except RecursionError:
        raise SceneError("arrays or inline tables nested too deeply for the TOML parser", file=file,
                         line=_deepest_line(text_), allowed="nesting a few levels deep") from None
    except ValueError as e:
        if not isinstance(e, tomllib.TOMLDecodeError):  # int("…" * 5000): Python's digit limit
            raise SceneError(f"a number too long to read ({str(e).split(':')[0]})", file=file,
                             line=_long_number_line(text_), allowed="numbers of at most 4300 digits") from None
        line = getattr(e, "lineno", None)
        if line is None:
            import re
            m = re.search(r"line (\d+)", str(e))
            line = int(m.group(1)) if m else None
        raise SceneError(f"TOML syntax error: {e}", file=file, line=line,
                         allowed="TOML (https://toml.io)") from None


def parse(text_: str, *, file: Path | str | None = None, name: str | None = None) -> Scene:
    """Validate a scene given as TOML text. Mesh files are relative to `file`'s folder."""
    file = Path(file) if file is not None else None
    raw = _toml(text_, file)
    try:
        return _from_dict(raw, file=file, text_=text_, name=name)
    except RecursionError:  # a value nested just below the parser's limit, copied or shown
        raise SceneError("a value nested too deeply", file=file, line=_deepest_line(text_),
                         allowed="nesting a few levels deep") from None


def _sweep(ctx: _Ctx, key: str, raw: dict, scene_raw: dict, file: Path | None) -> Sweep:
    for k in raw:
        if k not in SWEEP_KEYS:
            raise ctx.error(f"{key}.{_key_name(k)}", _unknown(k, SWEEP_KEYS), ", ".join(SWEEP_KEYS))
    for k in ("key", "values"):
        if k not in raw:
            raise ctx.error(f"{key}.{k}", "is required", "")
    target = text(ctx, f"{key}.key", raw["key"])
    _sweepable(ctx, f"{key}.key", target)
    values = raw["values"]
    if not isinstance(values, list) or not values:
        raise ctx.error(f"{key}.values", "expected a non-empty array of values", f"values for {target}")
    if len(values) > MAX_SWEEP_VALUES:
        raise ctx.error(f"{key}.values", f"{len(values)} values (each one a render of every renderer)",
                        f"at most {MAX_SWEEP_VALUES} values")
    for i, v in enumerate(values):  # every value must make a valid scene
        variant = _set_key(scene_raw, target, v, ctx, f"{key}.key")  # a bad path is the key's fault
        try:
            _from_dict(variant, file=file, text_="", sweeps=False)
        except SceneError as e:
            if e.problem.startswith("unknown key") and (target == e.key or target.startswith(e.key + ".")):
                raise ctx.error(f"{key}.key", f'"{target}": {e.key} is an {e.problem}', e.allowed) from None
            raise ctx.error(f"{key}.values[{i}]", f"{show(v)} for {target} is not valid: {e.problem}",
                            e.allowed) from None
    seeds = integer(1, 64)(ctx, f"{key}.seeds", raw["seeds"]) if "seeds" in raw else 1
    label = one_line(ctx, f"{key}.label", raw["label"]) if "label" in raw else ""
    return Sweep(key=target, values=tuple(values), label=label, seeds=seeds)


def _sweepable(ctx: _Ctx, where: str, path: str) -> None:
    """SceneError unless `path` names one setting a sweep can vary: a key of a table the
    format has (`render.shadow_bias`, `lights[0].position`, `materials.red.shininess`,
    `objects[0].tessellation`, an element `camera.eye[1]`) — not `sweeps`, `name` or a table."""
    import re

    allowed = ('a key path of one setting, e.g. "render.shadow_bias", "objects[0].tessellation", '
               '"materials.NAME.shininess", "lights[0].position"')
    m = re.fullmatch(r"(camera|light_model|render|reference)\.(\w+)(\[\d+\])?"
                     r"|(lights|objects)\[\d+\]\.(\w+)(\[\d+\])?"
                     r"|materials\.(\w+)\.(\w+)(\[\d+\])?", path)
    if m is None:
        head = re.match(r"\w*", path).group(0)
        why = (f'"{path}" cannot be swept: {head} is not a setting' if head in TOP_LEVEL and head not in SCHEMAS
               else f'"{path}" is not a key path of one setting')
        raise ctx.error(where, why, allowed)
    table = m.group(1) or m.group(4) or "materials"
    name = m.group(2) or m.group(5) or m.group(8)
    if name not in SCHEMAS[table]:
        raise ctx.error(where, f'"{path}": {table} has no key {name}{did_you_mean(name, SCHEMAS[table])}',
                        ", ".join(SCHEMAS[table]))


def _set_key(raw: dict, path: str, value: Any, ctx: _Ctx | None = None, where: str = "") -> dict:
    """A deep copy of the raw TOML dict with the key path (`objects[0].tessellation`) set."""
    import copy
    import re

    out = copy.deepcopy(raw)
    parts = [(m.group(1), m.group(2)) for m in re.finditer(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?", path)]
    if not parts or ".".join(p + (f"[{i}]" if i else "") for p, i in parts) != path:
        raise (ctx or _Ctx(None)).error(where, f'"{path}" is not a key path', 'e.g. "render.shadow_bias" or "objects[0].tessellation"')
    node = out
    for n, (name, idx) in enumerate(parts):
        last = n == len(parts) - 1
        if idx is not None and idx != "":
            lst = node.get(name)
            if not isinstance(lst, list) or int(idx) >= len(lst):
                raise (ctx or _Ctx(None)).error(where, f'"{path}": {name}[{idx}] does not exist', "a key path into this scene")
            if last:
                lst[int(idx)] = value
            else:
                node = lst[int(idx)]
        elif last:
            node[name] = value
        else:
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise (ctx or _Ctx(None)).error(where, f'"{path}": {name} is not a table', "a key path into this scene")
    return out


def with_value(scene: Scene, key: str, value: Any) -> Scene:
    """The scene with one key path set to a value, validated as a file would be (a
    sweep's variant) — the one way to make a variant by key path. The value is checked
    by parsing the scene's TOML with it, then set on `scene` itself, so changes made
    with `Scene.replace` before are kept; where the key path does not map onto one
    field of the records (an OBJ expanded into its groups), the parsed scene is the
    variant."""
    raw = scene.raw if scene.raw else _toml(scene.source, scene.path)
    parsed = _from_dict(_set_key(raw, key, value), file=scene.path, text_=scene.source, sweeps=False)
    try:
        return _set_field(scene, _path(key), _get_field(parsed, _path(key))).replace(sweeps=())
    except (AttributeError, IndexError, KeyError, TypeError):
        return parsed.replace(name=scene.name, sweeps=())


def _path(key: str) -> list:
    """'objects[0].tessellation' → ['objects', 0, 'tessellation']."""
    out: list = []
    for part in key.split("."):
        name, _, rest = part.partition("[")
        out.append(name)
        if rest:
            out.append(int(rest.rstrip("]")))
    return out


def _get_field(record, path: list):
    for step in path:
        record = record[step] if isinstance(step, int) or isinstance(record, dict) else getattr(record, step)
    return record


def _set_field(record, path: list, value):
    """`record` with the field at `path` replaced (records by `dataclasses.replace`,
    tuples and dicts copied)."""
    if not path:
        return value
    step, rest = path[0], path[1:]
    if isinstance(step, int):
        items = list(record)
        items[step] = _set_field(items[step], rest, value)
        return tuple(items)
    if isinstance(record, dict):
        return {**record, step: _set_field(record[step], rest, value)}
    return replace(record, **{step: _set_field(getattr(record, step), rest, value)})


def split_spectra(d: dict) -> dict:
    """A light's or material's table with spectra: their RGB in the fields, the spectra
    alongside (`scenes.spectra.split`); a table without spectra as it is."""
    from .spectra import Spectrum, split

    return split(d) if any(isinstance(v, Spectrum) for v in d.values()) else d


def _from_dict(raw: dict, *, file: Path | None, text_: str, name: str | None = None,
               sweeps: bool = True) -> Scene:
    ctx = _Ctx(file)
    for k in raw:
        if k not in TOP_LEVEL:
            raise ctx.error(_key_name(k), _unknown(k, TOP_LEVEL), ", ".join(TOP_LEVEL))
    base = file.parent if file is not None else Path.cwd()

    top: dict[str, Any] = {}
    for k in ("name", "description"):
        if k in raw:
            top[k] = (one_line if k == "name" else text)(ctx, k, raw[k])
    top.setdefault("name", file.stem if file is not None else (name or "scene"))

    if "camera" not in raw:
        raise ctx.error("camera", "is required", "[camera] with eye and target")
    cam = Camera(**_table(ctx, "camera", raw["camera"], SCHEMAS["camera"], required=("eye", "target")))
    _check_camera(ctx, cam)

    lm = LightModel(**_table(ctx, "light_model", raw.get("light_model", {}), SCHEMAS["light_model"]))

    lights_raw = _array_of_tables(ctx, "lights", raw.get("lights", []))
    if len(lights_raw) > MAX_LIGHTS:
        raise ctx.error("lights", f"{len(lights_raw)} lights declared", f"at most {MAX_LIGHTS} (GL_LIGHT0 .. GL_LIGHT7)")
    lights = tuple(Light(**split_spectra(_table(ctx, f"lights[{i}]", t, SCHEMAS["lights"])))
                   for i, t in enumerate(lights_raw))
    for i, light in enumerate(lights):
        if not light.directional and light.attenuation == (0.0, 0.0, 0.0):
            raise ctx.error(f"lights[{i}].attenuation", "(0, 0, 0) divides by zero: the light would be "
                            "infinitely bright", "constant, linear, quadratic ≥ 0, not all zero")

    mats_raw = raw.get("materials", {})
    if not isinstance(mats_raw, dict):
        raise ctx.error("materials", f"expected a table of named materials, got {_type_name(mats_raw)}", "[materials.NAME] tables")
    for n in mats_raw:
        one_line(ctx, f"materials.{_key_name(n)}", n)  # a material's name is its key
    materials = {n: Material(name=n, **split_spectra(_table(ctx, f"materials.{n}", t, SCHEMAS["materials"])))
                 for n, t in mats_raw.items()}
    for n, m in materials.items():
        if m.back is not None and m.back not in materials:
            raise ctx.error(f"materials.{n}.back", f'unknown material "{m.back}"{did_you_mean(m.back, materials)}',
                            ", ".join(f'"{k}"' for k in materials))

    if "objects" not in raw:
        raise ctx.error("objects", "at least one object is required", "[[objects]] tables")
    objs_raw = _array_of_tables(ctx, "objects", raw["objects"])
    if not objs_raw:
        raise ctx.error("objects", "at least one object is required", "[[objects]] tables")
    objects = tuple(_object(ctx, f"objects[{i}]", t, base, i) for i, t in enumerate(objs_raw))
    _check_derived(ctx, cam, lights, objects)
    from .budget import check_triangles

    check_triangles(file, objects)
    for i, o in enumerate(objects):
        if o.material is not None and o.material not in materials:
            allowed = ", ".join(f'"{k}"' for k in materials) or "none are defined: add [materials.NAME]"
            raise ctx.error(f"objects[{i}].material", f'unknown material "{o.material}"{did_you_mean(o.material, materials)}', allowed)
    if any(o.materials == "file" for o in objects):  # one object per usemtl group (scenes.obj)
        from .obj import with_file_materials

        objects, materials = with_file_materials(objects, materials)

    render = Render(**_table(ctx, "render", raw.get("render", {}), SCHEMAS["render"]))
    reference = Reference(**_table(ctx, "reference", raw.get("reference", {}), SCHEMAS["reference"]))

    sweep_list = ()
    if sweeps and "sweeps" in raw:
        sweep_list = tuple(_sweep(ctx, f"sweeps[{i}]", t, {k: v for k, v in raw.items() if k != "sweeps"}, file)
                           for i, t in enumerate(_array_of_tables(ctx, "sweeps", raw["sweeps"])))

    return Scene(camera=cam, objects=objects, light_model=lm, lights=lights, materials=materials,
                 render=render, reference=reference, sweeps=sweep_list, path=file, source=text_,
                 raw=raw, **top)


def load(path: str | Path) -> Scene:
    """Read and validate a scene file. Raises `SceneError` on any problem."""
    from .files import MAX_SCENE_BYTES, read_regular

    path = Path(path)
    data = read_regular(path, limit=MAX_SCENE_BYTES, what="scene file")
    try:
        text_ = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"is not UTF-8 text ({e.reason} at byte {e.start})", file=path,
                         allowed="a UTF-8 TOML file") from None
    return parse(text_, file=path)


__all__ = ["load", "parse", "with_value", "SCHEMAS"]
