"""TOML → `Scene`: parse, check every key against the format, fill nothing the
scene model does not default itself.

Each table has a schema: key → a checker (`scenes.checks`) that turns the TOML value
into the model's type or raises `SceneError` with the key path and what is allowed;
the records of `scenes.model` declare both next to their fields. Keys that are
left out are left out of the record's constructor, so the model's defaults apply.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .checks import Checker, integer, one_line, point, show, table_of, text
from .checks import Ctx as _Ctx
from .checks import key_name as _key_name
from .checks import single as _single
from .checks import type_name as _type_name
from .errors import SceneError, did_you_mean
from .model import (
    MAX_LIGHTS, Camera, Light, LightModel, Material, Object, Reference, Render, Scene, Sweep, replace,
)

MAX_SWEEP_VALUES = 64
SINGLE_MAX = 1e38  # about the largest single-precision number (3.4e38)
MAX_DEPTH_RATIO = 1e30  # far / near: Mitsuba's projection and its inverse stay finite in single precision

# The record each table of the file fills, and the table's keys and checkers as the
# record declares them (`scenes.checks.setting`).
RECORDS = {"camera": Camera, "light_model": LightModel, "lights": Light, "materials": Material,
           "objects": Object, "render": Render, "reference": Reference}
SCHEMAS: dict[str, dict[str, Checker | None]] = {t: table_of(r) for t, r in RECORDS.items()}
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
