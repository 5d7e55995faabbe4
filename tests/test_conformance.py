"""The local model against real OpenGL.

Every scene of `tests/conformance/` is drawn twice: by the software renderer
(`phong.render`) and by the driver's fixed-function pipeline (`phong.opengl.render`,
Mesa's llvmpipe here). Together the scenes cover every light type (directional,
positional, spot with exponent and cutoff), attenuation (constant, linear,
quadratic), the local viewer, two-sided lighting with a back material on an open
object, separate specular, camera-space lights, emission, global and per-light
ambient, flat and smooth shading, back and front culling, transparency blended in
draw order, eight lights, non-square resolutions and supersampling.

What must agree (issue 3):

- away from silhouettes — pixels within 1 px of a change of the ``object`` layer or
  of coverage, in either image — ≥ 99 % of the covered pixels within 2/255 per
  channel, compared as the 8-bit values OpenGL would store, round(255·clamp(c));
- the coverage masks overlap with IoU ≥ 0.99.

The built-in GLSL programs (`phong.glsl`) give the modes fixed function lacks an
oracle too, held to more:

- per-pixel (``shading = "phong"``): every scene again per-pixel, ≥ 99.9 % of the
  interior pixels within 2/255;
- shadow maps: the scenes of ``tests/conformance/shadows/`` (orthographic,
  perspective and cube maps, PCF 1–3, a camera-space light, a non-caster) and the
  suite's shadow scenes, flat, smooth and per-pixel, ≥ 99 % of the interior pixels.
  The few that differ (≤ 0.1 % here) sit where a receiver's depth is within
  float rounding of the stored depth (acne-prone texels) or where GLSL's float32
  projection lands in the neighbouring texel of NumPy's float64 one — at shadow
  edges and in acne, never in open light;
- Phong's r·v specular (the lecture's), which fixed function cannot draw at all.

These tests run wherever the suite runs (here and in CI); they are never skipped.
"""

from __future__ import annotations

import functools
import warnings
from pathlib import Path

import numpy as np
import pytest

import scenes
from phong import opengl
from phong.grade import agreement, coverage, silhouettes, to_8bit
from scenes.frame import srgb_encode

SCENE_DIR = Path(__file__).parent / "conformance"
SCENE_NAMES = sorted(p.stem for p in SCENE_DIR.glob("*.toml"))
SUITE_DIR = Path(__file__).parent.parent / "scenes" / "suite"
SHADOW_SCENES = sorted(str(p) for p in (SCENE_DIR / "shadows").glob("*.toml")) + [
    str(SUITE_DIR / f"{n}.toml") for n in ("teapot-shadow", "stress-shadow-acne", "stress-peter-panning",
                                           "stress-shadow-jagged")]
MIN_AGREEMENT_PER_PIXEL = 0.999  # the built-in per-pixel program
MIN_AGREEMENT_SHADOWS = 0.99  # shadow-mapped scenes (edge texels may differ: see the module doc)

MIN_AGREEMENT = 0.99  # fraction of the covered pixels away from silhouettes (phong.grade)
MIN_IOU = 0.99  # coverage masks

# Each scene with its own [render].shading, and the smooth ones again flat (and
# the flat one smooth): the same lighting at the provoking vertex instead of at
# every vertex.
# Known divergences of the software renderer, each with its cause; strict, so a fix
# turns the case into a failure until its entry is removed.
KNOWN: dict[str, str] = {}  # scene → why phong and OpenGL are known to differ (strict xfail)
CASES = [(name, None) for name in SCENE_NAMES] + [
    ("directional", "flat"), ("attenuation", "flat"), ("spot", "flat"), ("two_sided", "flat"),
    ("local_viewer", "flat"), ("headlight", "flat"), ("eight_lights", "flat"), ("flat", "smooth"),
]

FEATURES = {  # what each scene is there for; test_scenes_cover_every_feature checks it
    "directional light": ["directional"],
    "spot parameters on a directional light": ["directional_spot"],
    "positional light": ["attenuation", "local_viewer", "two_sided"],
    "spot light (exponent, cutoff)": ["spot", "headlight", "eight_lights"],
    "attenuation (kc, kl, kq)": ["attenuation", "spot", "eight_lights"],
    "local viewer": ["local_viewer"],
    "two-sided lighting, back material, open object": ["two_sided", "cull_front", "transparency_unculled"],
    "separate specular": ["separate_specular"],
    "camera-space lights": ["headlight", "eight_lights"],
    "emission": ["emission_ambient"],
    "global and per-light ambient": ["emission_ambient", "attenuation"],
    "flat shading": ["flat"],
    "smooth shading": ["directional", "spot"],
    "back-face culling": ["cull_back", "transparency"],
    "front-face culling": ["cull_front"],
    "transparency in draw order": ["transparency", "transparency_unculled"],
    "eight lights": ["eight_lights"],
    "non-square resolution": ["local_viewer", "supersampling"],
    "supersampling": ["supersampling"],
}


def load(name: str) -> scenes.Scene:
    return scenes.load(SCENE_DIR / f"{name}.toml")


@functools.cache
def both(name: str, shading: str | None) -> tuple[scenes.Frame, scenes.Frame]:
    """(phong, opengl) frames of a conformance scene, rendered once per session."""
    import phong

    scene = load(name)
    return phong.render(scene, shading=shading), opengl.render(scene, shading=shading, strict=True)


def _write_evidence(out: Path, ours: scenes.Frame, gl: scenes.Frame) -> None:
    """Both images and the 8-bit difference ×32, for a failing case."""
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(srgb_encode(ours.rgb)).save(out / "phong.png")
    Image.fromarray(srgb_encode(gl.rgb)).save(out / "opengl.png")
    d = np.abs(to_8bit(ours.rgb) - to_8bit(gl.rgb))
    Image.fromarray(np.clip(d * 32, 0, 255).astype(np.uint8)).save(out / "diff_x32.png")


# -- the conformance tests -----------------------------------------------------------


@pytest.mark.parametrize("name, shading", [
    pytest.param(n, s, id=n if s is None else f"{n}-{s}",
                 marks=[pytest.mark.xfail(strict=True, reason=KNOWN[n])] if n in KNOWN else [])
    for n, s in CASES])
def test_phong_matches_opengl(name, shading, tmp_path):
    ours, gl = both(name, shading)
    result = agreement(ours, gl)
    print(f"{name}{'' if shading is None else '-' + shading}: {result}")
    if result.iou < MIN_IOU or result.agreement < MIN_AGREEMENT:
        _write_evidence(tmp_path, ours, gl)
    assert result.iou >= MIN_IOU, f"coverage: {result}; images in {tmp_path}"
    assert result.agreement >= MIN_AGREEMENT, (
        f"{result}; worst (row, col, phong, opengl): {result.worst}; images in {tmp_path}")


def assert_agree(ours, gl, minimum: float, label: str, tmp_path) -> None:
    """The built-in programs' measure: coverage IoU and agreement ≥ `minimum`
    (images written to `tmp_path` when not)."""
    result = agreement(ours, gl)
    print(f"{label}: {result}")
    if result.iou < MIN_IOU or result.agreement < minimum:
        _write_evidence(tmp_path, ours, gl)
    assert result.iou >= MIN_IOU, f"coverage: {result}; images in {tmp_path}"
    assert result.agreement >= minimum, f"{result}; worst (row, col, phong, opengl): {result.worst}; images in {tmp_path}"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_per_pixel_matches_the_builtin_program(name, tmp_path):
    """phong per-pixel = OpenGL's built-in per-pixel program (every feature above)."""
    import phong

    scene = load(name)
    ours, gl = phong.render(scene, shading="phong"), opengl.render(scene, shading="phong", strict=True)
    assert all(p.startswith("built-in perpixel") for p in gl.metadata["programs"])
    assert_agree(ours, gl, MIN_AGREEMENT_PER_PIXEL, f"{name}-perpixel", tmp_path)


@pytest.mark.parametrize("path", SHADOW_SCENES, ids=[Path(p).stem for p in SHADOW_SCENES])
@pytest.mark.parametrize("shading", [None, "flat", "phong"])
def test_shadow_maps_match_opengl(path, shading, tmp_path):
    """Shadow maps rendered and tested in OpenGL (depth textures, GLSL) = phong's."""
    import phong

    scene = scenes.load(path)
    assert scene.render.shadows == "map"
    ours, gl = phong.render(scene, shading=shading), opengl.render(scene, shading=shading, strict=True)
    assert gl.metadata["shadows"] == "map" and all("shadow maps" in p for p in gl.metadata["programs"])
    unshadowed = phong.render(scene, shading=shading, shadows="none")
    shadowed = (to_8bit(unshadowed.rgb) - to_8bit(ours.rgb)).max(axis=2) > 8
    assert shadowed.mean() > 0.02, "the scene must have shadows to test"
    assert_agree(ours, gl, MIN_AGREEMENT_SHADOWS, f"{Path(path).stem}-{shading or 'own'}", tmp_path)


@pytest.mark.parametrize("name, shading", [("local_viewer", "phong"), ("local_viewer", "smooth"),
                                           ("eight_lights", "phong"), ("two_sided", "flat")])
def test_phong_specular_matches_opengl(name, shading):
    """The lecture's r·v specular, which fixed function cannot draw, by the built-in programs."""
    import phong

    scene = load(name)
    lecture = scene.replace(light_model=scenes.model.replace(scene.light_model, specular="phong"))
    ours, gl = phong.render(lecture, shading=shading), opengl.render(lecture, shading=shading, strict=True)
    assert all(p.startswith("built-in") for p in gl.metadata["programs"])
    result = agreement(ours, gl)
    assert result.agreement >= MIN_AGREEMENT_PER_PIXEL, f"{result}; worst: {result.worst}"
    blinn = opengl.render(scene, shading=shading, strict=True)
    assert np.abs(to_8bit(blinn.rgb) - to_8bit(gl.rgb)).max() > 2, "r·v must differ from n·h somewhere"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_layers_match_opengl(name):
    """What the depth buffer holds: the same surface (object layer) at the same
    eye-space depth, away from silhouettes; 0 and −1 where nothing is seen."""
    ours, gl = both(name, None)
    interior = ~silhouettes(ours, gl) & coverage(ours) & coverage(gl)
    same = ours.layers["object"][interior] == gl.layers["object"][interior]
    assert same.mean() >= 0.999, f"object layers differ on {(~same).sum()} of {interior.sum()} interior pixels"
    d_ours, d_gl = ours.layers["depth"][interior], gl.layers["depth"][interior]
    np.testing.assert_allclose(d_ours, d_gl, rtol=1e-3, err_msg="eye-space depth (24-bit in OpenGL)")
    outside = ~coverage(ours) & ~coverage(gl) & (gl.alpha == 0) & (ours.alpha == 0)
    assert (gl.layers["object"][outside] == -1).all() and (ours.layers["object"][outside] == -1).all()
    assert (gl.layers["depth"][outside] == 0).all() and (ours.layers["depth"][outside] == 0).all()


def test_scenes_cover_every_feature():
    for feature, names in FEATURES.items():
        for name in names:
            assert name in SCENE_NAMES, f"{feature}: scene {name!r} is missing from {SCENE_DIR}"
    shadings = {scenes.load(SCENE_DIR / f"{n}.toml").render.shading for n in SCENE_NAMES}
    assert {s for _, s in CASES if s} | shadings >= {"flat", "smooth"}
    for name in SCENE_NAMES:
        scene = load(name)
        assert scene.render.shadows == "none", f"{name}: fixed function has no shadow maps"
        assert scene.light_model.specular == "blinn", f"{name}: fixed function computes n·h only"
        # Mesa's corner (docs/lighting-model.md §1, measured): with s = 0, a light that is
        # attenuated or has a spot cutoff (directional ones too) gets the specular
        # att·spot·(n·l)^(n·l) instead of att·spot.
        if any(light.attenuated or light.spot_cutoff != 180.0 for light in scene.lights):
            for obj in scene.objects:
                for m in (scene.material_of(obj), scene.back_material_of(obj)):
                    assert m.shininess > 0, f"{name}: {obj.name} has shininess 0 under an attenuated or spot light"
        w, h = scene.camera.resolution
        assert w * h <= 160 * 120, f"{name}: keep conformance images small"


# -- the opengl backend on its own ---------------------------------------------------


def test_context_info_names_the_driver():
    info = opengl.context_info()
    assert set(info) == {"vendor", "renderer", "version"}
    assert all(isinstance(v, str) and v for v in info.values())


FACING_PLANE = """
[camera]
eye = [0.0, 0.0, 3.0]
target = [0.0, 0.0, 0.0]
resolution = [64, 48]
background = [0.25, 0.5, 0.75]

[light_model]
ambient = [0.1, 0.2, 0.3]

[[lights]]
position = [0.0, 0.6, 0.8, 0.0]
ambient = [0.05, 0.05, 0.05]
diffuse = [0.9, 0.8, 0.7]
specular = [0.5, 0.5, 0.5]

[materials.m]
ambient = [0.4, 0.4, 0.4]
diffuse = [0.5, 0.6, 0.7]
specular = [0.3, 0.2, 0.1]
shininess = 10.0
emission = [0.05, 0.0, 0.1]

[[objects]]                      # the upper half of the view: a quad facing the camera
shape = "mesh"
vertices = [[-3, 0.3, 0], [3, 0.3, 0], [3, 3, 0], [-3, 3, 0]]
faces = [[0, 1, 2, 3]]
material = "m"
"""


def test_opengl_closed_form_and_frame_conventions():
    """A directional light on a plane facing the camera: every term is constant, so
    the whole quad has the colour of the equation (docs/lighting-model.md §1), row 0 is
    the top, the background keeps its colour with alpha 0, and the layers name
    what is seen."""
    scene = scenes.parse(FACING_PLANE)
    frame = opengl.render(scene, strict=True)
    n, l = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.6, 0.8])
    h = (l + n) / np.linalg.norm(l + n)  # infinite viewer: l + (0, 0, 1)
    m, light, lm = scene.materials["m"], scene.lights[0], scene.light_model
    expected = (np.array(m.emission) + np.array(m.ambient) * lm.ambient
                + np.array(m.ambient) * light.ambient
                + n @ l * np.array(m.diffuse) * light.diffuse
                + (n @ h) ** m.shininess * np.array(m.specular) * light.specular)
    covered = coverage(frame)
    assert covered[0].all() and not covered[-1].any(), "row 0 must be the top row"
    interior = ~silhouettes(frame) & covered
    assert interior.sum() > 500
    np.testing.assert_allclose(frame.rgb[interior], np.broadcast_to(expected, (interior.sum(), 3)), atol=1e-5)
    np.testing.assert_allclose(frame.rgb[~covered], np.broadcast_to((0.25, 0.5, 0.75), ((~covered).sum(), 3)))
    assert (frame.alpha[covered] == 1).all() and (frame.alpha[~covered] == 0).all()
    assert set(np.unique(frame.layers["object"])) == {-1.0, 0.0}
    np.testing.assert_allclose(frame.layers["depth"][interior], 3.0, rtol=1e-4)
    assert frame.finite()
    assert frame.metadata["renderer"] == "opengl" and frame.metadata["unsupported"] == []
    assert frame.metadata["gl_renderer"] and frame.metadata["gl_version"] and frame.metadata["time_s"] > 0


def test_opengl_clamps_like_fixed_function():
    """Lit colours are clamped to [0, 1] per vertex (OpenGL 2.1 §2.14.8)."""
    text = FACING_PLANE.replace("diffuse = [0.9, 0.8, 0.7]", "diffuse = [9.0, 8.0, 0.0]")
    frame = opengl.render(scenes.parse(text))
    covered = coverage(frame) & ~silhouettes(frame)
    assert frame.rgb[covered][:, :2].max() == 1.0 and frame.rgb.max() <= 1.0


def test_opengl_names_what_draws_each_object():
    """Fixed function where it can; the built-in programs for per-pixel shading,
    shadow maps and r·v; what cannot be drawn is said (or raised with strict)."""
    scene = load("directional")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        frame = opengl.render(scene, shading="phong", strict=True)
        assert frame.metadata["programs"] == ["built-in perpixel"] * 2
        assert frame.metadata["unsupported"] == []
        assert opengl.render(scene).metadata["programs"] == ["fixed function (smooth)"] * 2
        shadowed = opengl.render(scene, shading="flat", shadows="map", strict=True)
        assert shadowed.metadata["programs"] == ["built-in vertexlit (flat) + shadow maps"] * 2
        assert shadowed.metadata["shadows"] == "map"
    with pytest.raises(ValueError, match="allowed"):
        opengl.render(scene, cull="sideways")
    with pytest.raises(ValueError, match="allowed"):
        opengl.render(scene, shading="gouraud")


def test_opengl_supersampling_is_a_box_over_the_grid():
    """n×n supersampling equals the box filter of the n× larger image, and the
    context is reused across sizes."""
    scene = load("flat")
    big_camera = scenes.model.replace(scene.camera, resolution=(2 * scene.camera.width, 2 * scene.camera.height))
    big = opengl.render(scene.replace(camera=big_camera), supersampling=1)
    small = opengl.render(scene, supersampling=2)
    box = big.rgba.reshape(scene.camera.height, 2, scene.camera.width, 2, 4).mean(axis=(1, 3))
    np.testing.assert_allclose(small.rgba, box, atol=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert opengl.render(scene).rgba.shape == (scene.camera.height, scene.camera.width, 4)


def _static_gl(scene):
    """The speed benchmark's baseline (`benchmarks/bench_phong.StaticGL`) for `scene`."""
    import sys

    root = str(Path(__file__).resolve().parents[1])
    if root not in sys.path:
        sys.path.insert(0, root)
    from benchmarks.bench_phong import StaticGL

    return StaticGL(scene)


@pytest.mark.parametrize("name", [n for n in SCENE_NAMES if "cull" not in n])
def test_back_faces_the_local_model_leaves_out_are_culled_by_opengl_without_a_change(name):
    """`SceneState.back_faces_hidden` — the rule by which the local model leaves back faces
    out, and by which the speed benchmark's OpenGL baseline culls them — holds for real
    OpenGL: with GL_CULL_FACE on exactly those objects its 8-bit frame is the frame with
    nothing culled, byte for byte, in every conformance scene."""
    gl = _static_gl(load(name))
    try:
        for shading in ("flat", "smooth"):
            assert gl.culling_keeps_image(shading), (name, shading)
    finally:
        gl.close()


def test_back_faces_are_kept_where_they_can_show():
    """The rule says no where a back face can be the nearest surface — the camera inside
    the sphere, a sphere through the near plane, an open plane — and says yes for the
    sphere seen from outside; inside the sphere, culling its back faces anyway does change
    OpenGL's frame (so the check above can fail)."""
    from phong.shading import scene_state

    def sphere(eye, target=(0.0, 0.0, 0.0), extra=""):
        return scenes.parse(f"""
[camera]
eye = {list(eye)}
target = {list(target)}
resolution = [48, 48]
near = 0.1
[materials.m]
diffuse = [0.8, 0.6, 0.4]
[[lights]]
position = [0.5, 0.5, 0.5, 1.0]
[[objects]]
shape = "sphere"
material = "m"
tessellation = 24
{extra}""")

    plane = '[[objects]]\nshape = "plane"\nmaterial = "m"\ntranslate = [0.0, 0.0, -3.0]\n'
    cases = {"outside": (sphere([0, 0, 4]), [True]), "inside": (sphere([0, 0, 0.3], [0, 0, -1]), [False]),
             "through the near plane": (sphere([0, 0, 1.05]), [False]),
             "an open plane beside it": (sphere([0, 0, 4], extra=plane), [True, False])}
    for label, (sc, want) in cases.items():
        assert scene_state(sc).back_faces_hidden().tolist() == want, label
    gl = _static_gl(cases["inside"][0])
    try:
        assert gl.culling_keeps_image("smooth")  # nothing culled: nothing to change
        gl.hidden = np.array([True])  # the sphere's back faces culled against the rule
        assert not gl.culling_keeps_image("smooth")
    finally:
        gl.close()
