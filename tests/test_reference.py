"""reference.render: units, camera, layers, noise, stopping rules, the integrator
it picks, and the physics of its lights against closed forms."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import scenes
import reference
from reference.render import sampler_count, valid_floor
from reference.translate import direct_light_is_exact

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)


def scene(body: str, *, res=(40, 32), eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), fov=40.0, extra=""):
    head = f"""
[camera]
eye = {list(eye)}
target = {list(target)}
fov = {fov}
resolution = {list(res)}
{extra}
[light_model]
ambient = [0.0, 0.0, 0.0]
"""
    return scenes.parse(head + body)


SPHERE = """
[[lights]]
position = [1.0, 1.0, 1.0, 0.0]
[materials.m]
diffuse = [0.7, 0.5, 0.3]
[[objects]]
shape = "sphere"
material = "m"
"""

# a wall facing +z (the camera), filling the view: a plane rotated up
WALL = """
[materials.wall]
diffuse = [{d}, {d}, {d}]
[[objects]]
shape = "plane"
material = "wall"
rotate = [[90.0, 1.0, 0.0, 0.0]]
scale = 10.0
"""


# -- the frame -------------------------------------------------------------------

def test_frame_layers_and_metadata():
    f = reference.render(scene(SPHERE), spp=16)
    assert f.rgba.shape == (32, 40, 4)
    assert set(f.layers) == {"direct", "indirect", "variance"}
    assert f.layers["variance"].shape == (32, 40, 3)
    np.testing.assert_allclose(f.layers["direct"] + f.layers["indirect"], f.rgb, atol=1e-6)
    for key in ("spp", "time_s", "variant", "integrator", "sampler", "integrator_mode", "integrator_reason",
                "passes", "notes", "relative_error"):
        assert key in f.metadata
    assert f.metadata["spp"] == 16 and f.metadata["sampler"] == "multijitter"
    assert f.finite()


def test_row_zero_is_the_top_row_and_x_is_not_mirrored():
    """A small sphere up and to the left on a wide image lands in the top-left."""
    body = SPHERE.replace('material = "m"', 'material = "m"\ntranslate = [-1.2, 0.6, 0.0]\nscale = 0.3')
    f = reference.render(scene(body, res=(64, 32)), spp=4)
    ys, xs = np.nonzero(f.alpha > 0.5)
    assert ys.mean() < 16 and xs.mean() < 32
    # and the vertical fov is camera.fov: the sphere's angular size
    h_px = ys.max() - ys.min() + 1
    expected = 2 * math.degrees(math.asin(0.3 / math.dist((-1.2, 0.6, 0), (0, 0, 5)))) / 40.0 * 32
    assert abs(h_px - expected) <= 2


def test_same_seed_same_image_other_seed_other_noise():
    s = scene(SPHERE)
    a, b = reference.render(s, spp=8, seed=1), reference.render(s, spp=8, seed=1)
    c = reference.render(s, spp=8, seed=2)
    np.testing.assert_array_equal(a.rgba, b.rgba)
    assert np.abs(a.rgba - c.rgba).max() > 0


def test_background_is_composited_and_lights_nothing():
    bg = "background = [0.2, 0.4, 0.6]"
    f = reference.render(scene(SPHERE, extra=bg), spp=8)
    g = reference.render(scene(SPHERE), spp=8)
    empty = f.alpha == 0
    np.testing.assert_allclose(f.rgb[empty], np.broadcast_to([0.2, 0.4, 0.6], f.rgb[empty].shape), atol=1e-6)
    solid = f.alpha == 1
    np.testing.assert_allclose(f.rgb[solid], g.rgb[solid], atol=1e-6)


# -- units: the same light, physically ---------------------------------------------

def test_directional_irradiance_is_pi_times_diffuse():
    """A Lambertian wall of albedo ρ under a directional light of diffuse d at angle θ:
    L = ρ·d·cosθ (the local model's value, since irradiance is π·d)."""
    body = "[[lights]]\nposition = [0.0, 0.6, 0.8, 0.0]\ndiffuse = [0.5, 1.0, 2.0]\n" + WALL.format(d=0.5)
    for bsdf in ("physical", "gl"):
        f = reference.render(scene(body), spp=4, bsdf=bsdf)
        np.testing.assert_allclose(f.rgb.mean((0, 1)), 0.5 * np.array([0.5, 1.0, 2.0]) * 0.8, rtol=1e-4)


def test_point_light_falls_off_inverse_square():
    """Intensity π·d: the wall's centre at distance r straight ahead gets E = π·d/r²,
    L = ρ·d/r²; and the notes say OpenGL's default attenuation has no fall-off."""
    body = "[[lights]]\nposition = [0.0, 0.0, 2.0, 1.0]\ndiffuse = [4.0, 4.0, 4.0]\n" + WALL.format(d=0.5)
    f = reference.render(scene(body, res=(33, 33), fov=2.0), spp=4)
    centre = f.rgb[16, 16]
    np.testing.assert_allclose(centre, 0.5 * 4.0 / 2.0 ** 2, rtol=2e-3)
    assert any("inverse-square" in n for n in f.metadata["notes"])


def test_spot_profile_is_s_to_the_exponent_with_a_hard_cutoff():
    """A spot straight down at a floor: L(x) = ρ·d·s^e·cosθ/r² with s = cosθ inside the
    cone, 0 outside."""
    s = scenes.load(SCENES / "spot-floor.toml")
    spot = s.lights[0]
    h, e, cutoff = spot.position[1], spot.spot_exponent, spot.spot_cutoff
    assert (h, e, cutoff) == (2.0, 5.0, 30.0) and s.camera.resolution == (64, 64)
    f = reference.render(s, spp=16, max_depth=2)
    # the ray through each pixel centre meets the floor at (x, 0, z)
    cam = s.camera
    j, i = np.mgrid[0:64, 0:64]
    ndc_x, ndc_y = (2 * (i + 0.5) / 64 - 1), 1 - 2 * (j + 0.5) / 64
    t = math.tan(math.radians(cam.fov) / 2)
    eye_from_world = cam.eye_from_world()
    d_eye = np.stack([ndc_x * t, ndc_y * t, -np.ones_like(ndc_x)], -1)
    d_world = d_eye @ eye_from_world[:3, :3]
    o = np.array(cam.eye)
    p = o + d_world * (-o[1] / d_world[..., 1:2])
    r2 = p[..., 0] ** 2 + p[..., 2] ** 2 + h * h
    cos = h / np.sqrt(r2)
    want = np.where(cos >= math.cos(math.radians(cutoff)), cos ** e * cos / r2, 0.0)
    inside = cos >= math.cos(math.radians(cutoff)) + 0.02
    outside = cos <= math.cos(math.radians(cutoff)) - 0.02
    np.testing.assert_allclose(f.rgb[..., 0][inside], want[inside], rtol=0.03)
    assert np.abs(f.rgb[..., 0][outside]).max() == 0.0


def test_sphere_light_has_the_power_of_the_point_light():
    """radius > 0: a spherical area light of the same power lights a distant wall as
    the point light does (exactly, for a fully visible sphere)."""
    point = "[[lights]]\nposition = [0.0, 0.0, 3.0, 1.0]\ndiffuse = [9.0, 9.0, 9.0]\n" + WALL.format(d=0.5)
    area = point.replace("diffuse = [9.0, 9.0, 9.0]", "diffuse = [9.0, 9.0, 9.0]\nradius = 0.3")
    kw = dict(res=(24, 24), eye=(0.0, 0.0, 2.0), fov=30.0)  # the light is behind the camera
    a = reference.render(scene(point, **kw), spp=16, max_depth=2)
    b = reference.render(scene(area, **kw), spp=64, max_depth=2)
    np.testing.assert_allclose(b.rgb.mean(), a.rgb.mean(), rtol=0.01)
    assert any("spherical area light" in n for n in b.metadata["notes"])


def test_local_only_light_is_left_out_of_the_reference():
    """local_only: the light stands in for an emissive object in the local model;
    the reference is lit by the object alone."""
    lit = "[[lights]]\nposition = [0.0, 0.0, 3.0, 1.0]\n" + WALL.format(d=0.5)
    out = lit.replace("position = [0.0, 0.0, 3.0, 1.0]", "position = [0.0, 0.0, 3.0, 1.0]\nlocal_only = true")
    assert reference.render(scene(lit), spp=4, max_depth=2).rgb.mean() > 0.01
    f = reference.render(scene(out), spp=4, max_depth=2)
    assert f.rgb.max() == 0.0
    assert any("local_only" in n for n in f.metadata["notes"])


def test_emissive_surface_shows_its_emission():
    body = WALL.format(d=0.0).replace("[materials.wall]", "[materials.wall]\nemission = [0.3, 0.6, 0.9]")
    f = reference.render(scene(body), spp=4)
    np.testing.assert_allclose(f.rgb.mean((0, 1)), [0.3, 0.6, 0.9], rtol=1e-4)
    np.testing.assert_allclose(f.layers["indirect"], 0.0, atol=1e-7)


def test_alpha_is_coverage_and_shadows_pass_its_transmission():
    """A wall of alpha 0.25 in front of the camera: coverage 0.25; a floor behind a
    half-transparent occluder gets half the light."""
    f = reference.render(scene(WALL.format(d=0.5).replace("[materials.wall]", "[materials.wall]\nalpha = 0.25")),
                         spp=64)
    assert f.alpha.mean() == pytest.approx(0.25, abs=0.02)
    body = """
[[lights]]
position = [0.0, 1.0, 0.0, 0.0]
[materials.floor]
diffuse = [0.5, 0.5, 0.5]
[materials.veil]
diffuse = [0.0, 0.0, 0.0]
alpha = 0.5
[[objects]]
shape = "plane"
material = "floor"
scale = 5.0
[[objects]]
shape = "plane"
material = "veil"
translate = [0.0, 1.0, 0.0]
scale = 20.0
"""
    s = scene(body, eye=(0.0, 0.5, 3.0), target=(0.0, 0.0, 0.0), res=(32, 32))
    f = reference.render(s, spp=64)
    seen = f.alpha > 0.99
    np.testing.assert_allclose(f.rgb[seen].mean(), 0.5 * 0.5, rtol=0.02)


# -- global illumination -------------------------------------------------------------

@pytest.mark.slow
def test_interreflection_inside_a_closed_sphere_is_le_over_one_minus_rho():
    """Inside a closed sphere of albedo ρ and emission L_e everywhere, L = L_e/(1 − ρ)
    (the Neumann series of a uniform furnace): the indirect layer holds ρ/(1 − ρ)·L_e."""
    import pyvista as pv

    sph = pv.Sphere(radius=1.0, theta_resolution=24, phi_resolution=24).triangulate()
    v = np.asarray(sph.points)
    f = np.asarray(sph.faces).reshape(-1, 4)[:, 1:][:, ::-1]  # reversed: fronts face inwards
    verts = ", ".join(f"[{a:.7f}, {b:.7f}, {c:.7f}]" for a, b, c in v)
    faces = ", ".join(f"[{a}, {b}, {c}]" for a, b, c in f)
    rho, le = 0.5, 0.2
    body = f"""
[materials.inside]
diffuse = [{rho}, {rho}, {rho}]
emission = [{le}, {le}, {le}]
[[objects]]
shape = "mesh"
material = "inside"
normals = "faceted"
vertices = [{verts}]
faces = [{faces}]
"""
    s = scene(body, eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), res=(16, 16), fov=60.0)
    frame = reference.render(s, spp=64, seed=4)
    assert frame.metadata["integrator_mode"] == "full"
    assert frame.rgb.mean() == pytest.approx(le / (1 - rho), rel=0.01)
    assert frame.layers["direct"].mean() == pytest.approx(le * (1 + rho), rel=0.01)


def test_direct_only_scene_is_detected_and_said():
    f = reference.render(scene(SPHERE), spp=4)
    assert f.metadata["integrator_mode"] == "direct" and f.metadata["max_depth"] == 2
    assert "convex" in f.metadata["integrator_reason"]
    np.testing.assert_array_equal(f.layers["indirect"], 0.0)


@pytest.mark.parametrize("body,exact", [
    (SPHERE, True),
    (SPHERE.replace('shape = "sphere"', 'shape = "cube"'), True),
    (SPHERE.replace('shape = "sphere"', 'shape = "plane"'), True),
    (SPHERE.replace('shape = "sphere"', 'shape = "torus"'), False),
    (SPHERE.replace('shape = "sphere"', 'shape = "teapot"'), False),
    (SPHERE + '[[objects]]\nshape = "plane"\nmaterial = "m"\ntranslate = [0.0, -1.0, 0.0]\n', False),
    (SPHERE.replace("diffuse = [0.7, 0.5, 0.3]", "diffuse = [0.0, 0.0, 0.0]")
     + '[[objects]]\nshape = "torus"\nmaterial = "m"\n', True),
    (SPHERE.replace("diffuse = [0.7, 0.5, 0.3]", "diffuse = [0.7, 0.5, 0.3]\nalpha = 0.5"), False),
])
def test_cheapest_exact_integrator(body, exact):
    got, reason = direct_light_is_exact(scene(body))
    assert got is exact, reason


def test_full_gi_adds_indirect_light_where_surfaces_see_each_other():
    body = SPHERE + '[[objects]]\nshape = "plane"\nmaterial = "m"\ntranslate = [0.0, -1.0, 0.0]\nscale = 3.0\n'
    s = scene(body, eye=(0.0, 1.0, 5.0))
    full = reference.render(s, spp=32)
    direct = reference.render(s, spp=32, max_depth=2)
    assert full.metadata["integrator_mode"] == "full" and direct.metadata["integrator_mode"] == "direct"
    assert full.layers["indirect"].mean() > 0.01 * full.rgb.mean()
    assert full.layers["direct"].mean() == pytest.approx(direct.rgb.mean(), rel=0.02)


# -- noise, passes and stopping ------------------------------------------------------

def test_sampler_counts_are_what_multijitter_takes():
    assert [sampler_count(n) for n in (1, 3, 5, 7, 16, 17, 64, 100, 128)] == [1, 3, 6, 8, 16, 20, 64, 100, 132]
    assert valid_floor(7) == 6 and valid_floor(128) == 121
    f = reference.render(scene(SPHERE), spp=7)
    assert f.metadata["spp"] == 8 and f.metadata["spp_requested"] == 7


def test_variance_layer_matches_the_spread_between_seeds():
    """The variance layer is the variance of the pixel estimate: compare it with the
    scatter of independent renders. From second moments it cannot see what the
    stratified sampler gains, so it may overstate (here ~5×), never understate much."""
    body = "[[lights]]\nposition = [0.8, 1.0, 1.0, 1.0]\nradius = 0.3\nattenuation = [0.0, 0.0, 1.0]\n" + SPHERE
    s = scene(body, res=(24, 24))
    frames = [reference.render(s, spp=16, seed=k, max_depth=2) for k in range(8)]
    spread = np.var([f.rgb for f in frames], axis=0, ddof=1)
    layer = np.mean([f.layers["variance"] for f in frames], axis=0)
    sel = spread > 1e-8
    ratio = layer[sel].mean() / spread[sel].mean()
    assert 0.7 < ratio < 8.0


def test_target_error_stops_when_met():
    body = "[[lights]]\nposition = [0.8, 1.0, 1.0, 1.0]\nradius = 0.4\nattenuation = [0.0, 0.0, 1.0]\n" + SPHERE
    s = scene(body, res=(24, 24))
    f = reference.render(s, spp=4096, target_error=0.03, max_depth=2)
    assert f.metadata["stopped_by"] == "target_error"
    assert f.metadata["relative_error"] <= 0.03
    assert f.metadata["spp"] < 4096 and f.metadata["passes"] >= 2
    fixed = reference.render(s, spp=f.metadata["spp"] // 2, max_depth=2)
    assert fixed.metadata["relative_error"] > 0.03  # it did not stop much later than needed


def test_time_budget_stops_in_time():
    body = "[[lights]]\nposition = [0.8, 1.0, 1.0, 1.0]\nradius = 0.4\nattenuation = [0.0, 0.0, 1.0]\n" + SPHERE
    s = scene(body, res=(24, 24))
    reference.render(s, spp=8, max_depth=2)  # compile first
    f = reference.render(s, spp=10 ** 6, time_budget=0.5, max_depth=2)
    assert f.metadata["stopped_by"] == "time_budget"
    assert f.metadata["render_s"] < 1.5
    assert f.metadata["spp"] < 10 ** 6


def test_progress_bar_runs_and_changes_nothing_but_passes(capsys):
    s = scene(SPHERE)
    f = reference.render(s, spp=64, progress=True)
    g = reference.render(s, spp=64)
    assert f.metadata["spp"] == g.metadata["spp"] == 64
    assert f.rgb.mean() == pytest.approx(g.rgb.mean(), rel=0.01)


def test_bad_arguments_say_what_is_allowed():
    s = scene(SPHERE)
    with pytest.raises(ValueError, match="allowed"):
        reference.render(s, spp=0)
    with pytest.raises(ValueError, match="allowed"):
        reference.render(s, bsdf="lambert")
    with pytest.raises(ValueError, match="allowed"):
        reference.render(s, max_depth=0)
    with pytest.raises(ValueError, match="allowed"):
        reference.render(s, target_error=-1)


def test_light_specular_other_than_diffuse_is_noted():
    body = SPHERE.replace("position = [1.0, 1.0, 1.0, 0.0]", "position = [1.0, 1.0, 1.0, 0.0]\nspecular = [0.2, 0.2, 0.2]")
    f = reference.render(scene(body), spp=4)
    assert any("specular" in n and "diffuse" in n for n in f.metadata["notes"])


def test_spot_cutoff_on_a_directional_light_is_a_constant_factor():
    """OpenGL 2.1 §2.14.1 applies the spot factor to directional lights too."""
    base = "[[lights]]\nposition = [0.0, 0.0, 1.0, 0.0]\n" + WALL.format(d=0.5)
    spot = base.replace("position = [0.0, 0.0, 1.0, 0.0]",
                        "position = [0.0, 0.0, 1.0, 0.0]\nspot_direction = [0.0, -0.6, -0.8]\n"
                        "spot_cutoff = 45.0\nspot_exponent = 2.0")
    a = reference.render(scene(base), spp=4)
    b = reference.render(scene(spot), spp=4)
    np.testing.assert_allclose(b.rgb.mean(), a.rgb.mean() * 0.8 ** 2, rtol=1e-4)
    off = spot.replace("spot_cutoff = 45.0", "spot_cutoff = 30.0")
    assert reference.render(scene(off), spp=4).rgb.max() == 0.0


def test_an_emitter_sampled_from_its_own_surface_gives_no_nan():
    """Next-event estimation from an emissive plane towards itself has a 0/0 pdf; it
    must contribute nothing rather than NaN (it did whenever another Mitsuba scene was
    alive, e.g. the local model's ray-casting scene)."""
    from scenes.runtime import mitsuba

    mi = mitsuba()
    other = mi.load_dict({"type": "scene", "m": {"type": "rectangle"}})  # another live scene
    body = WALL.format(d=0.5).replace("[materials.wall]", "[materials.wall]\nemission = [0.3, 0.6, 0.9]")
    f = reference.render(scene(body), spp=4)
    assert f.finite() and other is not None
    np.testing.assert_allclose(f.rgb.mean((0, 1)), [0.3, 0.6, 0.9], rtol=1e-3)


def test_one_sample_a_pixel_has_no_error_estimate():
    """With one sample a pixel there is no sample variance: a target error is not met
    by it, and the frame says the error is unknown."""
    f = reference.render(scene(SPHERE), spp=1, target_error=0.001)
    assert f.metadata["stopped_by"] != "target_error" and f.metadata["relative_error"] is None
    assert f.finite()


# -- a sound reference for any scene ------------------------------------------------

GOLD = (SCENES / "gold-objects.toml").read_text()


def gold_scene(body=GOLD):
    return scene(body, res=(64, 48), eye=(0.0, 1.6, 4.5), target=(0.0, 0.5, 0.0))


def test_energy_gaining_material_is_scaled_named_and_converges():
    """Gold, diffuse 0.8 + specular 0.9, on low-poly smooth meshes that light each
    other: before, the indirect layer exploded (relative error ~100, pixels ~10⁷);
    now d_m + s_m is scaled to 1 per channel, the factor is named, and the image is
    finite and converged. The rule is exactly the scaled material rendered."""
    s = gold_scene()
    f = reference.render(s, spp=64, seed=1)
    assert f.metadata["integrator_mode"] == "full" and f.finite()
    assert f.metadata["converged"] is True, f.metadata["convergence_notes"]
    assert f.metadata["relative_error"] < 0.1 and f.rgb.max() < 5.0
    (e,) = f.metadata["energy_scaled"]
    assert e["material"] == "gold" and e["reflects"] == pytest.approx(1.7) and e["scale"] == pytest.approx(1 / 1.7)
    assert any("170%" in n and "100%" in n for n in f.metadata["notes"])
    # red 1.7 → /1.7, green 1.4 → /1.4, blue 0.6 kept
    scaled = GOLD.replace("diffuse = [0.8, 0.6, 0.2]", f"diffuse = [{0.8 / 1.7!r}, {0.6 / 1.4!r}, 0.2]").replace(
        "specular = [0.9, 0.8, 0.4]", f"specular = [{0.9 / 1.7!r}, {0.8 / 1.4!r}, 0.4]")
    g = reference.render(gold_scene(scaled), spp=64, seed=1)
    assert g.metadata["energy_scaled"] == []
    np.testing.assert_allclose(g.rgb, f.rgb, rtol=1e-4, atol=1e-5)


def test_energy_is_not_scaled_for_the_gl_bsdf_or_a_conserving_material():
    assert reference.render(gold_scene(), spp=4, bsdf="gl", max_depth=2).metadata["energy_scaled"] == []
    assert reference.render(scene(SPHERE), spp=4).metadata["energy_scaled"] == []


def test_a_firefly_prone_render_is_flagged():
    """The suite's firefly scene (a glossy floor relaying a spot light to a wall) at
    64 spp is dominated by a few samples: not converged, and said. The gold scene,
    as noisy on average, is not."""
    f = reference.render(scenes.load(Path(scenes.__file__).parent / "suite" / "stress-fireflies.toml"),
                         spp=64, seed=1)
    assert f.metadata["converged"] is False
    assert any(n.startswith("fireflies:") for n in f.metadata["convergence_notes"])


def test_a_target_error_not_reached_is_flagged():
    s = gold_scene()
    f = reference.render(s, spp=16, target_error=0.001, seed=1)
    assert f.metadata["stopped_by"] == "spp" and f.metadata["converged"] is False
    assert any("did not converge" in n and "0.001" in n for n in f.metadata["convergence_notes"])
    g = reference.render(s, spp=256, target_error=0.2, seed=1)
    assert g.metadata["stopped_by"] == "target_error" and g.metadata["converged"] is True
    one = reference.render(s, spp=1)
    assert one.metadata["converged"] is False and one.metadata["convergence_notes"]


def test_fireflies_test_on_planted_fireflies():
    """Planted: a smooth image with 20 isolated pixels of one huge sample each
    (N_eff ≈ 1) is flagged; the same image without them, and a coverage edge (a few samples, darker
    than the object beside it), are not."""
    from reference.render import fireflies

    n, h, w = 64, 48, 48
    mean = np.full((h, w, 3), 0.5, np.float32)
    var = np.full((h, w, 3), 1e-4, np.float32)
    mask = np.ones((h, w), bool)
    assert fireflies(mean, var, n, mask)["pixels"] == 0
    edge = mean.copy()
    edge[:, 16:] = 0.0
    edge[:, 16] = 0.5 * 2 / n  # two of n samples hit the object
    edge_var = var.copy()
    edge_var[:, 16] = (0.25 * 2 / n - (0.5 * 2 / n) ** 2) / (n - 1)
    assert fireflies(edge, edge_var, n, mask)["light_share"] == 0.0
    ys, xs = np.divmod(np.arange(20) * 7 + 3, 10)  # apart: no two of them neighbours
    ys, xs = 3 * ys + 2, 3 * xs + 1
    x = 200.0  # one sample of 200 among 63 of 0.5
    m = (x + 63 * 0.5) / n
    fire, fire_var = mean.copy(), var.copy()
    fire[ys, xs] = m
    fire_var[ys, xs] = ((x * x + 63 * 0.25) / n - m * m) / (n - 1)
    got = fireflies(fire, fire_var, n, mask)
    assert got["pixels"] == len(set(zip(ys, xs))) and got["light_share"] > 0.05 and got["variance_share"] > 0.9


def test_the_loaded_scene_is_kept_while_the_scene_does_not_change():
    """Repeated renders of one scene load it once (any spp or seed); the image is the
    one a fresh load gives; another scene replaces it (only one is kept)."""
    import importlib

    render_module = importlib.import_module("reference.render")  # the module, not the function

    s = scene(SPHERE)
    a = reference.render(s, spp=8, seed=3)
    kept = render_module.kept()[0]
    reference.render(s, spp=16, seed=4)
    assert render_module.kept()[0] is kept and len(render_module.kept()) == 1
    render_module.forget()
    b = reference.render(s, spp=8, seed=3)
    np.testing.assert_array_equal(a.rgba, b.rgba)
    assert render_module.kept()[0] is not kept
    other = reference.render(scene(SPHERE.replace("0.7, 0.5, 0.3", "0.1, 0.5, 0.3")), spp=8, seed=3)
    assert len(render_module.kept()) == 1 and abs(other.rgb.mean() - a.rgb.mean()) > 1e-3
