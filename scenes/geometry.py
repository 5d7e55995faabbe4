"""The triangles both renderers draw, produced once per scene.

Built-in shapes come from pyvista (sphere, cube, plane, cylinder, cone), the torus
from pyvista's parametric torus, the Utah teapot from Newell's 32 bicubic Bézier
patches (`scenes/data/utah_teapot.json`), mesh files (OBJ, PLY, STL) through
pyvista's readers, inline meshes from the scene file. Each object is transformed
as OpenGL composes it (`Object.world_from_object`), its normals by the inverse
transpose, and counter-clockwise stays the front face.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SceneError
from .meshmath import _cross, _unique_rows, _unit, corner_angles, face_normals  # noqa: F401  (here too)
from .model import Material, Object, Scene

COORD_MAX = 1e19  # |world coordinate|: squares stay finite in single precision (the renderers')

# How each built-in shape's normals are made unless the object says otherwise: the
# shape's natural normals (a sphere is smooth, a cube's faces are flat, a cylinder
# is smooth around and flat on its caps).
NATURAL_NORMALS: dict[str, str | float] = {
    "sphere": "smooth", "torus": "smooth", "teapot": "smooth",
    "cube": "faceted", "plane": "faceted",
    "cylinder": 60.0, "cone": 60.0,
    "mesh": 30.0,  # inline meshes; a mesh file keeps its own normals when it has them
}


@dataclass(frozen=True, eq=False)
class Mesh:
    """One object's triangles in world space."""

    positions: np.ndarray  # (N, 3) float64, world
    normals: np.ndarray  # (N, 3) float64, world, unit
    faces: np.ndarray  # (M, 3) int32, counter-clockwise = front
    index: int  # the object's index in the scene
    obj: Object
    material: Material
    back_material: Material

    @property
    def triangle_count(self) -> int:
        return len(self.faces)


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    meshes: tuple[Mesh, ...]
    positions: np.ndarray = field(repr=False)  # every mesh, concatenated in scene order
    normals: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)  # global vertex indices
    face_object: np.ndarray = field(repr=False)  # (M,) object index of each triangle

    @property
    def triangle_count(self) -> int:
        return len(self.faces)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.positions.min(axis=0), self.positions.max(axis=0)


# -- the shapes (object space) -------------------------------------------------


def _from_pyvista(poly) -> tuple[np.ndarray, np.ndarray]:
    poly = poly.triangulate()
    faces = np.asarray(poly.faces).reshape(-1, 4)[:, 1:]
    return np.asarray(poly.points, np.float64), faces.astype(np.int64)


def _sphere(n: int):
    """pyvista's `Sphere` (VTK's vtkSphereSource, theta = phi resolution n), point for
    point and face for face, without importing VTK (that import costs a first frame
    more than the whole render): the poles, then the meridians (one more when the
    360° do not add up exactly in floating point, as VTK does), points rounded to
    float32 as VTK stores them."""
    T = P = max(n, 3)
    end_deg = T * (360.0 / T)
    d_theta = (end_deg * (np.pi / 180.0)) / T
    d_phi = (180.0 * (np.pi / 180.0)) / (P - 1)
    meridians = T + 1 if abs(end_deg) < 360.0 else T
    theta = np.arange(meridians) * d_theta
    phi = np.arange(1, P - 1) * d_phi
    r = np.sin(phi)[None, :]
    ring = np.stack([r * np.cos(theta)[:, None], r * np.sin(theta)[:, None],
                     np.broadcast_to(np.cos(phi)[None, :], (meridians, P - 2))], -1).reshape(-1, 3)
    p = np.concatenate([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], ring]).astype(np.float32).astype(np.float64)
    k = P - 2  # points per meridian
    base = k * meridians
    i = np.arange(T)[:, None]
    nxt = (k * (i + 1)) % base
    north = np.concatenate([k * i + 2, nxt + 2, np.zeros_like(i)], 1)
    south = np.concatenate([k * i + k + 1, np.ones_like(i), nxt + k + 1], 1)
    j = np.arange(k - 1)[None, :]
    p0 = k * i + j + 2
    p2 = (k * (i + 1) + j) % base + 3
    bands = np.stack([np.stack([p0, p0 + 1, p2], -1), np.stack([p0, p2, p2 - 1], -1)], 2).reshape(-1, 3)
    return p, np.concatenate([north, south, bands]).astype(np.int64)


def _cube(n: int):
    import pyvista as pv

    return _from_pyvista(pv.Box(bounds=(-1, 1, -1, 1, -1, 1), level=max(n, 1) - 1, quads=True))


def _plane(n: int):
    import pyvista as pv

    return _from_pyvista(pv.Plane(center=(0, 0, 0), direction=(0, 1, 0), i_size=2, j_size=2,
                                  i_resolution=max(n, 1), j_resolution=max(n, 1)))


def _cylinder(n: int):
    import pyvista as pv

    return _from_pyvista(pv.Cylinder(center=(0, 0, 0), direction=(0, 1, 0), radius=1.0, height=2.0,
                                     resolution=max(n, 3), capping=True))


def _cone(n: int):
    import pyvista as pv

    return _from_pyvista(pv.Cone(center=(0, 0, 0), direction=(0, 1, 0), height=2.0, radius=1.0,
                                 resolution=max(n, 3), capping=True))


def _torus(n: int):
    import pyvista as pv

    # ParametricTorus lies in the xy plane around z; u_res segments around the
    # ring, v_res around the tube (the grid closes on itself, hence the +1).
    t = pv.ParametricTorus(ringradius=1.0, crosssectionradius=0.25,
                           u_res=max(n, 3) + 1, v_res=max(n // 2, 3) + 1, w_res=1)
    p, f = _from_pyvista(t)
    return p[:, [0, 2, 1]] * [1, 1, -1], f  # rotate into the xz plane (−90° about x)


@functools.cache
def teapot_patches() -> tuple[np.ndarray, np.ndarray]:
    """Newell's control points (306, 3) in y-up coordinates and patches (32, 16)."""
    data = json.loads((Path(__file__).parent / "data" / "utah_teapot.json").read_text())
    cp = np.asarray(data["vertices"], np.float64)
    cp = np.stack([cp[:, 0], cp[:, 2], -cp[:, 1]], axis=1)  # z-up → y-up: −90° about x
    return cp, np.asarray(data["patches"], np.int64)


def _bernstein(t: np.ndarray) -> np.ndarray:
    s = 1.0 - t
    return np.stack([s ** 3, 3 * t * s ** 2, 3 * t ** 2 * s, t ** 3], axis=-1)


def _teapot(n: int):
    """Each bicubic patch evaluated on an (n+1)² grid, two triangles per cell;
    coincident points along patch seams are merged so normals average across them."""
    cp, patches = teapot_patches()
    t = np.linspace(0.0, 1.0, n + 1)
    b = _bernstein(t)  # (n+1, 4)
    g = cp[patches].reshape(-1, 4, 4, 3)  # (32, 4, 4, 3)
    pts = np.einsum("ui,vj,pijk->puvk", b, b, g).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    quad = np.stack([a, a + n + 1, a + n + 2, a + 1], axis=1)
    base = (np.arange(len(patches)) * (n + 1) ** 2)[:, None, None]
    quads = (quad[None] + base).reshape(-1, 4)
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    # Newell's patches run clockwise seen from outside: flip to counter-clockwise.
    faces = faces[:, ::-1]
    return _merge_points(pts, faces, tol=1e-9)


SHAPES = {"sphere": _sphere, "cube": _cube, "plane": _plane, "cylinder": _cylinder,
          "cone": _cone, "torus": _torus, "teapot": _teapot}


def _merge_points(p: np.ndarray, f: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    key = np.round(p / tol).astype(np.int64)
    first, inverse = _unique_rows(key)
    return p[first], inverse[f]


# -- mesh files ----------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def _read_mesh_cached(path: str, mtime: float):
    import logging
    import warnings

    import pyvista as pv

    # A file that is no mesh makes VTK log and warn; turn that into one error.
    logging.getLogger().disabled, was = True, logging.getLogger().disabled
    try:
        with pv.vtk_verbosity("off"), warnings.catch_warnings():
            warnings.simplefilter("error")
            mesh = pv.read(path)
    except Warning as w:
        raise ValueError(str(w).split("\n")[0]) from None
    finally:
        logging.getLogger().disabled = was
    if hasattr(mesh, "combine"):  # a MultiBlock (e.g. an OBJ with groups)
        mesh = mesh.combine()
    surf = mesh.extract_surface(algorithm="dataset_surface") if not isinstance(mesh, pv.PolyData) else mesh
    poly = surf.triangulate()
    faces = np.asarray(poly.faces).reshape(-1, 4)[:, 1:] if poly.n_cells else np.zeros((0, 3), int)
    normals = poly.point_data.get("Normals")
    if normals is None:
        normals = poly.point_data.get("normals")
    return (np.asarray(poly.points, np.float64), faces.astype(np.int64),
            None if normals is None else np.asarray(normals, np.float64))


@functools.lru_cache(maxsize=32)
def _read_ply_stl_cached(path: str, mtime: float):
    from . import meshfiles

    return meshfiles.read(Path(path))


def read_mesh_file(path: Path, *, key: str = "", scene_file: Path | None = None):
    """(positions, faces, normals or None) of a mesh file; SceneError if it is not one
    (PLY and STL through `scenes.meshfiles`, which never trusts a header)."""
    path = Path(path)
    try:
        if path.suffix.lower() == ".obj":  # scenes.obj: errors name the OBJ's own file and line
            from .obj import read_obj

            try:
                m = read_obj(path)
            except SceneError as e:  # a bare OBJ says it as is; a scene file at its key, with the OBJ's line
                if scene_file is None or Path(scene_file).resolve() == path.resolve():
                    raise
                where = f"{e.file}:{e.line}: " if e.line is not None else f"{e.file}: "
                raise SceneError(where + e.problem, file=scene_file, key=key, allowed=e.allowed) from None
            p, f, n = m.positions, m.faces, m.normals
        elif path.suffix.lower() in (".ply", ".stl"):
            try:
                p, f, n = _read_ply_stl_cached(str(path), path.stat().st_mtime)
            except SceneError as e:  # said for the file; re-said at the scene's key
                raise SceneError(e.problem, file=scene_file or path, key=key, allowed=e.allowed) from None
        else:
            p, f, n = _read_mesh_cached(str(path), path.stat().st_mtime)
    except SceneError:
        raise
    except Exception as e:  # the readers raise anything from ValueError to vtk errors
        raise SceneError(f'"{path.name}" could not be read as a mesh ({type(e).__name__}: {e})',
                         file=scene_file, key=key, allowed="an OBJ, PLY or STL mesh") from None
    if len(f) == 0 or len(p) == 0:
        raise SceneError(f'"{path.name}" has no triangles', file=scene_file, key=key,
                         allowed="a mesh with at least one face")
    if not np.all(np.isfinite(p)) or (n is not None and not np.all(np.isfinite(n))):
        what = "vertex positions" if not np.all(np.isfinite(p)) else "normals"
        raise SceneError(f'mesh file "{path.name}": its {what} include NaN or infinity', file=scene_file,
                         key=key, allowed="finite vertex positions and normals")
    if f.min() < 0 or f.max() >= len(p):  # the readers pass such indices through unchecked
        bad = int(f.max()) if f.max() >= len(p) else int(f.min())
        raise SceneError(f'"{path.name}" has a face with vertex index {bad}, outside its {len(p)} vertices',
                         file=scene_file, key=key, allowed=f"faces indexing vertices 0 .. {len(p) - 1}")
    return p, f, n


def _inline(obj: Object):
    p = np.asarray(obj.vertices, np.float64)
    tris = [(poly[0], poly[k], poly[k + 1]) for poly in obj.faces for k in range(1, len(poly) - 1)]
    return p, np.asarray(tris, np.int64)


# -- normals -------------------------------------------------------------------


def smooth_normals(p: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Averages of the faces around each (merged) vertex, each weighted by its angle
    at the vertex (Thürmer & Wüthrich 1998), so that how a quad was split into two
    triangles does not tilt the normal: a cube's corner gets (±1, ±1, ±1)/√3."""
    p, f = _merge_points(p, f, tol=1e-9)
    fu, w = _unit(face_normals(p, f)), corner_angles(p, f)
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, f[:, k], w[:, k, None] * fu)
    # Where faces cancel (the two sides of a flat, zero-thickness part), one face's normal.
    any_face = np.zeros_like(p)
    any_face[f.ravel()] = np.repeat(fu, 3, axis=0)
    n = np.where(np.linalg.norm(n, axis=1, keepdims=True) < 1e-9, any_face, n)
    return p, _unit(n), f


def faceted_normals(p: np.ndarray, f: np.ndarray):
    """One normal per face: every face gets vertices of its own."""
    fn = _unit(face_normals(p, f))
    return p[f].reshape(-1, 3), np.repeat(fn, 3, axis=0), np.arange(3 * len(f)).reshape(-1, 3)


def crease_normals(p: np.ndarray, f: np.ndarray, angle_deg: float):
    """Smooth within a crease angle, split across sharper edges (vertices are
    duplicated where the normal changes, as the lecture describes for sharp edges).

    For each corner (face, vertex), the normal averages the faces around that vertex
    whose normal is within `angle_deg` of the corner's face, weighted by their angles
    at the vertex as in `smooth_normals`."""
    p, f = _merge_points(p, f, tol=1e-9)
    fu = _unit(face_normals(p, f))
    cos_max = np.cos(np.radians(angle_deg))
    corner_vertex = f.ravel()
    corner_face = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(corner_vertex, kind="stable")
    cv, cf = corner_vertex[order], corner_face[order]
    ca = corner_angles(p, f).ravel()[order]
    starts = np.flatnonzero(np.r_[True, cv[1:] != cv[:-1]])
    counts = np.diff(np.r_[starts, len(cv)])
    out = np.zeros((len(cv), 3))
    # Group vertices by valence so each group is one dense array operation.
    for valence in np.unique(counts):
        s = starts[counts == valence]
        idx = s[:, None] + np.arange(valence)[None]  # (G, valence) corners around a vertex
        faces_g = cf[idx]
        u = fu[faces_g]  # (G, v, 3)
        close = np.einsum("gik,gjk->gij", u, u) >= cos_max - 1e-12  # (G, v, v)
        out[idx] = np.einsum("gij,gjk->gik", close.astype(float), fu[faces_g] * ca[idx][..., None])
    out = np.where(np.linalg.norm(out, axis=1, keepdims=True) < 1e-9, fu[cf], out)  # faces cancel: its own
    normals_sorted = _unit(out)
    normals = np.empty_like(normals_sorted)
    normals[order] = normals_sorted
    # One vertex per distinct (position, normal) pair.
    key = np.concatenate([corner_vertex[:, None].astype(float), np.round(normals * 1e9)], axis=1)
    first, inverse = _unique_rows(key)
    return p[corner_vertex[first]], normals[first], inverse.reshape(-1, 3)


def _make_normals(p, f, mode, file_normals):
    if mode == "file":
        if file_normals is not None and len(file_normals) == len(p):
            return p, _unit(file_normals), f
        mode = "smooth"
    if mode == "smooth":
        return smooth_normals(p, f)
    if mode == "faceted":
        return faceted_normals(p, f)
    return crease_normals(p, f, float(mode))


def _drop_degenerate(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Faces with a repeated vertex or (relative to the object's size) no area."""
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    size = np.ptp(p, axis=0).max() if len(p) else 0.0
    area2 = np.linalg.norm(face_normals(p, f), axis=1)
    return f[~repeated & (area2 > 1e-12 * size * size)]


# -- the scene -------------------------------------------------------------------


def object_mesh(obj: Object, *, scene_file: Path | None = None, key: str = "") -> tuple:
    """(positions, normals, faces) of one object in object space."""
    file_normals = None
    if obj.shape == "mesh" and obj.file is not None:
        p, f, file_normals = read_mesh_file(obj.file, key=f"{key}.file", scene_file=scene_file)
        if obj.group is not None:  # one usemtl group of an OBJ (materials = "file")
            from .obj import group_faces, read_obj

            f = group_faces(read_obj(obj.file), obj.group)
    elif obj.shape == "mesh":
        p, f = _inline(obj)
    else:
        p, f = SHAPES[obj.shape](obj.tessellation)
    mode = obj.normals if obj.normals is not None else (
        "file" if obj.shape == "mesh" and obj.file is not None else NATURAL_NORMALS[obj.shape])
    keep = _drop_degenerate(p, f)
    # Vertices no face uses (those of dropped faces, stray ones in a file) would be
    # left with a zero normal and widen the bounds: keep only the used ones.
    mark = np.zeros(len(p), bool)
    mark[keep.ravel()] = True
    used = np.flatnonzero(mark)  # np.unique(keep), without sorting
    remap = np.full(len(p), -1)
    remap[used] = np.arange(len(used))
    p, keep = p[used], remap[keep]
    if file_normals is not None and len(file_normals) == len(remap):
        file_normals = file_normals[used]
    if len(keep) == 0:
        what = f'mesh file "{obj.file.name}" ' if obj.file is not None else ""
        raise SceneError(f"{what}has no triangles with any area", file=scene_file, key=key or obj.name,
                         allowed="a mesh with at least one non-degenerate triangle")
    return _make_normals(p, keep, mode, file_normals)


def to_world(obj: Object, p: np.ndarray, n: np.ndarray, f: np.ndarray):
    m = obj.world_from_object()
    p_world = p @ m[:3, :3].T + m[:3, 3]
    normal_from_object = np.linalg.inv(m[:3, :3]).T
    n_world = _unit(n @ normal_from_object.T)
    if np.linalg.slogdet(m[:3, :3])[0] < 0:  # a mirror turns counter-clockwise into clockwise (the
        #                                       sign from slogdet: a determinant can underflow to −0)
        f = f[:, ::-1]
    return p_world, n_world, f


def build(scene: Scene) -> SceneGeometry:
    """Every object's triangles in world space, in scene order (cached by the scene's
    content and the size and time of its mesh files: an edited file is read again)."""
    return _build(scene, _file_stamps(scene))


def _file_stamps(scene: Scene) -> tuple:
    stamps = []
    for obj in scene.objects:
        if obj.file is not None:
            try:
                st = Path(obj.file).stat()
                stamps.append((str(obj.file), st.st_mtime_ns, st.st_size))
            except OSError:
                stamps.append((str(obj.file), None, None))  # object_mesh says what is wrong
    return tuple(stamps)


@functools.lru_cache(maxsize=16)
def _build(scene: Scene, stamps: tuple) -> SceneGeometry:
    meshes = []
    for i, obj in enumerate(scene.objects):
        p, n, f = object_mesh(obj, scene_file=scene.path, key=f"objects[{i}]")
        p, n, f = to_world(obj, p, n, f)
        if not np.all(np.abs(p) <= COORD_MAX):  # NaN fails too
            raise SceneError(f"its vertices in world space are not finite in single precision "
                             f"(|coordinate| up to {np.nanmax(np.abs(p)):.3g})", file=scene.path,
                             key=f"objects[{i}]", allowed=f"world coordinates of at most {COORD_MAX:.0e} in size: "
                             "lower the scale or translate")
        meshes.append(Mesh(p, n, np.ascontiguousarray(f, dtype=np.int32), i, obj,
                           scene.material_of(obj), scene.back_material_of(obj)))
    offsets = np.cumsum([0] + [len(m.positions) for m in meshes])
    return SceneGeometry(
        meshes=tuple(meshes),
        positions=np.concatenate([m.positions for m in meshes]),
        normals=np.concatenate([m.normals for m in meshes]),
        faces=np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]).astype(np.int32),
        face_object=np.concatenate([np.full(len(m.faces), m.index, np.int32) for m in meshes]),
    )
