"""The local model checked against closed forms (OpenGL 2.1 §2.14.1, Williams 1978).

The lighting function is tested on its own (points and normals chosen by hand),
the renderer on small scenes built so that the answer is known: a sphere under a
directional light obeys Lambert's cosine law, a flat triangle takes the colour of
its last vertex, two transparent sheets blend in the order they are drawn, a
shadow map without bias shows acne and with too much bias lets a box float.
"""

from __future__ import annotations

import numpy as np
import pytest

import phong
from phong.lighting import EyeLight, MaterialTable, light
from scenes import parse
from scenes.model import Light, LightModel, Material

I4 = np.eye(4)


def scene(text: str, res=(64, 64), **camera):
    cam = {"eye": [0, 0, 4], "target": [0, 0, 0], "fov": 40, "resolution": list(res), **camera}
    head = "[camera]\n" + "\n".join(f"{k} = {v!r}".replace("'", '"').replace("True", "true")
                                     .replace("False", "false") for k, v in cam.items())
    return parse(head + "\n" + text)


def lit_points(p, n, material=Material(), lights=(Light(),), model=LightModel(), back=None, **kw):
    """The lighting function at eye-space points, for one material."""
    p, n = np.atleast_2d(np.asarray(p, float)), np.atleast_2d(np.asarray(n, float))
    mats = (material,) if back is None else (material, back)
    table = MaterialTable(mats)
    N = len(p)
    front = np.zeros(N, int)
    back_rows = np.full(N, 1 if back is not None else 0)
    facing = kw.pop("facing_back", np.zeros(N, bool))
    return light(p, n, table, front, back_rows, facing, [EyeLight.of(li, I4) for li in lights], model, **kw)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


NO_AMBIENT = LightModel(ambient=(0.0, 0.0, 0.0))
MATTE = Material(ambient=(0.0, 0.0, 0.0), diffuse=(1.0, 1.0, 1.0))


# -- the lighting function ---------------------------------------------------------------


def test_lambert_cosine_law_at_points():
    theta = np.linspace(0, np.pi, 19)
    n = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], 1)
    r = lit_points(np.zeros((19, 3)) + [0, 0, -5], n, MATTE, model=NO_AMBIENT)
    np.testing.assert_allclose(r.diffuse[:, 0], np.maximum(np.cos(theta), 0), atol=1e-6)
    assert np.all(r.specular == 0)


def test_attenuation_closed_form():
    kc, kl, kq = 0.5, 0.3, 0.2
    d = np.array([0.0, 0.5, 1.0, 2.0, 4.0, 10.0])
    p = np.stack([np.zeros_like(d), np.zeros_like(d), -d], 1)  # light at the origin, normals towards it
    li = Light(position=(0, 0, 0, 1), attenuation=(kc, kl, kq), ambient=(0.25, 0.25, 0.25))
    r = lit_points(p, [[0, 0, 1]] * len(d), Material(ambient=(1, 1, 1), diffuse=(1, 1, 1)),
                   lights=[li], model=NO_AMBIENT)
    att = 1 / (kc + kl * d + kq * d * d)
    np.testing.assert_allclose(r.diffuse[1:, 0], att[1:], rtol=1e-5)
    np.testing.assert_allclose(r.ambient[:, 0], 0.25 * att, rtol=1e-5)  # attenuation scales ambient too


def test_directional_light_is_not_attenuated():
    li = Light(position=(0, 0, 1, 0), attenuation=(0.0, 0.0, 5.0))
    r = lit_points([[0, 0, -3], [0, 0, -30]], [[0, 0, 1]] * 2, MATTE, lights=[li], model=NO_AMBIENT)
    np.testing.assert_allclose(r.diffuse[:, 0], 1.0)


def test_spot_cutoff_and_exponent():
    cutoff, e = 30.0, 8.0
    li = Light(position=(0, 0, 0, 1), spot_direction=(0, 0, -1), spot_cutoff=cutoff, spot_exponent=e,
               ambient=(1, 1, 1), diffuse=(0, 0, 0), specular=(0, 0, 0))
    ang = np.radians(np.array([0, 10, 20, 29.5, 30.5, 45, 89]))
    p = np.stack([np.sin(ang), np.zeros_like(ang), -np.cos(ang)], 1) * 2.0
    r = lit_points(p, -unit(p), Material(ambient=(1, 1, 1)), lights=[li], model=NO_AMBIENT)
    expect = np.where(np.degrees(ang) <= cutoff, np.cos(ang) ** e, 0.0)
    np.testing.assert_allclose(r.ambient[:, 0], expect, atol=1e-6)
    assert r.ambient[3, 0] > 0.3 and r.ambient[4, 0] == 0.0  # a hard edge at the cutoff


def test_spot_factor_applies_to_directional_lights_too():
    """§2.14.1: spot_i depends only on the cutoff; for w = 0, L is the same everywhere."""
    inside = Light(position=(0, 0, 1, 0), spot_direction=(0, 0, -1), spot_cutoff=30.0, spot_exponent=2.0)
    outside = Light(position=(0, 0, 1, 0), spot_direction=(1, 0, 0), spot_cutoff=30.0)
    r = lit_points([[0, 0, -1]], [[0, 0, 1]], MATTE, lights=[inside], model=NO_AMBIENT)
    assert r.diffuse[0, 0] == pytest.approx(1.0)
    r = lit_points([[0, 0, -1]], [[0, 0, 1]], MATTE, lights=[outside], model=NO_AMBIENT)
    assert r.diffuse[0, 0] == 0.0


@pytest.mark.parametrize("delta_deg", [0.0, 5.0, 10.0, 20.0])
def test_blinn_and_phong_lobes(delta_deg):
    """Normal rotated by δ from the bisector of l and v (in their plane):
    Blinn gives cos^s δ, Phong cos^s 2δ (the mirror direction turns twice as fast)."""
    s = 20.0
    lam = np.radians(60.0)  # angle between l and v
    v = np.array([0.0, 0.0, 1.0])  # infinite viewer
    l = np.array([np.sin(lam), 0.0, np.cos(lam)])
    phi = lam / 2 + np.radians(delta_deg)
    n = np.array([[np.sin(phi), 0.0, np.cos(phi)]])
    mat = Material(ambient=(0, 0, 0), diffuse=(0, 0, 0), specular=(1, 1, 1), shininess=s)
    li = Light(position=(*l, 0.0))
    blinn = lit_points([[0, 0, -5]], n, mat, lights=[li], model=NO_AMBIENT).specular[0, 0]
    ph = lit_points([[0, 0, -5]], n, mat, lights=[li],
                    model=LightModel(ambient=(0, 0, 0), specular="phong")).specular[0, 0]
    d = np.radians(delta_deg)
    assert blinn == pytest.approx(np.cos(d) ** s, rel=1e-4)
    assert ph == pytest.approx(np.cos(2 * d) ** s, rel=1e-4)
    del v


def test_specular_peak_at_the_mirror_point_local_viewer():
    """A plane y = 0 (eye space, normal +y), a point light at (a, h1) and the eye at
    the origin, local viewer: both forms peak where the plane mirrors the light to
    the eye, x* = a·h2/(h1 + h2) with the eye h2 above the plane."""
    h2, a, h1 = 1.0, 3.0, 2.0
    x = np.linspace(-1, 4, 2001)
    p = np.stack([x, np.full_like(x, -h2), np.zeros_like(x)], 1)  # the eye, light and line in z = 0
    li = Light(position=(a, h1 - h2, 0.0, 1.0))
    mat = Material(ambient=(0, 0, 0), diffuse=(0, 0, 0), specular=(1, 1, 1), shininess=60)
    x_star = a * h2 / (h1 + h2)
    for form in ("blinn", "phong"):
        model = LightModel(ambient=(0, 0, 0), local_viewer=True, specular=form)
        r = lit_points(p, [[0, 1, 0]] * len(x), mat, lights=[li], model=model)
        assert x[np.argmax(r.specular[:, 0])] == pytest.approx(x_star, abs=1e-2)
        assert r.specular[:, 0].max() == pytest.approx(1.0, abs=1e-4)


def test_no_specular_on_the_unlit_side():
    mat = Material(diffuse=(0, 0, 0), specular=(1, 1, 1), shininess=0.0)  # 0^0 = 1 would light everything
    r = lit_points([[0, 0, -2]] * 2, [[0, 0, 1], [0, 0, -1]], mat, lights=[Light(position=(0, 0, 1, 0))],
                   model=NO_AMBIENT)
    assert r.specular[0, 0] == pytest.approx(1.0) and r.specular[1, 0] == 0.0


def test_two_sided_uses_back_material_and_flipped_normal():
    front = Material(name="f", ambient=(0, 0, 0), diffuse=(1, 0, 0))
    back = Material(name="b", ambient=(0, 0, 0), diffuse=(0, 0, 1))
    pts, n = [[0, 0, -2]] * 2, [[0, 0, -1]] * 2  # the normal points away from the light at +z
    facing = np.array([False, True])
    one = lit_points(pts, n, front, back=back, model=NO_AMBIENT, facing_back=facing)
    np.testing.assert_allclose(one.diffuse, [[0, 0, 0], [0, 0, 0]])  # one-sided: front material, n as given
    two = lit_points(pts, n, front, back=back, model=LightModel(ambient=(0, 0, 0), two_side=True),
                     facing_back=facing)
    np.testing.assert_allclose(two.diffuse, [[0, 0, 0], [0, 0, 1]])  # back face: blue, lit through −n


def test_separate_specular_clamps_each_colour():
    mat = Material(ambient=(0, 0, 0), diffuse=(0.9, 0.9, 0.9), specular=(0.8, 0.8, 0.8), shininess=1)
    n = [[0, 0, 1]]
    joint = lit_points([[0, 0, -2]], n, mat, model=NO_AMBIENT)
    sep = lit_points([[0, 0, -2]], n, mat, model=LightModel(ambient=(0, 0, 0), separate_specular=True))
    np.testing.assert_allclose(joint.primary, [[1, 1, 1]])
    np.testing.assert_allclose(joint.secondary, 0)
    np.testing.assert_allclose(sep.primary, [[0.9] * 3], rtol=1e-6)
    np.testing.assert_allclose(sep.secondary, [[0.8] * 3], rtol=1e-6)
    np.testing.assert_allclose(sep.color, 1.0)


def test_emission_and_global_ambient():
    mat = Material(ambient=(0.5, 0.25, 1.0), diffuse=(0, 0, 0), emission=(0.1, 0.2, 0.3))
    r = lit_points([[0, 0, -1]], [[0, 0, 1]], mat, lights=[], model=LightModel(ambient=(0.2, 0.4, 0.1)))
    np.testing.assert_allclose(r.color, [[0.1 + 0.1, 0.2 + 0.1, 0.3 + 0.1]], rtol=1e-6)


def test_no_nan_or_inf_from_degenerate_inputs():
    lights = [Light(position=(0, 0, -1, 1), attenuation=(0.0, 0.0, 1.0)),  # on the surface, 1/0
              Light(position=(0, 0, -1, 1), attenuation=(0.0, 0.0, 0.0)),  # all-zero denominator
              Light(position=(0, 0, -1, 1), spot_cutoff=45.0, spot_exponent=3.0),
              Light(position=(0, 0, -1, 0)),  # h = normalize(L + v) = 0 for the infinite viewer
              Light(position=(0, 0, 0, 1))]  # at the eye: local viewer normalize(−V) finite below
    mat = Material(specular=(1, 1, 1), shininess=0.0)
    p = [[0, 0, -1], [0, 0, -1], [0, 0, 0], [1, 0, -1]]
    n = [[0, 0, 0], [0, 0, 1], [0, 0, 1], [np.nan, 0, 0]][:3] + [[0, 1e-30, 0]]
    for model in (LightModel(), LightModel(local_viewer=True, two_side=True, specular="phong")):
        r = lit_points(p, n, mat, lights=lights, model=model, facing_back=np.array([0, 1, 0, 1], bool))
        for a in (r.primary, r.secondary, r.emission, r.ambient, r.diffuse, r.specular):
            assert np.isfinite(a).all()
        assert (r.primary >= 0).all() and (r.primary <= 1).all()


def test_the_frames_clamp_makes_every_colour_finite():
    """Dr.Jit's clamp of a colour (`JitOps.clamp01`) is what keeps a frame finite (the
    RGBA writer adds no test of its own): NaN → 0, +inf → 1, −inf → 0, the rest clamped."""
    import drjit as dr

    from phong.lighting import jit_ops

    xp = jit_ops()
    x = xp.Float(np.array([np.nan, np.inf, -np.inf, -0.5, 0.25, 1.5], np.float32))
    np.testing.assert_array_equal(np.asarray(xp.clamp01(x)), [0.0, 1.0, 0.0, 0.0, 0.25, 1.0])
    v = np.asarray(dr.ravel(xp.clamp01(xp.Vector3f(x, -x, x))))
    assert np.isfinite(v).all() and ((v >= 0) & (v <= 1)).all()


# -- rendering: visibility and the three shadings ---------------------------------------------

SPHERE_LAMBERT = """
[light_model]
ambient = [0.0, 0.0, 0.0]
[[lights]]
position = [1.0, 1.0, 2.0, 0.0]
[materials.m]
ambient = [0.0, 0.0, 0.0]
diffuse = [0.8, 0.8, 0.8]
[[objects]]
shape = "sphere"
material = "m"
tessellation = 96
"""


def analytic_sphere(sc, centre=(0, 0, 0), radius=1.0):
    """Per pixel: hit mask, eye-space point and normal of the exact sphere."""
    from phong.raster import camera_rays

    o, d, d_eye = camera_rays(sc.camera)
    V = sc.camera.eye_from_world()
    c = V[:3, :3] @ np.asarray(centre, float) + V[:3, 3]
    dd = d_eye.astype(float)
    a, b, cc = (dd * dd).sum(1), -2 * dd @ c, c @ c - radius ** 2
    disc = b * b - 4 * a * cc
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    p = dd * t[:, None]
    return disc > 0, p, (p - c) / radius, t


def test_lambert_cosine_law_on_a_sphere():
    sc = scene(SPHERE_LAMBERT)
    f = phong.render(sc, shading="phong")
    hit, p, n, t = analytic_sphere(sc)
    L = unit(sc.camera.eye_from_world()[:3, :3] @ np.array([1.0, 1.0, 2.0]))
    expect = 0.8 * np.maximum(n @ L, 0)
    diffuse = f.layers["diffuse"][..., 0].ravel()
    covered = f.alpha.ravel() > 0
    inner = hit & covered & (np.abs(n[:, 2]) > 0.3)  # away from the silhouette
    assert inner.sum() > 1000
    assert np.abs(diffuse[inner] - expect[inner]).max() < 0.01
    assert np.isclose(f.layers["depth"].ravel()[inner], t[inner], atol=0.02).all()  # depth = −z (chords)
    assert (hit == covered).mean() > 0.98


def test_layers_add_up_to_the_colour():
    sc = scene(SPHERE_LAMBERT.replace('diffuse = [0.8, 0.8, 0.8]', 'diffuse = [0.5, 0.4, 0.3]\n'
                                      'specular = [0.3, 0.3, 0.3]\nshininess = 10.0\nemission = [0.05, 0.0, 0.1]')
               .replace("ambient = [0.0, 0.0, 0.0]\n[[lights]]", "ambient = [0.2, 0.2, 0.2]\n[[lights]]"))
    for shading in ("flat", "smooth", "phong"):
        f = phong.render(sc, shading=shading)
        total = sum(f.layers[k] for k in ("emission", "ambient", "diffuse", "specular"))
        assert total.max() < 1.0  # nothing saturates, so the clamp does nothing
        m = f.alpha > 0
        np.testing.assert_allclose(f.rgb[m], total[m], atol=1e-5)
        assert np.all(f.rgb[~m] == 0) and np.all(f.layers["object"][~m] == -1)
        assert np.all(f.layers["object"][m] == 0)


def test_clamping_per_vertex_versus_per_pixel():
    """Over-exposed: per pixel the colour is clamp(sum of terms); Gouraud clamps at the
    vertices first, so (min(·,1) being concave) it can only be darker, and is, visibly."""
    sc = scene(SPHERE_LAMBERT.replace("[[lights]]", "[[lights]]\ndiffuse = [2.5, 2.5, 2.5]")
               .replace("tessellation = 96", "tessellation = 8"))
    per_pixel = phong.render(sc, shading="phong")
    gouraud = phong.render(sc, shading="smooth")
    for f in (per_pixel, gouraud):
        assert f.rgb.max() <= 1.0
    total = lambda f: sum(f.layers[k] for k in ("emission", "ambient", "diffuse", "specular"))  # noqa: E731
    np.testing.assert_allclose(per_pixel.rgb, np.clip(total(per_pixel), 0, 1), atol=1e-5)
    g_clamped = np.clip(total(gouraud), 0, 1)
    assert (gouraud.rgb <= g_clamped + 1e-5).all()
    assert (g_clamped - gouraud.rgb).max() > 0.1


def test_flat_uses_the_last_vertex():
    """One flat triangle and a close point light with quadratic fall-off: its three
    vertices get very different light; GL_FLAT paints the last vertex's colour."""
    verts = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]
    light_pos = np.array([0.0, 1.0, 0.5])
    sc = scene(f"""
[light_model]
ambient = [0.0, 0.0, 0.0]
[[lights]]
position = [{light_pos[0]}, {light_pos[1]}, {light_pos[2]}, 1.0]
attenuation = [0.0, 0.0, 1.0]
[materials.m]
ambient = [0.0, 0.0, 0.0]
diffuse = [0.1, 0.1, 0.1]
[[objects]]
shape = "mesh"
material = "m"
vertices = {verts}
faces = [[0, 1, 2]]
""")
    f = phong.render(sc, shading="flat")
    m = f.alpha > 0
    vals = f.rgb[m][:, 0]
    assert np.ptp(vals) < 1e-6  # one colour per triangle

    def at(v):
        to_l = light_pos - np.asarray(v)
        d = np.linalg.norm(to_l)
        return min(0.1 * (to_l[2] / d) / (d * d), 1.0)

    assert vals[0] == pytest.approx(at(verts[2]), rel=1e-4)
    assert abs(at(verts[0]) - at(verts[2])) > 0.05


def test_smooth_interpolates_vertex_colours_linearly_along_the_ray():
    """The triangle above, smoothly shaded: every pixel colour lies between the
    vertex colours and the flat colour is reached only at the last vertex."""
    verts = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]
    sc = scene(f"""
[light_model]
ambient = [0.0, 0.0, 0.0]
[[lights]]
position = [0.0, 1.0, 0.5, 1.0]
attenuation = [0.0, 0.0, 1.0]
[materials.m]
ambient = [0.0, 0.0, 0.0]
diffuse = [0.1, 0.1, 0.1]
[[objects]]
shape = "mesh"
material = "m"
vertices = {verts}
faces = [[0, 1, 2]]
""")
    f = phong.render(sc, shading="smooth")
    vals = f.rgb[f.alpha > 0][:, 0]
    assert np.ptp(vals) > 0.1 and vals.max() <= 0.1 * 0.5 / 0.25 ** 1.5 / 1.0 + 1e-6


def test_per_object_shading_override():
    """An object's own shading beats [render].shading; an explicit shading= keyword
    beats both (as phong.opengl.render does), so "everything per pixel" is one call."""
    text = SPHERE_LAMBERT.replace('material = "m"', 'material = "m"\nshading = "flat"')
    sc = scene(text.replace("tessellation = 96", "tessellation = 8") + '\n[render]\nshading = "phong"\n')
    own = phong.render(sc)
    flat = phong.render(sc, shading="flat")
    np.testing.assert_array_equal(own.rgb, flat.rgb)  # the object keeps its own shading over [render]
    per_pixel = phong.render(sc, shading="phong")
    assert np.abs(per_pixel.rgb - flat.rgb).max() > 0.05  # the keyword overrides the object's own
    np.testing.assert_allclose(per_pixel.rgb, phong.render(scene(text.replace(
        "tessellation = 96", "tessellation = 8").replace('shading = "flat"', 'shading = "phong"'))).rgb, atol=1e-6)


def test_two_sided_back_material_rendered():
    """A plane seen from below: with two-sided lighting the back material, lit through −n."""
    text = """
[light_model]
ambient = [0.0, 0.0, 0.0]
two_side = {two}
[[lights]]
position = [0.0, -1.0, 0.0, 0.0]
[materials.front]
ambient = [0.0, 0.0, 0.0]
diffuse = [1.0, 0.0, 0.0]
back = "back"
[materials.back]
ambient = [0.0, 0.0, 0.0]
diffuse = [0.0, 0.0, 0.5]
[[objects]]
shape = "plane"
material = "front"
"""
    kw = dict(eye=[0.0, -3.0, 0.01], target=[0, 0, 0])
    two = phong.render(scene(text.format(two="true"), **kw))
    one = phong.render(scene(text.format(two="false"), **kw))
    m = two.alpha > 0
    assert m.sum() > 500
    np.testing.assert_allclose(two.rgb[m], np.broadcast_to([0, 0, 0.5], (m.sum(), 3)), atol=1e-5)
    np.testing.assert_allclose(one.rgb[m], 0.0, atol=1e-6)  # front material, its normal faces away


def test_culling_and_clipping():
    base = SPHERE_LAMBERT
    out = phong.render(scene(base))
    back = phong.render(scene(base + '[render]\ncull = "back"\n'))
    np.testing.assert_array_equal(out.rgb, back.rgb)  # a closed sphere from outside: only front faces show
    front = phong.render(scene(base + '[render]\ncull = "front"\n'))
    assert (front.alpha == out.alpha).mean() > 0.99
    np.testing.assert_array_equal(phong.render(scene(base), cull="front").rgb, front.rgb)  # cull= overrides
    np.testing.assert_array_equal(phong.render(scene(base + '[render]\ncull = "front"\n'), cull="none").rgb,
                                  out.rgb)
    with pytest.raises(ValueError, match="cull"):
        phong.render(scene(base), cull="sideways")
    assert front.layers["depth"][32, 32] - out.layers["depth"][32, 32] == pytest.approx(2.0, abs=0.01)  # far side
    inside = phong.render(scene(base + '[render]\ncull = "back"\n', eye=[0, 0, 0.2], target=[0, 0, -1]))
    assert inside.alpha.max() == 0  # inside the sphere all faces are back faces
    far = phong.render(scene(base, far=2.5))
    assert far.alpha.sum() == 0  # the whole sphere (z ≥ 3 from the eye) is beyond far
    near = phong.render(scene(base, near=3.5))  # the near plane cuts the sphere: we see inside
    d = near.layers["depth"][near.alpha > 0]
    assert d.size > 0 and d.min() >= 3.5 - 1e-4


def test_supersampling_coverage_and_camera_light():
    sc = scene("""
[[lights]]
position = [0.0, 0.0, 0.0, 1.0]
space = "camera"
[[objects]]
shape = "sphere"
tessellation = 48
""")
    f1 = phong.render(sc)
    f3 = phong.render(sc, supersampling=3)
    a = f3.alpha
    assert ((a > 0) & (a < 1)).sum() > 20  # fractional coverage along the silhouette
    assert abs(a.sum() - f1.alpha.sum()) / f1.alpha.sum() < 0.02
    # a headlight at the eye: brightest where the normal faces the camera (image centre)
    d = f1.layers["diffuse"][..., 0]
    j, i = np.unravel_index(np.argmax(d), d.shape)
    assert abs(i - 31.5) <= 2 and abs(j - 31.5) <= 2
    assert f3.metadata["renderer"] == "phong" and f3.metadata["supersampling"] == 3
    for k in ("shading", "shadows", "time_s", "triangles"):
        assert k in f3.metadata
    assert f1.finite() and f3.finite()


def test_light_on_the_surface_renders_finite():
    sc = scene("""
[[lights]]
position = [1.0, 0.0, 0.0, 1.0]
attenuation = [0.0, 0.0, 1.0]
[[lights]]
position = [1.0, 0.0, 0.0, 1.0]
attenuation = [0.0, 1.0, 0.0]
spot_cutoff = 30.0
spot_direction = [-1.0, 0.0, 0.0]
[materials.m]
specular = [1.0, 1.0, 1.0]
[[objects]]
shape = "sphere"
material = "m"
tessellation = 16
""")
    for shading in ("flat", "smooth", "phong"):
        f = phong.render(sc, shading=shading)
        assert f.finite() and f.rgb.max() <= 1.0


def test_options_are_checked():
    sc = scene(SPHERE_LAMBERT)
    for kw in (dict(shading="gouraud"), dict(shadows="yes"), dict(supersampling=0)):
        with pytest.raises(ValueError, match="allowed"):
            phong.render(sc, **kw)


def test_layers_option_makes_only_the_layers_asked_for():
    sc = scene(SPHERE_LAMBERT + "[[lights]]\nposition = [-1.0, 0.5, 2.0, 1.0]\n")
    for shading in ("flat", "smooth", "phong"):
        for n in (1, 2):
            full = phong.render(sc, shading=shading, supersampling=n)
            assert sorted(full.layers) == sorted(phong.shading.LAYERS)
            for layers in ((), ("depth",), ("object",), ("diffuse", "normal")):
                f = phong.render(sc, shading=shading, supersampling=n, layers=layers)
                assert sorted(f.layers) == sorted(layers)
                np.testing.assert_array_equal(f.rgba, full.rgba)
                for k in layers:
                    np.testing.assert_array_equal(f.layers[k], full.layers[k])
    gl = phong.render(sc, backend="opengl", layers=("depth",))
    assert sorted(gl.layers) == ["depth"]
    for bad in ("depth", ("colour",), [1]):
        with pytest.raises(ValueError, match="allowed"):
            phong.render(sc, layers=bad)


@pytest.mark.parametrize("name", ["teapot-shadow", "transparency"])
def test_layers_option_with_shadow_maps_and_transparency(name):


    sc = _suite(name)
    for shading, n in (("flat", 1), ("smooth", 1), ("phong", 1), ("smooth", 2)):  # (2: the object from the depth)
        full = phong.render(sc, shading=shading, supersampling=n)
        alone = phong.render(sc, shading=shading, supersampling=n, layers=())
        some = phong.render(sc, shading=shading, supersampling=n, layers=("object", "specular"))
        assert not alone.layers and sorted(some.layers) == ["object", "specular"]
        np.testing.assert_array_equal(alone.rgba, full.rgba)
        np.testing.assert_array_equal(some.rgba, full.rgba)
        for k in some.layers:
            np.testing.assert_array_equal(some.layers[k], full.layers[k])


def test_replayed_frames_are_the_same_frames():
    """From its second frame on a scene's kernels are replayed (dr.freeze) without
    tracing; the frames equal the first, another scene rendered in between changes
    nothing, and a frame already returned is not written over by later ones."""
    from phong import shading

    a = scene(SPHERE_LAMBERT + "[[lights]]\nposition = [-1.0, 0.5, 2.0, 1.0]\n")
    b = scene(SPHERE_LAMBERT.replace("0.8, 0.8, 0.8", "0.2, 0.9, 0.4"), res=(48, 40))
    for kw in (dict(shading="flat"), dict(shading="smooth", layers=()), dict(shading="phong", supersampling=2)):
        first = phong.render(a, **kw)
        kept = first.rgba.copy()
        frames = []
        for _ in range(3):
            frames.append(phong.render(a, **kw))
            other = phong.render(b, **kw)
        assert not np.array_equal(other.rgba[:40, :48], frames[-1].rgba[:40, :48])
        np.testing.assert_array_equal(first.rgba, kept)
        for f in frames:
            np.testing.assert_array_equal(f.rgba, kept)
            for k in first.layers:
                np.testing.assert_array_equal(f.layers[k], first.layers[k])
        st = shading.scene_state(a)
        assert any(isinstance(e, tuple) for e in st._frozen.values())  # a frozen function, replayed


def _suite(name: str):
    """The built-in suite's scene `name` (scenes/suite/NAME.toml)."""
    from pathlib import Path

    import scenes

    return scenes.load(Path(__file__).resolve().parents[1] / "scenes" / "suite" / f"{name}.toml")


def _whole_and_subset(sc, monkeypatch, **kw):
    """The frame with every sample traced, and as rendered (a subset where it may)."""
    import dataclasses

    from phong import shading

    monkeypatch.setattr(shading, "VISIBILITY", "rays")  # the tile subsets are the ray tracer's
    with monkeypatch.context() as m:
        m.setattr(shading, "COMPACT_BELOW", 0.0)
        whole = phong.render(dataclasses.replace(sc), **kw)  # a new Scene: its own cached state
    sub = phong.render(sc, **kw)
    n, cull = kw.get("supersampling") or sc.render.supersampling, kw.get("cull") or sc.render.cull
    return whole, sub, shading.scene_state(sc).sample_sets.get((n, cull))


@pytest.mark.parametrize("name", ["stress-near-plane", "shading-modes", "two-sided", "stress-clipping",
                                  "stress-degenerate-triangles", "emissive-object"])
def test_tracing_a_subset_of_the_samples_loses_none(name, monkeypatch):
    """Only samples in screen tiles that a visible triangle's bounding box touches are
    traced: the frame is bit for bit the one where every sample is traced."""

    sc = _suite(name)
    for shading in ("flat", "smooth", "phong"):
        whole, sub, _ = _whole_and_subset(sc, monkeypatch, shading=shading)
        np.testing.assert_array_equal(sub.rgba, whole.rgba)
        for k in whole.layers:
            np.testing.assert_array_equal(sub.layers[k], whole.layers[k])


SCAN_SCENES = ["stress-near-plane", "shading-modes", "two-sided", "stress-clipping", "stress-degenerate-triangles",
               "emissive-object", "teapot-shadow", "stress-fireflies", "foley-room", "stress-shadow-acne"]


def _scanned_and_traced(sc, monkeypatch, **kw):
    """The frame by scan conversion (the default) and by one ray a sample."""
    import dataclasses

    from phong import shading

    scanned = phong.render(sc, **kw)
    with monkeypatch.context() as m:
        m.setattr(shading, "VISIBILITY", "rays")
        traced = phong.render(dataclasses.replace(sc), **kw)
    return scanned, traced


def _assert_same_frame(scanned, traced):
    """The same samples covered, showing the same surfaces in the same colours (to float
    rounding: the barycentrics are worked out another way). What may differ: a sample
    exactly on an edge (where Embree's test can miss both triangles — a crack — or
    picks the other one), and the winner between two surfaces at the same depth (a box
    standing on a floor: z-fighting, as in OpenGL)."""
    cov_s, cov_t = scanned.alpha > 0, traced.alpha > 0
    both = cov_s & cov_t
    assert (cov_s != cov_t).sum() <= max(1, 1e-4 * cov_t.sum())
    d_s, d_t = scanned.layers["depth"], traced.layers["depth"]
    tie = np.abs(d_s - d_t) <= 2e-3 * np.maximum(d_t, 1.0)  # the rays start on the near plane, in world space
    other = both & (scanned.layers["object"] != traced.layers["object"])
    # another object only where two are at one depth, or where the ray slipped through an
    # edge to what lies behind
    assert (d_s[other] <= d_t[other] * (1 + 2e-3)).all()
    assert (other & ~tie).sum() <= max(1, 1e-4 * cov_t.sum())
    same = both & ~other
    assert tie[same].mean() >= 0.999
    off = np.abs(scanned.rgba - traced.rgba).max(axis=2) > 1e-4
    assert off[same].sum() <= max(1, 5e-4 * same.sum())


@pytest.mark.parametrize("name", SCAN_SCENES)
def test_scan_conversion_sees_what_one_ray_a_sample_sees(name, monkeypatch):
    """Visibility by scan conversion (`phong.scanline`) against one ray a sample
    through Mitsuba's BVH (`phong.raster`): near-plane and frustum clipping, degenerate
    triangles, two-sided and closed meshes, shadow maps, every shading mode."""

    sc = _suite(name)
    for shading in ("flat", "smooth", "phong"):
        _assert_same_frame(*_scanned_and_traced(sc, monkeypatch, shading=shading))


@pytest.mark.parametrize("name", ["two-sided", "teapot-shadow", "foley-room"])
def test_flat_faces_lit_at_their_vertices_or_themselves_give_one_frame(name, monkeypatch):
    """Scan-converted flat shading takes a face's light from the vertex stage (its
    provoking vertex, on the side the face shows) or lights the face itself
    (`FLAT_FROM_VERTICES`): the same frame, every layer, bit for bit."""
    import dataclasses

    from phong import shading

    sc = _suite(name)
    frames = []
    for factor in (0.0, np.inf):
        with monkeypatch.context() as m:
            m.setattr(shading, "FLAT_FROM_VERTICES", factor)
            frames.append(phong.render(dataclasses.replace(sc), shading="flat"))
    _assert_identical(frames[0], frames[1])
    assert (frames[0].rgba[..., :3] > 0).any()


def test_flat_face_values_in_several_packed_rows_are_read_back_whole(monkeypatch):
    """Flat shading reads a fragment's face values as packed rows of its triangle
    (`Scanline.of_faces`, at most 16 numbers a row, each value whole in one row): with
    every layer and 8 shadow-mapped lights (colour, alpha, four terms and three numbers
    a light: six rows), the frame is the one a ray a sample sees."""
    import math

    from scenes import parse

    lights = "".join(f"""
[[lights]]
position = [{3 * math.cos(k):.3f}, 2.0, {3 * math.sin(k) + 1:.3f}, 1.0]
diffuse = [0.1, 0.1, 0.1]
specular = [0.06, 0.06, 0.06]
""" for k in range(8))
    sc = parse("""
[camera]
eye = [0.0, 0.3, 3.2]
target = [0.0, 0.0, 0.0]
resolution = [96, 96]
[materials.m]
diffuse = [0.7, 0.5, 0.3]
specular = [0.5, 0.5, 0.5]
shininess = 24.0
[[objects]]
material = "m"
shape = "sphere"
tessellation = 12
[[objects]]
shape = "plane"
material = "m"
translate = [0.0, -1.05, 0.0]
scale = 3.0
[render]
shadows = "map"
shadow_map_size = 256
""" + lights)
    scanned, traced = _scanned_and_traced(sc, monkeypatch, shading="flat")
    _assert_same_frame(scanned, traced)
    assert scanned.layers["specular"].max() > 0 and (scanned.rgba[..., :3] > 0).any()


def test_scan_conversion_clips_and_supersamples_like_rays(monkeypatch):
    """A small sphere off-centre, one across the frame's edge, one behind the eye, a
    triangle through the eye plane; 1 and 3 × 3 samples a pixel; every cull mode."""
    far = SPHERE_LAMBERT.replace('shape = "sphere"', 'shape = "sphere"\nscale = [0.3, 0.3, 0.3]\n'
                                 'translate = [0.9, -0.6, 0.0]')
    edge = SPHERE_LAMBERT.replace('shape = "sphere"', 'shape = "sphere"\ntranslate = [1.6, 0.0, 0.0]')
    behind = far + '[[objects]]\nshape = "sphere"\nmaterial = "m"\ntranslate = [0.0, 0.0, 6.0]\n'
    through = far + """[[objects]]
shape = "mesh"
material = "m"
vertices = [[-0.2, -0.9, 5.0], [0.2, -0.9, 5.0], [0.0, -0.9, -2.0]]
faces = [[0, 1, 2]]
"""
    for text in (far, edge, behind, through):
        for n in (1, 3):
            for cull in ("none", "back", "front"):
                _assert_same_frame(*_scanned_and_traced(scene(text), monkeypatch, supersampling=n, cull=cull))


def test_closed_meshes_are_known():
    """A closed mesh shows only its front faces (`phong.scanline`): the sphere and the
    cube are closed, a plane and a mesh with a triangle missing are not."""
    from phong import scanline
    from scenes import geometry

    text = SPHERE_LAMBERT + """[[objects]]
shape = "cube"
material = "m"
[[objects]]
shape = "plane"
material = "m"
[[objects]]
shape = "mesh"
material = "m"
vertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2]]
[[objects]]
shape = "mesh"
material = "m"
vertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
[[objects]]
shape = "mesh"
material = "m"
vertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 3, 2]]
"""
    sc = scene(text)
    closed = scanline.closed_objects(geometry.build(sc), sc.objects)
    assert closed.tolist() == [True, True, False, False, True, False]  # the last: one face turned


ALL_AMBIENT = "[light_model]\nambient = [1.0, 1.0, 1.0]\n"


def unlit(name: str, rgb, alpha: float | None = None) -> str:
    """A material that shows its colour under a white global ambient, and nothing else."""
    return (f"[materials.{name}]\nambient = [{rgb[0]:.1f}, {rgb[1]:.1f}, {rgb[2]:.1f}]\n"
            "diffuse = [0.0, 0.0, 0.0]\n" + ("" if alpha is None else f"alpha = {alpha}\n"))


WALLS = ALL_AMBIENT + unlit("red", (1, 0, 0)) + unlit("green", (0, 1, 0))


def test_depth_test_keeps_the_nearest_whatever_the_draw_order(monkeypatch):
    """Two overlapping walls, the nearer drawn first or last: the nearer one shows
    where they overlap (drawn first it is written first and the farther one's plain
    write must be undone by the second pass); at one depth the first drawn (GL_LESS).
    The depth test itself: no painter's order (`test_objects_apart_in_depth_...`), no
    hidden triangle left out (`test_triangles_that_are_no_samples_nearest_...`)."""
    from phong import scanline, shading

    monkeypatch.setattr(scanline, "PAINTER_MAX", 0)
    monkeypatch.setattr(scanline, "HIDDEN_BELOW", 0.0)
    for near_first in (True, False):
        walls = [sheet("red", 0.5), sheet("green", -0.5, size=1.5)]
        sc = scene(WALLS + "".join(walls if near_first else walls[::-1]))
        f = phong.render(sc)
        obj = f.layers["object"]
        red = 0 if near_first else 1
        inner = obj[16:48, 16:48]
        assert (inner == red).mean() > 0.99, near_first
        assert np.allclose(f.rgba[obj == red, :3], [1.0, 0.0, 0.0])
        assert (obj == 1 - red).any()  # the bigger wall shows around the smaller
        _assert_same_frame(*_scanned_and_traced(sc, monkeypatch))
        # the nearer drawn first: its fragments are written last, so that few are lost
        st = shading.scene_state(sc)
        sl = st.scanline(1, sc.render.cull)
        assert sl.reverse == near_first
        sl.reverse = not sl.reverse  # the other way round: most of the nearer one's are lost, and rewritten
        st._frozen.clear()
        again = phong.render(sc)
        np.testing.assert_array_equal(again.rgba, f.rgba)
        np.testing.assert_array_equal(again.layers["object"], obj)
        assert sl.nearest(census=True)[2]["lost"] > 500
    for first in ("red", "green"):  # coplanar: the first drawn keeps every sample it covers
        other = "green" if first == "red" else "red"
        f = phong.render(scene(WALLS + sheet(first, 0.0) + sheet(other, 0.0)))
        assert (f.layers["object"][f.alpha > 0] == 0).all(), first


def _painted_and_tested(sc, monkeypatch):
    """The frame of `sc` and the rasterizer's painter's order (`Scanline.layers`), then
    the same frame with the depth test made in full (no painter's order)."""
    import dataclasses

    from phong import scanline, shading

    f = phong.render(sc)
    layers = shading.scene_state(sc).scanline(1, sc.render.cull).layers
    with monkeypatch.context() as m:
        m.setattr(scanline, "PAINTER_MAX", 0)
        again = dataclasses.replace(sc)
        general = phong.render(again)
        assert shading.scene_state(again).scanline(1, sc.render.cull).layers is None
    return f, layers, general


def _assert_identical(a, b):
    np.testing.assert_array_equal(a.rgba, b.rgba)
    assert a.layers.keys() == b.layers.keys()
    for k in a.layers:
        np.testing.assert_array_equal(a.layers[k], b.layers[k])


def test_a_frame_every_sample_of_which_is_covered_needs_no_zeroed_depth_buffer(monkeypatch):
    """Where every sample has a fragment (`Scanline.covered`, the first frame's census)
    the depth buffer is not zeroed first — the plain pass writes every element — and the
    frame is the one made on a zeroed buffer, every layer, bit for bit, though the
    memory it is given held large keys just before: a wall through a sphere, by the
    full depth test and in two buffers (the wall's first: it covers every sample);
    behind it: the painter's order, one buffer. (The wall's triangles hidden behind the
    sphere kept: `test_triangles_that_are_no_samples_nearest_...`.)"""
    from phong import scanline, shading
    from phong.lighting import jit_ops

    monkeypatch.setattr(scanline, "HIDDEN_BELOW", 0.0)
    xp = jit_ops()
    for tilt, buffers in ((40.0, 1), (40.0, 2), (0.0, 1)):
        wall = f"""
[[objects]]
shape = "plane"
material = "green"
rotate = [[{tilt}, 0.0, 1.0, 0.0], [90.0, 1.0, 0.0, 0.0]]
translate = [0.0, 0.0, {0.0 if tilt else -1.0}]
scale = 4.0
"""
        text = WALLS + '[[objects]]\nshape = "sphere"\nmaterial = "red"\ntessellation = 16\n' + wall
        frames = []
        for zeroed in (False, True):
            with monkeypatch.context() as m:
                m.setattr(scanline, "BUFFERS_MAX", buffers)
                sc = scene(text)
                st = shading.scene_state(sc)
                sl = st.scanline(1, sc.render.cull)
            S = sl.W * sl.H
            full_test = tilt and buffers == 1
            assert sl.covered == S and (sl.layers is None) == full_test
            assert full_test or (len(sl.layers) == buffers and sl.first_full)
            if zeroed:
                sl.covered, sl.first_full = S - 1, False  # (the buffer zeroed first, as where a sample has none)
            junk = xp.dr.full(xp.UInt64, 0xFFFFFFFFFFFFFFFF, S)  # freed memory full of large keys
            xp.dr.eval(junk)
            del junk
            frames.append(phong.render(sc))
        _assert_identical(frames[0], frames[1])
        assert (frames[0].layers["object"] == 0).any() and (frames[0].layers["object"] == 1).any()


def test_objects_apart_in_depth_are_written_far_to_near_as_the_depth_test(monkeypatch):
    """Two walls one behind the other, each covering a sample once, drawn either way
    round: the first frame finds a painter's order (`Scanline._painter`: the farther
    wall's runs first) and the frames write them so, with no second pass — the same
    frame, every layer, bit for bit, as the full depth test's. Coplanar walls (one
    depth: the key's draw order apart) keep the first drawn. No such order where one
    object covers a sample twice, or where depths interleave (a floor under a teapot).
    (Every triangle kept, the hidden ones too: `test_triangles_that_are_no_samples_...`.)"""
    from phong import scanline

    monkeypatch.setattr(scanline, "HIDDEN_BELOW", 0.0)
    for near_first in (True, False):
        walls = [sheet("red", 0.5), sheet("green", -0.5, size=1.5)]
        f, layers, general = _painted_and_tested(scene(WALLS + "".join(walls if near_first else walls[::-1])),
                                                 monkeypatch)
        _assert_identical(f, general)
        assert layers is not None and len(layers) == 1 and len(layers[0]) == 2  # one buffer, two objects
        (a0, b0), (a1, b1) = layers[0]  # far (green) wall's runs, then the near (red) one's
        assert (a1 == 0 and b1 == a0) if near_first else (a0 == 0 and a1 == b0), layers
        red = 0 if near_first else 1
        assert (f.layers["object"] == red).any() and (f.layers["object"] == 1 - red).any()
    for first in ("red", "green"):
        other = "green" if first == "red" else "red"
        f, layers, general = _painted_and_tested(scene(WALLS + sheet(first, 0.0) + sheet(other, 0.0)), monkeypatch)
        _assert_identical(f, general)
        assert layers is not None and len(layers) == 1 and (f.layers["object"][f.alpha > 0] == 0).all(), first
    for name in ("two-sided", "teapot-shadow"):
        sc = _suite(name)
        f, layers, general = _painted_and_tested(sc, monkeypatch)
        assert layers is None, name
        _assert_identical(f, general)


CUT = """
[[objects]]
shape = "sphere"
material = "red"
tessellation = 24

[[objects]]
shape = "plane"
material = "green"
rotate = [[40.0, 0.0, 1.0, 0.0], [90.0, 1.0, 0.0, 0.0]]
scale = 4.0
"""


@pytest.mark.parametrize("name", ["cut", "two-directional-lights", "emissive-object"])
def test_objects_whose_depths_overlap_go_to_depth_buffers_of_their_own(name, monkeypatch):
    """Objects that each cover a sample once but whose depths overlap (a wall through a
    sphere; objects on a floor) are written each into a depth buffer of its own, or
    with those apart from it in depth (`Scanline._painter`), and the depth test is the
    buffers' per-sample maximum: the same depth buffer and the same frames, every
    shading and layer, supersampled and shadow-mapped too, bit for bit, as the full
    depth test's (one buffer: a plain pass,
    the check, the atomic rewrite). Where they would need more than BUFFERS_MAX
    buffers, the full depth test."""
    import dataclasses

    from phong import scanline, shading

    sc = scene(WALLS + CUT, res=(96, 96)) if name == "cut" else _suite(name)
    runs = []
    for most in (scanline.BUFFERS_MAX, 1):
        monkeypatch.setattr(scanline, "BUFFERS_MAX", most)
        s = dataclasses.replace(sc)
        frames = [phong.render(s, shading=sh, **kw) for sh in ("flat", "smooth", "phong")
                  for kw in ({}, {"layers": ()})]
        frames += [phong.render(s, supersampling=2), phong.render(s, shading="phong", shadows="map")]
        sl = shading.scene_state(s).scanline(1, s.render.cull)
        runs.append((frames, np.array(sl.nearest(fragments=False)[0]), sl.layers))
    (frames, buf, layers), (general, general_buf, none) = runs
    assert none is None and layers is not None and len(layers) == {"cut": 2}.get(name, 3), layers
    np.testing.assert_array_equal(buf, general_buf)
    for a, b in zip(frames, general):
        _assert_identical(a, b)
    if name == "cut":  # each buffer one object; the wall's first: it covers every sample, no zeros needed
        assert [len(b) for b in layers] == [1, 1] and shading.scene_state(s).scanline(1, s.render.cull).covered
        assert (frames[0].layers["object"] == 0).any() and (frames[0].layers["object"] == 1).any()
    monkeypatch.setattr(scanline, "BUFFERS_MAX", len(layers) - 1)
    s = dataclasses.replace(sc)
    _assert_identical(phong.render(s, shading="flat"), general[0])
    assert shading.scene_state(s).scanline(1, s.render.cull).layers is None


@pytest.mark.parametrize("wall", [4.0, 1.5])
def test_objects_in_a_painters_order_are_shaded_as_they_are_written(wall, monkeypatch):
    """A low-poly sphere before a wall (a painter's order, long spans, little overdraw):
    the RGBA image alone is shaded as the objects are written, far to near, each
    fragment's colour written and no depth test (`Scanline.in_turn`) — the same image,
    bit for bit, as the depth test's and the shading of every sample after it, flat
    and smooth (per-pixel is not made in turn), whether the wall fills the frame (no
    background written first) or the background shows around it; where the spans are
    short, Gouraud's still (its planes read once a run), GL_FLAT's not."""
    import dataclasses

    from phong import scanline, shading

    text = SPHERE_LAMBERT.replace("tessellation = 96", "tessellation = 8") + f"""
[[objects]]
shape = "plane"
material = "m"
rotate = [[90.0, 1.0, 0.0, 0.0]]
translate = [0.0, 0.0, -1.5]
scale = {wall}
tessellation = 1
"""
    sc = scene(text, res=(160, 120))
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, background=(0.2, 0.3, 0.4)))
    frames = {}
    for turn in (True, False):
        with monkeypatch.context() as m:
            if not turn:
                m.setattr(scanline, "TURN_MAX", 0.0)
            s = dataclasses.replace(sc)
            frames[turn] = [phong.render(s, shading=sh, layers=()) for sh in ("flat", "smooth", "phong")]
            sl = shading.scene_state(s).scanline(1, s.render.cull)
            assert sl.in_turn == turn and sl.layers is not None and len(sl.layers) == 1
            assert sl.first_full == (wall == 4.0)
    for a, b in zip(frames[True], frames[False]):
        np.testing.assert_array_equal(a.rgba, b.rgba)
    assert len(np.unique(frames[True][1].rgba[..., 0])) > 100  # lit, smooth: not one colour
    assert (wall == 4.0) == (frames[True][0].alpha > 0).all()
    monkeypatch.setattr(scanline, "TURN_RUNS", 1e9)  # as where the spans are short
    in_turn = []
    runs_frame = shading._runs_frame
    monkeypatch.setattr(shading, "_runs_frame", lambda *a, **k: in_turn.append(k["in_turn"]) or runs_frame(*a, **k))
    s = dataclasses.replace(sc)
    for sh, k in (("smooth", 1), ("flat", 0)):
        np.testing.assert_array_equal(phong.render(s, shading=sh, layers=()).rgba, frames[False][k].rgba)
        assert set(in_turn) == ({True} if sh == "smooth" else set())  # (recorded, then replayed)
        in_turn.clear()
    assert not shading.scene_state(s).scanline(1, s.render.cull).turn_long


def test_two_depth_buffers_in_turn_test_one_against_the_other(monkeypatch):
    """A sphere cut by a wall, drawn either way round (two depth buffers, the wall's
    first: it covers every sample): the RGBA image is shaded as the objects are written
    (`Scanline.in_turn`), the sphere's 1/depth kept as it is shaded and the wall's
    fragments tested against it — flat and smooth, the same image bit for bit as the two
    buffers' keys and every sample shaded after, and as the full depth test. At one
    depth the first drawn wins, as GL_LESS keeps it: two tilted walls, one over the
    other exactly (each in a buffer of its own, every sample a tie), show the first
    drawn's colour either way round (`Scanline.ties`), the background around them."""
    import dataclasses

    from phong import scanline, shading

    wall = """
[[objects]]
shape = "plane"
material = "{m}"
rotate = [[40.0, 0.0, 1.0, 0.0], [90.0, 1.0, 0.0, 0.0]]
scale = {size}
tessellation = 1
"""
    lit = SPHERE_LAMBERT.split("[[objects]]")[0]
    ball = '[[objects]]\nshape = "sphere"\nmaterial = "m"\ntessellation = 12\n'
    big = wall.format(m="m", size=8.0)  # (filling the frame)
    for text, ties in ((lit + ball + big, True), (lit + big + ball, False)):
        sc = scene(text, res=(96, 96))
        for sh in ("flat", "smooth"):
            frames = {}
            for way in ("in turn", "keys", "full"):
                with monkeypatch.context() as m:
                    if way == "keys":
                        m.setattr(scanline, "TURN_TWO", False)
                    if way == "full":
                        m.setattr(scanline, "BUFFERS_MAX", 1)
                    s = dataclasses.replace(sc)
                    frames[way] = phong.render(s, shading=sh, layers=())
                    sl = shading.scene_state(s).scanline(1, s.render.cull)
                    assert sl.in_turn == (way == "in turn"), (way, sh)
                    if way != "full":
                        assert len(sl.layers) == 2 and sl.ties == ties and sl.first_full
            for way in ("keys", "full"):
                np.testing.assert_array_equal(frames["in turn"].rgba, frames[way].rgba, err_msg=f"{sh} {way}")
            assert len(np.unique(frames["in turn"].rgba[..., 0])) > 10
    monkeypatch.setattr(scanline, "HIDDEN_BELOW", 0.0)  # (the wall under the other is hidden everywhere)
    for first, second in (("red", "green"), ("green", "red")):
        sc = scene(WALLS + wall.format(m=first, size=1.0) + wall.format(m=second, size=1.0))
        f = phong.render(sc, shading="smooth", layers=())
        sl = shading.scene_state(sc).scanline(1, sc.render.cull)
        assert sl.in_turn and len(sl.layers) == 2 and sl.ties is True and not sl.first_full
        shown = f.rgba[f.alpha > 0][:, :3]
        assert len(shown) > 1000 and np.all(shown == {"red": (1, 0, 0), "green": (0, 1, 0)}[first]), first


@pytest.mark.parametrize("name", ["emissive-object", "stress-peter-panning", "positional-vs-directional",
                                  "foley-room"])
def test_covered_samples_worked_on_the_fragments_after_a_scan_or_all_alike(name, monkeypatch):
    """Per-pixel work (shading, shadow-map lookups) runs on the fragments where there
    is little overdraw (`phong.scanline.OVERDRAW_MAX`), on every sample where nearly all
    are covered (`DENSE_MIN`), and on the covered samples found by a scan of the
    coverage otherwise: the same frame, bit for bit, with every layer and a background
    that is not black."""
    import dataclasses

    from phong import scanline, shading

    sc = _suite(name)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, background=(0.2, 0.3, 0.4)))
    ways = {"fragments": dict(OVERDRAW_MAX=1e9, DENSE_MIN=2.0), "scan": dict(OVERDRAW_MAX=0.0, DENSE_MIN=2.0),
            "every sample": dict(OVERDRAW_MAX=0.0, DENSE_MIN=0.0)}
    for kw in (dict(shading="phong"), dict(shading="smooth", shadows="map"), dict(shading="phong", layers=())):
        frames = {}
        for way, consts in ways.items():
            with monkeypatch.context() as m:
                for k, v in consts.items():
                    m.setattr(scanline, k, v)
                other = dataclasses.replace(sc)
                frames[way] = phong.render(other, **kw)
                sl = shading.scene_state(other).scanline(sc.render.supersampling, sc.render.cull)
                assert (sl.on_fragments, sl.dense) == {"fragments": (True, False), "scan": (False, False),
                                                       "every sample": (False, True)}[way] or sl.disjoint
        first = frames["fragments"]
        assert np.allclose(first.rgba[first.alpha == 0], [0.2, 0.3, 0.4, 0.0])
        for way, f in frames.items():
            np.testing.assert_array_equal(f.rgba, first.rgba, err_msg=way)
            assert set(f.layers) == set(first.layers)
            for k in f.layers:
                np.testing.assert_array_equal(f.layers[k], first.layers[k], err_msg=f"{way}: {k}")


@pytest.mark.parametrize("name", ["shading-modes", "two-sided", "shininess-sweep", "foley-room",
                                  "stress-near-plane", "teapot-tessellation"])
def test_the_rgba_image_alone_shaded_along_runs_is_the_one_shaded_a_fragment_a_lane(name, monkeypatch):
    """The RGBA image alone, its fragments shaded along their runs (`Scanline.in_runs`:
    a triangle's numbers read once a run) or one a lane: the same image, bit for bit —
    objects in different shading modes, two-sided lighting, several materials, the
    near plane cutting triangles, overlapping surfaces (the depth test) and not."""
    import dataclasses

    from phong import scanline, shading

    sc = _suite(name)
    sc = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, background=(0.2, 0.3, 0.4)))
    ran = set()
    for kw in (dict(), dict(shading="flat"), dict(shading="smooth"), dict(shading="phong")):
        frames = {}
        for in_runs in (True, False):
            with monkeypatch.context() as m:
                m.setattr(scanline, "OVERDRAW_MAX", 1e9)  # the image on the fragments, however many
                m.setattr(scanline, "RUN_MIN", 0.0 if in_runs else 1e9)
                other = dataclasses.replace(sc)
                frames[in_runs] = phong.render(other, layers=(), shadows="none", **kw)
                sl = shading.scene_state(other).scanline(sc.render.supersampling, sc.render.cull)
                assert sl.in_runs == in_runs
                ran.add(sl.disjoint)
                if in_runs and not kw:  # and replayed (dr.freeze) from the second frame on, the same
                    for _ in range(2):
                        again = phong.render(other, layers=(), shadows="none")
                        np.testing.assert_array_equal(again.rgba, frames[True].rgba)
                    assert any(isinstance(e, tuple) for e in shading.scene_state(other)._frozen.values())
        np.testing.assert_array_equal(frames[True].rgba, frames[False].rgba, err_msg=str(kw))
        assert (frames[True].alpha > 0).any() and (frames[True].alpha == 0).any()
    if name == "foley-room":
        assert ran == {False}  # overlapping surfaces: the depth test made


def test_shading_along_runs_refuses_gathers_the_loop_did_not_make_before_it(monkeypatch):
    """Inside the loop every gather of a triangle's numbers is answered by the one made
    before it, in order: a shading that gathers otherwise the second time is an error
    said in words, not a wrong image."""
    from phong import shading

    real, calls = shading.shade, []

    def uneven(st, fr, *a, **k):
        calls.append(1)
        if len(calls) % 2 == 0:  # inside the loop: one gather more than before it
            fr.gather(jit_ops_uint32(), st.jit()["face_object"], fr.face)
        return real(st, fr, *a, **k)

    def jit_ops_uint32():
        from phong.lighting import jit_ops

        return jit_ops().UInt32

    monkeypatch.setattr(shading, "shade", uneven)
    sc = scene(SPHERE_LAMBERT.replace("tessellation = 96", "tessellation = 24"), res=(256, 256))
    with pytest.raises(RuntimeError) as raised:
        phong.render(sc, layers=())
    chain, e = [], raised.value
    while e is not None:  # (Dr.Jit's loop says "see above": ours is the cause it carries)
        chain.append(str(e))
        e = e.__cause__ or e.__context__
    assert any("shading along runs: the loop's gathers are not those made before it" in m for m in chain), chain
    assert shading.scene_state(sc).scanline(1, sc.render.cull).in_runs


def test_long_spans_are_shaded_along_runs_and_short_ones_a_fragment_a_lane():
    """A sphere of 1k triangles at 512² has spans of some ten samples: its RGBA image
    is shaded along runs; one of 100k triangles, spans of one or two: a fragment a lane."""
    from phong import shading

    for tessellation, expected in ((24, True), (224, False)):
        sc = scene(SPHERE_LAMBERT.replace("tessellation = 96", f"tessellation = {tessellation}"), res=(512, 512))
        phong.render(sc, layers=())
        sl = shading.scene_state(sc).scanline(1, sc.render.cull)
        assert sl.in_runs == expected, tessellation


def test_a_shared_edge_covers_each_sample_once():
    """Of two triangles on a shared edge exactly one covers a sample exactly on it (the
    top-left rule): a sphere and a tessellated plane in view cover every sample they
    cover once — fragments and covered samples are as many."""
    from phong import shading

    for shape, res in (('shape = "sphere"\ntessellation = 24', (512, 512)),
                       ('shape = "sphere"\ntessellation = 224', (512, 512)),
                       ('shape = "plane"\ntessellation = 16\nrotate = [[90.0, 1.0, 0.0, 0.0]]', (256, 256))):
        sc = scene(SPHERE_LAMBERT.replace('shape = "sphere"\nmaterial = "m"\ntessellation = 96',
                                          f'material = "m"\n{shape}'), res=res)
        f = phong.render(sc, layers=())
        sl = shading.scene_state(sc).scanline(1, sc.render.cull)
        assert sl.T2 == sl.covered == int((f.alpha > 0).sum()), shape
        assert sl.disjoint


def test_the_edge_test_is_exactly_negated_across_a_shared_edge():
    """Every coverage test of the scan conversion is an edge's line along the row at the
    sample's column (`Scanline.edge_line`, `scanline.edge_value`): for the exactly
    opposite vector of the neighbour across the edge it gives exactly the negated
    number at every column and row — so that the top-left rule gives a sample on the
    edge to exactly one of the two — and it is monotonic along the row."""
    from phong import scanline, shading
    from phong.lighting import jit_ops

    xp = jit_ops()
    sc = scene(SPHERE_LAMBERT, res=(256, 256))
    phong.render(sc, layers=())
    sl = shading.scene_state(sc).scanline(1, sc.render.cull)
    tri = sl._triangles()
    n = sl.M * 40
    t = xp.UInt32(np.arange(n, dtype=np.uint32) % sl.M)
    py = xp.Int32(np.arange(n, dtype=np.int32) % sl.H)
    cols = [xp.Int32(np.full(n, c, np.int32)) for c in (0, 1, 17, 128, 255)]
    for e in sl._edges(tri, t)["e"]:
        c0, a = sl.edge_line(e, py)
        c0n, an = sl.edge_line(-e, py)
        values = [np.array(scanline.edge_value(c, c0, a)) for c in cols]
        for c, v in zip(cols, values):
            np.testing.assert_array_equal(np.array(scanline.edge_value(c, c0n, an)), -v)
        rising = np.array(a) > 0
        steps = np.diff(np.stack(values), axis=0)
        assert (steps[:, rising] >= 0).all() and (steps[:, ~rising] <= 0).all()


def test_triangles_without_a_fragment_are_left_out_of_the_rasterizer(monkeypatch):
    """Spheres of 10k and 100k triangles at 64² (most fall between the samples), the
    finer before a wall: the rasterizer is made of the triangles that have fragments
    alone, and its rows of the rows that have samples (`scanline.TRIM_BELOW`, found on
    the first frame) — and every frame, every shading and layer, is the frame made
    with all of them, bit for bit."""
    import dataclasses

    from phong import scanline, shading

    fine = SPHERE_LAMBERT.replace("tessellation = 96", "tessellation = 224")
    wall = '[[objects]]\nshape = "plane"\nmaterial = "m"\ntranslate = [0.0, 0.0, -1.5]\nscale = 4.0\n'
    for text, rows in ((SPHERE_LAMBERT, True), (fine, False), (fine + wall, False)):  # rows: empty rows left out
        sc = scene(text)
        for kw in (dict(shading="flat"), dict(shading="smooth"), dict(shading="phong"), dict(shading="smooth", layers=())):
            trimmed = phong.render(sc, **kw)
            sl = shading.scene_state(sc).scanline(1, sc.render.cull)
            with monkeypatch.context() as m:
                m.setattr(scanline, "TRIM_BELOW", 0.0)
                m.setattr(scanline, "HIDDEN_BELOW", 0.0)  # (which would leave them out too)
                other = dataclasses.replace(sc)
                whole = phong.render(other, **kw)
                full = shading.scene_state(other).scanline(1, sc.render.cull)
            assert sl.M < 0.75 * full.M and sl.T2 == full.T2, kw
            assert (sl.row_list is not None) == rows and full.row_list is None and sl.T1 < full.T1, kw
            _assert_identical(trimmed, whole)


def test_triangles_that_are_no_samples_nearest_are_left_out_of_the_rasterizer(monkeypatch):
    """A teapot (not closed: its back faces are rasterized, hidden behind its front) and
    a sphere cut by a wall (the part behind it hidden): the rasterizer is made of the
    triangles that are some sample's nearest on the first frame alone
    (`scanline.HIDDEN_BELOW`) — exactly those of the whole list, in its order — and
    every frame, every shading and layer, supersampled too, is the frame made with all
    of them, bit for bit."""
    import dataclasses

    from phong import scanline, shading

    lit_cut = SPHERE_LAMBERT.split("[[objects]]")[0] + CUT.replace('"red"', '"m"').replace('"green"', '"m"')
    for sc, most in ((_suite("teapot-tessellation"), 0.6), (scene(lit_cut, res=(96, 96)), 0.95)):
        for kw in (dict(shading="flat"), dict(shading="smooth"), dict(shading="phong"),
                   dict(shading="smooth", layers=()), dict(shading="smooth", supersampling=2)):
            n = kw.get("supersampling", 1)
            kept = phong.render(sc, **kw)
            sl = shading.scene_state(sc).scanline(n, sc.render.cull)
            with monkeypatch.context() as m:
                m.setattr(scanline, "HIDDEN_BELOW", 0.0)
                other = dataclasses.replace(sc)
                whole = phong.render(other, **kw)
                full = shading.scene_state(other).scanline(n, sc.render.cull)
            _assert_identical(kept, whole)
            winners = full.face_ids[full._nearest_somewhere(full.nearest(fragments=False)[0])]
            np.testing.assert_array_equal(sl.face_ids, winners)
            assert sl.M < most * full.M, (kw, sl.M, full.M)


def test_the_vertex_stage_lights_only_the_vertices_the_rasterizer_reads(monkeypatch):
    """A sphere cut by a wall, its hidden part left out, and the two-sided suite scene:
    the vertex stage lights the entries the rasterizer's triangles read alone
    (`Scanline.vertices_read`: their corners, on the side each face shows) — and every
    frame, flat (from the vertices) and smooth, every layer, shadow-mapped too, is the
    frame made with every vertex lit, bit for bit."""
    import dataclasses

    from phong import scanline, shading

    lit_cut = SPHERE_LAMBERT.split("[[objects]]")[0] + CUT.replace('"red"', '"m"').replace('"green"', '"m"')
    for sc in (scene(lit_cut, res=(96, 96)), _suite("two-sided")):
        two_side = sc.light_model.two_side
        for kw in (dict(shading="flat"), dict(shading="smooth"), dict(shading="smooth", layers=()),
                   dict(shading="smooth", shadows="map")):
            some = phong.render(sc, **kw)
            st = shading.scene_state(sc)
            sl = st.scanline(1, sc.render.cull)
            for _ in range(2):  # replayed (dr.freeze: the entries read among its inputs), the same
                np.testing.assert_array_equal(phong.render(sc, **kw).rgba, some.rgba)
            assert all(isinstance(e, tuple) for k, e in st._frozen.items() if k[0] == "scanline"), st._frozen
            with monkeypatch.context() as m:
                m.setattr(scanline, "VERTICES_READ", False)
                every = phong.render(dataclasses.replace(sc), **kw)
            _assert_identical(some, every)
            corners = st.geom.faces[sl.face_ids].astype(np.int64)
            if two_side:
                corners += np.where(st.facing_back[sl.face_ids], len(st.p_eye), 0)[:, None]
            read = sl.vertices_read(two_side)
            assert read is not None and len(np.array(read)) < (1 + two_side) * len(st.p_eye)
            np.testing.assert_array_equal(np.array(read), np.unique(corners))


def test_disjoint_fragments_skip_the_depth_test_and_give_the_same_frame():
    """One closed convex mesh: no sample has two fragments, so the scene's frames make
    no depth test (`Scanline.disjoint`) — and are the frames the depth test gives, bit
    for bit, every shading and layer; two overlapping walls are not disjoint."""
    import dataclasses

    from phong import shading

    sc = scene(SPHERE_LAMBERT, background=[0.1, 0.2, 0.3])
    for kw in (dict(shading="flat"), dict(shading="smooth"), dict(shading="phong"), dict(shading="phong", layers=()),
               dict(shading="flat", layers=()), dict(shading="smooth", layers=()),
               dict(shading="smooth", shadows="map")):
        fast = phong.render(sc, **kw)
        assert shading.scene_state(sc).scanline(1, sc.render.cull).disjoint
        other = dataclasses.replace(sc)
        st = shading.scene_state(other)
        st.scanline(1, sc.render.cull).disjoint = False
        tested = phong.render(other, **kw)
        np.testing.assert_array_equal(fast.rgba, tested.rgba)
        for k in fast.layers:
            np.testing.assert_array_equal(fast.layers[k], tested.layers[k], err_msg=k)
    walls = scene(WALLS + sheet("red", 0.5) + sheet("green", -0.5, size=1.5))
    phong.render(walls)
    assert not shading.scene_state(walls).scanline(1, walls.render.cull).disjoint


def test_memory_budget_is_checked_once_a_scene_and_options(monkeypatch):
    """`phong.render` checks the memory budget before a scene's first frame with given
    options; later frames of that scene reuse what the first allocated."""
    from scenes import budget

    calls = []
    real = budget.check
    monkeypatch.setattr(budget, "check", lambda *a, **k: calls.append(k) or real(*a, **k))
    sc = scene(SPHERE_LAMBERT)
    phong.render(sc)
    phong.render(sc, shading="flat")
    assert len(calls) == 1
    phong.render(sc, supersampling=2)
    phong.render(sc, supersampling=2)
    assert len(calls) == 2
    phong.render(scene(SPHERE_LAMBERT))
    assert len(calls) == 3


def test_power_and_row_col_in_the_kernels():
    """The kernels' pow (exp2·log2 in single precision, or repeated squaring for a whole
    exponent) within 2e-5 of the exact power, 0^0 = 1 and 0^y = 0; row and column of a
    sample index exact without a division (fewer than 2^22 rows); max, min and clip as
    NumPy's."""
    from phong.lighting import jit_ops

    xp = jit_ops()
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.random(20000), 1.0 - 1e-3 * rng.random(2000), [0.0, 1.0, 0.5, 1e-20]]).astype(np.float32)
    for y in (0.0, 0.5, 1.0, 5.0, 24.0, 37.5, 100.0, 128.0):
        exact = np.power(x.astype(np.float64), y)
        for got in (xp.power(xp.Float(x), xp.Float(np.full(len(x), y, np.float32))).numpy(),
                    xp.power_of(xp.Float(x), y).numpy()):
            big = exact > 1e-30
            assert np.abs(got[big] / exact[big] - 1.0).max() < 2e-5, y
            assert np.abs(got - exact).max() < 2e-5, y
            assert got[-4] == (1.0 if y == 0 else 0.0)
    for width in (1, 7, 512, 1000, 4096, 40000):  # any image of fewer than 2^22 rows and 2^31 samples
        top = width * min(1 << 22, ((1 << 31) - 1) // width)
        i = np.concatenate([np.arange(min(width * 70, 1 << 22)), top - 1 - np.arange(1000)]).astype(np.uint32)
        row, col = xp.row_col(xp.UInt32(i), width)
        np.testing.assert_array_equal(row.numpy(), i // width)
        np.testing.assert_array_equal(col.numpy(), i % width)
    a, b = rng.normal(size=1000).astype(np.float32), rng.normal(size=1000).astype(np.float32)
    np.testing.assert_array_equal(xp.maximum(xp.Float(a), xp.Float(b)).numpy(), np.maximum(a, b))
    np.testing.assert_array_equal(xp.minimum(xp.Float(a), xp.Float(b)).numpy(), np.minimum(a, b))
    np.testing.assert_array_equal(xp.clamp01(xp.Float(a)).numpy(), np.clip(a, 0, 1))


@pytest.mark.parametrize("name", ["emissive-object", "stress-near-plane", "two-directional-lights", "foley-room",
                                  "stress-fireflies"])
def test_the_last_object_written_unchecked_leaves_the_depth_test_as_it_was(name, monkeypatch):
    """The depth test's last-written object, one covering no sample twice, written in a
    plain pass of its own and not checked for lost fragments (`Scanline._unchecked`):
    the same depth buffer and frame, every layer, bit for bit, as with every run
    checked. (One depth buffer: objects whose depths overlap would go to buffers of
    their own, `test_objects_whose_depths_overlap_...`.)"""
    import dataclasses

    from phong import scanline, shading

    monkeypatch.setattr(scanline, "BUFFERS_MAX", 1)
    sc = _suite(name)
    frames, buffers, unchecked = [], [], []
    for skip in (True, False):
        with monkeypatch.context() as m:
            if not skip:
                m.setattr(scanline.Scanline, "_unchecked", lambda self, objects: 0)
            s = dataclasses.replace(sc)
            frames.append(phong.render(s))
            sl = shading.scene_state(s).scanline(1, s.render.cull)
            buffers.append(np.array(sl.nearest(fragments=False)[0]))
            unchecked.append(sl.unchecked)
            if skip:  # the unchecked runs: the last-written object's, all of them; it covers no sample twice
                st = shading.scene_state(s)
                tri = sl._triangles()
                t = np.array(sl._run_list(sl._rows(tri), "depth")["t"])
                obj = st.geom.face_object[sl.face_ids[t]]
                assert (obj[-sl.unchecked:] == obj[-1]).all() and obj[-sl.unchecked - 1] != obj[-1]
                frag = sl.nearest()[2]
                mine = np.array(frag["inside"]) & (st.geom.face_object[sl.face_ids[np.array(frag["tri"])]] == obj[-1])
                at = np.array(frag["at"])[mine]
                assert len(at) and len(np.unique(at)) == len(at)
    assert unchecked[0] > 0 and unchecked[1] == 0
    np.testing.assert_array_equal(buffers[0], buffers[1])
    _assert_identical(frames[0], frames[1])


@pytest.mark.parametrize("name", ["stress-degenerate-triangles", "stress-clipping", "teapot-tessellation",
                                  "stress-near-plane"])
def test_row_ends_tested_sample_by_sample_or_walked_from_the_edges_agree(name, monkeypatch):
    """A row's covered samples found by testing each sample of a narrow bounding range
    against the edges (`scanline.NARROW`) or by walking from each edge's line: the same
    depth buffer and the same frame, every layer, bit for bit — with every row one way,
    then the other."""
    import dataclasses

    from phong import scanline, shading

    sc = _suite(name)
    frames, buffers = [], []
    for narrow in (0, 12):
        with monkeypatch.context() as m:
            m.setattr(scanline, "NARROW", narrow)
            s = dataclasses.replace(sc)
            frames.append(phong.render(s))
            sl = shading.scene_state(s).scanline(1, s.render.cull)
            buffers.append(np.array(sl.nearest(fragments=False)[0]))
    np.testing.assert_array_equal(buffers[0], buffers[1])
    assert (buffers[0] != 0).any()
    _assert_identical(frames[0], frames[1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expand_gives_each_lane_its_element_and_rank(seed):
    """`scanline.expand`: element i owns counts_i lanes in order (zeros own none: runs
    of them, at the start and the end too), each lane its owner and its rank there —
    NumPy's repeat — and without ranks the owners and exclusive offsets."""
    from phong import scanline
    from phong.lighting import jit_ops

    xp = jit_ops()
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 5, 300) * (rng.random(300) < 0.6)
    counts[:3] = 0
    counts[-4:] = 0
    counts[100] = 700  # a long span among short ones
    total = int(counts.sum())
    owner, rank = scanline.expand(xp.UInt32(counts.astype(np.uint32)), total)
    want = np.repeat(np.arange(len(counts)), counts)
    np.testing.assert_array_equal(np.array(owner), want)
    np.testing.assert_array_equal(np.array(rank), np.arange(total) - np.concatenate([[0], np.cumsum(counts)])[want])
    owner, off = scanline.expand(xp.UInt32(counts.astype(np.uint32)), total, ranks=False)
    np.testing.assert_array_equal(np.array(owner), want)
    np.testing.assert_array_equal(np.array(off), np.concatenate([[0], np.cumsum(counts)[:-1]]))


@pytest.mark.parametrize("columns", [1, 4, 5, 7, 8, 13, 16])
def test_packed_rows_read_back_the_columns(columns):
    """A triangle's numbers packed in rows (`scanline.packed`: 4, 8 or 16 side by side,
    the padding zeros) read back by one packet gather a lane (`row_of`) as the columns
    themselves, bit for bit (Int32s as their bits too); a masked lane reads zeros; more
    than 16 columns are refused."""
    from phong import scanline
    from phong.lighting import jit_ops

    xp = jit_ops()
    dr = xp.dr
    rng = np.random.default_rng(columns)
    n = 37
    cols = [rng.normal(size=n).astype(np.float32) for _ in range(columns)]
    ints = rng.integers(-5000, 5000, n).astype(np.int32)
    cols[0] = ints.view(np.float32)  # an Int32 column, as stage 1 packs its rows and columns
    flat, width = scanline.packed([xp.Float(c) for c in cols], n)
    assert width == next(w for w in (4, 8, 16) if w >= columns)
    assert dr.width(flat) == width * n
    index = rng.integers(0, n, 200).astype(np.uint32)
    active = rng.random(200) < 0.8
    row = scanline.row_of((flat, width), xp.UInt32(index), xp.Bool(active))
    assert len(row) == width
    for k in range(width):
        want = np.where(active, cols[k][index] if k < columns else 0.0, 0.0).astype(np.float32)
        np.testing.assert_array_equal(row[k].numpy().view(np.uint32), want.view(np.uint32))
    np.testing.assert_array_equal(dr.reinterpret_array(xp.Int32, row[0]).numpy()[active], ints[index][active])
    if columns == 16:
        with pytest.raises(ValueError, match="at most 16"):
            scanline.packed([xp.Float(c) for c in cols] + [xp.Float(cols[1])], n)


def test_a_subset_is_traced_where_the_scene_covers_little(monkeypatch):
    """A small sphere off-centre, one crossing the frame's edge, one behind the eye
    (left out by its depth), and a triangle through the eye plane (every tile)."""
    far = SPHERE_LAMBERT.replace('shape = "sphere"', 'shape = "sphere"\nscale = [0.3, 0.3, 0.3]\n'
                                 'translate = [0.9, -0.6, 0.0]')
    edge = SPHERE_LAMBERT.replace('shape = "sphere"', 'shape = "sphere"\ntranslate = [1.6, 0.0, 0.0]')
    behind = far + '[[objects]]\nshape = "sphere"\nmaterial = "m"\ntranslate = [0.0, 0.0, 6.0]\n'
    for text, subset in ((far, True), (edge, True), (behind, True)):
        for n in (1, 3):
            whole, sub, traced = _whole_and_subset(scene(text), monkeypatch, supersampling=n)
            assert (traced is not None) == subset
            np.testing.assert_array_equal(sub.rgba, whole.rgba)
            for k in whole.layers:
                np.testing.assert_array_equal(sub.layers[k], whole.layers[k])
            assert 0 < sub.alpha.mean() < 0.5
    through = far + """[[objects]]
shape = "mesh"
material = "m"
vertices = [[-0.2, -0.9, 5.0], [0.2, -0.9, 5.0], [0.0, -0.9, -2.0]]
faces = [[0, 1, 2]]
"""
    whole, sub, traced = _whole_and_subset(scene(through), monkeypatch, cull="none")
    assert traced is None  # a triangle through the eye plane may cover any sample
    np.testing.assert_array_equal(sub.rgba, whole.rgba)


# -- transparency -------------------------------------------------------------------------------

SHEETS = ALL_AMBIENT + unlit("red", (1, 0, 0), 0.5) + unlit("blue", (0, 0, 1), 0.25) + unlit("wall", (0, 1, 0))


def sheet(material, z, size=1.0):
    return f"""
[[objects]]
shape = "plane"
material = "{material}"
rotate = [[90.0, 1.0, 0.0, 0.0]]
translate = [0.0, 0.0, {z}]
scale = {size}
"""


def test_transparency_blends_in_scene_order_not_depth_order():
    wall = sheet("wall", -1.0, 3.0)
    red_near, blue_far = sheet("red", 0.5), sheet("blue", 0.0)
    a = phong.render(scene(SHEETS + wall + red_near + blue_far, background=[0.0, 0.0, 0.0]))
    b = phong.render(scene(SHEETS + wall + blue_far + red_near, background=[0.0, 0.0, 0.0]))
    g = np.array([0.0, 1.0, 0.0])
    red, blue = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    over = lambda c, a_, dst: a_ * c + (1 - a_) * dst  # noqa: E731
    c = a.rgb[32, 32]
    np.testing.assert_allclose(c, over(blue, 0.25, over(red, 0.5, g)), atol=1e-5)  # red drawn first
    np.testing.assert_allclose(b.rgb[32, 32], over(red, 0.5, over(blue, 0.25, g)), atol=1e-5)
    assert np.abs(a.rgb[32, 32] - b.rgb[32, 32]).max() > 0.1  # order matters, as in OpenGL
    assert a.layers["object"][32, 32] == 0  # the opaque wall is in the depth buffer
    # behind an opaque object a transparent one is hidden (depth test against opaque depth)
    hidden = phong.render(scene(SHEETS + sheet("wall", 1.0, 3.0) + sheet("red", 0.0), background=[0, 0, 0]))
    np.testing.assert_allclose(hidden.rgb[32, 32], g, atol=1e-6)


def test_transparent_over_background():
    f = phong.render(scene(SHEETS + sheet("red", 0.0), background=[0.0, 0.0, 1.0]))
    np.testing.assert_allclose(f.rgb[32, 32], [0.5, 0.0, 0.5], atol=1e-5)
    assert f.alpha[32, 32] == 1.0 and f.alpha[0, 0] == 0.0
    np.testing.assert_allclose(f.rgb[0, 0], [0, 0, 1])


# -- shadow maps -----------------------------------------------------------------------------------

SHADOW = """
[light_model]
ambient = [0.2, 0.2, 0.2]
[[lights]]
position = [{lx}, 1.2, 0.5, 0.0]
[materials.floor]
ambient = [1.0, 1.0, 1.0]
diffuse = [1.0, 1.0, 1.0]
emission = [0.05, 0.05, 0.05]
[[objects]]
shape = "plane"
material = "floor"
scale = 3.0
tessellation = 4
[[objects]]
shape = "cube"
scale = {box_scale}
translate = {box_at}
[render]
shading = "phong"
shadows = "map"
shadow_map_size = {size}
shadow_bias = {bias}
shadow_slope_bias = {slope}
shadow_pcf = {pcf}
"""


CUBE = ([0.5, 0.5, 0.5], [0.0, 0.5, 0.0])  # half size, centre: a unit cube standing on the floor
SLAB = ([0.6, 0.03, 0.6], [0.0, 0.15, 0.0])  # a thin plate hovering just above it


def shadow_scene(lx=1.0, size=512, bias=0.0005, slope=1.0, pcf=1, res=96, box=CUBE):
    text = SHADOW.format(lx=lx, size=size, bias=bias, slope=slope, pcf=pcf, box_scale=box[0], box_at=box[1])
    return scene(text, res=(res, res), eye=[0.0, 5.0, 4.0], target=[0.0, 0.0, 0.0])


def floor_truth(sc, f, box=CUBE):
    """Per pixel of the floor: is it in the cube's shadow (exact, by a slab test
    towards the directional light)?"""
    V = sc.camera.eye_from_world()
    Vinv = np.linalg.inv(V)
    from phong.raster import camera_rays

    o, d, d_eye = camera_rays(sc.camera)
    floor = (f.layers["object"].ravel() == 0)
    t = f.layers["depth"].ravel()
    p = d_eye * t[:, None]
    p_w = p @ Vinv[:3, :3].T + Vinv[:3, 3]
    L = unit(np.array([sc.lights[0].position[:3]]))[0]
    half, centre = (np.asarray(v, float) for v in box)
    lo, hi = centre - half, centre + half
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - p_w) / L, (hi - p_w) / L
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    shadowed = (tmax >= np.maximum(tmin, 0)) & (tmax > 1e-6)
    return floor, shadowed


def in_shadow(f):
    return (f.layers["diffuse"][..., 0] < 1e-6).ravel()


def test_shadow_matches_the_exact_shadow_and_keeps_ambient():
    sc = shadow_scene()
    f = phong.render(sc)
    floor, truth = floor_truth(sc, f)
    sh = in_shadow(f)
    assert truth[floor].mean() > 0.03
    assert (sh[floor] != truth[floor]).mean() < 0.01
    # shadowed floor keeps emission and ambient: 0.05 + 0.2·1
    rgb = f.rgb.reshape(-1, 3)
    np.testing.assert_allclose(rgb[floor & sh & truth], 0.25, atol=1e-5)
    none = phong.render(sc, shadows="none")
    assert (in_shadow(none)[floor] & truth[floor]).sum() == 0


def test_shadow_acne_without_bias():
    lit_floor = lambda f, floor, truth: floor & ~truth  # noqa: E731
    sc = shadow_scene(bias=0.0, slope=0.0)
    f = phong.render(sc)
    floor, truth = floor_truth(sc, f)
    acne = in_shadow(f)[lit_floor(f, floor, truth)].mean()
    ok = phong.render(shadow_scene())
    clean = in_shadow(ok)[lit_floor(ok, floor, truth)].mean()
    assert acne > 0.1 and clean < 0.01


def test_peter_panning_with_large_bias():
    """A thin plate just above the floor: a bias larger than the gap (in light
    depth) lets the floor behind it pass the test, the shadow detaches and the plate
    seems to float. A small bias keeps the shadow."""
    sc = shadow_scene(lx=3.0, bias=0.2, slope=0.0, box=SLAB)  # 0.2 of the depth range ≈ 1.5 units
    f = phong.render(sc)
    floor, truth = floor_truth(sc, f, SLAB)
    assert truth[floor].sum() > 100
    missed = (~in_shadow(f) & truth)[floor].sum() / truth[floor].sum()
    ok = phong.render(shadow_scene(lx=3.0, box=SLAB))
    missed_ok = (~in_shadow(ok) & truth)[floor].sum() / truth[floor].sum()
    assert missed > 0.5 and missed_ok < 0.03


def test_small_map_gives_jagged_edges_and_pcf_softens():
    errs = {}
    for size in (16, 1024):
        sc = shadow_scene(size=size, bias=0.01)
        f = phong.render(sc)
        floor, truth = floor_truth(sc, f)
        errs[size] = (in_shadow(f) != truth)[floor].mean()
    assert errs[16] > 4 * errs[1024] and errs[16] > 0.01
    f = phong.render(shadow_scene(size=64, pcf=3, bias=0.01))
    d = f.layers["diffuse"][..., 0]
    assert ((d > 0.05) & (d < 0.95 * d.max())).sum() > 10  # partial shadow at the edge


@pytest.mark.parametrize("light", ["point", "spot"])
def test_point_and_spot_light_shadows(light):
    extra = 'spot_cutoff = 50.0\nspot_direction = [-0.3, -1.0, 0.0]' if light == "spot" else ""
    text = SHADOW.format(lx=1.0, size=256, bias=0.001, slope=1.0, pcf=1, box_scale=CUBE[0], box_at=CUBE[1]).replace(
        "position = [1.0, 1.2, 0.5, 0.0]", f"position = [1.2, 3.0, 0.3, 1.0]\n{extra}")
    sc = scene(text, res=(80, 80), eye=[0.0, 5.0, 4.0], target=[0.0, 0.0, 0.0])
    f = phong.render(sc)
    assert f.finite()
    # exact: floor points whose segment to the light passes through the cube
    from phong.raster import camera_rays

    _, _, d_eye = camera_rays(sc.camera)
    Vinv = np.linalg.inv(sc.camera.eye_from_world())
    p = (d_eye * f.layers["depth"].ravel()[:, None]) @ Vinv[:3, :3].T + Vinv[:3, 3]
    L = np.array([1.2, 3.0, 0.3]) - p
    lo, hi = np.array([-0.5, 0.0, -0.5]), np.array([0.5, 1.0, 0.5])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - p) / L, (hi - p) / L
    tmin, tmax = np.nanmax(np.minimum(t1, t2), 1), np.nanmin(np.maximum(t1, t2), 1)
    truth = (tmax >= np.maximum(tmin, 0)) & (tmin < 1) & (tmax > 1e-6)
    floor = f.layers["object"].ravel() == 0
    lit_by_spot = f.layers["ambient"].ravel()[::3] >= 0  # all floor pixels
    sh = in_shadow(f) & floor
    if light == "spot":  # outside the cone nothing is lit anyway: compare inside it only
        on = phong.render(sc, shadows="none").layers["diffuse"][..., 0].ravel() > 1e-6
        floor = floor & on
    assert truth[floor].sum() > 50
    assert (sh[floor] != truth[floor]).mean() < 0.02
    del lit_by_spot


def _lit_numpy(view, p, pcf):
    """The shadow test of world points `p` against one view, written out in NumPy
    (float64 projection, float32 z_w against the stored depth), to check the kernel's."""
    q = p @ view.light_from_world[:3, :3].T + view.light_from_world[:3, 3]
    lam = -q[:, 2]
    hx, hy = view.half
    w = 1.0 if view.ortho else np.where(lam > 0, lam, 1.0)
    xn, yn = q[:, 0] / (w * hx), q[:, 1] / (w * hy)
    S = view.size
    inside = (lam >= view.near) & (lam <= view.far) & (np.abs(xn) <= 1) & (np.abs(yn) <= 1)
    ci, ri = np.floor((xn + 1.0) * 0.5 * S).astype(np.int64), np.floor((1.0 - yn) * 0.5 * S).astype(np.int64)
    z = view.window_depth(lam)
    acc = np.zeros(len(p), np.float32)
    lo = -((pcf - 1) // 2)
    for dr_ in range(lo, lo + pcf):
        for dc in range(lo, lo + pcf):
            r, c = ri + dr_, ci + dc
            on = (r >= 0) & (r < S) & (c >= 0) & (c < S)
            acc += np.where(on, z <= view.depth[np.clip(r, 0, S - 1), np.clip(c, 0, S - 1)], True)
    return np.where(inside, acc / (pcf * pcf), 1.0).astype(np.float32)


@pytest.mark.parametrize("light", ["directional", "spot", "point"])
@pytest.mark.parametrize("pcf", [1, 3])
def test_shadow_lookup_in_the_kernel_matches_a_numpy_lookup(light, pcf):
    """The frame kernel's shadow test (`ShadowMap.lit_jit`, Dr.Jit) gives what the
    same test in NumPy gives, point for point: an orthographic map, a spot's and a
    cube map (each point's face by its major axis), with and without PCF, at points
    in the maps, on their edges and outside them."""
    from phong import shading
    from phong.lighting import jit_ops

    where = {"directional": "position = [1.0, 1.2, 0.5, 0.0]",
             "spot": "position = [1.2, 3.0, 0.3, 1.0]\nspot_cutoff = 50.0\nspot_direction = [-0.3, -1.0, 0.0]",
             "point": "position = [0.2, 1.6, 0.3, 1.0]"}[light]
    text = SHADOW.format(lx=1.0, size=64, bias=0.001, slope=1.0, pcf=pcf, box_scale=CUBE[0], box_at=CUBE[1])
    sc = scene(text.replace("position = [1.0, 1.2, 0.5, 0.0]", where), res=(32, 32), eye=[0.0, 5.0, 4.0])
    st = shading.scene_state(sc)
    sm = st.shadow_map(0)
    assert len(sm.views) == (6 if light == "point" else 1)
    rng = np.random.default_rng(7)
    lo, hi = (np.asarray(b, float) for b in st.geom.bounds())
    p = lo - 0.5 * (hi - lo) + rng.random((20000, 3)) * 2.0 * (hi - lo)
    p[:2000, 1] = lo[1]  # on the floor, where the maps' texels tell
    if sm.cube_origin is None:
        want = _lit_numpy(sm.views[0], p, pcf)
    else:
        d = p - sm.cube_origin
        axis = np.argmax(np.abs(d), axis=1)
        face = 2 * axis + (np.take_along_axis(d, axis[:, None], 1)[:, 0] < 0)
        want = np.ones(len(p), np.float32)
        for k, view in enumerate(sm.views):
            want[face == k] = _lit_numpy(view, p[face == k], pcf)
    xp = jit_ops()
    got = sm.lit_jit(xp, [xp.Float64(np.ascontiguousarray(p[:, k])) for k in range(3)], pcf, True)
    got = xp.Float(got).numpy()
    assert 0.05 < (want < 1).mean() < 0.95, "some points in shadow, some lit"
    np.testing.assert_array_equal(got, want)


def test_shadow_mapped_frames_are_replayed():
    """A shadow-mapped frame is recorded with its lookups (dr.freeze) and replayed:
    later frames equal the first, in every shading mode."""
    from phong import shading

    sc = shadow_scene(pcf=3, res=48)
    for mode in ("flat", "smooth", "phong"):
        first = phong.render(sc, shading=mode)
        for _ in range(2):
            f = phong.render(sc, shading=mode)
            np.testing.assert_array_equal(f.rgba, first.rgba)
            np.testing.assert_array_equal(f.layers["diffuse"], first.layers["diffuse"])
    frozen = [k for k, e in shading.scene_state(sc)._frozen.items() if isinstance(e, tuple) and k[-1] is True]
    assert len(frozen) == 3
