"""The reference's integrator, ``lightgap_path``, registered with Mitsuba on import
(as `reference.bsdfs` and `reference.emitters` register theirs).

``lightgap_path`` is Mitsuba's path tracer (next-event estimation, MIS
with the power heuristic, Russian roulette from depth 5) that also returns the
direct part as an AOV: light seen along the primary ray, and light scattered once
(next-event at the first vertex, BSDF-sampled emitter hits at the second). Null
events (alpha masks passed through) cost no depth, and when the scene has masks
shadow rays carry their transmission. `max_depth` counts like Mitsuba's: 1 sees
emitters, 2 is direct light only.
"""

from __future__ import annotations

import scenes.runtime
from scenes.model import RANGES

mi = scenes.runtime.mitsuba()
import drjit as dr  # noqa: E402


# -----------------------------------------------------------------------------
# the integrator
# -----------------------------------------------------------------------------

def _mis_power(a, b):
    """Power heuristic a²/(a² + b²); 0 where it is not finite (both pdfs vanish, or
    one is infinite or NaN), as Mitsuba's own `mis_weight` does."""
    a2, b2 = dr.square(a), dr.square(b)
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


class SplitPathIntegrator(mi.SamplingIntegrator):
    """Path tracing whose AOV ``direct`` is the single-scattering part of L.

    ==========  =====  =======  ==================================================
    name        type   default  meaning
    ==========  =====  =======  ==================================================
    max_depth   int    -1       −1 unbounded; 1 emitters only; 2 direct light only
    rr_depth    int    5        depth at which Russian roulette starts
    masks       bool   false    the scene has alpha masks: shadow rays pass them
    ==========  =====  =======  ==================================================
    """

    def __init__(self, props):
        mi.SamplingIntegrator.__init__(self, props)
        depth = int(props.get("max_depth")) if "max_depth" in props else -1
        RANGES["max_depth"].check("lightgap_path: max_depth", depth)  # the scene format's range
        self.max_depth_requested = depth
        self.max_depth = 0xFFFFFFFF if depth == -1 else depth
        self.rr_depth = int(props.get("rr_depth")) if "rr_depth" in props else 5
        self.masks = bool(props.get("masks")) if "masks" in props else False

    def aov_names(self):
        return ["direct.R", "direct.G", "direct.B", "m2.R", "m2.G", "m2.B"]

    @dr.syntax
    def transmittance(self, scene, si, ds, active):
        """Product of (1 − alpha) of the masks between si and the light sample."""
        T = mi.Spectrum(1.0)
        ray = si.spawn_ray_to(ds.p)
        active = mi.Bool(active)
        while dr.hint(active, label="lightgap_path shadow"):
            si_t = scene.ray_intersect(ray, mi.RayFlags.All, False, active)
            hit = active & si_t.is_valid()
            bsdf_t = si_t.bsdf(ray)
            passable = mi.has_flag(bsdf_t.flags(), mi.BSDFFlags.Null)
            T[hit] *= dr.select(passable, bsdf_t.eval_null_transmission(si_t, hit), 0.0)
            ray = si_t.spawn_ray_to(ds.p)
            active = hit & passable & (dr.max(T) > 0.0)
        return T

    @dr.syntax
    def sample(self, scene, sampler, ray, medium=None, active=True):
        ctx = mi.BSDFContext()
        ray = mi.Ray3f(ray)
        active = mi.Bool(active)
        depth = mi.UInt32(0)                   # scattering events so far (null passes cost none)
        L = mi.Spectrum(0.0)                   # radiance
        L_direct = mi.Spectrum(0.0)            # its direct part
        β = mi.Spectrum(1.0)                   # path throughput
        valid = mi.Bool(False)                 # the ray met something opaque
        prev_si = dr.zeros(mi.SurfaceInteraction3f)
        prev_pdf = mi.Float(1.0)               # BSDF pdf of the last scattering
        prev_delta = mi.Bool(True)
        masks = self.masks
        wavelengths = ray.wavelengths          # a spectral variant's (the AOVs are converted below)
        si = scene.ray_intersect(ray, mi.RayFlags.All, True, active)   # coherent primary rays

        while dr.hint(active, label="lightgap_path"):
            # -- emission met along the ray (MIS against next-event) --------------
            ds = mi.DirectionSample3f(scene, si=si, ref=prev_si)
            em_pdf = scene.pdf_emitter_direction(prev_si, ds, active & ~prev_delta)
            mis = dr.select(prev_delta, 1.0, _mis_power(prev_pdf, em_pdf))
            Le = β * mis * ds.emitter.eval(si, active)
            L += Le
            L_direct += dr.select(depth <= 1, Le, 0.0)

            bsdf = si.bsdf(ray)
            scatter = active & si.is_valid() & (depth + 1 < self.max_depth)

            # -- next-event estimation --------------------------------------------
            active_em = scatter & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
            ds, em_weight = scene.sample_emitter_direction(si, sampler.next_2d(), not masks, active_em)
            # a light sampled from its own surface (an emissive plane seen from itself)
            # has a degenerate pdf (0/0): no contribution, as in Mitsuba's path tracer
            active_em &= (ds.pdf > 0.0) & dr.isfinite(ds.pdf) & dr.all(dr.isfinite(em_weight))
            if dr.hint(masks, mode="scalar"):
                em_weight *= self.transmittance(scene, si, ds, active_em)
            wo = si.to_local(ds.d)
            f_em, pdf_em = bsdf.eval_pdf(ctx, si, wo, active_em)
            mis_em = dr.select(ds.delta, 1.0, _mis_power(ds.pdf, pdf_em))
            Lr = dr.select(active_em, β * mis_em * f_em * em_weight, 0.0)
            L += Lr
            L_direct += dr.select(depth == 0, Lr, 0.0)

            # -- BSDF sampling: the next ray ---------------------------------------
            if dr.hint(masks, mode="scalar"):
                can_sample = active & si.is_valid()     # a mask at the last vertex still passes light
            else:
                can_sample = scatter
            bs, weight = bsdf.sample(ctx, si, sampler.next_1d(), sampler.next_2d(), can_sample)
            null = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Null)
            valid |= active & si.is_valid() & ~null
            active_next = can_sample & (scatter | null)
            ray = si.spawn_ray(si.to_world(bs.wo))
            β *= weight
            prev_si[~null] = si
            prev_pdf = dr.select(null, prev_pdf, bs.pdf)
            prev_delta = dr.select(null, prev_delta, mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta))
            depth = dr.select(null, depth, depth + 1)

            # -- Russian roulette ---------------------------------------------------
            β_max = dr.max(β)
            active_next &= β_max != 0.0
            rr_prob = dr.minimum(β_max, 0.95)
            rr_active = depth >= self.rr_depth
            β[rr_active] *= dr.rcp(rr_prob)
            active_next &= ~rr_active | (sampler.next_1d() < rr_prob)

            si = scene.ray_intersect(ray, mi.RayFlags.All, False, active_next)
            active = active_next

        # the second moment L² per channel: the per-sample variance of each pixel
        if dr.hint(mi.is_spectral, mode="scalar"):  # the AOVs in linear sRGB, as the film converts L
            rgb, rgb_direct = spectral_to_srgb(L, wavelengths), spectral_to_srgb(L_direct, wavelengths)
            return L, valid, [rgb_direct.x, rgb_direct.y, rgb_direct.z, rgb.x * rgb.x, rgb.y * rgb.y, rgb.z * rgb.z]
        return L, valid, [L_direct.x, L_direct.y, L_direct.z, L.x * L.x, L.y * L.y, L.z * L.z]

    def to_string(self):
        return f"SplitPathIntegrator[max_depth={self.max_depth_requested}, rr_depth={self.rr_depth}, masks={self.masks}]"


def spectral_to_srgb(L, wavelengths):
    """A path's radiance at its sampled wavelengths → linear sRGB, as the film does it: the
    sensor's wavelength weight 1/pdf (Mitsuba's `sample_rgb_spectrum`) and `spectrum_to_srgb`."""
    return mi.spectrum_to_srgb(L * dr.rcp(mi.pdf_rgb_spectrum(wavelengths)), wavelengths)


def register() -> None:
    mi.register_integrator("lightgap_path", lambda props: SplitPathIntegrator(props))


register()
