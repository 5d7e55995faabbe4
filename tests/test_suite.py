"""The built-in suite: every scene loads, says what it shows, and renders without
NaN or infinity in any frame, with both renderers, at every shading mode and at
every value of its sweeps.

Renders are small (`SMALL` pixels across, the scene's aspect ratio kept) and the
path tracer takes `SPP` samples: these tests look for broken numbers, not noise.
"""

from __future__ import annotations

import numpy as np
import pytest

import scenes
from reports.check import resized
from scenes.geometry import build
from scenes.loader import with_value
from scenes.model import SHADINGS

SUITE = {p.stem: p for p in scenes.builtin_scenes()}
NAMES = sorted(SUITE)
SMALL = 48
SPP = 4

# The suite must show what the lecture and the issue ask for; one scene each.
REQUIRED = [
    "foley-room", "teapot-tessellation", "ambient-diffuse-grid", "shininess-sweep", "specular-only",
    "two-directional-lights", "two-sided", "positional-vs-directional", "shading-modes",
    "emissive-object", "transparency", "teapot-shadow",
    "stress-gouraud-highlight", "stress-mach-bands", "stress-shadow-acne", "stress-peter-panning",
    "stress-shadow-jagged", "stress-transparency-order", "stress-fireflies", "stress-grazing-light",
    "stress-light-inside", "stress-degenerate-triangles", "stress-shininess-128", "stress-clipping",
    "stress-near-plane",
]


def load(name: str) -> scenes.Scene:
    return scenes.load(SUITE[name])


def assert_finite(frame, what: str):
    bad = {"rgba": int(np.count_nonzero(~np.isfinite(frame.rgba)))}
    for layer, data in frame.layers.items():
        if np.issubdtype(np.asarray(data).dtype, np.floating):
            bad[layer] = int(np.count_nonzero(~np.isfinite(data)))
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"{what}: non-finite values (count per layer): {bad}"


def test_suite_is_complete():
    missing = [n for n in REQUIRED if n not in SUITE]
    assert not missing, f"scenes/suite lacks {missing}"


@pytest.mark.parametrize("name", NAMES)
def test_scene_validates_and_builds(name):
    scene = load(name)
    assert scene.name == name
    geom = build(scene)
    assert geom.triangle_count > 0
    assert np.isfinite(geom.positions).all() and np.isfinite(geom.normals).all()


@pytest.mark.parametrize("name", NAMES)
def test_scene_has_a_description(name):
    text = " ".join(load(name).description.split())
    assert len(text) >= 80, f"{name}: the description should say what the scene shows ({text!r})"


@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith("stress-")])
def test_stress_scene_has_a_sweep(name):
    scene = load(name)
    assert scene.sweeps, f"{name}: a stress scene needs [[sweeps]] for its stability curve"
    for sw in scene.sweeps:
        assert 3 <= len(sw.values) <= 5, f"{name}: {sw.key} has {len(sw.values)} values (keep 3–5)"


# The scenes a lecture shows, big enough to look at (issue 9: at least 256² pixels);
# the stress scenes stay small, their point is one failure each.
LECTURE = ("ambient-diffuse-grid", "emissive-object", "foley-room", "positional-vs-directional", "shading-modes",
           "shininess-sweep", "specular-only", "teapot-shadow", "teapot-tessellation", "transparency",
           "two-directional-lights", "two-sided")


@pytest.mark.parametrize("name", NAMES)
def test_modest_size(name):
    """The report renders the whole suite in minutes: keep each scene small, the
    lecture's scenes at least 256² pixels."""
    scene = load(name)
    w, h = scene.camera.resolution
    assert w * h <= 384 * 240, f"{name}: {w}×{h}"
    if name in LECTURE:
        assert w * h >= 256 * 256, f"{name}: {w}×{h}, below 256² pixels"
    assert scene.reference.spp <= 256, f"{name}: {scene.reference.spp} spp"


def test_lecture_scenes_are_in_the_suite():
    assert set(LECTURE) <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_local_model_finite(name):
    import phong

    scene = resized(load(name), SMALL)
    assert_finite(phong.render(scene), f"{name} (phong, its own shading)")
    for shading in SHADINGS:
        assert_finite(phong.render(scene, shading=shading), f"{name} (phong, {shading})")


@pytest.mark.parametrize("name", NAMES)
def test_reference_finite(name):
    import reference

    frame = reference.render(resized(load(name), SMALL), spp=SPP)
    assert_finite(frame, f"{name} (reference, {SPP} spp)")


def _sweep_variants():
    for name in NAMES:
        for sw in load(name).sweeps:
            for v in sw.values:
                yield pytest.param(name, sw.key, v, id=f"{name}-{sw.key}={v}")


@pytest.mark.slow
@pytest.mark.parametrize("name,key,value", list(_sweep_variants()))
def test_sweep_variants_finite(name, key, value):
    import phong
    import reference

    scene = resized(with_value(load(name), key, value), SMALL)
    assert_finite(phong.render(scene), f"{name} with {key} = {value!r} (phong)")
    if not key.startswith("render."):  # render.* changes the local model only
        spp = min(int(value), SPP) if key == "reference.spp" else SPP
        assert_finite(reference.render(scene, spp=spp), f"{name} with {key} = {value!r} (reference)")
