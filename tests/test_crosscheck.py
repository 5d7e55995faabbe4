"""The two renderers check each other (issue 4).

For scenes without occlusion, `phong` per pixel with every ambient term zero must
equal the reference with direct light only and the `gl` BSDF, within the
reference's noise: a per-pixel Z-test on interior pixels as Mitsuba's own render
tests do it (per-sample variance floored at 1e-4, Šidák-corrected α = 0.01, at
least 99.75% of the pixel channels passing); coverage masks overlap with IoU ≥ 0.99.
The scenes cover every light type, local and infinite viewer, both specular forms,
camera-space lights and non-square images, with the object off centre and lit from
one side, so a flipped axis or a wrong fov axis cannot pass.

Both sides estimate the same pixel integral: the reference box-filters its samples
over each pixel, so the local model is supersampled 8 × 8 (a point-sampled pixel
differs from the pixel's mean wherever the image has an edge inside the object:
a cube's crease, the specular cut at n·l = 0). Spheres are tessellated finely so
that the band where the flat facets shadow themselves at the terminator (a real
visibility effect the local model has no counterpart for) stays under a pixel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scenes
from scenes.model import replace

import phong
import reference

SPP = 256
SUPERSAMPLING = 8
ALPHA = 0.01
PASS_RATIO = 0.9975

HEAD = """
[camera]
eye = [0.4, 0.6, 5.0]
target = [0.0, 0.0, 0.0]
fov = {fov}
resolution = [{w}, {h}]
[light_model]
ambient = [0.0, 0.0, 0.0]
local_viewer = {local}
specular = "{form}"
[render]
shading = "phong"
[reference]
bsdf = "gl"
max_depth = 2
"""

SCENES = {
    "directional-blinn-infinite-wide": (
        dict(fov=35.0, w=72, h=40, local="false", form="blinn"), """
[[lights]]
position = [-1.0, 0.8, 1.0, 0.0]
diffuse = [0.9, 0.8, 0.7]
specular = [0.9, 0.8, 0.7]
[materials.m]
diffuse = [0.7, 0.3, 0.2]
specular = [0.4, 0.4, 0.4]
shininess = 12.0
[[objects]]
shape = "sphere"
material = "m"
tessellation = 64
translate = [0.6, 0.25, 0.0]
"""),
    "point-phong-local-tall": (
        dict(fov=45.0, w=40, h=64, local="true", form="phong"), """
[[lights]]
position = [2.0, 2.5, 3.0, 1.0]
attenuation = [0.0, 0.0, 1.0]
diffuse = [6.0, 6.0, 6.0]
specular = [6.0, 6.0, 6.0]
[materials.m]
diffuse = [0.2, 0.5, 0.8]
specular = [0.3, 0.3, 0.3]
shininess = 8.0
[[objects]]
shape = "sphere"
material = "m"
tessellation = 64
translate = [-0.3, 0.5, 0.0]
scale = [1.0, 1.3, 1.0]
"""),
    "spot-blinn-local": (
        dict(fov=40.0, w=64, h=48, local="true", form="blinn"), """
[[lights]]
position = [1.0, 3.0, 3.0, 1.0]
attenuation = [0.0, 0.0, 1.0]
diffuse = [12.0, 12.0, 12.0]
specular = [12.0, 12.0, 12.0]
spot_direction = [-0.25, -0.75, -0.75]
spot_exponent = 6.0
spot_cutoff = 60.0
[materials.m]
diffuse = [0.8, 0.8, 0.3]
specular = [0.2, 0.2, 0.2]
shininess = 6.0
[[objects]]
shape = "sphere"
material = "m"
tessellation = 64
translate = [0.3, -0.2, 0.0]
"""),
    "headlight-cube-phong-infinite": (
        dict(fov=40.0, w=56, h=44, local="false", form="phong"), """
[[lights]]
position = [0.8, 0.6, 0.0, 1.0]
space = "camera"
attenuation = [0.0, 0.0, 1.0]
diffuse = [20.0, 20.0, 20.0]
specular = [20.0, 20.0, 20.0]
[materials.m]
diffuse = [0.6, 0.6, 0.6]
specular = [0.3, 0.2, 0.1]
shininess = 4.0
[[objects]]
shape = "cube"
material = "m"
translate = [-0.4, 0.2, 0.0]
rotate = [[30.0, 0.0, 1.0, 0.0], [20.0, 1.0, 0.0, 0.0]]
scale = 0.8
"""),
    "two-lights-cylinder-blinn": (
        dict(fov=38.0, w=48, h=60, local="false", form="blinn"), """
[[lights]]
position = [1.0, 0.3, 0.5, 0.0]
diffuse = [0.6, 0.2, 0.2]
specular = [0.6, 0.2, 0.2]
[[lights]]
position = [-3.0, 2.0, 2.0, 1.0]
attenuation = [0.0, 0.0, 1.0]
diffuse = [0.3, 3.0, 6.0]
specular = [0.3, 3.0, 6.0]
[materials.m]
diffuse = [0.7, 0.7, 0.7]
specular = [0.3, 0.3, 0.3]
shininess = 10.0
[[objects]]
shape = "cylinder"
material = "m"
translate = [0.2, -0.3, 0.0]
rotate = [[25.0, 1.0, 0.0, 1.0]]
scale = [0.9, 1.2, 0.9]
tessellation = 48
"""),
}


def load(name):
    params, body = SCENES[name]
    return scenes.parse(HEAD.format(**params) + body)


def interior(mask):
    """Pixels whose 3×3 neighbourhood is all covered (silhouettes are box-filtered in
    the reference and point-sampled in the local model)."""
    m = np.pad(mask, 1)
    out = np.ones_like(mask)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out &= m[1 + dy:1 + dy + mask.shape[0], 1 + dx:1 + dx + mask.shape[1]]
    return out


def z_test(mean, sample_count, expected, per_sample_var, significance=ALPHA):
    """Mitsuba's render-test Z-test: per-channel p-values against a Šidák-corrected
    significance. Returns the fraction of channels that pass."""
    from scipy.special import erfc

    var = np.maximum(per_sample_var, 1e-4)
    z = np.abs(mean - expected) * np.sqrt(sample_count / var)
    p_value = erfc(z / math.sqrt(2.0))
    alpha = 1.0 - (1.0 - significance) ** (1.0 / mean.size)
    return float(np.mean(p_value > alpha))


@pytest.fixture(scope="module")
def rendered():
    out = {}
    for name in SCENES:
        scene = load(name)
        local = phong.render(scene, shading="phong", supersampling=SUPERSAMPLING)
        ref = reference.render(scene, spp=SPP, bsdf="gl", max_depth=2, seed=3)
        out[name] = (scene, local, ref)
    return out


@pytest.mark.parametrize("name", list(SCENES))
def test_local_model_equals_reference_direct_gl(rendered, name):
    scene, local, ref = rendered[name]
    assert local.rgb.shape == ref.rgb.shape == (scene.camera.height, scene.camera.width, 3)
    inside = interior(local.alpha > 0.5) & interior(ref.alpha > 0.999)
    assert inside.sum() > 150, "the object must cover a fair part of the image"
    n = ref.metadata["spp"]
    per_sample_var = ref.layers["variance"][inside] * n
    ratio = z_test(ref.rgb[inside], n, local.rgb[inside], per_sample_var)
    rel = np.abs(ref.rgb[inside] - local.rgb[inside]).mean() / local.rgb[inside].mean()
    assert ratio >= PASS_RATIO, f"{name}: {ratio:.4%} of channels pass (mean rel. diff {rel:.3%})"
    assert rel < 0.01


@pytest.mark.parametrize("name", list(SCENES))
def test_coverage_masks_agree(rendered, name):
    _, local, ref = rendered[name]
    a, b = local.alpha > 0.5, ref.alpha > 0.5
    iou = (a & b).sum() / (a | b).sum()
    assert iou >= 0.99, f"{name}: coverage IoU {iou:.4f}"


def test_a_mirrored_image_would_fail(rendered):
    """The test has teeth: the reference flipped left-right or upside down does not pass."""
    scene, local, ref = rendered["directional-blinn-infinite-wide"]
    n = ref.metadata["spp"]
    tested = 0
    for flip in (np.fliplr, np.flipud):
        rgb, var, alpha = flip(ref.rgb), flip(ref.layers["variance"]), flip(ref.alpha)
        inside = interior(local.alpha > 0.5) & interior(alpha > 0.999)
        if inside.sum() < 50:
            continue  # the flip moved the object off itself: coverage fails instead
        assert z_test(rgb[inside], n, local.rgb[inside], var[inside] * n) < PASS_RATIO
        tested += 1
    assert tested == 2


def test_a_wrong_fov_axis_would_fail():
    """Mitsuba's default fov axis is x: on a non-square image that scales the picture."""
    scene = load("directional-blinn-infinite-wide")
    local = phong.render(scene, shading="phong", supersampling=SUPERSAMPLING)
    cam = scene.camera
    wrong_fov = math.degrees(2 * math.atan(math.tan(math.radians(cam.fov) / 2) * cam.aspect))
    wrong = scene.replace(camera=replace(cam, fov=wrong_fov))
    ref = reference.render(wrong, spp=16, bsdf="gl", max_depth=2)
    a, b = local.alpha > 0.5, ref.alpha > 0.5
    assert (a & b).sum() / (a | b).sum() < 0.9
