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
from pathlib import Path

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

# Each scene: a camera, lights and one object, lit per pixel with the gl BSDF, direct light only
CROSSCHECK = Path(__file__).parent / "scenes" / "crosscheck"
SCENES = sorted(p.stem for p in CROSSCHECK.glob("*.toml"))


def load(name):
    return scenes.load(CROSSCHECK / f"{name}.toml")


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
