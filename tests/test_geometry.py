"""Geometry: the triangles both renderers draw.

Shape dimensions against the format's definitions, outward unit normals, the
three normal modes, the teapot's exact triangle count, mesh files, inline
polygons, degenerate triangles, and the modelling transform against
glTranslate · glRotate · glScale composed by hand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scenes
from scenes import geometry
from scenes.geometry import NATURAL_NORMALS, build, face_normals, object_mesh, teapot_patches
from scenes.model import Object, rotation

BUILT_IN = ("sphere", "cube", "plane", "cylinder", "cone", "torus", "teapot")
CLOSED = ("sphere", "cube", "cylinder", "cone", "torus")


def shape(name: str, n: int = 16, normals=None, **kw):
    """(positions, normals, faces) of a built-in shape in object space."""
    return object_mesh(Object(shape=name, tessellation=n, normals=normals, **kw))


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def signed_volume(p, f) -> float:
    """Σ p0 · (p1 × p2) / 6: positive when a closed surface's faces are counter-clockwise seen from outside."""
    return float(np.einsum("ij,ij->i", p[f[:, 0]], np.cross(p[f[:, 1]], p[f[:, 2]])).sum() / 6.0)


def corner_agreement(p, n, f) -> np.ndarray:
    """(M, 3) cosines between each face's geometric normal and its corners' normals."""
    return np.einsum("ij,ikj->ik", unit(face_normals(p, f)), n[f])


MINIMAL = '[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\n'


def scene_of(*objects: str, tmp_path: Path | None = None) -> scenes.Scene:
    text = MINIMAL + "".join(f"\n[[objects]]\n{o}\n" for o in objects)
    if tmp_path is None:
        return scenes.parse(text)
    (tmp_path / "scene.toml").write_text(text)
    return scenes.load(tmp_path / "scene.toml")


# -- dimensions of the built-in shapes ---------------------------------------------


def test_sphere_has_radius_1():
    p, n, f = shape("sphere", 32)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(p.min(0)[2], -1.0, atol=1e-6)  # the poles lie on ±z
    np.testing.assert_allclose(p.max(0)[2], 1.0, atol=1e-6)


def test_cube_spans_minus_1_to_1():
    for n in (1, 3):
        p, _, f = shape("cube", n)
        np.testing.assert_allclose(p.min(0), -1.0)
        np.testing.assert_allclose(p.max(0), 1.0)
        np.testing.assert_allclose(np.abs(p).max(1), 1.0)  # every point on the surface
        assert signed_volume(p, f) == pytest.approx(8.0)


def test_plane_is_the_square_at_y_0_facing_plus_y():
    p, n, f = shape("plane", 4)
    np.testing.assert_array_equal(p[:, 1], 0.0)
    np.testing.assert_allclose(p.min(0)[[0, 2]], -1.0)
    np.testing.assert_allclose(p.max(0)[[0, 2]], 1.0)
    np.testing.assert_allclose(unit(face_normals(p, f)), np.tile([0.0, 1.0, 0.0], (len(f), 1)), atol=1e-12)
    np.testing.assert_allclose(n, np.tile([0.0, 1.0, 0.0], (len(n), 1)), atol=1e-12)
    assert np.abs(face_normals(p, f)[:, 1]).sum() / 2 == pytest.approx(4.0)  # area 2 × 2


def test_cylinder_has_radius_1_from_y_minus_1_to_1():
    p, _, f = shape("cylinder", 32)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 2]), 1.0, atol=1e-6)
    assert set(np.round(p[:, 1], 9)) == {-1.0, 1.0}
    assert signed_volume(p, f) == pytest.approx(32 * np.sin(2 * np.pi / 32), rel=1e-6)  # the inscribed prism


def test_cone_has_radius_1_base_at_y_minus_1_apex_at_y_1():
    p, _, f = shape("cone", 32)
    base, apex = p[p[:, 1] < 0], p[p[:, 1] > 0]
    np.testing.assert_allclose(base[:, 1], -1.0, atol=1e-9)
    np.testing.assert_allclose(np.hypot(base[:, 0], base[:, 2]), 1.0, atol=1e-6)
    np.testing.assert_allclose(apex, np.tile([0.0, 1.0, 0.0], (len(apex), 1)), atol=1e-9)
    assert signed_volume(p, f) == pytest.approx(32 * np.sin(2 * np.pi / 32) / 3, rel=1e-6)


def test_torus_radii_1_and_a_quarter_in_xz():
    p, n, f = shape("torus", 32)
    ring = np.hypot(p[:, 0], p[:, 2])
    np.testing.assert_allclose((ring - 1.0) ** 2 + p[:, 1] ** 2, 0.25 ** 2, rtol=1e-5)
    np.testing.assert_allclose(p.max(0), [1.25, 0.25, 1.25], rtol=1e-5)
    np.testing.assert_allclose(p.min(0), [-1.25, -0.25, -1.25], rtol=1e-5)
    centre = p.copy()
    centre[:, 1] = 0.0
    centre = unit(centre)  # nearest point of the ring, radius 1
    outward = unit(p - centre)
    assert np.einsum("ij,ij->i", n, outward).min() > np.cos(np.radians(5))


def test_teapot_rests_on_y_0_with_y_up_and_spout_to_plus_x():
    p, n, f = shape("teapot", 8)
    lo, hi = p.min(0), p.max(0)
    assert lo[1] == pytest.approx(0.0, abs=1e-12) and hi[1] == pytest.approx(3.15)
    np.testing.assert_allclose([lo[2], hi[2]], [-2.0, 2.0])  # the body's radius, symmetric in z
    tip, handle = p[np.argmax(p[:, 0])], p[np.argmin(p[:, 0])]
    assert tip[0] > 3.4 and tip[1] > 2.0  # the spout's tip, high on +x
    assert handle[0] == pytest.approx(-3.0) and 1.0 < handle[1] < 3.0  # the handle on −x
    top = np.argmax(p[:, 1])
    np.testing.assert_allclose(p[top, [0, 2]], 0.0, atol=1e-12)  # the lid's knob, on the y axis
    assert n[top] @ [0, 1, 0] > 0.99
    bottom = np.flatnonzero((p[:, 1] < 1e-9) & (np.hypot(p[:, 0], p[:, 2]) < 1e-9))
    assert len(bottom) == 1 and n[bottom[0]] @ [0, -1, 0] > 0.99


def test_teapot_control_points_are_newells():
    cp, patches = teapot_patches()
    assert cp.shape == (306, 3) and patches.shape == (32, 16)
    assert patches.min() == 0 and patches.max() == 305


# -- tessellation: what `tessellation = n` makes ------------------------------------


@pytest.mark.parametrize("n", [4, 8, 32])
def test_triangle_counts_of_the_built_in_shapes(n):
    counts = {name: len(shape(name, n)[2]) for name in BUILT_IN if name != "teapot"}
    assert counts == {
        "sphere": 2 * n * (n - 2),  # n meridians, n parallels with the poles
        "cube": 6 * 2 * n * n,  # n × n quads a side
        "plane": 2 * n * n,
        "cylinder": 2 * n + 2 * (n - 2),  # n side quads, two n-gons fanned
        "cone": n + (n - 2),
        "torus": 2 * n * max(n // 2, 3),  # n around the ring, n/2 around the tube
    }


def test_low_tessellations_are_clamped_to_the_least_a_shape_needs():
    assert len(shape("sphere", 1)[2]) == len(shape("sphere", 3)[2]) == 2 * 3 * 1
    assert len(shape("cylinder", 1)[2]) == 2 * 3 + 2
    assert len(shape("torus", 2)[2]) == 2 * 3 * 3


def _collapsed_patch_edges() -> int:
    """Boundary rows of Newell's patches whose 4 control points coincide (the poles of
    the lid and the bottom): each turns one triangle per cell of that row into a point."""
    cp, patches = teapot_patches()
    g = cp[patches].reshape(32, 4, 4, 3)
    rows = [g[:, 0, :], g[:, 3, :], g[:, :, 0], g[:, :, 3]]
    return sum(int(np.all(np.ptp(r, axis=1) < 1e-12, axis=-1).sum()) for r in rows)


@pytest.mark.parametrize("n", [2, 3, 5, 16])
def test_teapot_triangle_count(n):
    """32 patches × n × n cells × 2 triangles, less the degenerate ones at the poles."""
    edges = _collapsed_patch_edges()
    assert edges == 8  # four lid patches and four bottom patches meet at a pole
    p, _, f = shape("teapot", n)
    assert len(f) == 2 * n * n * 32 - edges * n


def test_teapot_tessellation_1():
    # one cell a patch: besides the 8 at the poles, 4 more triangles have no area
    assert len(shape("teapot", 1)[2]) == 2 * 32 - 12


# -- normals: unit, outward, the three modes ----------------------------------------


@pytest.mark.parametrize("name", BUILT_IN)
@pytest.mark.parametrize("n", [1, 2, 3, 8])
def test_normals_are_unit_and_every_vertex_is_used(name, n):
    for mode in (None, "smooth", "faceted", 45.0):
        p, nrm, f = shape(name, n, normals=mode)
        np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-12)
        assert np.array_equal(np.unique(f), np.arange(len(p))), f"{name}: unused vertices"
        assert f.min() >= 0 and f.max() < len(p) and len(nrm) == len(p)


@pytest.mark.parametrize("name", CLOSED)
def test_closed_shapes_face_outward(name):
    p, n, f = shape(name, 16)
    assert signed_volume(p, f) > 0
    assert corner_agreement(p, n, f).min() > 0  # vertex normals on the side the face faces
    centroid = p[f].mean(1)
    if name != "torus":  # convex: every face looks away from the centre
        assert np.einsum("ij,ij->i", face_normals(p, f), centroid).min() > 0


def test_teapot_faces_outward():
    for n in (8, 16):
        p, nrm, f = shape("teapot", n)
        assert signed_volume(p, f) > 20.0
        c = corner_agreement(p, nrm, f)
        assert (c.sum(1) > 0).all()
        # Only where the handle's lower end meets the body, merged into one smooth
        # vertex, do corner normals point to the other side.
        odd = p[f][c < 0]
        np.testing.assert_allclose(odd, np.tile([-2.0, 0.9, 0.0], (len(odd), 1)), atol=1e-6)


@pytest.mark.parametrize("name", BUILT_IN)
def test_faceted_gives_one_normal_per_face(name):
    p, n, f = shape(name, 6, normals="faceted")
    assert len(p) == 3 * len(f)
    fn = unit(face_normals(p, f))
    for k in range(3):
        np.testing.assert_allclose(n[f[:, k]], fn, atol=1e-12)


def test_cube_crease_splits_corners():
    p, n, f = shape("cube", 1, normals=30.0)
    assert len(p) == 24 and len(np.unique(np.c_[p, n].round(9), axis=0)) == 24
    assert len(np.unique(p.round(9), axis=0)) == 8
    np.testing.assert_allclose(np.abs(n).max(1), 1.0)  # each one axis-aligned
    np.testing.assert_allclose(corner_agreement(p, n, f), 1.0)


def test_cube_smooth_shares_corners():
    p, n, f = shape("cube", 1, normals="smooth")
    assert len(p) == 8
    np.testing.assert_allclose(n, p / np.sqrt(3.0))


def test_crease_angle_at_the_limits():
    assert len(shape("cube", 1, normals=91.0)[0]) == 8  # 90° edges now smooth
    assert len(shape("cube", 2, normals=0.0)[0]) == 6 * 9  # coplanar faces still share vertices


def test_natural_normals():
    assert NATURAL_NORMALS == {"sphere": "smooth", "torus": "smooth", "teapot": "smooth", "cube": "faceted",
                               "plane": "faceted", "cylinder": 60.0, "cone": 60.0, "mesh": 30.0}
    # cylinder: smooth around, flat caps, 4n vertices (two rims on the side, two on the caps)
    p, n, f = shape("cylinder", 32)
    assert len(p) == 4 * 32
    side = np.abs(n[:, 1]) < 1e-9
    assert side.sum() == 2 * 32
    np.testing.assert_allclose(n[side], unit(p[side] * [1, 0, 1]), atol=1e-6)  # pyvista: float32 points
    np.testing.assert_allclose(n[~side][:, 1], np.sign(p[~side][:, 1]))
    # cube: faceted, three vertices of its own per triangle, six distinct normals
    p, n, f = shape("cube", 1)
    assert len(p) == 36 and len(np.unique(n.round(9), axis=0)) == 6


def test_sphere_smooth_normals_are_radial():
    p, n, f = shape("sphere", 32)
    assert np.einsum("ij,ij->i", n, p).min() > np.cos(np.radians(1.0))


# -- inline meshes: fans, degenerate triangles --------------------------------------


def test_inline_polygons_are_fanned_from_their_first_vertex():
    pent = [[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 6)[:-1]]
    o = Object(shape="mesh", vertices=tuple(map(tuple, pent)), faces=((0, 1, 2, 3, 4),), normals="faceted")
    p, n, f = object_mesh(o)
    got = p[f]
    want = np.asarray(pent)[[[0, 1, 2], [0, 2, 3], [0, 3, 4]]]
    np.testing.assert_allclose(got, want)
    np.testing.assert_allclose(n, np.tile([0.0, 0.0, 1.0], (9, 1)), atol=1e-12)


def test_degenerate_triangles_are_removed_and_orientation_kept():
    vs = ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (3, 0, 0), (4, 0, 0))
    fs = ((0, 1, 2), (0, 1, 1), (4, 5, 6), (0, 2, 3), (2, 2, 2))  # 2nd: repeated; 3rd: collinear
    for mode in ("smooth", "faceted", 30.0):
        p, n, f = object_mesh(Object(shape="mesh", vertices=vs, faces=fs, normals=mode))
        assert len(f) == 2
        np.testing.assert_allclose(unit(face_normals(p, f)), [[0, 0, 1]] * 2, atol=1e-12)
        np.testing.assert_allclose(n, np.tile([0.0, 0.0, 1.0], (len(n), 1)), atol=1e-12)
        assert p[:, 0].max() == 1.0  # the collinear points are gone with their triangle


def test_degeneracy_is_relative_to_the_object_size():
    tiny = ((0, 0, 0), (1e-4, 0, 0), (0, 1e-4, 0))
    assert len(object_mesh(Object(shape="mesh", vertices=tiny, faces=((0, 1, 2),)))[2]) == 1
    sliver = ((0, 0, 0), (1, 0, 0), (0.5, 1e-14, 0), (0, 1, 0))
    assert len(object_mesh(Object(shape="mesh", vertices=sliver, faces=((0, 1, 2), (0, 1, 3))))[2]) == 1


def test_inline_mesh_default_normals_crease_at_30_degrees():
    # a roof: two faces at 90° are split under the default 30° and smooth under 100°
    vs = ((0, 0, 0), (1, 0, 0), (1, 1, 1), (0, 1, 1), (1, 2, 0), (0, 2, 0))
    fs = ((0, 1, 2, 3), (3, 2, 4, 5))
    assert len(object_mesh(Object(shape="mesh", vertices=vs, faces=fs))[0]) == 8
    assert len(object_mesh(Object(shape="mesh", vertices=vs, faces=fs, normals=100.0))[0]) == 6


# -- mesh files ----------------------------------------------------------------------


def _sphere_file(folder: Path, suffix: str, *, normals: str | None) -> tuple[Path, object]:
    """A pyvista sphere written as OBJ/PLY/STL, with its own (deliberately
    non-radial) normals, or none."""
    import pyvista as pv

    s = pv.Sphere(radius=1.0, theta_resolution=12, phi_resolution=12)
    s = pv.PolyData(np.asarray(s.points), np.asarray(s.faces))  # no arrays
    if normals == "own":
        s.point_data["Normals"] = unit(np.asarray(s.points) + [0.0, 0.0, 0.5]).astype(np.float32)
        s.point_data.active_normals_name = "Normals"  # what VTK's writers write as normals
    path = folder / f"ball-{normals}{suffix}"
    s.save(path, recompute_normals=False) if suffix in (".ply", ".stl") else s.save(path)
    return path, s


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_mesh_file_normals_are_used_as_given(tmp_path, suffix):
    path, s = _sphere_file(tmp_path, suffix, normals="own")
    p, n, f = object_mesh(Object(shape="mesh", file=path))
    assert len(p) == s.n_points and len(f) == s.n_cells
    want = unit(p + [0.0, 0.0, 0.5])
    np.testing.assert_allclose(n, want, atol=1e-6)


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl"])
def test_mesh_file_without_normals_gets_smooth_ones(tmp_path, suffix):
    path, s = _sphere_file(tmp_path, suffix, normals=None)
    assert geometry.read_mesh_file(path)[2] is None
    p, n, f = object_mesh(Object(shape="mesh", file=path))
    assert len(p) == s.n_points and len(f) == s.n_cells
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-6)
    assert np.einsum("ij,ij->i", n, p).min() > np.cos(np.radians(5))  # smooth: close to radial
    assert corner_agreement(p, n, f).min() > 0 and signed_volume(p, f) > 0


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_mesh_file_normals_overridden_when_asked(tmp_path, suffix):
    path, _ = _sphere_file(tmp_path, suffix, normals="own")
    p, n, f = object_mesh(Object(shape="mesh", file=path, normals="faceted"))
    assert len(p) == 3 * len(f)
    np.testing.assert_allclose(n[f[:, 0]], unit(face_normals(p, f)), atol=1e-6)
    p, n, f = object_mesh(Object(shape="mesh", file=path, normals="smooth"))
    assert np.einsum("ij,ij->i", n, p).min() > np.cos(np.radians(5))


def test_mesh_file_through_a_scene(tmp_path):
    path, s = _sphere_file(tmp_path, ".stl", normals=None)
    scene = scene_of(f'shape = "mesh"\nfile = "{path.name}"\ntranslate = [0, 2, 0]\nscale = 0.5', tmp_path=tmp_path)
    geom = build(scene)
    lo, hi = geom.bounds()
    file_points = np.asarray(s.points)
    np.testing.assert_allclose(lo, 0.5 * file_points.min(0) + [0, 2, 0], atol=1e-6)
    np.testing.assert_allclose(hi, 0.5 * file_points.max(0) + [0, 2, 0], atol=1e-6)
    assert geom.triangle_count == s.n_cells


# -- the modelling transform ------------------------------------------------------------


def T(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def S(x, y, z):
    return np.diag([x, y, z, 1.0])


RZ90 = np.array([[0.0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])  # glRotatef(90, 0, 0, 1)
RX90 = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # glRotatef(90, 1, 0, 0)


def test_rotation_is_glrotatef():
    np.testing.assert_allclose(rotation(90, (0, 0, 1)), RZ90, atol=1e-15)
    np.testing.assert_allclose(rotation(90, (2, 0, 0)), RX90, atol=1e-15)  # the axis is normalized
    from scipy.spatial.transform import Rotation

    axis = np.array([1.0, -2.0, 0.5])
    want = Rotation.from_rotvec(np.radians(37.0) * axis / np.linalg.norm(axis)).as_matrix()
    np.testing.assert_allclose(rotation(37.0, axis)[:3, :3], want, atol=1e-12)


def test_world_from_object_is_t_r1_r2_s():
    o = Object(shape="sphere", translate=(1, 2, 3), rotate=((90, 0, 0, 1), (90, 1, 0, 0)), scale=(2, 3, 4))
    np.testing.assert_allclose(o.world_from_object(), T(1, 2, 3) @ RZ90 @ RX90 @ S(2, 3, 4), atol=1e-15)


def test_a_point_is_scaled_first_then_rotated_in_reverse_order_then_translated():
    scene = scene_of('shape = "mesh"\nvertices = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nfaces = [[0, 1, 2]]\n'
                     'normals = "faceted"\ntranslate = [10, 20, 30]\n'
                     'rotate = [[90, 0, 0, 1], [90, 1, 0, 0]]\nscale = [2, 3, 4]')
    (mesh,) = build(scene).meshes
    # (1,0,0) → S (2,0,0) → Rx (2,0,0) → Rz (0,2,0) → T (10,22,30)
    # (0,1,0) → S (0,3,0) → Rx (0,0,3) → Rz (0,0,3) → T (10,20,33)
    # (0,0,1) → S (0,0,4) → Rx (0,−4,0) → Rz (4,0,0) → T (14,20,30)
    np.testing.assert_allclose(mesh.positions[mesh.faces[0]], [[10, 22, 30], [10, 20, 33], [14, 20, 30]],
                               atol=1e-12)


def test_mirrored_scale_keeps_counter_clockwise_front():
    tri = 'shape = "mesh"\nvertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\nfaces = [[0, 1, 2]]\nnormals = "faceted"\n'
    for s in ("[-1, 1, 1]", "[1, -1, 1]", "[-1, -1, -1]", "[1, 1, -2]"):
        (mesh,) = build(scene_of(tri + f"scale = {s}")).meshes
        p, n, f = mesh.positions, mesh.normals, mesh.faces
        np.testing.assert_allclose(corner_agreement(p, n, f), 1.0, atol=1e-12)
    (mesh,) = build(scene_of(tri + "scale = [-1, 1, 1]")).meshes
    np.testing.assert_allclose(mesh.normals, [[0, 0, 1]] * 3, atol=1e-12)  # the front still faces +z
    for s in ("[-1, 1, 1]", "[2, -3, 0.5]"):
        (mesh,) = build(scene_of(f'shape = "sphere"\ntessellation = 12\nscale = {s}')).meshes
        assert signed_volume(mesh.positions, mesh.faces) > 0
        assert corner_agreement(mesh.positions, mesh.normals, mesh.faces).min() > 0


def test_normals_use_the_inverse_transpose_under_non_uniform_scale():
    tilted = ('shape = "mesh"\nvertices = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nfaces = [[0, 1, 2]]\n'
              'normals = "faceted"\nscale = [3, 1, 0.25]\nrotate = [[30, 1, 1, 0]]')
    (mesh,) = build(scene_of(tilted)).meshes
    p, n, f = mesh.positions, mesh.normals, mesh.faces
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    edges = np.stack([p[f[0, 1]] - p[f[0, 0]], p[f[0, 2]] - p[f[0, 0]]])
    np.testing.assert_allclose(edges @ n[0], 0.0, atol=1e-12)  # still perpendicular to the surface
    # an ellipsoid: smooth normals follow its gradient (x/a², y/b², z/c²)
    (mesh,) = build(scene_of('shape = "sphere"\nscale = [2, 1, 0.5]')).meshes
    p, n = mesh.positions, mesh.normals
    grad = unit(p / np.array([2.0, 1.0, 0.5]) ** 2)
    assert np.einsum("ij,ij->i", n, grad).min() > np.cos(np.radians(2))
    naive = unit(p / np.array([2.0, 1.0, 0.5]))  # what M·n (not its inverse transpose) would give
    assert np.einsum("ij,ij->i", naive, grad).min() < np.cos(np.radians(10))


# -- the whole scene ---------------------------------------------------------------------


def test_build_concatenates_in_scene_order(tmp_path):
    text = (MINIMAL + '\n[materials.red]\ndiffuse = [1, 0, 0]\nback = "blue"\n[materials.blue]\n'
            '\n[[objects]]\nshape = "cube"\ntessellation = 1\nmaterial = "red"\n'
            '\n[[objects]]\nshape = "plane"\ntessellation = 2\ntranslate = [0, -1, 0]\nscale = 5\n')
    s = scenes.parse(text)
    geom = build(s)
    assert build(s) is geom  # cached per scene
    cube, plane = geom.meshes
    assert (cube.index, plane.index) == (0, 1) and cube.obj is s.objects[0]
    assert cube.material is s.materials["red"] and cube.back_material is s.materials["blue"]
    assert plane.material is scenes.DEFAULT_MATERIAL
    assert cube.faces.dtype == np.int32 and geom.faces.dtype == np.int32
    assert geom.triangle_count == 12 + 8 == len(geom.face_object)
    np.testing.assert_array_equal(geom.face_object, [0] * 12 + [1] * 8)
    np.testing.assert_array_equal(geom.faces[12:], plane.faces + len(cube.positions))
    np.testing.assert_array_equal(geom.positions[geom.faces], np.concatenate([cube.positions[cube.faces],
                                                                               plane.positions[plane.faces]]))
    lo, hi = geom.bounds()
    np.testing.assert_allclose(lo, [-5, -1, -5])
    np.testing.assert_allclose(hi, [5, 1, 5])
