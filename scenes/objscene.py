"""The scene a bare Wavefront OBJ becomes: a camera framing its bounding box, a
local light standing in for each emissive MTL group (or the default light), the
materials from its MTL files — as TOML (`scene_toml`, `lightgap scene-from` writes
it: `write_scene_toml`) and as a loaded `Scene` (`load_obj_scene`, what
`scenes.load` gives for an .obj).

It sits above the reader (`scenes.obj`) and the loader; neither imports it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .atomic import write_text
from .loader import parse
from .model import MAX_LIGHTS, OBJ_DEFAULT_LIGHT, OBJ_FOV, OBJ_MARGIN, OBJ_RESOLUTION
from .obj import MtlMaterial, ObjMesh, _error, file_materials, read_obj


# -- the scene of a bare .obj ------------------------------------------------------------------


def _fmt(x: float) -> str:
    return repr(float(round(x, 9))) if math.isfinite(x) else "0.0"


def _vec(v) -> str:
    return "[" + ", ".join(_fmt(x) for x in v) + "]"


def _emitters(mesh: ObjMesh, materials: dict[str, MtlMaterial]):
    """(name, centroid, unit normal or None, area, radiance) of each emissive usemtl group."""
    out = []
    for g, name in enumerate(mesh.groups):
        m = materials.get(name)
        e = m.values.get("emission") if m else None
        if not e or max(e) <= 0:
            continue
        f = mesh.faces[mesh.face_group == g]
        if not len(f):
            continue
        p = mesh.positions
        cr = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]) / 2.0
        a = np.linalg.norm(cr, axis=1)
        area = float(a.sum())
        if area <= 0:
            continue
        centroid = (p[f].mean(axis=1) * a[:, None]).sum(0) / area
        n = cr.sum(0)
        planar = np.linalg.norm(n) >= 0.99 * area
        out.append((name, centroid, n / np.linalg.norm(n) if planar else None, area, e))
    return out


def scene_toml(obj_path: Path, toml_path: Path | None = None) -> str:
    """The scene a bare OBJ file makes, as TOML with every inferred choice commented.
    Paths in it are relative to `toml_path`'s folder (default: the OBJ's)."""

    obj_path = Path(obj_path).resolve()
    toml_path = Path(toml_path).resolve() if toml_path is not None else obj_path.with_suffix(".toml")
    mesh = read_obj(obj_path)
    materials, notes = file_materials(mesh)
    notes = list(mesh.notes) + notes
    said = list(mesh.said)
    if mesh.normals is None:
        said.append("no vn and no smoothing groups (s): smooth normals, as for any mesh file without normals")
    used = sorted({mesh.groups[g] for g in np.unique(mesh.face_group).tolist()} - {""})
    lo, hi = mesh.positions[np.unique(mesh.faces)].min(0), mesh.positions[np.unique(mesh.faces)].max(0)
    c, half = (lo + hi) / 2.0, np.maximum((hi - lo) / 2.0, 1e-9)
    aspect = OBJ_RESOLUTION[0] / OBJ_RESOLUTION[1]
    t = math.tan(math.radians(OBJ_FOV) / 2.0)
    dist = half[2] + OBJ_MARGIN * max(half[1], half[0] / aspect) / t
    eye = c + np.array([0.0, 0.0, dist])
    near, far = (dist - half[2]) / 2.0, 2.0 * (dist + half[2])
    rel = os.path.relpath(obj_path, toml_path.parent)
    if rel.split(os.sep)[:3] == [os.pardir] * 3:  # far apart: the absolute path reads better
        rel = str(obj_path)
    L = []
    add = L.append
    add(f"# The scene lightgap makes of {obj_path.name} (lightgap scene-from): every value below is")
    add("# inferred from the OBJ and its MTL files; edit any of them. Loading this file renders")
    add(f"# exactly what `lightgap render {obj_path.name}` renders.")
    for n in notes:
        add(f"# note: {n}")
    for n in said:
        add(f"# {n}")
    add(f"name = {_toml_string(obj_path.stem)}")
    about = f"{mesh.header} " if mesh.header else ""
    add(f"description = {_toml_string(about + f'({obj_path.name} as written, with the camera and lights lightgap infers for a bare OBJ.)')}")
    add("")
    add(f"[camera]  # on the +z side of the bounding box {_vec(lo)} .. {_vec(hi)}, looking along −z, +y up,")
    add(f"#           framing the box's front (x, y) with a margin of {OBJ_MARGIN:g} at fov {OBJ_FOV:g}°;")
    add("#           near and far: half the distance to the box's front, twice the distance to its back")
    add(f"eye = {_vec(eye)}")
    add(f"target = {_vec(c)}")
    add("up = [0.0, 1.0, 0.0]")
    add(f"fov = {_fmt(OBJ_FOV)}")
    add(f"resolution = [{OBJ_RESOLUTION[0]}, {OBJ_RESOLUTION[1]}]")
    add(f"near = {_fmt(near)}")
    add(f"far = {_fmt(far)}")
    emitters = _emitters(mesh, materials)
    if len(emitters) > MAX_LIGHTS:
        emitters.sort(key=lambda e: -max(e[4]) * e[3])
        add(f"# {len(emitters)} emissive groups: only the {MAX_LIGHTS} most powerful get a local stand-in")
        emitters = emitters[:MAX_LIGHTS]
    diag = float(np.linalg.norm(hi - lo))
    for name, centroid, n, area, e in emitters:
        add("")
        if n is not None:
            power = [x * area / math.pi for x in e]
            add(f"[[lights]]  # the local model's stand-in for the emissive group {name!r} (Ke = {_vec(e)}, area")
            add(f"#             {area:.6g}): at its centroid, 0.001 × the box diagonal in front of it, a spot")
            add("#             facing along its normal with cutoff 90° and exponent 1 (the cos θ profile of a")
            add("#             Lambertian emitter) and inverse-square fall-off; d_l = Ke · area / π, the same")
            add("#             power; the reference is lit by the emissive faces themselves")
            add(f"position = {_vec(centroid + 1e-3 * diag * n)}")
            add("local_only = true")
            add("attenuation = [0.0, 0.0, 1.0]")
            add(f"diffuse = {_vec(power)}")
            add(f"specular = {_vec(power)}")
            add(f"spot_direction = {_vec(n)}")
            add("spot_cutoff = 90.0")
            add("spot_exponent = 1.0")
        else:
            power = [x * area / 4.0 for x in e]
            add(f"[[lights]]  # the local model's stand-in for the emissive group {name!r} (Ke = {_vec(e)}, area")
            add(f"#             {area:.6g}, not flat): a point light at its centroid with inverse-square fall-off,")
            add("#             d_l = Ke · area / 4 (the power of a sphere of that area); the reference is lit")
            add("#             by the emissive faces themselves")
            add(f"position = {_vec(centroid)}")
            add("local_only = true")
            add("attenuation = [0.0, 0.0, 1.0]")
            add(f"diffuse = {_vec(power)}")
            add(f"specular = {_vec(power)}")
    if not emitters:
        add("")
        add("[[lights]]  # no material is emissive (Ke > 0): one default light, directional, from the")
        add("#             upper right behind the camera (scenes.model.OBJ_DEFAULT_LIGHT), in both renderers")
        add(f"position = {_vec(OBJ_DEFAULT_LIGHT.position)}")
    for name in used:
        m = materials[name]
        add("")
        mapped = ", ".join(f"{k}" for k in m.values) or "nothing set: OpenGL's default material"
        add(f"[materials.{_toml_string(name)}]  # {m.file.name}:{m.line} (newmtl {name}); sets {mapped}")
        for s in m.said:
            add(f"# {s}")
        for k, v in m.values.items():
            add(f"{k} = {_vec(v) if isinstance(v, tuple) else _fmt(v)}")
    add("")
    add("[[objects]]")
    add(f"name = {_toml_string(obj_path.stem)}")
    add('shape = "mesh"')
    add(f"file = {_toml_string(rel)}")
    add('materials = "file"  # one object per usemtl group, each with its [materials] table above')
    if "" in {mesh.groups[g] for g in np.unique(mesh.face_group).tolist()}:
        add("#                     (faces before any usemtl: OpenGL's default material)")
    return "\n".join(L) + "\n"


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_scene_toml(obj_path: Path, toml_path: Path) -> None:
    """`lightgap scene-from`: the scene of a bare OBJ as TOML at `toml_path` (its paths
    relative to it), validated before it is written, written whole or not at all."""
    obj_path, toml_path = Path(obj_path), Path(toml_path)
    if not obj_path.is_file():
        raise _error(obj_path, None, "not found" if not obj_path.exists() else "is a folder", "an .obj file")
    text = scene_toml(obj_path, toml_path)
    parse(text, file=toml_path.resolve())  # what is written loads
    write_text(toml_path, text)


def load_obj_scene(path: Path):
    """A bare OBJ file as a scene (`scene_toml` parsed, the OBJ as its path)."""
    path = Path(path)
    if not path.is_file():
        raise _error(path, None, "scene file not found" if not path.exists() else "is a folder, not a scene file",
                     "a .toml scene file or an .obj file")
    return parse(scene_toml(path), file=path)


__all__ = ["scene_toml", "write_scene_toml", "load_obj_scene"]
