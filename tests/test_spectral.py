"""Spectra in scenes and the spectral reference (issue 14): the RGB of a spectrum against
colour-science, bad spectra as errors, and physics checks of the spectral render —
flat reflectances under D65 as in RGB, the white furnace, one diffuse plane by hand."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import reference
import scenes
from scenes import spectra

ROOT = Path(__file__).resolve().parent.parent
LIGHTGAP = ROOT / ".venv" / "bin" / "lightgap"

HEAD = """
[camera]
eye = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
resolution = [24, 16]
[light_model]
ambient = [0.0, 0.0, 0.0]
"""


def _grid_sd(values, name="s"):
    import colour

    return colour.SpectralDistribution(dict(zip(spectra.GRID_NM, values)), name=name)


def _colour_science_rgb(wl, values, kind):
    """colour-science's own: sd_to_XYZ (integration on the 1 nm grid, the CIE 1931 2°
    observer; D65 for a reflectance, E for a light) → XYZ_to_sRGB without the transfer curve."""
    import colour

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    sd = _grid_sd(np.interp(spectra.GRID_NM, wl, values))
    if kind == "reflectance":
        d65 = colour.SDS_ILLUMINANTS["D65"]
        illum = _grid_sd(np.interp(spectra.GRID_NM, d65.wavelengths, d65.values), "D65")
        XYZ = colour.sd_to_XYZ(sd, cmfs, illum, method="Integration") / 100.0
    else:
        XYZ = colour.sd_to_XYZ(sd, cmfs, _grid_sd(np.ones(len(spectra.GRID_NM)), "E"), method="Integration")
        XYZ = XYZ / XYZ[1]  # luminance 1
    return colour.XYZ_to_sRGB(XYZ, apply_cctf_encoding=False)


@pytest.mark.parametrize("kind", ["reflectance", "light"])
def test_rgb_of_a_spectrum_is_colour_sciences(kind):
    rng = np.random.default_rng(3)
    wl = np.concatenate([[390.0], np.sort(rng.uniform(391.0, 719.0, 38)), [720.0]])
    values = rng.uniform(0.0, 1.0, len(wl))
    sp = spectra.parse({"wavelengths": wl.tolist(), "values": values.tolist()}, kind=kind, key="k", scene_file=None)
    np.testing.assert_allclose(sp.rgb, _colour_science_rgb(wl, values, kind), atol=1e-6, rtol=0)


def test_a_d65_light_is_white_and_its_scale_is_its_luminance():
    sp = spectra.parse({"illuminant": "D65", "scale": 3.0}, kind="light", key="k", scene_file=None)
    np.testing.assert_allclose(sp.rgb, 3.0, rtol=3e-4)
    assert float(spectra.light_XYZ(sp.on_grid())[1]) == pytest.approx(3.0, rel=1e-12)


def test_scene_keeps_rgb_in_the_field_and_the_spectrum_beside_it(tmp_path):
    (tmp_path / "r.csv").write_text("# a flat grey\n380, 0.25\n550,0.25 # middle\n800 0.25\n")
    s = scenes.parse(HEAD + """
[[lights]]
diffuse = { illuminant = "FL11" }
[materials.m]
diffuse = { file = "r.csv" }
[[objects]]
shape = "sphere"
material = "m"
""", file=tmp_path / "a.toml")
    m = s.materials["m"]
    np.testing.assert_allclose(m.diffuse, 0.25, rtol=3e-4)
    assert m.spectrum("diffuse").source == 'file "r.csv"' and m.spectrum("specular") is None
    assert s.lights[0].spectrum("diffuse").kind == "light"
    assert spectra.has_spectra(s) and spectra.spectral_reference(s)
    assert not spectra.spectral_reference(s, "off") and not spectra.spectral_reference(s.replace(
        reference=scenes.model.replace(s.reference, spectral=False)))


BAD = [  # (the colour's table, the key path the message names, words it says)
    ('{ wavelengths = [400, 700, 600], values = [0.1, 0.2, 0.3] }', "materials.m.diffuse.wavelengths", "not increasing"),
    ('{ wavelengths = [0, 400, 700], values = [0.1, 0.2, 0.3] }', "materials.m.diffuse.wavelengths", "not positive"),
    ('{ wavelengths = [420, 700], values = [0.1, 0.2] }', "materials.m.diffuse.wavelengths", "does not cover"),
    ('{ wavelengths = [400, 650], values = [0.1, 0.2] }', "materials.m.diffuse.wavelengths", "does not cover"),
    ('{ wavelengths = [400, 700], values = [0.1, -0.2] }', "materials.m.diffuse.values", "negative"),
    ('{ wavelengths = [400, 700], values = [0.1, 1.2] }', "materials.m.diffuse.values", "above 1"),
    ('{ wavelengths = [400, 700], values = [0.5, 0.6], scale = 2 }', "materials.m.diffuse.values", "above 1"),
    ('{ file = "bad.csv" }', "materials.m.diffuse.file", "bad.csv:3"),
    ('{ file = "missing.csv" }', "materials.m.diffuse.file", "not found"),
    ('{ illuminant = "D65" }', "materials.m.diffuse.illuminant", "not a reflectance"),
    ('{ illuminant = "D66" }', "materials.m.emission.illuminant", 'did you mean "D65"'),
    ('{ wavelengths = [400, 700] }', "materials.m.diffuse", "gives wavelengths"),
    ('{ colour = "red" }', "materials.m.diffuse.colour", "unknown key"),
]


@pytest.mark.parametrize("table, key, words", BAD)
def test_a_bad_spectrum_is_exit_2_with_the_key_path_and_the_file(tmp_path, table, key, words):
    (tmp_path / "bad.csv").write_text("400, 0.1\n500, 0.2\n600\n700, 0.3\n")
    field = "emission" if ".emission" in key else "diffuse"
    path = tmp_path / "s.toml"
    path.write_text(HEAD + f"[materials.m]\n{field} = {table}\n[[objects]]\nshape = \"sphere\"\nmaterial = \"m\"\n")
    r = subprocess.run([str(LIGHTGAP), "validate", str(path)], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONWARNINGS="ignore"))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert str(path) in r.stderr and f"{key}:" in r.stderr and words in r.stderr, r.stderr


def _means(frame, mask):
    """Per-channel mean over `mask` and its standard error (the variance layer)."""
    var = frame.layers["variance"][mask]
    return frame.rgb[mask].mean(0), np.sqrt(var.sum(0)) / mask.sum()


def test_flat_reflectances_under_d65_render_the_same_spectral_and_rgb():
    s = scenes.parse(HEAD + """
[[lights]]
position = [0.3, 0.5, 1.0, 0.0]
diffuse = { illuminant = "D65" }
specular = { illuminant = "D65" }
[materials.grey]
diffuse = { wavelengths = [360, 830], values = [0.6, 0.6] }
specular = { wavelengths = [360, 830], values = [0.2, 0.2] }
shininess = 20
[[objects]]
shape = "sphere"
material = "grey"
[[objects]]
shape = "plane"
material = "grey"
translate = [0.0, -1.0, 0.0]
scale = [4.0, 1.0, 4.0]
""")
    rgb = reference.render(s, spp=64, seed=1, spectral=False)
    spec = reference.render(s, spp=64, seed=2)
    assert rgb.metadata["variant"].endswith("_rgb") and spec.metadata["variant"].endswith("_spectral")
    mask = rgb.rgba[..., 3] > 0
    (a, ea), (b, eb) = _means(rgb, mask), _means(spec, mask)
    assert np.all(np.abs(a - b) < 4.0 * np.hypot(ea, eb) + 2e-3 * a), (a, b, ea, eb)


def test_the_white_furnace_holds_spectrally():
    """Inside a closed sphere that emits L_e (D65) and reflects ρ at every wavelength,
    the radiance is L_e/(1 − ρ) at every wavelength: so in RGB too."""
    import pyvista as pv

    sph = pv.Sphere(radius=1.0, theta_resolution=24, phi_resolution=24).triangulate()
    v = np.asarray(sph.points)
    f = np.asarray(sph.faces).reshape(-1, 4)[:, 1:][:, ::-1]  # reversed: fronts face inwards
    rho, le = 0.5, 0.2
    s = scenes.parse(f"""
[camera]
eye = [0.0, 0.0, 0.0]
target = [0.0, 0.0, -1.0]
fov = 60.0
resolution = [16, 16]
[materials.inside]
diffuse = {{ wavelengths = [360, 830], values = [{rho}, {rho}] }}
emission = {{ illuminant = "D65", scale = {le} }}
[[objects]]
shape = "mesh"
material = "inside"
normals = "faceted"
vertices = [{", ".join(f"[{a:.7f}, {b:.7f}, {c:.7f}]" for a, b, c in v)}]
faces = [{", ".join(f"[{a}, {b}, {c}]" for a, b, c in f)}]
""")
    frame = reference.render(s, spp=64, seed=4)
    assert frame.metadata["variant"].endswith("_spectral") and frame.metadata["integrator_mode"] == "full"
    white = np.asarray(s.materials["inside"].emission) / le  # D65 at luminance 1: ≈ (1, 1, 1)
    np.testing.assert_allclose(frame.rgb.reshape(-1, 3).mean(0), le / (1 - rho) * white, rtol=0.02)
    np.testing.assert_allclose(frame.layers["direct"].reshape(-1, 3).mean(0), le * (1 + rho) * white, rtol=0.02)


def test_mitsubas_spectral_output_is_the_hand_integration_for_one_diffuse_plane():
    """A Lambertian plane facing a directional light of spectrum S (luminance Y = 1):
    irradiance π·S(λ), outgoing radiance R(λ)·S(λ), so each pixel is
    M_XYZ→sRGB · Σ R·S·x̄ȳz̄ / Σ ȳ (the observer's sums on the 1 nm grid)."""
    s = scenes.parse("""
[camera]
eye = [0.0, 0.0, 3.0]
target = [0.0, 0.0, 0.0]
fov = 20.0
resolution = [16, 16]
[light_model]
ambient = [0.0, 0.0, 0.0]
[[lights]]
position = [0.0, 0.0, 1.0, 0.0]
diffuse = { illuminant = "FL11" }
specular = { illuminant = "FL11" }
[materials.orange]
diffuse = { wavelengths = [380, 500, 560, 600, 780], values = [0.05, 0.06, 0.3, 0.7, 0.8] }
[[objects]]
shape = "plane"
material = "orange"
rotate = [[90.0, 1.0, 0.0, 0.0]]
scale = [4.0, 1.0, 4.0]
""")
    light, mat = s.lights[0].spectrum("diffuse"), s.materials["orange"].spectrum("diffuse")
    expected = spectra.XYZ_to_linear_sRGB(spectra.light_XYZ(mat.on_grid() * light.on_grid()))
    frame = reference.render(s, spp=256, seed=7)
    assert frame.metadata["variant"].endswith("_spectral") and frame.rgba[..., 3].min() == 1.0
    got, err = _means(frame, frame.rgba[..., 3] > 0)
    assert np.all(np.abs(got - expected) < 4.0 * err + 2e-3 * np.abs(expected)), (got, expected, err)
    rgb = np.asarray(mat.rgb) * np.asarray(light.rgb)  # what multiplying RGB gives: far from it
    assert np.abs(rgb - expected).max() > 10 * err.max()


def test_render_spectral_off_on_and_the_exr_says_the_variant(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + """
[[lights]]
diffuse = { illuminant = "FL11" }
[[objects]]
shape = "sphere"
tessellation = 8
""")
    for flag, ending in (("auto", "_spectral"), ("off", "_rgb")):
        out = tmp_path / f"{flag}.exr"
        r = subprocess.run([str(LIGHTGAP), "render", str(path), "--renderer", "reference", "--spp", "4",
                            "--spectral", flag, "--no-cache", "-o", str(out)], capture_output=True, text=True,
                           timeout=300, env=dict(os.environ, PYTHONWARNINGS="ignore"))
        assert r.returncode == 0, r.stderr
        meta = scenes.Frame.read_exr(out).metadata
        assert meta["variant"].endswith(ending), (flag, meta["variant"])
    rgb_only = scenes.parse(HEAD + "[[lights]]\n[[objects]]\nshape = \"sphere\"\n")
    assert not spectra.spectral_reference(rgb_only) and spectra.spectral_reference(rgb_only, "on")


def test_the_narrow_band_suite_scene_has_a_large_rgb_vs_spectral_step():
    s = scenes.load(Path(scenes.__file__).parent / "suite" / "narrow-band-light.toml")
    small = s.replace(camera=scenes.model.replace(s.camera, resolution=(48, 32)))
    rgb = reference.render(small, spp=32, seed=1, spectral=False)
    spec = reference.render(small, spp=32, seed=2)
    import phong

    obj = phong.render(small).layers["object"]
    orange, green = (obj == 0), (obj == 1)
    (ro, _), (so, eo) = _means(rgb, orange), _means(spec, orange)
    (rg, _), (sg, eg) = _means(rgb, green), _means(spec, green)
    assert so[0] < 0.93 * ro[0] and so[0] + 4 * eo[0] < ro[0]  # the orange's red: less under FL11
    assert sg[1] > 1.05 * rg[1] and sg[1] - 4 * eg[1] > rg[1]  # the green's green: more
    json.dumps(spec.metadata)  # the metadata stays JSON (the EXR header)


def test_a_spectrum_outside_the_srgb_gamut_is_clipped_for_rgb_and_said(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + "[materials.m]\nemission = { wavelengths = [360, 365, 830], values = [1, 0, 0] }\n"
                    "[[objects]]\nshape = \"sphere\"\nmaterial = \"m\"\n")
    m = scenes.load(path).materials["m"]
    assert min(m.emission) == 0.0 and m.spectrum("emission").clipped[1] > 1.0  # violet: green below 0
    r = subprocess.run([str(LIGHTGAP), "validate", str(path)], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONWARNINGS="ignore"))
    assert r.returncode == 0 and "materials.m.emission" in r.stderr and "outside the sRGB gamut" in r.stderr, r.stderr
