"""User GLSL programs against the exact local model, and their errors.

A student's program is drawn by `phong.opengl.render(shader=…)` with every
fixed-function state it can read set as the fixed-function path sets it, and
graded with `phong.grade.agreement` against `phong.render` — so a right program
must match, a program that leaves terms out must differ exactly where those terms
are, and a wrong one must fail. Programs that do not compile or link are the
user's bugs: exit 2, one FILE:LINE: text line per driver message.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import phong
import scenes
from phong import glsl, opengl
from phong.grade import agreement, to_8bit
from phong.lighting import EyeLight
from reports import cli

SHADERS = Path(__file__).parent / "shaders"
SUITE = Path(__file__).parent.parent / "scenes" / "suite"
LECTURE = (SUITE / "shaders" / "lecture-diffuse.vert", SUITE / "shaders" / "lecture-diffuse.frag")
BLINN = (SHADERS / "blinn_phong.vert", SHADERS / "blinn_phong.frag")

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
SCENE = (SCENES / "glsl-plastic.toml").read_text()  # one light, a sphere with a highlight, a floor; per pixel


def scene(text: str = SCENE, **render) -> scenes.Scene:
    s = scenes.parse(text)
    return s.replace(render=scenes.model.replace(s.render, **render)) if render else s


def grade(s: scenes.Scene, program) -> tuple:
    """(agreement of the program's frame with phong's, phong's frame, the program's)."""
    exact = phong.render(s)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a right program draws without a warning
        drawn = opengl.render(s, shader=program)
    return agreement(exact, drawn), exact, drawn


# -- programs that should match, or fail, against phong ---------------------------------


def test_per_pixel_blinn_phong_program_matches_phong():
    result, _, frame = grade(scene(), BLINN)
    assert result.iou >= 0.99
    assert result.agreement >= 0.999, f"{result}; worst {result.worst}"
    assert frame.metadata["programs"] == [f"user {BLINN[0]} + {BLINN[1]}"] * 2
    assert frame.metadata["layers_not_given"] == list(opengl.USER_LAYERS_NOT_GIVEN)
    assert frame.metadata["nonfinite_pixels"] == 0


@pytest.mark.parametrize("version", ["110", "130", "140", "150 compatibility", "330 compatibility",
                                     "450 compatibility"])
def test_every_compatibility_version_reads_the_same_state(tmp_path, version):
    """The same per-pixel Blinn-Phong under each GLSL version with the fixed-function
    built-ins: the same grade."""
    pair = []
    for path in BLINN:
        text = path.read_text().replace("#version 120", f"#version {version}")
        (tmp_path / path.name).write_text(text)
        pair.append(tmp_path / path.name)
    result, _, _ = grade(scene(), tuple(pair))
    assert result.agreement >= 0.999, f"#version {version}: {result}"


def test_core_profile_program_reads_the_lightgap_uniforms():
    """The same Blinn-Phong as #version 330 core, from lightgap_* attributes and
    uniforms only: the same image."""
    result, _, _ = grade(scene(), (SHADERS / "core.vert", SHADERS / "core.frag"))
    assert result.agreement >= 0.999, f"{result}; worst {result.worst}"


def test_lecture_diffuse_pair_matches_only_where_its_terms_are_the_model():
    """The lecture's diffuse-only pair: on a diffuse-only Gouraud scene (no
    ambient, emission or specular) it is the model; on the full scene it differs,
    and exactly where the left-out terms are."""
    diffuse_only = SCENE.replace("ambient = [0.1, 0.1, 0.12]", "ambient = [0.0, 0.0, 0.0]") \
        .replace("ambient = [0.05, 0.05, 0.05]", "ambient = [0.0, 0.0, 0.0]") \
        .replace("ambient = [0.3, 0.2, 0.2]", "ambient = [0.0, 0.0, 0.0]") \
        .replace("emission = [0.02, 0.0, 0.03]", "emission = [0.0, 0.0, 0.0]") \
        .replace("specular = [0.5, 0.5, 0.5]", "specular = [0.0, 0.0, 0.0]")
    matched, _, _ = grade(scene(diffuse_only, shading="smooth"), LECTURE)
    assert matched.agreement >= 0.999, f"{matched}; worst {matched.worst}"

    full, exact, _ = grade(scene(shading="smooth"), LECTURE)
    assert full.agreement < 0.5, f"the pair leaves out ambient and emission everywhere: {full}"
    # per pixel, the program's error is what it leaves out: emission + ambient + specular
    left_out = to_8bit(exact.layers["emission"] + exact.layers["ambient"] + exact.layers["specular"]).max(axis=2)
    compared = full.diff >= 0
    assert np.corrcoef(full.diff[compared], left_out[compared])[0, 1] > 0.9


def test_wrong_program_fails():
    """The viewer vector's sign flipped: the highlight is wrong, the grade fails."""
    result, exact, _ = grade(scene(), (SHADERS / "blinn_phong.vert", SHADERS / "wrong_half.frag"))
    assert result.agreement < 0.99 and result.max_diff > 40, str(result)
    highlight = to_8bit(exact.layers["specular"]).max(axis=2) > 10
    assert (result.off & highlight).sum() > 0.5 * result.off.sum(), "it differs on the highlight"


def test_grading_says_what_a_program_leaves_out():
    """The grading view's words: the lecture pair on the full scene is the model
    without its emission, ambient and specular terms; a right program differs nowhere."""
    from reports.program import where_it_differs

    s = scene(shading="smooth")
    result, exact, drawn = grade(s, LECTURE)
    words = where_it_differs(result, exact, s, drawn)
    assert any("without its emission + ambient + specular terms" in w for w in words), words
    s = scene()
    result, exact, drawn = grade(s, BLINN)
    assert where_it_differs(result, exact, s, drawn)[0].startswith("nowhere")


PROBE_VERT = """#version 120
void main() { gl_Position = ftransform(); }
"""

CAMERA_LIGHTS = SCENE + """
[[lights]]
space = "camera"
position = [0.2, 0.3, 0.1, 1.0]
spot_direction = [0.1, -0.2, -1.0]
spot_cutoff = 40.0
spot_exponent = 3.0
attenuation = [0.9, 0.2, 0.05]
"""


@pytest.mark.parametrize("expression, expected", [
    ("gl_LightSource[0].position.xyz * 0.25 + 0.5", lambda s, e: e[0].position[:3] * 0.25 + 0.5),
    ("gl_LightSource[1].position.xyz * 0.5 + 0.5", lambda s, e: e[1].position[:3] * 0.5 + 0.5),
    ("normalize(gl_LightSource[1].spotDirection) * 0.5 + 0.5", lambda s, e: e[1].spot_direction * 0.5 + 0.5),
    ("vec3(gl_LightSource[1].spotCutoff / 90.0, gl_LightSource[1].spotExponent / 4.0, "
     "gl_LightSource[1].quadraticAttenuation * 10.0)", lambda s, e: np.array([40 / 90, 3 / 4, 0.5])),
    ("gl_LightModel.ambient.rgb * 4.0", lambda s, e: np.array(s.light_model.ambient) * 4),
    ("gl_FrontMaterial.diffuse.rgb", lambda s, e: np.array(s.materials["plastic"].diffuse)),
    ("vec3(gl_FrontMaterial.shininess / 100.0, gl_BackMaterial.specular.rg)",
     lambda s, e: np.array([0.3, 0.5, 0.5])),
])
def test_program_reads_the_fixed_function_state(tmp_path, expression, expected):
    """What a program reads is what glLight / glLightModel / glMaterial set, in eye
    coordinates for positions and spot directions (camera-space lights too)."""
    s = scene(CAMERA_LIGHTS)
    (tmp_path / "probe.vert").write_text(PROBE_VERT)
    (tmp_path / "probe.frag").write_text(f"#version 120\nvoid main() {{ gl_FragColor = vec4({expression}, 1.0); }}\n")
    frame = opengl.render(s, shader=(tmp_path / "probe.vert", tmp_path / "probe.frag"))
    eye = [EyeLight.of(li, s.camera.eye_from_world()) for li in s.lights]
    want = np.clip(np.asarray(expected(s, eye), float), 0, 1)
    covered = frame.alpha > 0.5
    np.testing.assert_allclose(frame.rgb[covered], np.broadcast_to(want, (covered.sum(), 3)), atol=2e-6)


def test_lights_the_scene_lacks_hold_gl_defaults(tmp_path):
    """After an eight-light scene, a one-light scene's program reads GL's defaults
    for lights 1–7 (black, at (0, 0, 1, 0)), not the earlier scene's."""
    opengl.render(scenes.load(Path(__file__).parent / "conformance" / "eight_lights.toml"))
    (tmp_path / "p.vert").write_text(PROBE_VERT)
    (tmp_path / "p.frag").write_text("#version 120\nvoid main() { gl_FragColor = vec4(gl_LightSource[5].diffuse.rgb"
                                     " + gl_LightSource[5].position.xyz * 0.5 + gl_LightSource[7].specular.rgb, 1.0); }\n")
    frame = opengl.render(scene(), shader=(tmp_path / "p.vert", tmp_path / "p.frag"))
    covered = frame.alpha > 0.5
    np.testing.assert_allclose(frame.rgb[covered], np.broadcast_to([0.0, 0.0, 0.5], (covered.sum(), 3)))


def test_program_sees_the_matrices_and_facing(tmp_path):
    """gl_ModelViewMatrix·gl_Vertex is eye space (its −z is the depth layer),
    ftransform() covers what fixed function covers, gl_FrontFacing is the
    window-space winding."""
    s = scene(shading="smooth")
    (tmp_path / "m.vert").write_text("#version 120\nvarying float depth;\nvoid main() {\n"
                                     "  depth = -(gl_ModelViewMatrix * gl_Vertex).z;\n"
                                     "  gl_Position = gl_ProjectionMatrix * gl_ModelViewMatrix * gl_Vertex;\n}\n")
    (tmp_path / "m.frag").write_text("#version 120\nvarying float depth;\nvoid main() {\n"
                                     "  gl_FragColor = vec4(depth / 10.0, gl_FrontFacing ? 1.0 : 0.0, 0.0, 1.0);\n}\n")
    frame = opengl.render(s, shader=(tmp_path / "m.vert", tmp_path / "m.frag"))
    fixed = opengl.render(s)
    assert (frame.alpha == fixed.alpha).all()
    covered = frame.alpha > 0.5
    np.testing.assert_allclose(frame.rgb[covered, 0] * 10, frame.layers["depth"][covered], rtol=2e-3)
    assert (frame.rgb[covered, 1] == 1.0).mean() > 0.99  # closed sphere and the floor's top: front faces


def test_a_program_is_given_no_shadow_maps_and_says_so():
    with pytest.warns(RuntimeWarning, match="given no shadow maps"):
        frame = opengl.render(scene(shadows="map"), shader=BLINN)
    assert frame.metadata["shadows"] == "none" and frame.metadata["unsupported"]
    with pytest.raises(opengl.Unsupported, match="shadow"):
        opengl.render(scene(shadows="map"), shader=BLINN, strict=True)


def test_nan_is_said_not_drawn():
    with pytest.warns(RuntimeWarning, match="NaN or infinity on"):
        frame = opengl.render(scene(), shader=(BLINN[0], SHADERS / "nan.frag"))
    assert frame.metadata["nonfinite_pixels"] > 1000
    assert frame.finite()


def test_scene_shader_table(tmp_path):
    """[render] shader, paths relative to the scene file; a missing file is a SceneError."""
    shutil.copy(BLINN[0], tmp_path / "s.vert")
    shutil.copy(BLINN[1], tmp_path / "s.frag")
    path = tmp_path / "scene.toml"
    path.write_text(SCENE + 'shader = { vertex = "s.vert", fragment = "s.frag" }\n')
    s = scenes.load(path)
    assert s.render.shader == scenes.model.Shader(tmp_path / "s.vert", tmp_path / "s.frag")
    frame = opengl.render(s)
    assert frame.metadata["shader"] == [str(tmp_path / "s.vert"), str(tmp_path / "s.frag")]
    assert agreement(phong.render(s), frame).agreement >= 0.999
    path.write_text(SCENE + 'shader = { vertex = "s.vert", fragment = "gone.frag" }\n')
    with pytest.raises(scenes.SceneError, match=r"render\.shader\.fragment.*gone\.frag"):
        scenes.load(path)


# -- errors: exit 2, FILE:LINE ---------------------------------------------------------------


@pytest.mark.parametrize("vert, frag, expected", [
    ("broken_vertex.vert", "blinn_phong.frag", r"broken_vertex\.vert:5: error: .*normal"),
    ("blinn_phong.vert", "broken_fragment.frag", r"broken_fragment\.frag:7: error: .*shade"),
    ("blinn_phong.vert", "unlinked.frag", r"blinn_phong\.vert \+ .*unlinked\.frag: link error: .*colour_from_vertex"),
    ("blinn_phong.vert", "silent.frag", r"silent\.frag: the fragment shader writes no colour"),
])
def test_broken_programs_exit_2_with_file_and_line(tmp_path, cli_run, vert, frag, expected):
    import re

    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    out = tmp_path / "out.exr"
    code, _, err = cli_run("render", path, "--renderer", "opengl", "--shader", SHADERS / vert, SHADERS / frag,
                           "-o", out)
    assert code == 2
    assert re.search(expected, err), err
    assert "Traceback" not in err and not out.exists()


def test_both_stages_logs_are_given():
    with pytest.raises(glsl.ShaderError) as e:
        glsl.user_program(SHADERS / "broken_vertex.vert", SHADERS / "broken_fragment.frag")
    text = e.value.message()
    assert "broken_vertex.vert:5:" in text and "broken_fragment.frag:7:" in text


def test_info_log_forms():
    """Mesa's, Intel/AMD's and NVIDIA's log lines all become FILE:LINE: text."""
    assert glsl.info_lines("0:5(31): error: `x' undeclared\n", "a.frag") == ["a.frag:5: error: `x' undeclared"]
    assert glsl.info_lines("ERROR: 0:12: 'y' : undeclared identifier\n", "a.frag") == \
        ["a.frag:12: error: 'y' : undeclared identifier"]
    assert glsl.info_lines("0(7) : error C1008: undefined variable \"z\"\n", "b.vert") == \
        ['b.vert:7: error C1008: undefined variable "z"']
    assert glsl.info_lines("something odd\n", "c.frag") == ["c.frag: something odd"]


def test_shader_option_belongs_to_opengl(tmp_path, cli_run):
    code, _, err = cli_run("render", "shading-modes", "--shader", *BLINN, "-o", tmp_path / "x.exr")
    assert code == 2 and "--renderer opengl" in err


def test_a_scene_shader_is_said_to_be_ignored_by_phong(tmp_path, cli_run):
    code, _, err = cli_run("render", "glsl-lecture-diffuse", "-o", tmp_path / "x.exr")
    assert code == 0 and "[render] shader is drawn by --renderer opengl only" in err


def test_render_cli_draws_the_program(tmp_path, cli_run):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    code = cli_run("render", path, "--renderer", "opengl", "--shader", *BLINN, "-o", tmp_path / "x.exr").code
    assert code == 0 and (tmp_path / "x.exr").exists() and (tmp_path / "x.png").exists()


# -- the grading view: compare and report -----------------------------------------------------


def test_compare_grades_a_program(tmp_path, capsys, monkeypatch):
    """compare --shader: the program's image, its grade against phong at the scene's
    shading, its metrics against the reference and its point on the chart."""
    from reports import program

    monkeypatch.delenv(program.SHADER_ENV, raising=False)  # restored after the test
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.replace("resolution = [128, 96]", "resolution = [64, 48]"))
    out = tmp_path / "page"
    code = cli.main(["compare", str(path), "--quick", "--shader", str(BLINN[0]), str(BLINN[1]), "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "GLSL blinn_phong.vert + blinn_phong.frag against phong (per-pixel): 100.00% of" in printed
    page = (out / "index.html").read_text()
    assert 'id="program"' in page and "program.png" in page and "program_diff.png" in page
    assert (out / "program.png").exists() and (out / "program" / "blinn_phong.frag").exists()
    assert '<tr class="local"><td>GLSL blinn_phong.vert + blinn_phong.frag</td>' in page  # a speed–accuracy point


def test_report_shows_the_suite_shader_scene(tmp_path, capsys, monkeypatch):
    """The suite's lecture scene in a report: its own [render] shader graded on its
    page, a column in the index, the pair copied beside the page's scene.toml so it
    renders again from the report."""
    from reports import program

    monkeypatch.delenv(program.SHADER_ENV, raising=False)
    out = tmp_path / "report"
    assert cli.main(["report", "glsl-lecture-diffuse", "--quick", "-o", str(out)]) == 0
    capsys.readouterr()
    index = (out / "index.html").read_text()
    assert "GLSL program" in index and "#program" in index
    pages = [p for p in out.iterdir() if (p / "scene.toml").exists()]
    assert len(pages) == 1
    page = pages[0]
    html = (page / "index.html").read_text()
    assert 'id="program"' in html and "graded against phong (Gouraud)" in html
    assert "within 2/255 of the model" in html and (page / "program.png").exists()
    again = scenes.load(page / "scene.toml")
    assert again.render.shader.vertex == page / "shaders" / "lecture-diffuse.vert"
    assert opengl.render(again).metadata["programs"][0].startswith("user ")
