"""Physics checks of the reference's BSDF plugins: Lambert's 1/π, a white furnace,
the sampling routine against its pdf (χ²), reciprocity, and the gl BSDF against the
OpenGL equation it must reproduce."""

from __future__ import annotations

import math

import numpy as np
import pytest

import scenes.runtime

mi = scenes.runtime.mitsuba()
import drjit as dr  # noqa: E402

import reference.bsdfs  # noqa: E402,F401  (registers the plugins)
from reference.bsdfs import blinn_normalization  # noqa: E402


def bsdf(plugin="lightgap_physical", d=(0.5, 0.5, 0.5), s=(0.0, 0.0, 0.0), n=0.0, **extra):
    return mi.load_dict({"type": plugin, "diffuse": {"type": "rgb", "value": list(d)},
                         "specular": {"type": "rgb", "value": list(s)}, "shininess": float(n), **extra})


def interaction(wi, count):
    si = dr.zeros(mi.SurfaceInteraction3f, count)
    si.wi = mi.Vector3f(*wi)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    return si


def spherical(theta, phi=0.0):
    return (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta))


def hemisphere_grid(res=400):
    """Midpoint quadrature of the upper hemisphere: directions and solid angles."""
    t = (np.arange(res) + 0.5) / res * (math.pi / 2)
    p = (np.arange(2 * res) + 0.5) / (2 * res) * (2 * math.pi)
    tt, pp = np.meshgrid(t, p, indexing="ij")
    w = np.sin(tt) * (math.pi / 2 / res) * (2 * math.pi / (2 * res))
    d = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    return d, w.ravel()


def albedo(b, wi, res=400):
    """∫ f·cosθ_o dω_o by quadrature of `eval` (independent of the sampling code)."""
    d, w = hemisphere_grid(res)
    si = interaction(wi, len(w))
    if wi[2] < 0:
        d = d * np.array([1, 1, -1])
    value = np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(d[:, 0], d[:, 1], d[:, 2])))
    return (value * w).sum(axis=1)


def sampled_albedo(b, wi, count=200_000, seed=0):
    """The mean of sample()'s weights: the same integral, by its own importance sampling."""
    si = interaction(wi, count)
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, count)
    _, weight = b.sample(mi.BSDFContext(), si, sampler.next_1d(), sampler.next_2d())
    return np.array(weight).mean(axis=1)


# -- Lambert -------------------------------------------------------------------

@pytest.mark.parametrize("plugin", ["lightgap_physical", "lightgap_gl"])
def test_lambert_is_albedo_over_pi(plugin):
    b = bsdf(plugin, d=(0.2, 0.5, 0.9))
    wo = [spherical(t, 1.0) for t in (0.0, 0.4, 1.2, 1.5)]
    si = interaction(spherical(0.3), len(wo))
    value = np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(*np.array(wo).T)))
    cos = np.array(wo)[:, 2]
    np.testing.assert_allclose(value, np.outer([0.2, 0.5, 0.9], cos) / math.pi, rtol=1e-5)


# -- white furnace -------------------------------------------------------------

@pytest.mark.parametrize("form", ["phong", "blinn"])
@pytest.mark.parametrize("n", [0.0, 1.0, 10.0, 128.0])
def test_white_furnace_physical(form, n):
    """Energy ≤ 1 at every incidence; = 1 (within 1%) at normal incidence when
    d_m + s_m = 1, by quadrature of eval and by the sampler's weights."""
    b = bsdf(d=(0.4,) * 3, s=(0.6,) * 3, n=n, form=form)
    res = 800 if n >= 100 else 300
    assert albedo(b, (0, 0, 1), res)[0] == pytest.approx(1.0, abs=0.01)
    assert sampled_albedo(b, (0, 0, 1))[0] == pytest.approx(1.0, abs=0.01)
    for theta in (0.3, 0.8, 1.2, 1.5):
        assert albedo(b, spherical(theta), res)[0] <= 1.0 + 1e-3
        assert sampled_albedo(b, spherical(theta))[0] <= 1.0 + 0.01


def test_white_furnace_lambert_every_angle_both_sides():
    b = bsdf(d=(1.0,) * 3)
    for theta in (0.0, 0.7, 1.4):
        assert albedo(b, spherical(theta))[0] == pytest.approx(1.0, abs=2e-3)
        assert sampled_albedo(b, spherical(math.pi - theta))[0] == pytest.approx(1.0, abs=1e-4)


def test_blinn_normalization_closed_form():
    """C(s) against a direct quadrature of the normal-incidence integral."""
    for s in (0.0, 3.0, 40.0):
        t = (np.arange(200_000) + 0.5) / 200_000 * (math.pi / 2)
        integral = (np.cos(t / 2) ** s * np.cos(t) * np.sin(t)).sum() * (math.pi / 2 / len(t)) * 2 * math.pi
        assert blinn_normalization(s) * integral == pytest.approx(1.0, rel=1e-6)
    assert blinn_normalization(0.0) == pytest.approx(1 / math.pi)


# -- sampling against the pdf (χ²) ---------------------------------------------

CHI2_CASES = [
    ("lightgap_physical", dict(d=(0.5,) * 3, s=(0.5,) * 3, n=10.0, form="phong"), 0.6),
    ("lightgap_physical", dict(d=(0.2,) * 3, s=(0.8,) * 3, n=40.0, form="phong"), 1.1),
    ("lightgap_physical", dict(d=(0.5,) * 3, s=(0.5,) * 3, n=10.0, form="blinn"), 0.6),
    ("lightgap_physical", dict(d=(0.0,) * 3, s=(1.0,) * 3, n=0.0, form="blinn"), 1.3),
    ("lightgap_physical", dict(d=(0.3,) * 3, s=(0.7,) * 3, n=20.0, form="phong"), math.pi - 0.5),
    ("lightgap_gl", dict(d=(0.5,) * 3, s=(0.5,) * 3, n=30.0, form="blinn"), 0.5),
]


@pytest.mark.parametrize("plugin,params,theta", CHI2_CASES)
def test_sampling_matches_pdf_chi2(plugin, params, theta):
    from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

    params = dict(params)
    d, s, n = params.pop("d"), params.pop("s"), params.pop("n")
    spec = {"type": plugin, "diffuse": {"type": "rgb", "value": list(d)},
            "specular": {"type": "rgb", "value": list(s)}, "shininess": n, **params}
    sample, pdf = BSDFAdapter(plugin, spec, wi=list(spherical(theta)))
    test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                         sample_dim=3, sample_count=400_000, res=81)
    assert test.run(0.01, test_count=len(CHI2_CASES)), test.messages


# -- reciprocity ---------------------------------------------------------------

@pytest.mark.parametrize("form", ["phong", "blinn"])
def test_physical_is_reciprocal(form):
    rng = np.random.default_rng(1)
    count = 2000
    a = rng.normal(size=(count, 3)); a[:, 2] = np.abs(a[:, 2])
    c = rng.normal(size=(count, 3)); c[:, 2] = np.abs(c[:, 2])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    b = bsdf(d=(0.3, 0.2, 0.1), s=(0.5, 0.6, 0.7), n=8.0, form=form)

    def f(wi, wo):
        si = interaction(mi.Vector3f(*wi.T), count)
        return np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(*wo.T))) / wo[:, 2]

    np.testing.assert_allclose(f(a, c), f(c, a), rtol=2e-4, atol=1e-6)


def test_gl_is_not_reciprocal():
    """Its specular term is divided by cosθ_o on purpose (so the local model's
    (n·h)^s comes out): swapping the directions changes it."""
    b = bsdf("lightgap_gl", d=(0,) * 3, s=(1,) * 3, n=4.0, viewer="local")
    wi, wo = spherical(0.2), spherical(1.2, 2.0)
    f = lambda x, y: b.eval(mi.BSDFContext(), interaction(x, 1), mi.Vector3f(*y))[0][0] / y[2]
    assert abs(f(wi, wo) - f(wo, wi)) > 0.01 * f(wi, wo)


# -- the gl BSDF is the OpenGL equation ----------------------------------------

@pytest.mark.parametrize("form", ["blinn", "phong"])
@pytest.mark.parametrize("viewer", ["infinite", "local"])
def test_gl_reproduces_opengl_under_direct_light(form, viewer):
    """π·f·cosθ_l = d_m·max(n·l,0) + s_m·f_i·max(n·h,0)^s (OpenGL 2.1 §2.14.1), with
    h = normalize(l + v), v = z_eye (infinite viewer) or ω_i (local viewer);
    r·v for the lecture's form."""
    rng = np.random.default_rng(2)
    count = 500
    z_eye = np.array([0.3, -0.2, 0.93]); z_eye /= np.linalg.norm(z_eye)
    wi = rng.normal(size=(count, 3)); wi[:, 2] = np.abs(wi[:, 2])
    l = rng.normal(size=(count, 3))   # both sides: f_i must switch specular off below
    wi /= np.linalg.norm(wi, axis=1, keepdims=True)
    l /= np.linalg.norm(l, axis=1, keepdims=True)
    d, s, n = np.array([0.6, 0.3, 0.1]), np.array([0.4, 0.5, 0.9]), 12.0
    b = bsdf("lightgap_gl", d=d, s=s, n=n, form=form, viewer=viewer, view=mi.ScalarVector3f(*z_eye))
    si = interaction(mi.Vector3f(*wi.T), count)
    got = np.pi * np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(*l.T))).T

    v = wi if viewer == "local" else np.broadcast_to(z_eye, wi.shape)
    n_dot_l = l[:, 2]
    if form == "blinn":
        h = l + v; h /= np.linalg.norm(h, axis=1, keepdims=True)
        base = h[:, 2]
    else:
        r = 2 * n_dot_l[:, None] * np.array([0, 0, 1]) - l
        base = (r * v).sum(1)
    lit = (n_dot_l > 0)[:, None]
    want = np.where(lit, np.outer(np.maximum(n_dot_l, 0), d) + np.outer(np.maximum(base, 0) ** n, s), 0)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)


def test_gl_shininess_zero_is_full_specular_over_the_lit_side():
    """0^0 = 1: with s = 0 the whole specular colour is added wherever n·l > 0."""
    b = bsdf("lightgap_gl", d=(0,) * 3, s=(0.5,) * 3, n=0.0, viewer="local")
    si = interaction(spherical(1.4), 2)
    got = np.pi * np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f([0.99, 0.0], [0, 0], [0.141, -1.0])))
    np.testing.assert_allclose(got[0], [0.5, 0.0], atol=1e-5)


def test_gl_two_sided_uses_back_material_and_minus_n():
    spec = {"back_diffuse": {"type": "rgb", "value": [0.0, 0.0, 1.0]}, "two_sided": True}
    b = bsdf("lightgap_gl", d=(1.0, 0.0, 0.0), viewer="local", **spec)
    si = interaction((0.0, 0.0, -1.0), 1)       # the viewer is behind the surface
    got = np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, -1))).ravel() * np.pi
    np.testing.assert_allclose(got, [0, 0, 1], atol=1e-6)
    one = bsdf("lightgap_gl", d=(1.0, 0.0, 0.0), viewer="local")  # two_side off: n, front material
    got = np.array(one.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, -1))).ravel()
    np.testing.assert_allclose(got, 0.0, atol=1e-7)
    got = np.array(one.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, 1))).ravel() * np.pi
    np.testing.assert_allclose(got, [1, 0, 0], atol=1e-6)


def test_physical_back_side_uses_back_material():
    b = bsdf(d=(1.0, 0.0, 0.0), back_diffuse={"type": "rgb", "value": [0.0, 1.0, 0.0]})
    si = interaction((0.0, 0.0, -1.0), 1)
    got = np.array(b.eval(mi.BSDFContext(), si, mi.Vector3f(0, 0, -1))).ravel() * np.pi
    np.testing.assert_allclose(got, [0, 1, 0], atol=1e-6)


def test_finite_at_the_edges():
    """Grazing directions, s = 0 and s = 128, black materials: no NaN or inf."""
    for plugin in ("lightgap_physical", "lightgap_gl"):
        for n in (0.0, 128.0):
            for d, s in (((0,) * 3, (0,) * 3), ((0.5,) * 3, (0.5,) * 3)):
                b = bsdf(plugin, d=d, s=s, n=n)
                for wi in ((0, 0, 1), (1, 0, 0), (0.6, 0, -0.8)):
                    w = sampled_albedo(b, wi, count=20_000)
                    assert np.isfinite(w).all()
                    assert np.isfinite(albedo(b, wi, res=40)).all()


def test_bad_parameters_say_what_is_allowed():
    with pytest.raises(Exception, match=r"\[0, 128\]"):
        bsdf(n=200.0)
    with pytest.raises(Exception, match="blinn, phong"):
        bsdf(form="cook-torrance")


# -- shading normals: a low-poly smooth sphere in a white furnace ----------------

@pytest.mark.parametrize("tessellation", [6, 10])
def test_white_furnace_low_poly_smooth_sphere(tessellation):
    """A closed, convex, low-poly sphere with smooth normals, albedo 1, in a uniform
    environment of radiance 1: the exact answer is 1 everywhere. With shading normals
    no pixel may exceed 1 beyond its noise (no energy created; before the fix, up to
    1.41), and none may fall below 1 − (1 − cos δ)/2 beyond its noise, δ the largest
    angle between a vertex normal and its face's normal (the bound of the part of
    the cosine lobe below the face: reference.bsdfs; before, silhouettes fell to 0.82
    on this mesh at tessellation 6), and no pixel is noisier than its samples' bound."""
    import scenes
    from scenes import geometry
    from reference.translate import translate

    s = scenes.parse(f"""
[camera]
eye = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
fov = 35.0
resolution = [64, 64]
[materials.white]
diffuse = [1.0, 1.0, 1.0]
[[objects]]
shape = "sphere"
material = "white"
tessellation = {tessellation}
rotate = [[20.0, 1.0, 0.0, 0.0]]
""")
    m = geometry.build(s).meshes[0]
    p, f, n = m.positions, m.faces, m.normals
    n_face = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    n_face /= np.linalg.norm(n_face, axis=1, keepdims=True)
    cos_delta = np.einsum("ij,ikj->ik", n_face, n[f]).min()
    loss = (1.0 - cos_delta) / 2.0
    assert loss > 0.01  # the mesh is coarse enough for shading normals to matter

    d = dict(translate(s).scene_dict)
    d["integrator"] = {"type": "lightgap_path", "max_depth": -1}
    d["furnace"] = {"type": "constant", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}
    spp = 256
    img = np.asarray(mi.render(mi.load_dict(d), spp=spp, seed=3))
    rgb, alpha, m2 = img[..., :3], img[..., 3], img[..., 7:10]
    covered = alpha > 0.999
    sigma = np.sqrt(np.maximum(m2 - rgb * rgb, 0.0) / (spp - 1))[covered]
    L = rgb[covered]
    assert covered.sum() > 1000
    assert (L <= 1.0 + 4.0 * sigma + 1e-3).all(), L.max()
    assert (L >= 1.0 - loss - 4.0 * sigma - 1e-3).all(), (L.min(), 1.0 - loss)
    assert L.mean() <= 1.0 + 1e-3
    # noise: one sample is a BSDF-sampled hit of the environment (weight 1, times its
    # MIS weight ≤ 1) plus a light sample (4·cosθ·w_light ≤ ½), so it lies in [0, 1.5]
    # and its standard deviation is at most 0.75 (Popoviciu); before, up to 7.7
    assert (np.sqrt(np.maximum(m2 - rgb * rgb, 0.0))[covered] <= 0.75).all()
