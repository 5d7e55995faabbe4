"""The two BSDFs of the reference, as Mitsuba Python plugins (docs/lighting-model.md §2).

Both read the OpenGL material (d_m, s_m, shininess s) and the scene's specular
form (Blinn's n·h or the lecture's r·v). Directions follow Mitsuba: in the local
shading frame, `wi` points towards the viewer, `wo` towards the light, and `eval`
returns f·cosθ_o.

``lightgap_gl`` — the local model's BRDF, so that direct light reproduces OpenGL
2.1 §2.14.1 exactly (no ambient):

    f = d_m/π + s_m·f_i·max(n·h, 0)^s / (π·cosθ_o)      (Blinn; r·v for "phong")

so that an emitter of irradiance π·d_l gives d_m·d_l·(n·l) + s_m·d_l·(n·h)^s.
h uses OpenGL's viewer: infinite, h = normalize(l + z_eye) with z_eye the camera's
backward axis; local, h = normalize(l + ω_i). Two-sided lighting as OpenGL: with
`two_sided` the back side uses the back material and −n; without it the front
material and n, whichever side the viewer is on. Not reciprocal, not energy
conserving: it exists for the cross-check.

``lightgap_physical`` — energy-normalized modified Phong (Lafortune & Willems 1994)
or Blinn-Phong:

    f = d_m/π + s_m·(s+2)/(2π)·max(r·ω_o, 0)^s        r = mirror of ω_i   ("phong")
    f = d_m/π + s_m·C(s)·(n·h)^s                       h = normalize(ω_i+ω_o) ("blinn")

C(s) normalizes the Blinn lobe exactly at normal incidence (the common
(s+8)/(8π) overshoots by up to ~7.5%; `blinn_normalization`). Reciprocal; conserves
energy when d_m + s_m ≤ 1. Reflects on both sides (the back material on the back
side). Sampling: the diffuse lobe with probability ∝ mean(d_m), cosine-weighted;
the specular with ∝ mean(s_m): Phong around the mirror direction,
cos α = ξ^(1/(s+1)), pdf (s+1)/(2π)·cos^s α; Blinn draws h the same way around n.
Where d_m + s_m > 1 `reference.translate` scales the pair down before it gets here
(`energy_conserving`).

Shading normals (low-polygon meshes with smooth normals). The side (front or back
material) is the geometric one: the face's own normal n_g. The lobes use the
shading normal n_s, or n_g where the viewer is behind n_s (a smooth silhouette; Mitsuba's
projective integrators bend n_s towards the viewer there instead,
`direct_projective.py`: its loss is not bounded the way this one is). Light is
reflected only between directions on the viewer's side of the face (ω_i·n_g > 0,
ω_o·n_g > 0: nothing leaks through the surface) and of the lobes' normal. So the
albedo of a point is its albedo about that normal over a part of the hemisphere:
shading normals never create energy. They lose at most the part of the cosine lobe
about n_s below the face's plane, (1 − cos δ)/2 for an angle δ between n_s and n_g
(the lobe projects to a uniform disc; the plane cuts it along an ellipse of axes
1 and cos δ): 3.0% at δ = 20°, 6.7% at δ = 30°. Radiance is traced from the camera
only, so Veach's adjoint correction (1997, §5.3) is not needed.

Parameters (both plugins):

=================  =======  =========  ============================================
name               type     default    meaning
=================  =======  =========  ============================================
diffuse            rgb      0.8        d_m, front side
specular           rgb      0          s_m, front side
shininess          float    0          s ∈ [0, 128]
back_diffuse ...   rgb      = front    back_diffuse, back_specular, back_shininess
form               string   "blinn"    "blinn" (n·h) | "phong" (r·v)
viewer             string   "infinite" gl only: "infinite" | "local"
view               vector   (0,0,1)    gl only: world-space z_eye, infinite viewer
two_sided          bool     false      gl only: GL_LIGHT_MODEL_TWO_SIDE
=================  =======  =========  ============================================
"""

from __future__ import annotations

import math

import scenes.runtime

mi = scenes.runtime.mitsuba()
import drjit as dr  # noqa: E402  (after the variant is set)

FORMS = ("blinn", "phong")
VIEWERS = ("infinite", "local")
INV_PI = 1.0 / math.pi
INV_TWO_PI = 0.5 / math.pi


def blinn_normalization(s: float) -> float:
    """C(s) with ∫ C·(n·h)^s cosθ_o dω_o = 1 at normal incidence (ω_i = n).

    With u = cos(θ_o/2) = n·h: cosθ_o = 2u² − 1, dω = 8πu du·… gives
    1/C = 8π·[2(1 − 2^{−(s+4)/2})/(s+4) − (1 − 2^{−(s+2)/2})/(s+2)].
    C(0) = 1/π (Lambert), C(s) → (s+2)(s+4)/(8πs) for large s."""
    inv = 8.0 * math.pi * (2.0 * (1.0 - 2.0 ** (-(s + 4.0) / 2.0)) / (s + 4.0)
                           - (1.0 - 2.0 ** (-(s + 2.0) / 2.0)) / (s + 2.0))
    return 1.0 / inv


def _pow(x, s, *, zero_to_zero: float):
    """max(x, 0)^s with 0^0 = `zero_to_zero` (OpenGL: 1; a sampled lobe: 0)."""
    xp = dr.maximum(x, 0.0)
    return dr.select(xp > 0.0, dr.power(xp, s), zero_to_zero if s == 0.0 else 0.0)


class _Side:
    """One side's material: d_m, s_m (tuples and arrays), s, the lobe-choice probability.
    In a spectral variant d_m and s_m are also textures (`diffuse_spectrum`, else the RGB
    upsampled), evaluated at each path's wavelengths (`colours`)."""

    def __init__(self, d, s_m, shininess, textures=None):
        self.rgb = (tuple(d), tuple(s_m), float(shininess))
        self.textures = textures  # (d_m, s_m) as mi.Texture in a spectral variant, else None
        self.key = (self.rgb, None if textures is None else tuple(id(t) for t in textures))
        self.d = mi.Color3f(*d)
        self.s = mi.Color3f(*s_m)
        self.shininess = float(shininess)
        wd, ws = sum(d) / 3.0, sum(s_m) / 3.0
        self.p_diffuse = 1.0 if wd + ws == 0.0 else wd / (wd + ws)
        self.glossy = ws > 0.0

    def colours(self, si):
        """(d_m, s_m) at the interaction: the RGB constants, or in a spectral variant the
        textures at si.wavelengths."""
        if self.textures is None:
            return self.d, self.s
        return self.textures[0].eval(si), self.textures[1].eval(si)


def _read(props, prefix: str, fallback: _Side | None) -> _Side:
    """One side from the properties; the back side falls back to the front."""
    def get(key, default):
        name = prefix + key
        return props.get(name) if name in props else default

    d0, s0, n0 = fallback.rgb if fallback else ((0.8,) * 3, (0.0,) * 3, 0.0)
    d = tuple(float(c) for c in get("diffuse", d0))
    s = tuple(float(c) for c in get("specular", s0))
    n = float(get("shininess", n0))
    if not 0.0 <= n <= 128.0:
        raise ValueError(f"{prefix}shininess = {n:g}: allowed: a number in [0, 128]")
    textures = None
    if mi.is_spectral:  # a measured spectrum where translate gives one, else the RGB upsampled
        def texture(key, i):
            for name in (prefix + key + "_spectrum", prefix + key):
                if name in props:
                    return props.get_texture(name)
            if fallback is not None and fallback.textures is not None:
                return fallback.textures[i]
            return mi.load_dict({"type": "srgb", "color": (d, s)[i]})
        textures = (texture("diffuse", 0), texture("specular", 1))
    return _Side(d, s, n, textures)


class _PhongFamily(mi.BSDF):
    """What both plugins share: the parameters, the two sides, the flags."""

    plugin = ""

    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.front = _read(props, "", None)
        self.back = _read(props, "back_", self.front)
        self.form = props.get("form") if "form" in props else "blinn"
        if self.form not in FORMS:
            raise ValueError(f"{self.plugin}: form = {self.form!r}: allowed: {', '.join(FORMS)}")
        sides = mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
        self.m_components = [mi.BSDFFlags.DiffuseReflection | sides,
                             mi.BSDFFlags.GlossyReflection | sides]
        glossy = self.front.glossy or self.back.glossy
        self.m_flags = self.m_components[0] | (self.m_components[1] if glossy else 0)

    # -- helpers ------------------------------------------------------------

    def traverse(self, callback):
        pass

    def parameters_changed(self, keys):
        pass

    def to_string(self):
        f, b = self.front, self.back
        return (f"{type(self).__name__}[form={self.form}, diffuse={f.d}, specular={f.s}, "
                f"shininess={f.shininess}, back_diffuse={b.d}, back_specular={b.s}, "
                f"back_shininess={b.shininess}]")

    # eval, pdf and eval_pdf share one evaluation (`_eval_pdf`, per subclass)
    def eval(self, ctx, si, wo, active=True):
        return self._eval_pdf(ctx, si, wo, active)[0]

    def pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(ctx, si, wo, active)[1]

    def eval_pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(ctx, si, wo, active)


# -----------------------------------------------------------------------------
# physical: energy-normalized modified Phong / Blinn-Phong
# -----------------------------------------------------------------------------

class PhysicalBSDF(_PhongFamily):
    __doc__ = __doc__
    plugin = "lightgap_physical"

    def _side(self, si):
        """The viewer's side and the normal the lobes use, in the shading frame.

        The side is the geometric one (si.n, the face's own normal: counter-clockwise
        is the front), so the back material is never chosen by an interpolated
        normal. The lobes use the shading normal n_s turned to that side, except
        where the viewer is behind it (a smooth low-poly silhouette): there the face
        normal n_g. Returns (back, n_g, n), n_g and n unit vectors on the viewer's side.
        A hand-made interaction without a geometric normal (si.n = 0) uses n_s."""
        n_s = mi.Vector3f(0.0, 0.0, 1.0)
        n_g = si.to_local(si.n)
        n_g = dr.select(dr.squared_norm(si.n) > 0.0, dr.normalize(n_g), n_s)
        back = dr.dot(si.wi, n_g) < 0.0
        sign = dr.select(back, -1.0, 1.0)
        n_g, n_s = n_g * sign, n_s * sign
        n = dr.select(dr.dot(si.wi, n_s) > 0.0, n_s, n_g)
        return back, n_g, n

    def _lobes(self, side: _Side, wi, wo, si):
        """f·cosθ_o and the sampling pdf of one side's material, scalars folded in
        (wi, wo in the frame of the lobes' normal)."""
        cos_o = mi.Frame3f.cos_theta(wo)
        n = side.shininess
        if self.form == "phong":
            c = dr.dot(mi.reflect(wi), wo)
            spec = (n + 2.0) * INV_TWO_PI * _pow(c, n, zero_to_zero=0.0)
            pdf_spec = (n + 1.0) * INV_TWO_PI * _pow(c, n, zero_to_zero=0.0)
        else:
            h = dr.normalize(wi + wo)
            cos_h = mi.Frame3f.cos_theta(h)
            spec = blinn_normalization(n) * _pow(cos_h, n, zero_to_zero=0.0)
            pdf_h = (n + 1.0) * INV_TWO_PI * _pow(cos_h, n, zero_to_zero=0.0)
            pdf_spec = pdf_h / (4.0 * dr.abs(dr.dot(wo, h)))
        d_m, s_m = side.colours(si)
        value = (d_m * INV_PI + s_m * spec) * cos_o
        pdf = side.p_diffuse * cos_o * INV_PI + (1.0 - side.p_diffuse) * pdf_spec
        return value, pdf

    def _eval_pdf(self, ctx, si, wo, active):
        back, n_g, n = self._side(si)
        frame = mi.Frame3f(n)
        wi_n, wo_n = frame.to_local(si.wi), frame.to_local(wo)
        # reflection only, both directions on the viewer's side of the face itself
        # (no light through the surface) and of the lobes' normal
        active = (active & (mi.Frame3f.cos_theta(wi_n) > 0.0) & (mi.Frame3f.cos_theta(wo_n) > 0.0)
                  & (dr.dot(wo, n_g) > 0.0))
        value, pdf = self._lobes(self.front, wi_n, wo_n, si)
        if not _same(self.front, self.back):
            value_b, pdf_b = self._lobes(self.back, wi_n, wo_n, si)
            value, pdf = dr.select(back, value_b, value), dr.select(back, pdf_b, pdf)
        return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        back, n_g, n = self._side(si)
        frame = mi.Frame3f(n)
        wi_n = frame.to_local(si.wi)
        active = active & (mi.Frame3f.cos_theta(wi_n) > 0.0)
        p_diffuse = self.front.p_diffuse if _same(self.front, self.back) else \
            dr.select(back, self.back.p_diffuse, self.front.p_diffuse)
        shininess = self.front.shininess if _same(self.front, self.back) else \
            dr.select(back, self.back.shininess, self.front.shininess)
        pick_diffuse = sample1 < p_diffuse

        # diffuse: cosine-weighted hemisphere
        wo_d = mi.warp.square_to_cosine_hemisphere(sample2)
        # specular: cos α = ξ^(1/(s+1)) around the lobe axis (r for Phong, n for Blinn's h)
        cos_a = dr.power(sample2.x, 1.0 / (shininess + 1.0))
        sin_a = dr.safe_sqrt(1.0 - cos_a * cos_a)
        sp, cp = dr.sincos(2.0 * math.pi * sample2.y)
        local = mi.Vector3f(sin_a * cp, sin_a * sp, cos_a)
        if self.form == "phong":
            wo_s = mi.Frame3f(mi.reflect(wi_n)).to_world(local)
        else:
            wo_s = mi.reflect(wi_n, local)
        wo = frame.to_world(dr.select(pick_diffuse, wo_d, wo_s))

        bs = dr.zeros(mi.BSDFSample3f)
        value, pdf = self._eval_pdf(ctx, si, wo, active)
        bs.wo = wo
        bs.eta = 1.0
        bs.sampled_type = dr.select(pick_diffuse, mi.UInt32(int(mi.BSDFFlags.DiffuseReflection)),
                                    mi.UInt32(int(mi.BSDFFlags.GlossyReflection)))
        bs.sampled_component = dr.select(pick_diffuse, mi.UInt32(0), mi.UInt32(1))
        active &= pdf > 0.0
        weight = dr.select(active, value / dr.select(pdf > 0.0, pdf, 1.0), 0.0)
        bs.pdf = dr.select(active, pdf, 0.0)
        return bs, weight


def _same(a: _Side, b: _Side) -> bool:
    return a is b or a.key == b.key


# -----------------------------------------------------------------------------
# gl: the local model's BRDF
# -----------------------------------------------------------------------------

class GLBSDF(_PhongFamily):
    plugin = "lightgap_gl"

    def __init__(self, props):
        super().__init__(props)
        self.viewer = props.get("viewer") if "viewer" in props else "infinite"
        if self.viewer not in VIEWERS:
            raise ValueError(f"lightgap_gl: viewer = {self.viewer!r}: allowed: {', '.join(VIEWERS)}")
        v = props.get("view") if "view" in props else (0.0, 0.0, 1.0)
        self.z_eye_world = mi.Vector3f(*[float(c) for c in v])
        self.two_sided = bool(props.get("two_sided")) if "two_sided" in props else False

    def _setup(self, si, wo):
        """Directions in the frame whose +z is OpenGL's n for this side."""
        if self.two_sided:
            back = mi.Frame3f.cos_theta(si.wi) < 0.0
            flip = mi.Vector3f(1.0, 1.0, dr.select(back, -1.0, 1.0))
        else:
            back = mi.Bool(False)
            flip = mi.Vector3f(1.0)
        wi = si.wi * flip
        v = wi if self.viewer == "local" else si.to_local(self.z_eye_world) * flip
        return back, wi, v, (None if wo is None else wo * flip), flip

    def _value(self, side: _Side, l, v, si):
        """f·cosθ_o = d_m·(n·l)/π + s_m·f_i·max(n·h, 0)^s/π  (OpenGL 2.1 eq. 2.1, ÷π)."""
        n_dot_l = mi.Frame3f.cos_theta(l)
        lit = n_dot_l > 0.0                                          # f_i
        if self.form == "phong":
            spec_base = dr.dot(mi.reflect(l), v)                     # r·v
        else:
            spec_base = mi.Frame3f.cos_theta(dr.normalize(l + v))    # n·h
        spec = _pow(spec_base, side.shininess, zero_to_zero=1.0)
        d_m, s_m = side.colours(si)
        value = (d_m * dr.maximum(n_dot_l, 0.0) + s_m * spec) * INV_PI
        return dr.select(lit, value, 0.0)

    def _pdf(self, side_p_diffuse, l):
        """Cosine-weighted for d_m, uniform hemisphere for s_m: bounded weights."""
        cos_o = mi.Frame3f.cos_theta(l)
        return dr.select(cos_o > 0.0, side_p_diffuse * cos_o * INV_PI
                         + (1.0 - side_p_diffuse) * INV_TWO_PI, 0.0)

    def _eval_pdf(self, ctx, si, wo, active):
        back, wi, v, l, _ = self._setup(si, wo)
        value = self._value(self.front, l, v, si)
        pd = self.front.p_diffuse
        if not _same(self.front, self.back) and self.two_sided:
            value = dr.select(back, self._value(self.back, l, v, si), value)
            pd = dr.select(back, self.back.p_diffuse, pd)
        return dr.select(active, value, 0.0), dr.select(active, self._pdf(pd, l), 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        back, _, _, _, flip = self._setup(si, None)
        pd = self.front.p_diffuse
        if not _same(self.front, self.back) and self.two_sided:
            pd = dr.select(back, self.back.p_diffuse, pd)
        pick_diffuse = sample1 < pd
        wo = dr.select(pick_diffuse, mi.warp.square_to_cosine_hemisphere(sample2),
                       mi.warp.square_to_uniform_hemisphere(sample2)) * flip
        value, pdf = self._eval_pdf(ctx, si, wo, active)
        bs = dr.zeros(mi.BSDFSample3f)
        active = active & (pdf > 0.0)
        bs.wo = wo
        bs.pdf = dr.select(active, pdf, 0.0)
        bs.eta = 1.0
        bs.sampled_type = dr.select(pick_diffuse, mi.UInt32(int(mi.BSDFFlags.DiffuseReflection)),
                                    mi.UInt32(int(mi.BSDFFlags.GlossyReflection)))
        bs.sampled_component = dr.select(pick_diffuse, mi.UInt32(0), mi.UInt32(1))
        weight = dr.select(active, value / dr.select(pdf > 0.0, pdf, 1.0), 0.0)
        return bs, weight


PLUGINS = {"physical": ("lightgap_physical", PhysicalBSDF), "gl": ("lightgap_gl", GLBSDF)}


def register() -> None:
    """Register both plugins with Mitsuba (idempotent; `import reference` does it)."""
    for name, cls in PLUGINS.values():
        mi.register_bsdf(name, lambda props, cls=cls: cls(props))


register()
