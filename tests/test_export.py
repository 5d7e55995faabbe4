"""The Mitsuba export round-trips: the XML (and its PLY meshes) renders the image
`reference.render` renders, within noise; the portable file uses only Mitsuba's
built-in plugins and says what that changes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scenes
import scenes.runtime

mi = scenes.runtime.mitsuba()
import reference  # noqa: E402
from reference.export import export_mitsuba  # noqa: E402

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
SCENE = (SCENES / "export-check.toml").read_text()


@pytest.fixture(scope="module")
def scene():
    return scenes.parse(SCENE)


def test_export_round_trips(scene, tmp_path):
    notes = export_mitsuba(scene, tmp_path / "scene.xml")
    assert isinstance(notes, list) and all(isinstance(n, str) for n in notes)
    plys = sorted((tmp_path / "scene-meshes").glob("*.ply"))
    assert len(plys) == len(scene.objects)
    loaded = mi.load_file(str(tmp_path / "scene.xml"))
    spp = 64
    images = np.stack([np.asarray(mi.render(loaded, spp=spp, seed=100 + k))[..., :4] for k in range(4)])
    exported = images.mean(0)
    ref = reference.render(scene, spp=4 * spp, seed=5)
    assert exported.shape == ref.rgba.shape
    # within noise: the two independent estimates differ by less than 4.5 combined σ
    var_exported = images[..., :3].var(0, ddof=1) / 4
    sigma = np.sqrt(var_exported + ref.layers["variance"] + 1e-6)
    z = np.abs(exported[..., :3] - ref.rgb) / sigma
    assert np.mean(z < 4.5) > 0.995
    assert abs(exported[..., :3].mean() / ref.rgb.mean() - 1) < 0.01
    np.testing.assert_allclose(exported[..., 3].mean(), ref.alpha.mean(), atol=0.01)


def test_portable_uses_builtin_plugins_only(scene, tmp_path):
    notes = export_mitsuba(scene, tmp_path / "portable.xml", portable=True)
    text = (tmp_path / "portable.xml").read_text()
    assert "lightgap_" not in text
    assert "roughplastic" in text and 'type="spot"' in text and 'type="path"' in text
    joined = " ".join(notes)
    assert "roughplastic" in joined and "spot" in joined and "path" in joined
    loaded = mi.load_file(str(tmp_path / "portable.xml"))
    img = np.asarray(mi.render(loaded, spp=16))
    assert np.isfinite(img).all() and img[..., :3].mean() > 0


def test_portable_diffuse_scene_matches(tmp_path):
    """Where the mapping is exact (diffuse materials, point lights) the portable file
    renders the reference image."""
    text = SCENE.replace("specular = [0.3, 0.3, 0.3]", "specular = [0.0, 0.0, 0.0]")
    text = text.split("[[lights]]\nposition = [-1.0")[0] + "[materials.shiny]" + text.split("[materials.shiny]")[1]
    scene = scenes.parse(text)
    export_mitsuba(scene, tmp_path / "p.xml", portable=True)
    loaded = mi.load_file(str(tmp_path / "p.xml"))
    img = np.mean([np.asarray(mi.render(loaded, spp=64, seed=k))[..., :3] for k in range(4)], axis=0)
    ref = reference.render(scene, spp=256, seed=9)
    assert abs(img.mean() / ref.rgb.mean() - 1) < 0.01
