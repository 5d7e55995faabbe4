"""Invariants of `analyze()` with stand-in renderers (`reports.analysis.Renderers`):
the steps add up to the end error minus the start error, a factor the scene does
not have makes no step, and each factor alone changes only its own step.

The stand-ins are cheap functions of the scene: each factor of the chain sets the
pixels of its own band of columns, and nothing else, so what a step changes can be
read off the bands. No Mitsuba, no OpenGL: an analysis takes about 0.06 s (the metrics'
libraries, imported once, take longer)."""

import numpy as np
import pytest

import scenes
from reports.analysis import Plan, Renderers, analyze
from scenes.model import replace

H, BAND = 6, 4  # image height; columns of one band
BANDS = ("interpolation", "fall-off", "two-sided", "clamping", "area", "brdf", "indirect", "lamp")
W = BAND * len(BANDS)
A = 0.02  # the local ambient term, everywhere


def band(name: str) -> slice:
    i = BANDS.index(name)
    return slice(i * BAND, (i + 1) * BAND)


def _light(scene):
    return scene.lights[0]


def _bands(values: dict, lamp: float) -> np.ndarray:
    img = np.zeros((H, W, 3))
    for name, v in values.items():
        img[:, band(name)] = v
    img[:, band("lamp")] = lamp
    return img


def local(scene, shading=None, **_):
    """The local model: per-pixel 0.40, Gouraud 0.34, flat 0.30; OpenGL attenuation
    0.42 against inverse-square 0.50; one-sided 0.20 against two-sided 0.26; the
    diffuse band 0.6 × the light's diffuse (above 1 it clamps). The lamp band sees
    the emissive object (object 2) when the scene has one, at the local model's 1."""
    shading = shading or scene.render.shading
    lamp = any(scene.material_of(o).emissive for o in scene.objects)
    total = _bands({"interpolation": {"flat": 0.30, "smooth": 0.34, "phong": 0.40}[shading],
                    "fall-off": 0.50 if _light(scene).attenuation == (0.0, 0.0, 1.0) else 0.42,
                    "two-sided": 0.26 if scene.light_model.two_side else 0.20,
                    "clamping": 0.6 * _light(scene).diffuse[0], "area": 0.30, "brdf": 0.45,
                    "indirect": 0.10}, 1.0 if lamp else 0.3)
    obj = np.zeros((H, W))
    if lamp:
        obj[:, band("lamp")] = 2
    layers = {"emission": np.zeros((H, W, 3)), "ambient": np.full((H, W, 3), A), "diffuse": total - A,
              "specular": np.zeros((H, W, 3)), "object": obj}
    rgba = np.dstack([np.clip(total, 0.0, 1.0), np.ones((H, W))])
    return scenes.Frame(rgba, layers, {"shading": shading})


def reference(scene, spp=16, seed=0, bsdf=None, max_depth=None, **_):
    """The path tracer: the gl BSDF 0.45 and the physical one 0.40 in the BRDF band; a
    light with a radius 0.33 in the area band (a point 0.30); direct light only
    (max_depth 2) 0.10 in the indirect band, full light 0.25; a seen lamp 30. The
    two-sided band follows two_side under the gl BSDF (0.26 with it, as local), the
    physical BSDF reflects on both sides. A little noise of its own per seed."""
    physical = bsdf in (None, "physical")
    lamp = any(scene.material_of(o).emissive for o in scene.objects)
    rgb = _bands({"interpolation": 0.40, "fall-off": 0.50,
                  "two-sided": 0.26 if physical or scene.light_model.two_side else 0.20,
                  "clamping": 0.6 * _light(scene).diffuse[0], "area": 0.33 if _light(scene).radius > 0 else 0.30,
                  "brdf": 0.40 if physical else 0.45, "indirect": 0.10 if max_depth == 2 else 0.25},
                 30.0 if lamp and max_depth != 2 else 0.3)
    rgb = rgb + np.random.default_rng(seed).normal(0.0, 1e-5, rgb.shape)
    var = np.full((H, W, 3), 1e-10 / spp)
    return scenes.Frame(np.dstack([rgb, np.ones((H, W))]), {"variance": var},
                        {"spp": spp, "seed": seed, "time_s": 0.01, "relative_error": 1e-4})


STAND_INS = Renderers(local, reference)
PLAN = Plan(time_budget=0.0)

# each factor alone: how it is set on the base scene, the cause of its step, its band
FACTORS = {
    "interpolation": (lambda s: s.replace(render=replace(s.render, shading="flat")), "interpolation"),
    "fall-off": (lambda s: s.replace(lights=(replace(_light(s), attenuation=(1.0, 0.0, 0.0)),)), "light fall-off"),
    "two-sided": (lambda s: s.replace(light_model=replace(s.light_model, two_side=False)), "two-sided lighting"),
    "clamping": (lambda s: s.replace(lights=(replace(_light(s), diffuse=(2.0, 2.0, 2.0)),)), "clamping at 1"),
    "area": (lambda s: s.replace(lights=(replace(_light(s), radius=0.2),)), "point vs area light"),
}
# the steps every scene has: one cause each
ALWAYS = ("visibility", "BRDF normalization", "indirect vs ambient")


@pytest.fixture(scope="module")
def base(scene_text):
    """tests/scenes/stand-in.toml: per-pixel, two-sided, one point light falling off as 1/d²."""
    return scenes.parse(scene_text("stand-in"))


@pytest.fixture(scope="module")
def plain(base):
    """The base scene's analysis: no factor but the three every scene has."""
    return run(base)


def run(scene):
    return analyze(scene, PLAN, renderers=STAND_INS, sections=("chain",))


def by_cause(a) -> dict:
    return {s.cause: s for s in a.steps}


def changed_bands(step) -> set:
    return {name for name in BANDS if np.abs(step.diff[:, band(name)]).max() > 1e-3}


def all_factors(scene):
    for set_factor, _ in FACTORS.values():
        scene = set_factor(scene)
    return scene


@pytest.mark.parametrize("which", [None, *FACTORS, "all"])
def test_the_steps_add_up_to_the_end_error_minus_the_start(base, which):
    scene = all_factors(base) if which == "all" else base if which is None else FACTORS[which][0](base)
    a = run(scene)
    start, end = a.chain[0], a.chain[-1]
    assert start.key == "local_own" and end.key == "ref_full" and end.error == pytest.approx(0.0, abs=1e-12)
    assert sum(s.delta for s in a.steps) == pytest.approx(end.error - start.error, abs=1e-12)
    assert start.error > 0.05  # something to add up
    # each step goes from one image of the chain to the next, and its image is after − before
    keys = [c.key for c in a.chain]
    assert [(s.before, s.after) for s in a.steps] == list(zip(keys, keys[1:]))
    images = {c.key: c for c in a.chain}
    for s in a.steps:
        assert s.delta == pytest.approx(images[s.after].error - images[s.before].error, abs=1e-12)
        assert np.allclose(s.diff, images[s.after].rgb - images[s.before].rgb, atol=1e-6)
    bars = a.waterfall
    assert bars["start"][1] + sum(d for _, d in bars["steps"]) == pytest.approx(bars["end"][1], abs=1e-12)


def test_an_absent_factor_makes_no_step(plain):
    a = plain
    assert [s.cause for s in a.steps] == list(ALWAYS)
    said = dict(a.factors)
    assert "per pixel already" in said["interpolation"]
    assert "no pixel of the local image reaches 1" in said["clamping"]
    assert "(0, 0, 1)" in said["light fall-off"]
    assert "two_side is on" in said["two-sided lighting"]
    assert "no light has a radius" in said["point vs area"]


def test_a_factor_that_changes_no_pixel_makes_no_step(base):
    """two_side off where the stand-in lights both sides alike: no two-sided step."""
    def same_both_sides(scene, shading=None, **kw):
        return local(scene.replace(light_model=replace(scene.light_model, two_side=True)), shading, **kw)

    a = analyze(FACTORS["two-sided"][0](base), PLAN, renderers=Renderers(same_both_sides, reference),
                sections=("chain",))
    assert [s.cause for s in a.steps] == list(ALWAYS)
    assert "no back face is seen lit" in dict(a.factors)["two-sided lighting"]


@pytest.mark.parametrize("which", FACTORS)
def test_each_factor_alone_changes_only_its_own_step(base, plain, which):
    set_factor, cause = FACTORS[which]
    before, after = by_cause(plain), by_cause(run(set_factor(base)))
    assert set(after) == set(before) | {cause} and cause not in before
    # its own step changes its own band and nothing else
    assert changed_bands(after[cause]) == {which}
    # every other step is the same step: the same image of what it changes, the same size
    for c, s in before.items():
        assert np.allclose(after[c].diff, s.diff, atol=1e-4), c
        assert after[c].change["rmse"] == pytest.approx(s.change["rmse"], abs=1e-4), c


def test_the_steps_change_their_own_bands(base):
    """With every factor on, each step's image is nonzero only where its cause acts."""
    steps = by_cause(run(all_factors(base)))
    for which, (_, cause) in FACTORS.items():
        assert changed_bands(steps[cause]) == {which}, cause
    assert changed_bands(steps["BRDF normalization"]) == {"brdf"}
    assert changed_bands(steps["indirect vs ambient"]) == set(BANDS)  # A → indirect light, everywhere


def test_a_lamp_seen_directly_is_left_out_of_every_error(scene_text):
    """A lamp of radiance 30, seen: its pixels (and the ring around them) are left out of
    every error of the chain, the mask passed to each measure; the steps still add up."""
    from reports import masks

    lit = scenes.parse(scene_text("stand-in") + '[materials.lamp]\nemission = [30.0, 30.0, 30.0]\n'
                              '[[objects]]\nshape = "sphere"\nmaterial = "lamp"\n')
    a = run(lit)
    assert any("left out of every error" in n for n in a.notes)
    mask = masks.seen_bright_emitters(lit, a.local)
    assert mask[:, band("lamp")].all() and mask.sum() == H * (BAND + 1)  # the band and the column beside it
    ref = a.chain[-1].rgb
    assert np.abs(ref[mask] - a.local.rgb[mask]).max() > 20  # the lamp is in the images, not in their errors
    for img in a.chain:
        kept = np.where(mask[..., None], 0.0, img.rgb - ref)
        assert img.error == pytest.approx(np.sqrt(np.mean(kept ** 2)), rel=1e-9, abs=1e-12), img.key
    assert a.metrics["rmse"] == pytest.approx(a.chain[0].error, rel=1e-6)
    assert masks.measure(a.local.rgb, ref, None)["rmse"] > 1.0  # what the page would say without the mask
    assert sum(s.delta for s in a.steps) == pytest.approx(a.chain[-1].error - a.chain[0].error, abs=1e-12)
