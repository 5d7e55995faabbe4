"""Wavefront OBJ + MTL (scenes/obj.py): each feature with a small file written here,
the MTL → OpenGL material table, bad input → exit 2 with file:line, the scene a bare
OBJ becomes, and `scene-from` giving the same render."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scenes
from scenes import obj as O
from scenes.geometry import build

QUAD_MTL = "newmtl red\nKd 0.8 0.1 0.1\nnewmtl blue\nKd 0.1 0.1 0.8\n"


def write(folder: Path, name: str, text: str, newline: str = "\n") -> Path:
    p = folder / name
    p.write_bytes(text.replace("\n", newline).encode())
    return p


def mesh(folder: Path, text: str, name: str = "m.obj", **kw) -> O.ObjMesh:
    return O.read_obj(write(folder, name, text, **kw))


def triangles(m: O.ObjMesh) -> np.ndarray:
    """Each triangle as its 3 positions (T, 3, 3): independent of how vertices are numbered."""
    return m.positions[m.faces]


SQUARE_V = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


# -- statements ------------------------------------------------------------------


def test_the_four_corner_forms_give_the_same_triangles_and_vn_is_used(tmp_path):
    plain = mesh(tmp_path, SQUARE_V + "f 1 2 3\nf 1 3 4\n", "a.obj")
    vt = mesh(tmp_path, SQUARE_V + "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n", "b.obj")
    vn = mesh(tmp_path, SQUARE_V + "vn 0 0 1\nf 1//1 2//1 3//1\nf 1//1 3//1 4//1\n", "c.obj")
    full = mesh(tmp_path, SQUARE_V + "vt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf 1/1/1 3/1/1 4/1/1\n", "d.obj")
    for m in (vt, vn, full):
        assert np.array_equal(triangles(m), triangles(plain))
    assert plain.normals is None and vt.normals is None  # no vn, no s: the format's smooth normals
    for m in (vn, full):
        assert np.allclose(m.normals, [0, 0, 1])


def test_negative_indices_give_the_same_triangles_as_positive_ones(tmp_path):
    pos = mesh(tmp_path, SQUARE_V + "vn 0 0 1\nf 1//1 2//1 3//1\n" + SQUARE_V + "f 5//1 6//1 7//1 8//1\n", "p.obj")
    neg = mesh(tmp_path, SQUARE_V + "vn 0 0 1\nf -4//-1 -3//-1 -2//-1\n" + SQUARE_V + "f -4//-1 -3//-1 -2//-1 -1//-1\n", "n.obj")
    assert np.array_equal(triangles(neg), triangles(pos))
    assert len(pos.faces) == 3


def test_ngons_give_the_same_triangles_as_the_triangulated_file(tmp_path):
    hexagon = [(np.cos(a), np.sin(a), 0.0) for a in np.linspace(0, 2 * np.pi, 7)[:-1]]
    v = "".join(f"v {x} {y} {z}\n" for x, y, z in hexagon)
    ngon = mesh(tmp_path, v + "f 1 2 3 4 5 6\n" + SQUARE_V + "f 7 8 9 10\n", "ngon.obj")
    tris = mesh(tmp_path, v + "f 1 2 3\nf 1 3 4\nf 1 4 5\nf 1 5 6\n" + SQUARE_V + "f 7 8 9\nf 7 9 10\n", "tris.obj")
    assert np.array_equal(triangles(ngon), triangles(tris))  # convex: a fan from the first corner
    assert any("fanned" in s for s in ngon.said)


def test_a_non_convex_polygon_is_ear_clipped(tmp_path):
    # An L: fanning from corner 1 (the reflex corner's neighbour) would cover the notch.
    L = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    text = "".join(f"v {x} {y} 0\n" for x, y in L) + "f 3 4 5 6 1 2\n"
    m = mesh(tmp_path, text)
    t = triangles(m)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert len(t) == 4 and (n[:, 2] > 0).all()  # all counter-clockwise, as written
    assert np.isclose(np.abs(n[:, 2]).sum() / 2, 3.0)  # the L's area: nothing outside it
    centroids = t.mean(axis=1)
    assert not ((centroids[:, 0] > 1) & (centroids[:, 1] > 1)).any()  # nothing in the notch
    assert any("ear-clipped" in s for s in m.said)


def test_smoothing_groups_off_faceted_numbered_smooth_within_the_group(tmp_path):
    # Two triangles folded along the edge 1–3, as one smooth group, then as faceted.
    v = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
    smooth = mesh(tmp_path, v + "s 1\nf 1 2 3\nf 1 3 4\n", "s1.obj")
    assert len(smooth.positions) == 4  # the edge is shared
    n = smooth.normals[np.flatnonzero((smooth.positions == [0, 0, 0]).all(1))[0]]
    assert np.allclose(n, np.array([1, 0, 1]) / np.sqrt(2))  # between +z and +x
    off = mesh(tmp_path, v + "s off\nf 1 2 3\nf 1 3 4\n", "off.obj")
    assert len(off.positions) == 6 and np.allclose(np.abs(off.normals).sum(1), 1.0)  # one normal per face
    two = mesh(tmp_path, v + "s 1\nf 1 2 3\ns 2\nf 1 3 4\n", "s12.obj")
    assert len(two.positions) == 6  # different groups: split along the edge
    assert np.allclose(np.sort(np.abs(two.normals).sum(1)), 1.0)


def test_usemtl_groups_and_several_mtllibs(tmp_path):
    write(tmp_path, "a.mtl", "newmtl red\nKd 0.8 0.1 0.1\n")
    write(tmp_path, "b.mtl", "newmtl blue\nKd 0.1 0.1 0.8\n")
    m = mesh(tmp_path, "mtllib a.mtl\nmtllib b.mtl\n" + SQUARE_V + "f 1 2 3\ng part\no thing\nusemtl red\nf 1 3 4\n"
             "usemtl blue\nf 1 2 4\nusemtl red\nf 2 3 4\n")
    assert m.groups == ("", "red", "blue")
    assert m.face_group.tolist() == [0, 1, 2, 1]
    materials, _ = O.file_materials(m)
    assert materials["red"].values == {"diffuse": (0.8, 0.1, 0.1)}
    assert materials["blue"].values == {"diffuse": (0.1, 0.1, 0.8)}


def test_comments_tabs_trailing_spaces_crlf_and_continuations_read_as_the_plain_file(tmp_path):
    plain = mesh(tmp_path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", "plain.obj")
    wild = "# a comment\n\tv 0 0 0  \nv\t1 0 0 # inline\nv 1 \\\n 1 0\n\nv 0 1 0\t\n#\nf 1 2 \\\n3 4   \n"
    for i, nl in enumerate(("\n", "\r\n")):
        m = mesh(tmp_path, wild, f"wild{i}.obj", newline=nl)
        assert np.array_equal(triangles(m), triangles(plain))


def test_a_vertex_line_short_of_a_number_is_not_made_up_by_its_neighbour(tmp_path):
    p = write(tmp_path, "m.obj", "v 0 0 0 1\nv 1 0\nv 0 1 0\nf 1 2 3\n")  # 4 + 2 numbers: still 2 lines of 3
    with pytest.raises(scenes.SceneError) as e:
        O.read_obj(p)
    assert e.value.line == 2 and "a vertex has 2 numbers" in e.value.problem


def test_a_byte_order_mark_and_a_missing_last_newline_are_read(tmp_path):
    p = tmp_path / "bom.obj"
    p.write_bytes(b"\xef\xbb\xbf" + SQUARE_V.encode() + b"f 1 2 3")
    assert np.array_equal(O.read_obj(p).positions[O.read_obj(p).faces[0]], [[0, 0, 0], [1, 0, 0], [1, 1, 0]])


def test_faces_may_name_vertices_defined_after_them(tmp_path):
    m = mesh(tmp_path, "f 1 2 3\n" + SQUARE_V)
    assert np.array_equal(triangles(m), [[[0, 0, 0], [1, 0, 0], [1, 1, 0]]])


def test_a_continued_line_keeps_the_line_numbers_of_the_errors(tmp_path):
    p = write(tmp_path, "m.obj", "v 0 0 \\\n 0\nv 1 0 0\nv 1 1 0\n\nf 1 2 9\n")
    with pytest.raises(scenes.SceneError) as e:
        O.read_obj(p)
    assert e.value.line == 6 and e.value.file == p


@pytest.mark.parametrize("form", ["v", "v/vt", "v//vn", "v/vt/vn"])
def test_the_fast_and_the_slow_path_agree_on_a_bigger_file(tmp_path, form):
    """Random polygons (3–6 corners, relative and absolute indices, smoothing groups),
    read by the block-wise fast path, and again with a comment on every line, which
    sends every line down the line-by-line path."""
    rng = np.random.default_rng(len(form))
    p = rng.random((300, 3))
    lines = [f"v {x} {y} {z}" for x, y, z in p.tolist()]
    lines += ["vt 0.5 0.5"] * 10 + ["vn 0 0 1", "vn 0 1 0", "vn 1 0 0"]
    for i in range(400):
        if i % 97 == 0:
            lines.append(f"s {i % 3}")
        corners = []
        for v in rng.integers(1, 301, rng.integers(3, 7)):
            v = int(v) - 301 if rng.random() < 0.3 else int(v)  # -1 is the last vertex (300)
            vt, vn = int(rng.integers(1, 11)), int(rng.integers(1, 4))
            corners.append({"v": f"{v}", "v/vt": f"{v}/{vt}", "v//vn": f"{v}//{vn}", "v/vt/vn": f"{v}/{vt}/{vn}"}[form])
        lines.append("f " + " ".join(corners))
    clean = "\n".join(lines) + "\n"
    odd = "\n".join(line + "  # a comment" for line in lines) + "\n"
    O_block = O.BLOCK_BYTES
    try:
        O.BLOCK_BYTES = 1000  # many blocks, lines cut across them
        a = mesh(tmp_path, clean, "clean.obj")
        b = mesh(tmp_path, odd, "odd.obj")
    finally:
        O.BLOCK_BYTES = O_block
    assert len(a.faces) > 400
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.faces, b.faces)
    assert (a.normals is None) == (b.normals is None)
    if a.normals is not None:
        assert np.array_equal(a.normals, b.normals)
    assert np.isin(a.positions, p).all()


def test_unsupported_statements_are_noted_once_never_dropped_silently(tmp_path, cli_run):
    write(tmp_path, "m.mtl", "newmtl a\nKd 1 1 1\nmap_Kd tex.png\nbump b.png\nmap_Kd tex2.png\n")
    p = write(tmp_path, "m.obj", "mtllib m.mtl\n" + SQUARE_V + "vt 0 0\ncstype bezier\ncurv 0 1 1 2\n"
              "l 1 2\nl 2 3\nusemtl a\nf 1 2 3\n")
    from scenes.lint import lint

    scene = scenes.load(p)
    said = lint(scene)
    for word in ("`cstype`", "`curv`", "`l`", "`map_Kd`", "`bump`", "texture coordinates (vt)"):
        assert sum(word in s for s in said) == 1, (word, said)
    assert any("`l` (line elements) is not read: 2 line(s), first at line 9" in s for s in said)
    assert len(scene.objects) == 1
    code, _, err = cli_run("validate", p)
    assert code == 0 and err.count("warning: ") == len(said) and "`cstype`" in err  # on the terminal
    assert "`cstype`" in scene.source  # and in the scene's comments (scene-from)


def test_usemtl_groups_under_one_material_are_said(tmp_path):
    from scenes.lint import lint

    _two_group_obj(tmp_path)
    write(tmp_path, "s.toml", '[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n[[objects]]\nshape = "mesh"\nfile = "m.obj"\n')
    said = lint(scenes.load(tmp_path / "s.toml"))
    assert any("2 usemtl group(s), all drawn with one material" in s for s in said)


# -- MTL → the OpenGL material ----------------------------------------------------


def _mtl(tmp_path, body: str) -> O.MtlMaterial:
    materials, _ = O.read_mtl(write(tmp_path, "t.mtl", "newmtl t\n" + body))
    return materials["t"]


@pytest.mark.parametrize("body, values", [
    ("Ka 0.1 0.2 0.3\nKd 0.4 0.5 0.6\nKs 0.7 0.8 0.9\nNs 32\nKe 1 2 3\nd 0.5\n",
     {"ambient": (0.1, 0.2, 0.3), "diffuse": (0.4, 0.5, 0.6), "specular": (0.7, 0.8, 0.9), "shininess": 32.0,
      "emission": (1.0, 2.0, 3.0), "alpha": 0.5}),
    ("Kd 0.3\n", {"diffuse": (0.3, 0.3, 0.3)}),  # one number: grey
    ("Tr 0.25\n", {"alpha": 0.75}),
    ("d 0.4\nTr 0.9\n", {"alpha": 0.4}),  # d wins
    ("Ns 500\n", {"shininess": 128.0}),  # OpenGL's limit
    ("Kd 0.5 0.4 0.3\nKs 1 1 1\nillum 0\n", {"diffuse": (0.0, 0.0, 0.0), "specular": (0.0, 0.0, 0.0),
                                            "ambient": (0.0, 0.0, 0.0), "emission": (0.5, 0.4, 0.3)}),
    ("Kd 0.5 0.4 0.3\nKs 1 1 1\nillum 1\n", {"diffuse": (0.5, 0.4, 0.3), "specular": (0.0, 0.0, 0.0)}),
    ("Kd 0.5 0.4 0.3\nKs 1 1 1\nillum 2\n", {"diffuse": (0.5, 0.4, 0.3), "specular": (1.0, 1.0, 1.0)}),
    ("Kd 0.5 0.4 0.3\nKs 1 1 1\nillum 7\n", {"diffuse": (0.5, 0.4, 0.3), "specular": (1.0, 1.0, 1.0)}),
    ("Ni 1.5\nTf 1 1 1\n", {}),
])
def test_the_mtl_table_maps_as_documented(tmp_path, body, values):
    assert _mtl(tmp_path, body).values == values


# an MTL statement the model cannot follow → the note it gets
CANNOT_FOLLOW = {"Ns 500\n": "Ns 500 clamped to OpenGL's 128", "illum 7\n": "illum 7 approximated as illum 2",
                 "Ni 1.5\n": "Ni is not part of the model", "Tf 1 1 1\n": "Tf is not part of the model"}


@pytest.mark.parametrize("body, note", CANNOT_FOLLOW.items())
def test_what_the_model_cannot_follow_is_a_note(tmp_path, body, note):
    assert note in "; ".join(_mtl(tmp_path, body).notes)


def test_the_mtl_table_is_in_the_scene_format_document():
    doc = (Path(__file__).parents[1] / "docs" / "scene-format.md").read_text()
    for mtl, maps_to, _ in O.MTL_TABLE:
        assert f"`{mtl}`" in doc and maps_to in doc, mtl


# -- bad input: exit 2, file:line, what is allowed -----------------------------------


@pytest.mark.parametrize("obj, mtl, where, words", [
    ("mtllib m.mtl\n" + SQUARE_V + "usemtl green\nf 1 2 3\n", "newmtl red\n", "bad.obj:6", 'usemtl "green": no such material'),
    ("mtllib nowhere.mtl\n" + SQUARE_V + "f 1 2 3\n", None, "bad.obj:1", 'mtllib file "nowhere.mtl" not found'),
    (SQUARE_V + "f 1 2 5\n", None, "bad.obj:5", "vertex index 5 is outside the 4 vertices"),
    (SQUARE_V + "f 1 0 3\n", None, "bad.obj:5", "vertex index 0 (OBJ counts from 1)"),
    (SQUARE_V + "f 1 2 -5\n", None, "bad.obj:5", "vertex index -5 reaches before the first vertex"),
    (SQUARE_V + "vn 0 0 1\nf 1//1 2//2 3//1\n", None, "bad.obj:6", "normal index 2 is outside the 1 normals"),
    (SQUARE_V + "f 1/1 2/1 3/1\n", None, "bad.obj:5", "no texture index: the file defines no textures"),
    ("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", None, "bad.obj:2", "not finite"),
    ("v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n", None, "bad.obj:2", "not finite"),
    ("v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n", None, "bad.obj:2", "expected numbers"),
    (SQUARE_V + "f 1 2\n", None, "bad.obj:5", "a face with 2 corners"),
    (SQUARE_V + "f 1 2 99999999999\n", None, "bad.obj:5", "vertex index 99999999999 is too large"),
    ("f 1 2 3 # c\nf 1 2 99999999999\n" + SQUARE_V, None, "bad.obj:2", "vertex index 99999999999 is too large"),
    ("", None, "bad.obj", "has no triangles"),
    (SQUARE_V + "f 1/1 2//1 3\n", None, "bad.obj:5", "does not match the corners before it"),
    ("mtllib m.mtl\n" + SQUARE_V + "usemtl red\nf 1 2 3\n", "newmtl red\nKd 0.5 nan 0.5\n", "m.mtl:2", "Kd: nan is not a finite number"),
    ("mtllib m.mtl\n" + SQUARE_V + "usemtl red\nf 1 2 3\n", "newmtl red\nKd 0.5 -1 0.5\n", "m.mtl:2", "Kd -1 is negative"),
    ("mtllib m.mtl\n" + SQUARE_V + "usemtl red\nf 1 2 3\n", "newmtl red\nd 1.5\n", "m.mtl:2", "d 1.5 is out of range"),
])
def test_bad_input_is_exit_2_with_file_and_line(tmp_path, obj, mtl, where, words, cli_run):
    p = write(tmp_path, "bad.obj", obj)
    if mtl is not None:
        write(tmp_path, "m.mtl", mtl)
    where = f"{tmp_path}/{where}" + (":" if ":" in where else ": ")
    for verb in (["validate", p], ["render", p, "-o", tmp_path / "x.exr"]):
        code, _, err = cli_run(*verb)
        assert code == 2, err
        assert where in err and words in err, err
        assert "allowed:" in err and "Traceback" not in err
    assert not (tmp_path / "x.exr").exists()


def test_a_toml_scene_with_a_bad_obj_is_exit_2_with_the_obj_line(tmp_path, cli_run):
    write(tmp_path, "bad.obj", SQUARE_V + "f 1 2 7\n")
    write(tmp_path, "s.toml", '[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n[[objects]]\nshape = "mesh"\nfile = "bad.obj"\n')
    code, _, err = cli_run("validate", tmp_path / "s.toml")
    assert code == 2 and f"{tmp_path / 's.toml'}: objects[0].file: {tmp_path / 'bad.obj'}:5: face vertex index 7" in err


def test_materials_file_only_with_an_obj(tmp_path, cli_run):
    write(tmp_path, "s.toml", '[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n[[objects]]\nshape = "sphere"\nmaterials = "file"\n')
    code, _, err = cli_run("validate", tmp_path / "s.toml")
    assert code == 2 and "objects[0].materials" in err and ".obj" in err


# -- the scene of a bare OBJ ------------------------------------------------------------


def _two_group_obj(tmp_path, emissive=False) -> Path:
    write(tmp_path, "m.mtl", QUAD_MTL + ("newmtl lamp\nKd 0 0 0\nKe 10 10 10\n" if emissive else ""))
    text = ("mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\n"
            "usemtl red\nf 1 2 3 4\nusemtl blue\nf 5 6 7 8\n")
    if emissive:  # a small downward quad above
        text += "v -0.2 2 -0.2\nv 0.2 2 -0.2\nv 0.2 2 0.2\nv -0.2 2 0.2\nusemtl lamp\nf 9 10 11 12\n"
    return write(tmp_path, "m.obj", text)


def test_the_camera_frames_the_bounding_box_from_plus_z(tmp_path):
    s = scenes.load(_two_group_obj(tmp_path))
    geom = build(s)
    lo, hi = geom.bounds()
    cam = s.camera
    assert np.allclose(cam.target, (lo + hi) / 2) and cam.eye[2] > hi[2]
    assert np.allclose(cam.eye[:2], cam.target[:2]) and cam.up == (0.0, 1.0, 0.0)
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    clip = corners @ (cam.clip_from_eye() @ cam.eye_from_world()).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert (np.abs(ndc[:, :2]) <= 1).all() and (np.abs(ndc[:, 2]) < 1).all()  # all of the box in view
    assert np.abs(ndc[:, :2]).max() > 0.8  # and framed, not lost in the middle


def test_the_opening_comment_is_the_description(tmp_path):
    p = write(tmp_path, "m.obj", "# A red square,\n#  made by hand.\n" + SQUARE_V + "# not this\nf 1 2 3\n")
    assert scenes.load(p).description.startswith("A red square, made by hand. (m.obj as written")


def test_a_file_without_emitters_gets_the_documented_default_light(tmp_path):
    from scenes.model import OBJ_DEFAULT_LIGHT

    s = scenes.load(_two_group_obj(tmp_path))
    assert s.lights == (OBJ_DEFAULT_LIGHT,)
    assert "no material is emissive" in s.source


def test_usemtl_groups_become_objects_with_the_mtl_materials(tmp_path):
    s = scenes.load(_two_group_obj(tmp_path))
    assert [o.group for o in s.objects] == ["red", "blue"]
    assert [s.material_of(o).diffuse for o in s.objects] == [(0.8, 0.1, 0.1), (0.1, 0.1, 0.8)]
    geom = build(s)
    assert [m.triangle_count for m in geom.meshes] == [2, 2]
    assert geom.meshes[0].positions[:, 2].max() == 0 and geom.meshes[1].positions[:, 2].max() == -1


def test_an_emitter_becomes_an_area_light_and_a_local_only_stand_in(tmp_path):
    s = scenes.load(_two_group_obj(tmp_path, emissive=True))
    (light,) = s.lights
    assert light.local_only and light.spot_cutoff == 90.0 and light.spot_exponent == 1.0
    assert light.attenuation == (0.0, 0.0, 1.0)
    assert np.allclose(light.spot_direction, (0, -1, 0))  # the quad faces down
    assert np.allclose(light.position[:3], (0, 2, 0), atol=0.01) and light.position[1] < 2
    assert np.allclose(light.diffuse, 10 * 0.16 / np.pi)  # Ke · area / π: the same power
    assert s.materials["lamp"].emission == (10.0, 10.0, 10.0)  # the reference's area light


def test_the_cornell_box_stand_in_is_foley_rooms(tmp_path):
    cb = scenes.load(Path(scenes.__file__).parent / "suite" / "cornell-box.obj")
    foley = scenes.load(Path(scenes.__file__).parent / "suite" / "foley-room.toml")
    (a,), (b,) = cb.lights, foley.lights
    # the same power: foley-room's lamp is its measured spectrum (warm), the MTL's white, at
    # the same luminance Y (linear sRGB's Rec. 709 weights)
    Y = np.array([0.2126, 0.7152, 0.0722])
    assert np.dot(Y, a.diffuse) == pytest.approx(np.dot(Y, b.diffuse), rel=1e-3) and a.spot_direction == b.spot_direction
    assert np.dot(Y, cb.materials["lamp"].emission) == pytest.approx(np.dot(Y, foley.materials["lamp"].emission), rel=1e-3)
    assert {o.group for o in cb.objects} == {"white", "green", "red", "lamp"}


def test_a_toml_scene_around_the_obj_overrides_camera_lights_and_materials(tmp_path):
    _two_group_obj(tmp_path)
    write(tmp_path, "s.toml", '[camera]\neye = [0, 0, 9]\ntarget = [0, 0, 0]\n[[lights]]\nposition = [0, 0, 5]\n'
          '[materials.red]\ndiffuse = [0, 1, 0]\n[[objects]]\nshape = "mesh"\nfile = "m.obj"\nmaterials = "file"\n')
    s = scenes.load(tmp_path / "s.toml")
    assert s.camera.eye == (0.0, 0.0, 9.0) and s.lights[0].position == (0.0, 0.0, 5.0, 1.0)
    assert s.material_of(s.objects[0]).diffuse == (0.0, 1.0, 0.0)  # the scene's own "red" wins
    assert s.material_of(s.objects[1]).diffuse == (0.1, 0.1, 0.8)  # the MTL's "blue"


def test_scene_from_writes_a_scene_that_renders_identically_to_the_obj(tmp_path, cli_run):
    import phong
    import reference

    obj = _two_group_obj(tmp_path, emissive=True)
    out = tmp_path / "out" / "scene.toml"
    code, _, err = cli_run("scene-from", obj, "-o", out)
    assert code == 0, err
    text = out.read_text()
    assert 'file = "../m.obj"' in text and 'materials = "file"' in text and "# " in text
    a, b = scenes.load(obj), scenes.load(out)
    assert a.objects == b.objects and a.lights == b.lights and a.camera == b.camera and a.materials == b.materials
    for render in (lambda s: phong.render(s), lambda s: reference.render(s, spp=4, seed=3)):
        fa, fb = render(a), render(b)
        assert fa.rgb.max() > 0 and np.array_equal(fa.rgba, fb.rgba)
    code, _, err = cli_run("scene-from", obj, "-o", out)
    assert code == 2 and "exists" in err  # never over a file of yours without --force


def test_every_verb_takes_an_obj_and_folders_list_them(tmp_path, cli_run):
    from reports.compare import scene_paths

    obj = _two_group_obj(tmp_path)
    assert cli_run("validate", obj).code == 0
    code, _, err = cli_run("render", obj, "--renderer", "phong", "-o", tmp_path / "r.exr")
    assert code == 0 and (tmp_path / "r.exr").is_file(), err
    code, _, err = cli_run("export-mitsuba", obj, "-o", tmp_path / "x.xml")
    assert code == 0 and (tmp_path / "x.xml").is_file(), err
    assert scene_paths([str(tmp_path)]) == [obj]
    # An OBJ that a TOML in the folder uses as its mesh is not a scene of its own.
    write(tmp_path, "s.toml", '[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n[[objects]]\nshape = "mesh"\nfile = "m.obj"\n')
    assert scene_paths([str(tmp_path)]) == [tmp_path / "s.toml"]


def test_the_suite_has_the_cornell_box_obj_and_the_package_ships_it():
    names = [p.name for p in scenes.builtin_scenes()]
    assert "cornell-box.obj" in names and "foley-room.toml" in names
    pyproject = (Path(__file__).parents[1] / "pyproject.toml").read_text()
    assert '"suite/*.obj"' in pyproject and '"suite/*.mtl"' in pyproject
    s = scenes.load(Path(scenes.__file__).parent / "suite" / "cornell-box.obj")
    assert s.camera.width * s.camera.height <= 128 * 128  # no more than foley-room: the report stays fast


def test_a_report_page_keeps_the_obj_and_its_mtl_beside_its_scene_file(tmp_path):
    from reports.html import copy_mesh_files

    (tmp_path / "model").mkdir()
    scene = scenes.load(_two_group_obj(tmp_path / "model"))
    page = tmp_path / "page"
    page.mkdir()
    (page / "scene.toml").write_text(scene.source)  # what the page writes
    notes: list = []
    copy_mesh_files(scene, page, notes)
    assert not notes and (page / "m.obj").is_file() and (page / "m.mtl").is_file()
    again = scenes.load(page / "scene.toml")
    assert again.materials == scene.materials and len(again.objects) == len(scene.objects)


def test_check_takes_an_obj(tmp_path, cli_run):
    obj = _two_group_obj(tmp_path)
    code, _, err = cli_run("check", obj, "--baseline", tmp_path / "base", "--update")
    assert code == 0, err
    assert (tmp_path / "base" / "m.phong.exr").is_file() and (tmp_path / "base" / "m.reference.exr").is_file()
