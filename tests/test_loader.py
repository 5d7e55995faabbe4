"""The scene loader: OpenGL's defaults for every key left out, and a clear
`SceneError` (file, key path, what is allowed) for every kind of bad input.

The defaults are written out here as numbers, from the table in
`docs/lighting-model.md` §1 and OpenGL 2.1 tables 6.9–6.11, not read back from
`scenes.model`: a default changed there by mistake must fail here.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

import scenes
from scenes import DEFAULT_MATERIAL, SceneError
from scenes.loader import with_value
from scenes.model import Sweep

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
MINIMAL = (SCENES / "minimal.toml").read_text()


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def load(tmp_path: Path, text: str, name: str = "scene.toml") -> scenes.Scene:
    return scenes.load(write(tmp_path, text, name))


def bad(tmp_path: Path, text: str, key: str, *, says: str = "", allows: str = "") -> SceneError:
    """Load `text` from a file, expect a SceneError at `key` that names the file
    and says what is allowed; return it for further checks."""
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        scenes.load(path)
    e = info.value
    assert e.key == key, e.message()
    assert e.file == path
    msg = e.message()
    assert str(path) in msg and str(e) == msg
    assert e.allowed or e.problem == "is required", f"no 'allowed' in: {msg}"
    assert "\n" not in msg, "the message is one paragraph"
    if says:
        assert says in msg, msg
    if allows:
        assert allows in e.allowed, msg
    return e


def with_lines(*lines: str, before: str = "") -> str:
    """MINIMAL with extra top-level keys `before` the tables and extra `lines` after."""
    return before + MINIMAL + "\n".join(lines) + "\n"


def camera(**keys: str) -> str:
    """MINIMAL's camera with keys replaced or added (values as TOML text)."""
    cam = {"eye": "[0.0, 0.0, 5.0]", "target": "[0.0, 0.0, 0.0]", **keys}
    body = "\n".join(f"{k} = {v}" for k, v in cam.items())
    return f'[camera]\n{body}\n\n[[objects]]\nshape = "sphere"\n'


def light(**keys: str) -> str:
    body = "\n".join(f"{k} = {v}" for k, v in keys.items())
    return MINIMAL + f"\n[[lights]]\n{body}\n"


def material(**keys: str) -> str:
    body = "\n".join(f"{k} = {v}" for k, v in keys.items())
    return MINIMAL.replace('shape = "sphere"', 'shape = "sphere"\nmaterial = "m"') + f"\n[materials.m]\n{body}\n"


def obj(**keys: str) -> str:
    body = "\n".join(f"{k} = {v}" for k, v in keys.items())
    return camera().replace('shape = "sphere"\n', "") + body + "\n"


# -- defaults: OpenGL's, for every key left out -----------------------------------


def test_minimal_scene_takes_every_default(tmp_path):
    s = load(tmp_path, MINIMAL, "my-scene.toml")
    assert s.name == "my-scene"  # the file's stem
    assert s.description == ""
    assert s.path == tmp_path / "my-scene.toml"
    assert s.source == MINIMAL
    assert s.lights == () and s.materials == {} and s.sweeps == ()

    c = s.camera
    assert c.eye == (0.0, 0.0, 5.0) and c.target == (0.0, 0.0, 0.0)
    assert c.up == (0.0, 1.0, 0.0)
    assert c.fov == 40.0
    assert c.resolution == (320, 240) and (c.width, c.height) == (320, 240)
    assert c.near == 0.1 and c.far == 100.0
    assert c.background == (0.0, 0.0, 0.0)


def test_light_model_defaults(tmp_path):
    lm = load(tmp_path, MINIMAL).light_model
    assert lm.ambient == (0.2, 0.2, 0.2)  # GL_LIGHT_MODEL_AMBIENT
    assert lm.local_viewer is False and lm.two_side is False
    assert lm.separate_specular is False  # GL_SINGLE_COLOR
    assert lm.specular == "blinn"  # n·h, as fixed-function OpenGL


def test_declared_light_defaults(tmp_path):
    """A declared light shines: diffuse and specular 1 (GL_LIGHT0's defaults)."""
    s = load(tmp_path, MINIMAL + "\n[[lights]]\n")
    (lt,) = s.lights
    assert lt.position == (0.0, 0.0, 1.0, 0.0)  # directional, from +z
    assert lt.directional and not lt.spot and not lt.attenuated
    assert lt.space == "world"
    assert lt.ambient == (0.0, 0.0, 0.0)
    assert lt.diffuse == (1.0, 1.0, 1.0)
    assert lt.specular == (1.0, 1.0, 1.0)
    assert lt.attenuation == (1.0, 0.0, 0.0)  # kc, kl, kq: no fall-off
    assert lt.spot_direction == (0.0, 0.0, -1.0)
    assert lt.spot_exponent == 0.0
    assert lt.spot_cutoff == 180.0
    assert lt.radius == 0.0


def test_every_declared_light_shines_not_only_light0(tmp_path):
    s = load(tmp_path, MINIMAL + "\n[[lights]]\n" * 8)
    assert len(s.lights) == 8
    assert all(lt.diffuse == (1.0, 1.0, 1.0) and lt.specular == (1.0, 1.0, 1.0) for lt in s.lights)


def test_declared_material_defaults(tmp_path):
    s = load(tmp_path, material())
    m = s.materials["m"]
    assert m.name == "m"
    assert m.ambient == (0.2, 0.2, 0.2)
    assert m.diffuse == (0.8, 0.8, 0.8)
    assert m.specular == (0.0, 0.0, 0.0)
    assert m.emission == (0.0, 0.0, 0.0)
    assert m.shininess == 0.0
    assert m.alpha == 1.0 and not m.transparent and not m.emissive
    assert m.back is None
    assert s.material_of(s.objects[0]) is m
    assert s.back_material_of(s.objects[0]) is m  # back faces: itself


def test_object_without_material_gets_opengl_default_material(tmp_path):
    s = load(tmp_path, MINIMAL)
    o = s.objects[0]
    assert o.material is None
    m = s.material_of(o)
    assert m is DEFAULT_MATERIAL and s.back_material_of(o) is DEFAULT_MATERIAL
    assert (m.ambient, m.diffuse, m.specular, m.emission, m.shininess, m.alpha) == (
        (0.2, 0.2, 0.2), (0.8, 0.8, 0.8), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 1.0)


def test_object_defaults(tmp_path):
    s = load(tmp_path, MINIMAL)
    o = s.objects[0]
    assert o.shape == "sphere"
    assert o.translate == (0.0, 0.0, 0.0)
    assert o.rotate == ()
    assert o.scale == (1.0, 1.0, 1.0)
    assert o.tessellation == 32
    assert o.normals is None and o.normal_mode == "smooth"
    assert o.shading is None and s.shading_of(o) == "smooth"
    assert o.cast_shadows is True
    assert o.file is None and o.vertices is None and o.faces is None
    assert o.name == "objects[0]"
    np.testing.assert_array_equal(o.world_from_object(), np.eye(4))


def test_render_and_reference_defaults(tmp_path):
    s = load(tmp_path, MINIMAL)
    r = s.render
    assert (r.shading, r.shadows, r.shadow_map_size, r.shadow_bias, r.shadow_slope_bias,
            r.shadow_pcf, r.supersampling, r.cull) == ("smooth", "none", 1024, 0.0005, 1.0, 1, 1, "none")
    ref = s.reference
    assert (ref.spp, ref.max_depth, ref.bsdf, ref.seed, ref.target_error, ref.time_budget) == (
        256, -1, "physical", 0, None, None)


def test_parse_without_file(tmp_path):
    s = scenes.parse(MINIMAL)
    assert s.name == "scene" and s.path is None
    assert scenes.parse(MINIMAL, name="given").name == "given"
    assert scenes.parse('name = "named"\n' + MINIMAL, name="given").name == "named"


def test_short_forms(tmp_path):
    """Three numbers for a position mean w = 1; one number scales all axes; one
    rotation step may be written without the outer brackets."""
    s = load(tmp_path, light(position="[1.0, 2.0, 3.0]").replace(
        'shape = "sphere"', 'shape = "sphere"\nscale = 2.0\nrotate = [90.0, 0.0, 1.0, 0.0]'))
    assert s.lights[0].position == (1.0, 2.0, 3.0, 1.0) and not s.lights[0].directional
    assert s.objects[0].scale == (2.0, 2.0, 2.0)
    assert s.objects[0].rotate == ((90.0, 0.0, 1.0, 0.0),)


def test_homogeneous_position_is_divided_out(tmp_path):
    s = load(tmp_path, light(position="[2.0, 4.0, 6.0, 2.0]"))
    assert s.lights[0].position == (1.0, 2.0, 3.0, 1.0)


def test_integers_are_accepted_for_numbers(tmp_path):
    s = load(tmp_path, camera(fov="30", eye="[0, 0, 5]"))
    assert s.camera.fov == 30.0 and isinstance(s.camera.fov, float)
    assert s.camera.eye == (0.0, 0.0, 5.0)


def test_boundaries_are_allowed(tmp_path):
    s = load(tmp_path, light(spot_exponent="128", spot_cutoff="90", position="[0, 0, 1, 1]"))
    assert s.lights[0].spot and s.lights[0].spot_cutoff == 90.0
    for cutoff in ("0", "180"):
        assert load(tmp_path, light(spot_cutoff=cutoff)).lights[0].spot_cutoff == float(cutoff)
    for sh in ("0", "128"):
        assert load(tmp_path, material(shininess=sh)).materials["m"].shininess == float(sh)
    assert load(tmp_path, camera(resolution="[1, 16384]")).camera.resolution == (1, 16384)


# -- the format page's own example ------------------------------------------------

# The big TOML block of the format's original contract, verbatim except for one line
# marked NOTE: its `back = "blue"` names a material the block never defines.
FORMAT_EXAMPLE = '''\
name = "teapot-flat"          # default: the file's stem
description = "Flat shading at four tessellations."   # shown in reports

[camera]                      # required
eye = [0.0, 1.0, 4.0]         # required
target = [0.0, 0.5, 0.0]      # required
up = [0.0, 1.0, 0.0]
fov = 40.0                    # vertical field of view in degrees (gluPerspective's fovy)
resolution = [320, 240]       # width, height in pixels
near = 0.1                    # clip planes of the local model
far = 100.0
background = [0.0, 0.0, 0.0]  # linear RGB of a pixel that sees nothing, in both renderers

[light_model]                 # glLightModel
ambient = [0.2, 0.2, 0.2]     # GL_LIGHT_MODEL_AMBIENT
local_viewer = false          # GL_LIGHT_MODEL_LOCAL_VIEWER
two_side = false              # GL_LIGHT_MODEL_TWO_SIDE
separate_specular = false     # GL_SEPARATE_SPECULAR_COLOR
specular = "blinn"            # "blinn": n·h, as fixed-function OpenGL; "phong": r·v, as the lecture writes it

[[lights]]                    # 0 to 8 of them (GL_LIGHT0 .. GL_LIGHT7)
position = [2.0, 4.0, 3.0, 1.0]  # as glLightfv(GL_POSITION): w = 0 directional (xyz points towards the light), w = 1 positional; 3 numbers mean w = 1
space = "world"               # "world", or "camera": fixed to the camera (a headlight)
ambient = [0.0, 0.0, 0.0]
diffuse = [1.0, 1.0, 1.0]
specular = [1.0, 1.0, 1.0]
attenuation = [1.0, 0.0, 0.0] # constant, linear, quadratic (positional lights)
spot_direction = [0.0, 0.0, -1.0]
spot_exponent = 0.0           # 0 .. 128
spot_cutoff = 180.0           # 0 .. 90, or 180 (not a spot light)
radius = 0.0                  # reference only: > 0 makes a spherical area light of the same power

[materials.red]               # glMaterial; any number of named materials
ambient = [0.2, 0.0, 0.0]
diffuse = [0.8, 0.0, 0.0]
specular = [0.0, 0.0, 0.0]
shininess = 0.0               # 0 .. 128
emission = [0.0, 0.0, 0.0]
alpha = 1.0                   # below 1: transparent (blended in the local model, an opacity mask in the reference)
back = "blue"                 # material of back faces under two-sided lighting; default: itself

[materials.blue]              # NOTE: added here, so that `back = "blue"` names a material

[[objects]]                   # at least one
shape = "sphere"              # sphere | cube | plane | cylinder | cone | torus | teapot | mesh
material = "red"              # default: OpenGL's default material
translate = [0.0, 0.0, 0.0]
rotate = [[90.0, 1.0, 0.0, 0.0]]  # glRotatef(angle, x, y, z) steps, applied in order
scale = 1.0                   # one number or three
tessellation = 32             # subdivisions of a built-in shape
normals = "smooth"            # "smooth": averaged vertex normals; "faceted": one per face; or a crease angle in degrees;
                              # a mesh file's own normals are used as given unless this is set
shading = "smooth"            # overrides [render].shading for this object
cast_shadows = true

[[objects]]
shape = "mesh"
file = "meshes/bunny.ply"     # OBJ, PLY or STL, relative to this scene file
# or inline, for walls and boxes:
# vertices = [[0,0,0], [1,0,0], [1,1,0]]
# faces = [[0,1,2]]           # counter-clockwise seen from the front; polygons are fanned from their first vertex

[render]                      # the local model; command-line options override
shading = "smooth"            # "flat" (GL_FLAT) | "smooth" (GL_SMOOTH, Gouraud) | "phong" (per pixel)
shadows = "none"              # "none" | "map"
shadow_map_size = 1024
shadow_bias = 0.0005          # constant bias, in light-space depth [0,1]
shadow_slope_bias = 1.0       # slope-scaled bias factor (glPolygonOffset factor)
shadow_pcf = 1                # percentage-closer filter width in texels; 1 = none
supersampling = 1             # n × n samples per pixel
cull = "none"                 # "none" | "back" | "front"

[reference]                   # the path tracer; command-line options override
spp = 256                     # samples per pixel; or stop earlier at a target error, below
max_depth = -1                # -1: unbounded (Russian roulette); 2: direct light only
bsdf = "physical"             # "physical" (energy-normalized) | "gl" (matches the local model under direct light)
seed = 0
'''


def _bunny(folder: Path) -> Path:
    import pyvista as pv

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "bunny.ply"
    pv.Sphere(theta_resolution=8, phi_resolution=8).save(path)
    return path


def test_format_example_parses_as_written(tmp_path):
    bunny = _bunny(tmp_path / "meshes")
    s = load(tmp_path, FORMAT_EXAMPLE)
    assert s.name == "teapot-flat" and s.description == "Flat shading at four tessellations."
    c = s.camera
    assert (c.eye, c.target, c.up, c.fov, c.resolution, c.near, c.far, c.background) == (
        (0.0, 1.0, 4.0), (0.0, 0.5, 0.0), (0.0, 1.0, 0.0), 40.0, (320, 240), 0.1, 100.0, (0.0, 0.0, 0.0))
    lm = s.light_model
    assert (lm.ambient, lm.local_viewer, lm.two_side, lm.separate_specular, lm.specular) == (
        (0.2, 0.2, 0.2), False, False, False, "blinn")
    (lt,) = s.lights
    assert lt.position == (2.0, 4.0, 3.0, 1.0) and lt.space == "world"
    assert (lt.ambient, lt.diffuse, lt.specular, lt.attenuation) == (
        (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0), (1.0, 0.0, 0.0))
    assert (lt.spot_direction, lt.spot_exponent, lt.spot_cutoff, lt.radius) == ((0.0, 0.0, -1.0), 0.0, 180.0, 0.0)
    red = s.materials["red"]
    assert (red.ambient, red.diffuse, red.specular, red.shininess, red.emission, red.alpha, red.back) == (
        (0.2, 0.0, 0.0), (0.8, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), 1.0, "blue")
    sphere, mesh = s.objects
    assert s.material_of(sphere) is red and s.back_material_of(sphere) is s.materials["blue"]
    assert (sphere.shape, sphere.translate, sphere.rotate, sphere.scale, sphere.tessellation, sphere.normals,
            sphere.shading, sphere.cast_shadows) == (
        "sphere", (0.0, 0.0, 0.0), ((90.0, 1.0, 0.0, 0.0),), (1.0, 1.0, 1.0), 32, "smooth", "smooth", True)
    assert mesh.shape == "mesh" and mesh.file == bunny.resolve()
    assert mesh.normal_mode == "file" and s.material_of(mesh) is DEFAULT_MATERIAL
    r = s.render
    assert (r.shading, r.shadows, r.shadow_map_size, r.shadow_bias, r.shadow_slope_bias, r.shadow_pcf,
            r.supersampling, r.cull) == ("smooth", "none", 1024, 0.0005, 1.0, 1, 1, "none")
    ref = s.reference
    assert (ref.spp, ref.max_depth, ref.bsdf, ref.seed) == (256, -1, "physical", 0)

    from scenes.geometry import build

    geom = build(s)
    assert len(geom.meshes) == 2 and geom.triangle_count > 0


def test_format_example_inline_mesh_variant(tmp_path):
    text = FORMAT_EXAMPLE.replace('file = "meshes/bunny.ply"', "").replace("# vertices", "vertices").replace(
        "# faces", "faces")
    s = load(tmp_path, text)
    mesh = s.objects[1]
    assert mesh.file is None
    assert mesh.vertices == ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0))
    assert mesh.faces == ((0, 1, 2),)


def test_every_enumerated_value_is_accepted(tmp_path):
    for shape in ("sphere", "cube", "plane", "cylinder", "cone", "torus", "teapot"):
        assert load(tmp_path, obj(shape=f'"{shape}"')).objects[0].shape == shape
    for sh in ("flat", "smooth", "phong"):
        assert load(tmp_path, with_lines("[render]", f'shading = "{sh}"')).render.shading == sh
    for v in ("none", "back", "front"):
        assert load(tmp_path, with_lines("[render]", f'cull = "{v}"')).render.cull == v
    for v in ("physical", "gl"):
        assert load(tmp_path, with_lines("[reference]", f'bsdf = "{v}"')).reference.bsdf == v
    for v in ('"smooth"', '"faceted"', "45.0", "0", "180"):
        assert load(tmp_path, obj(shape='"cube"', normals=v)).objects[0].normals == (
            v.strip('"') if v.startswith('"') else float(v))
    assert load(tmp_path, light(space='"camera"')).lights[0].space == "camera"
    assert load(tmp_path, with_lines("[light_model]", 'specular = "phong"')).light_model.specular == "phong"


# -- bad input: each class its own test ---------------------------------------------


def test_toml_syntax_error_names_the_line(tmp_path):
    text = MINIMAL + "\n[render]\nshading = \n"  # line 9
    e = bad(tmp_path, text, "", says="TOML syntax error")
    assert e.line == 9
    assert f"scene.toml:9:" in e.message()


def test_toml_duplicate_table_is_a_syntax_error(tmp_path):
    e = bad(tmp_path, MINIMAL + "[camera]\nfov = 30\n", "", says="TOML syntax error")
    assert e.line == 7


def test_file_not_found_and_not_text(tmp_path):
    with pytest.raises(SceneError, match="not found") as info:
        scenes.load(tmp_path / "nowhere.toml")
    assert info.value.file == tmp_path / "nowhere.toml"
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(SceneError, match="not UTF-8"):
        scenes.load(tmp_path / "binary.toml")
    with pytest.raises(SceneError, match="folder"):
        scenes.load(tmp_path)


def test_unknown_top_level_key_suggests_the_right_one(tmp_path):
    e = bad(tmp_path, 'nmae = "x"\n' + MINIMAL, "nmae", says='did you mean "name"', allows="camera")


def test_misspelt_light_key_suggests_the_right_one(tmp_path):
    e = bad(tmp_path, light(difuse="[1.0, 1.0, 1.0]"), "lights[0].difuse", says='did you mean "diffuse"')
    assert "diffuse" in e.allowed and "spot_cutoff" in e.allowed


@pytest.mark.parametrize("table, key, near", [
    ("camera", "fvo", "fov"), ("light_model", "two_sided", "two_side"), ("render", "shadow", "shadows"),
    ("reference", "sp", "spp"),
])
def test_misspelt_table_keys(tmp_path, table, key, near):
    text = camera(fvo="40") if table == "camera" else with_lines(f"[{table}]", f"{key} = 1")
    bad(tmp_path, text, f"{table}.{key}", says=f'did you mean "{near}"')


def test_misspelt_material_and_object_keys(tmp_path):
    bad(tmp_path, material(shinyness="10"), "materials.m.shinyness", says='did you mean "shininess"')
    bad(tmp_path, obj(shape='"sphere"', tesselation="8"), "objects[0].tesselation",
        says='did you mean "tessellation"')


def test_unknown_key_without_a_near_match(tmp_path):
    e = bad(tmp_path, light(colour_temperature="6500"), "lights[0].colour_temperature")
    assert "did you mean" not in e.message()


def test_misspelt_choice_suggests_the_right_one(tmp_path):
    bad(tmp_path, obj(shape='"sphre"'), "objects[0].shape", says='did you mean "sphere"', allows='"teapot"')
    bad(tmp_path, with_lines("[render]", 'shading = "gourad"'), "render.shading", allows='"flat"')
    bad(tmp_path, obj(shape='"cube"', normals='"facetted"'), "objects[0].normals",
        says='did you mean "faceted"')


@pytest.mark.parametrize("text, key", [
    (camera(fov='"wide"'), "camera.fov"),
    (camera(eye='"origin"'), "camera.eye"),
    (camera(eye='[0.0, "a", 5.0]'), "camera.eye[1]"),
    (camera(fov="true"), "camera.fov"),
    (with_lines("[light_model]", "two_side = 1"), "light_model.two_side"),
    (with_lines("[light_model]", 'local_viewer = "yes"'), "light_model.local_viewer"),
    (light(spot_cutoff='"wide"'), "lights[0].spot_cutoff"),
    (light(space="1"), "lights[0].space"),
    (material(back="3"), "materials.m.back"),
    (obj(shape='"sphere"', tessellation="3.5"), "objects[0].tessellation"),
    (obj(shape='"sphere"', cast_shadows='"no"'), "objects[0].cast_shadows"),
    (obj(shape='"sphere"', material="1"), "objects[0].material"),
    (obj(shape="1"), "objects[0].shape"),
    (with_lines("[render]", "shadow_map_size = 1024.0"), "render.shadow_map_size"),
    (with_lines("[reference]", "spp = true"), "reference.spp"),
    (with_lines(before="name = 3\n"), "name"),
    (with_lines(before="description = [1]\n"), "description"),
    (with_lines(before="lights = 3\n"), "lights"),
    (with_lines(before="materials = 3\n"), "materials"),
    ("camera = 3\n", "camera"),
    ('objects = "sphere"\n[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\n', "objects"),
    (camera(resolution="[320.5, 240]"), "camera.resolution[0]"),
    (camera(resolution='"320x240"'), "camera.resolution"),
])
def test_wrong_types(tmp_path, text, key):
    e = bad(tmp_path, text, key)
    assert "expected" in e.problem or "is not" in e.problem or "unknown" in e.problem


@pytest.mark.parametrize("text, key, n", [
    (camera(eye="[0.0, 5.0]"), "camera.eye", 2),
    (camera(up="[0.0, 1.0, 0.0, 0.0]"), "camera.up", 4),
    (camera(background="[0.0, 0.0, 0.0, 1.0]"), "camera.background", 4),
    (camera(resolution="[320, 240, 3]"), "camera.resolution", 3),
    (light(position="[1.0, 2.0]"), "lights[0].position", 2),
    (light(position="[1.0, 2.0, 3.0, 1.0, 0.0]"), "lights[0].position", 5),
    (light(attenuation="[1.0, 0.0]"), "lights[0].attenuation", 2),
    (light(diffuse="[]"), "lights[0].diffuse", 0),
    (material(diffuse="[0.8]"), "materials.m.diffuse", 1),
    (obj(shape='"sphere"', translate="[1.0, 2.0]"), "objects[0].translate", 2),
    (obj(shape='"sphere"', scale="[1.0, 2.0]"), "objects[0].scale", 2),
    (obj(shape='"sphere"', rotate="[[90.0, 1.0, 0.0]]"), "objects[0].rotate[0]", 3),
])
def test_wrong_vector_lengths(tmp_path, text, key, n):
    e = bad(tmp_path, text, key)
    if key != "camera.resolution":
        assert e.problem == f"has {n} elements"


@pytest.mark.parametrize("text, key", [
    (camera(fov="nan"), "camera.fov"),
    (camera(fov="inf"), "camera.fov"),
    (camera(far="+inf"), "camera.far"),
    (camera(eye="[0.0, nan, 5.0]"), "camera.eye[1]"),
    (light(diffuse="[1.0, inf, 1.0]"), "lights[0].diffuse[1]"),
    (light(position="[0.0, -inf, 1.0, 0.0]"), "lights[0].position[1]"),
    (light(spot_exponent="nan"), "lights[0].spot_exponent"),
    (light(spot_cutoff="-nan"), "lights[0].spot_cutoff"),
    (light(radius="inf"), "lights[0].radius"),
    (material(shininess="nan"), "materials.m.shininess"),
    (obj(shape='"sphere"', scale="inf"), "objects[0].scale"),
    (obj(shape='"sphere"', rotate="[[nan, 1.0, 0.0, 0.0]]"), "objects[0].rotate[0][0]"),
    (with_lines("[render]", "shadow_bias = nan"), "render.shadow_bias"),
    (with_lines("[reference]", "time_budget = inf"), "reference.time_budget"),
])
def test_nan_and_infinite_numbers(tmp_path, text, key):
    e = bad(tmp_path, text, key)
    assert "is not a finite number" in e.problem


@pytest.mark.parametrize("text, key", [
    (camera(background="[0.0, -0.1, 0.0]"), "camera.background[1]"),
    (with_lines("[light_model]", "ambient = [-0.2, 0.2, 0.2]"), "light_model.ambient[0]"),
    (light(ambient="[0.0, 0.0, -1.0]"), "lights[0].ambient[2]"),
    (light(diffuse="[-1.0, 1.0, 1.0]"), "lights[0].diffuse[0]"),
    (light(specular="[1.0, -0.5, 1.0]"), "lights[0].specular[1]"),
    (material(ambient="[-0.1, 0.0, 0.0]"), "materials.m.ambient[0]"),
    (material(diffuse="[0.8, -0.0001, 0.0]"), "materials.m.diffuse[1]"),
    (material(specular="[0.0, 0.0, -1]"), "materials.m.specular[2]"),
    (material(emission="[-1, 0, 0]"), "materials.m.emission[0]"),
])
def test_negative_colours(tmp_path, text, key):
    e = bad(tmp_path, text, key, says="is negative")
    assert "non-negative" in e.allowed


@pytest.mark.parametrize("value", ["-1", "128.5", "129", "1000"])
def test_shininess_outside_0_128(tmp_path, value):
    bad(tmp_path, material(shininess=value), "materials.m.shininess", says="out of range", allows="[0, 128]")


@pytest.mark.parametrize("value", ["-0.5", "128.01", "200"])
def test_spot_exponent_outside_0_128(tmp_path, value):
    bad(tmp_path, light(spot_exponent=value), "lights[0].spot_exponent", says="out of range", allows="[0, 128]")


@pytest.mark.parametrize("value", ["-1", "90.5", "120", "179.9", "180.1", "360"])
def test_spot_cutoff_outside_0_90_and_not_180(tmp_path, value):
    e = bad(tmp_path, light(spot_cutoff=value), "lights[0].spot_cutoff", says="out of range")
    assert "[0, 90]" in e.allowed and "180" in e.allowed


@pytest.mark.parametrize("value, index", [("[-1.0, 0.0, 0.0]", 0), ("[1.0, -0.1, 0.0]", 1), ("[1.0, 0.0, -2]", 2)])
def test_negative_attenuation(tmp_path, value, index):
    bad(tmp_path, light(attenuation=value), f"lights[0].attenuation[{index}]", says="negative")


def test_more_than_8_lights(tmp_path):
    e = bad(tmp_path, MINIMAL + "\n[[lights]]\n" * 9, "lights", says="9 lights", allows="at most 8")
    assert "GL_LIGHT7" in e.allowed


def test_unknown_material(tmp_path):
    text = material(diffuse="[1, 0, 0]").replace('material = "m"', 'material = "n"')
    bad(tmp_path, text, "objects[0].material", says='unknown material "n"', allows='"m"')


def test_unknown_material_suggests_a_close_one(tmp_path):
    text = MINIMAL.replace('shape = "sphere"', 'shape = "sphere"\nmaterial = "rde"') + "[materials.red]\n"
    bad(tmp_path, text, "objects[0].material", says='did you mean "red"', allows='"red"')


def test_unknown_material_when_none_are_defined(tmp_path):
    bad(tmp_path, obj(shape='"sphere"', material='"red"'), "objects[0].material", allows="[materials.NAME]")


def test_unknown_back_material(tmp_path):
    bad(tmp_path, material(back='"bleu"') + "[materials.blue]\n", "materials.m.back",
        says='did you mean "blue"', allows='"blue"')


# -- mesh files ---------------------------------------------------------------------


def mesh_object(file: str) -> str:
    return obj(shape='"mesh"', file=f'"{file}"')


def test_missing_mesh_file(tmp_path):
    e = bad(tmp_path, mesh_object("meshes/gone.ply"), "objects[0].file", says="not found")
    assert "gone.ply" in e.problem and str(tmp_path / "meshes" / "gone.ply") in e.problem


def test_mesh_file_that_is_a_folder(tmp_path):
    """A folder named like a mesh cannot be read as one, even by root."""
    (tmp_path / "x.ply").mkdir()
    e = bad(tmp_path, mesh_object("x.ply"), "objects[0].file", says="x.ply")
    assert "folder" in e.problem and "not found" not in e.problem


def test_unreadable_mesh_file(tmp_path):
    """chmod 000: root reads through file modes, so as root the scene is loaded by
    an unprivileged user (nobody) in a child process."""
    import pyvista as pv

    if os.geteuid() != 0:
        pv.Sphere(theta_resolution=4, phi_resolution=4).save(tmp_path / "locked.ply")
        (tmp_path / "locked.ply").chmod(0)
        try:
            bad(tmp_path, mesh_object("locked.ply"), "objects[0].file", says="cannot be read")
        finally:
            (tmp_path / "locked.ply").chmod(0o644)
        return
    folder = Path(tempfile.mkdtemp(prefix="lightgap-unreadable-"))
    try:
        folder.chmod(0o755)
        pv.Sphere(theta_resolution=4, phi_resolution=4).save(folder / "locked.ply")
        (folder / "locked.ply").chmod(0)
        (folder / "scene.toml").write_text(mesh_object("locked.ply"))
        (folder / "scene.toml").chmod(0o644)
        read, write_ = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: become nobody, load, report through the pipe
            status = 1
            try:
                os.close(read)
                os.setgid(65534)
                os.setuid(65534)
                try:
                    scenes.load(folder / "scene.toml")
                    os.write(write_, b"loaded\n")
                except SceneError as e:
                    os.write(write_, f"{e.key}\n{e.message()}\n".encode())
                status = 0
            finally:
                os._exit(status)
        os.close(write_)
        with os.fdopen(read) as f:
            out = f.read()
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0, out
        key, msg = out.splitlines()[:2]
        assert key == "objects[0].file", out
        assert str(folder / "scene.toml") in msg and "cannot be read" in msg and "locked.ply" in msg
    finally:
        for p in folder.iterdir():
            p.chmod(0o644)
            p.unlink()
        folder.rmdir()


def test_mesh_file_with_another_suffix(tmp_path):
    (tmp_path / "bunny.txt").write_text("hello")
    bad(tmp_path, mesh_object("bunny.txt"), "objects[0].file", says="is not a mesh file", allows=".ply")


@pytest.mark.parametrize("suffix, content", [
    (".ply", b"hello, I am not a mesh\n"),
    (".obj", b"\x00\x01\x02 binary junk \xff"),
    (".stl", b"solid nothing\nendsolid nothing\n"),
    (".ply", b""),
])
def test_file_that_is_not_a_mesh(tmp_path, suffix, content, capfd):
    (tmp_path / f"junk{suffix}").write_bytes(content)
    e = bad(tmp_path, mesh_object(f"junk{suffix}"), "objects[0].file", allows="mesh")
    assert f"junk{suffix}" in e.problem
    assert "could not be read as a mesh" in e.problem or "has no triangles" in e.problem
    out, err = capfd.readouterr()
    assert "vtk" not in (out + err).lower(), "VTK's own complaints leak out"


PLY_HEADER = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"


def test_mesh_file_with_no_triangles(tmp_path):
    (tmp_path / "points.ply").write_text(PLY_HEADER + "end_header\n0 0 0\n1 0 0\n0 1 0\n")
    bad(tmp_path, mesh_object("points.ply"), "objects[0].file", says="has no triangles")


def test_mesh_file_faces_outside_the_vertices(tmp_path):
    (tmp_path / "bad.ply").write_text(
        PLY_HEADER + "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    bad(tmp_path, mesh_object("bad.ply"), "objects[0].file", says="outside")
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    bad(tmp_path, mesh_object("bad.obj"), "objects[0].file", says="outside")


def test_inline_mesh_with_no_triangles(tmp_path):
    bad(tmp_path, obj(shape='"mesh"', vertices="[[0, 0, 0], [1, 0, 0], [0, 1, 0]]", faces="[]"),
        "objects[0].faces", says="no triangles")


def test_inline_mesh_of_degenerate_triangles_only(tmp_path):
    """Loads (each face is well-formed) but has no area: geometry says so."""
    from scenes.geometry import build

    s = load(tmp_path, obj(shape='"mesh"', vertices="[[0, 0, 0], [1, 0, 0], [2, 0, 0]]", faces="[[0, 1, 2]]"))
    with pytest.raises(SceneError, match="no triangles") as info:
        build(s)
    assert info.value.key == "objects[0]" and info.value.file == s.path


@pytest.mark.parametrize("faces, key, says", [
    ("[[0, 1, 3]]", "objects[0].faces[0][2]", "index 3 is outside the 3 vertices"),
    ("[[0, 1, 2], [-1, 0, 1]]", "objects[0].faces[1][0]", "index -1"),
    ("[[0, 1]]", "objects[0].faces[0]", "≥ 3 indices"),
    ("[[0, 1, 2.0]]", "objects[0].faces[0][2]", "integer index"),
    ("[3]", "objects[0].faces[0]", "polygon"),
])
def test_inline_faces_outside_the_vertices(tmp_path, faces, key, says):
    text = obj(shape='"mesh"', vertices="[[0, 0, 0], [1, 0, 0], [0, 1, 0]]", faces=faces)
    e = bad(tmp_path, text, key, says=says)
    assert "[0, 2]" in e.allowed


def test_inline_mesh_needs_vertices_and_faces(tmp_path):
    bad(tmp_path, obj(shape='"mesh"', vertices="[[0, 0, 0], [1, 0, 0], [0, 1, 0]]"), "objects[0]",
        says="both vertices and faces")
    bad(tmp_path, obj(shape='"mesh"'), "objects[0]", says="either file or vertices")
    bad(tmp_path, obj(shape='"mesh"', vertices="[[0, 0], [1, 0, 0], [0, 1, 0]]", faces="[[0, 1, 2]]"),
        "objects[0].vertices[0]", says="has 2 elements")


def test_mesh_keys_on_a_built_in_shape(tmp_path):
    bad(tmp_path, obj(shape='"cube"', file='"a.ply"'), "objects[0].file", says='only a "mesh" object')


def test_objects_are_required(tmp_path):
    bad(tmp_path, '[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\n', "objects", says="at least one")
    bad(tmp_path, obj(tessellation="8"), "objects[0].shape", says="is required")


def test_camera_and_its_eye_and_target_are_required(tmp_path):
    bad(tmp_path, '[[objects]]\nshape = "sphere"\n', "camera", says="is required")
    bad(tmp_path, '[camera]\neye = [0, 0, 5]\n[[objects]]\nshape = "sphere"\n', "camera.target",
        says="is required")


# -- the camera ---------------------------------------------------------------------


@pytest.mark.parametrize("res, key", [
    ("[0, 240]", "camera.resolution[0]"), ("[320, 0]", "camera.resolution[1]"),
    ("[-320, 240]", "camera.resolution[0]"), ("[100000, 240]", "camera.resolution[0]"),
    ("[320, 16385]", "camera.resolution[1]"), ("[320]", "camera.resolution"),
])
def test_zero_or_absurd_resolution(tmp_path, res, key):
    bad(tmp_path, camera(resolution=res), key, allows="16384")


@pytest.mark.parametrize("near, far, key", [
    ("10.0", "10.0", "camera.near"), ("50.0", "10.0", "camera.near"),
    ("0.0", "10.0", "camera.near"), ("-1.0", "10.0", "camera.near"), ("0.1", "0.0", "camera.far"),
])
def test_near_not_less_than_far(tmp_path, near, far, key):
    bad(tmp_path, camera(near=near, far=far), key)


@pytest.mark.parametrize("fov", ["0", "0.0", "-10", "179.5", "180"])
def test_field_of_view_out_of_range(tmp_path, fov):
    bad(tmp_path, camera(fov=fov), "camera.fov", says="out of range", allows="(0, 179]")


def test_eye_equals_target(tmp_path):
    bad(tmp_path, camera(eye="[1.0, 2.0, 3.0]", target="[1.0, 2.0, 3.0]"), "camera.target", says="equals camera.eye")


@pytest.mark.parametrize("eye, up", [
    ("[0.0, 0.0, 5.0]", "[0.0, 0.0, 1.0]"), ("[0.0, 0.0, 5.0]", "[0.0, 0.0, -2.0]"),
    ("[0.0, 5.0, 0.0]", "[0.0, 1.0, 0.0]"), ("[1.0, 1.0, 1.0]", "[1.0, 1.0, 1.0]"),
])
def test_up_parallel_to_view_direction(tmp_path, eye, up):
    bad(tmp_path, camera(eye=eye, up=up), "camera.up", says="parallel")


def test_zero_up_and_zero_directions(tmp_path):
    bad(tmp_path, camera(up="[0, 0, 0]"), "camera.up", says="zero vector")
    bad(tmp_path, light(spot_direction="[0, 0, 0]"), "lights[0].spot_direction", says="zero vector")
    bad(tmp_path, light(position="[0, 0, 0, 0]"), "lights[0].position", says="needs a direction")
    bad(tmp_path, obj(shape='"sphere"', rotate="[[90, 0, 0, 0]]"), "objects[0].rotate[0]", says="axis is zero")
    bad(tmp_path, obj(shape='"sphere"', scale="[1, 0, 1]"), "objects[0].scale", says="zero scale")


@pytest.mark.parametrize("text, key", [
    (material(alpha="1.5"), "materials.m.alpha"),
    (material(alpha="-0.1"), "materials.m.alpha"),
    (light(radius="-1"), "lights[0].radius"),
    (obj(shape='"sphere"', tessellation="0"), "objects[0].tessellation"),
    (obj(shape='"sphere"', tessellation="100000"), "objects[0].tessellation"),
    (obj(shape='"cube"', normals="-5"), "objects[0].normals"),
    (obj(shape='"cube"', normals="181"), "objects[0].normals"),
    (with_lines("[render]", "shadow_map_size = 0"), "render.shadow_map_size"),
    (with_lines("[render]", "shadow_bias = -0.1"), "render.shadow_bias"),
    (with_lines("[render]", "supersampling = 17"), "render.supersampling"),
    (with_lines("[render]", "shadow_pcf = 0"), "render.shadow_pcf"),
    (with_lines("[reference]", "spp = 0"), "reference.spp"),
    (with_lines("[reference]", "max_depth = -2"), "reference.max_depth"),
    (with_lines("[reference]", "max_depth = 0"), "reference.max_depth"),
    (with_lines("[reference]", "seed = -1"), "reference.seed"),
    (with_lines("[reference]", "target_error = 0"), "reference.target_error"),
    (with_lines("[reference]", "time_budget = 0"), "reference.time_budget"),
])
def test_other_ranges(tmp_path, text, key):
    bad(tmp_path, text, key, says="out of range")


# -- sweeps -------------------------------------------------------------------------

SWEEP = MINIMAL + '\n[[sweeps]]\nkey = "{key}"\nvalues = {values}\n'


def test_sweep_is_read(tmp_path):
    s = load(tmp_path, MINIMAL + '\n[[sweeps]]\nkey = "render.shadow_bias"\nvalues = [0.0, 0.001, 0.01]\n'
             'label = "bias"\nseeds = 3\n\n[[sweeps]]\nkey = "objects[0].tessellation"\nvalues = [4, 8]\n')
    assert s.sweeps == (Sweep("render.shadow_bias", (0.0, 0.001, 0.01), "bias", 3),
                        Sweep("objects[0].tessellation", (4, 8), "", 1))
    assert s.sweeps[0].title == "bias" and s.sweeps[1].title == "objects[0].tessellation"


@pytest.mark.parametrize("key, values, bad_index, says", [
    ("render.shadow_bias", "[0.001, -1.0]", 1, "out of range"),
    ("objects[0].tessellation", "[8, 0]", 1, "out of range"),
    ("objects[0].tessellation", "[8, 2.5]", 1, "expected an integer"),
    ("reference.spp", '["many"]', 0, "expected an integer"),
    ("camera.near", "[0.5, 200.0]", 1, "not less than far"),
    ("lights[0].spot_cutoff", "[30, 120]", 1, "out of range"),
])
def test_sweep_with_a_bad_value(tmp_path, key, values, bad_index, says):
    text = SWEEP.format(key=key, values=values)
    if key.startswith("lights"):
        text = text.replace("[[sweeps]]", "[[lights]]\nposition = [0, 0, 5, 1]\n\n[[sweeps]]")
    e = bad(tmp_path, text, f"sweeps[0].values[{bad_index}]", says=says)
    assert key in e.problem


@pytest.mark.parametrize("key, says", [
    ("render.shadow_bais", 'did you mean "shadow_bias"'),
    ("objects[3].tessellation", "does not exist"),
    ("objects..tessellation", "is not a key path"),
    ("lights[0].diffuse", "does not exist"),
])
def test_sweep_with_a_bad_key(tmp_path, key, says):
    bad(tmp_path, SWEEP.format(key=key, values="[1.0]"), "sweeps[0].key", says=says)


@pytest.mark.parametrize("extra, key", [
    ('\nvalues = "0.1"', "sweeps[0].values"),
    ("\nvalues = []", "sweeps[0].values"),
    ("\nvalues = [0.1]\nseeds = 0", "sweeps[0].seeds"),
    ("\nvalues = [0.1]\nseeds = 1.5", "sweeps[0].seeds"),
    ("\nvalues = [0.1]\nlabel = 3", "sweeps[0].label"),
    ("\nvalues = [0.1]\nvalue = 3", "sweeps[0].value"),
    ("", "sweeps[0].values"),
])
def test_sweep_table_errors(tmp_path, extra, key):
    bad(tmp_path, MINIMAL + '\n[[sweeps]]\nkey = "render.shadow_bias"' + extra + "\n", key)


def test_sweep_needs_a_key(tmp_path):
    bad(tmp_path, MINIMAL + "\n[[sweeps]]\nvalues = [1]\n", "sweeps[0].key", says="is required")


def test_with_value_makes_one_variant(tmp_path):
    s = load(tmp_path, 'name = "base"\n' + MINIMAL +
             '\n[[sweeps]]\nkey = "objects[0].tessellation"\nvalues = [4, 8]\n')
    v = with_value(s, "objects[0].tessellation", 8)
    assert v.objects[0].tessellation == 8 and s.objects[0].tessellation == 32
    assert v.name == "base" and v.sweeps == () and v.path == s.path
    v = with_value(s, "render.shadow_bias", 0.01)
    assert v.render.shadow_bias == 0.01 and s.render.shadow_bias == 0.0005
    v = with_value(s, "lights", [{"diffuse": [0.5, 0.5, 0.5]}])  # a whole table, as TOML would give
    assert v.lights[0].diffuse == (0.5, 0.5, 0.5)
    v = with_value(scenes.parse(MINIMAL), "camera.fov", 60)
    assert v.camera.fov == 60.0


def test_with_value_validates_like_the_file(tmp_path):
    s = load(tmp_path, MINIMAL)
    with pytest.raises(SceneError) as info:
        with_value(s, "render.shadow_bias", -1.0)
    assert info.value.key == "render.shadow_bias" and info.value.file == s.path
    with pytest.raises(SceneError) as info:
        with_value(s, "camera.fov", math.inf)
    assert info.value.key == "camera.fov"
    with pytest.raises(SceneError, match="does not exist"):
        with_value(s, "objects[5].tessellation", 8)
    with pytest.raises(SceneError, match="unknown key"):
        with_value(s, "render.bias", 0.1)


def test_zero_attenuation_of_a_positional_light_is_an_error(tmp_path):
    path = tmp_path / "att0.toml"
    path.write_text('[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\n'
                    '[[lights]]\nposition = [0, 1, 0, 1]\nattenuation = [0, 0, 0]\n'
                    '[[objects]]\nshape = "sphere"\n')
    with pytest.raises(scenes.SceneError) as e:
        scenes.load(path)
    assert e.value.key == "lights[0].attenuation"
    assert str(path) in e.value.message() and "not all zero" in e.value.allowed


def test_a_variant_of_a_variant_keeps_both_changes():
    from scenes.loader import with_value

    s = scenes.parse('[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\n[[objects]]\nshape = "sphere"\n')
    v = with_value(with_value(s, "objects[0].tessellation", 8), "camera.resolution", [64, 48])
    assert v.objects[0].tessellation == 8 and v.camera.resolution == (64, 48)


def test_with_value_keeps_earlier_replace_changes_and_validates():
    """One way to make a variant: with_value sets one key path on the scene it is
    given (a `replace` made before survives), after checking the value as a file would."""
    from scenes.loader import with_value
    from scenes.model import replace

    s = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == "stress-gouraud-highlight"))
    small = s.replace(camera=replace(s.camera, resolution=(40, 30)))
    v = with_value(small, "objects[0].tessellation", 24)
    assert v.objects[0].tessellation == 24 and v.camera.resolution == (40, 30)
    assert v.sweeps == () and v.name == s.name
    with pytest.raises(SceneError, match="tessellation"):
        with_value(small, "objects[0].tessellation", -3)


def test_equal_scenes_hash_equal_and_variants_differ():
    a = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == "foley-room"))
    b = scenes.load(a.path)
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    c = a.replace(description="other words")
    assert c != a


def test_a_scene_pickles_the_same_before_and_after_it_is_hashed():
    """The hash is remembered on the record but never pickled (string hashes differ
    between processes, and a cluster keys a scene's files by its pickle)."""
    import pickle

    s = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == "foley-room"))
    before = pickle.dumps(s)
    hash(s)
    assert pickle.dumps(s) == before and pickle.loads(before) == s
