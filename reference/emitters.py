"""OpenGL's spot light as a Mitsuba Python emitter (docs/lighting-model.md §2).

Mitsuba's own `spot` fades smoothly between two angles; OpenGL's spot factor is

    spot = s^e  when s = dot(−l, d̂) ≥ cos(cutoff), else 0        (OpenGL 2.1 §2.14.1)

so ``lightgap_spot`` is a point light whose intensity is scaled by that profile:
I(ω) = I₀·spot(ω), with inverse-square fall-off like Mitsuba's `point`.

=================  =======  =========  ============================================
name               type     default    meaning
=================  =======  =========  ============================================
intensity          rgb      1          I₀, radiant intensity on the axis (W/sr)
position           point    (0,0,0)    world space
direction          vector   (0,0,−1)   spot axis d, world space (normalized here)
exponent           float    0          e ∈ [0, 128]
cutoff             float    90         degrees, ∈ [0, 90]
=================  =======  =========  ============================================
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import scenes.runtime
from scenes.spot import spot_factor

mi = scenes.runtime.mitsuba()
import drjit as dr  # noqa: E402

_DRJIT = SimpleNamespace(where=dr.select, power=dr.power, maximum=dr.maximum)  # spot_factor's namespace


def _vec(props, key, default):
    return tuple(float(c) for c in (props.get(key) if key in props else default))


class SpotGL(mi.Emitter):
    def __init__(self, props):
        mi.Emitter.__init__(self, props)
        self.intensity_rgb = _vec(props, "intensity", (1.0, 1.0, 1.0))
        self.position_rgb = _vec(props, "position", (0.0, 0.0, 0.0))
        d = _vec(props, "direction", (0.0, 0.0, -1.0))
        norm = math.sqrt(sum(c * c for c in d))
        if norm == 0.0:
            raise ValueError("lightgap_spot: direction is the zero vector: allowed: any non-zero vector")
        self.direction_rgb = tuple(c / norm for c in d)
        self.exponent = float(props.get("exponent")) if "exponent" in props else 0.0
        self.cutoff = float(props.get("cutoff")) if "cutoff" in props else 90.0
        if not 0.0 <= self.exponent <= 128.0:
            raise ValueError(f"lightgap_spot: exponent = {self.exponent:g}: allowed: a number in [0, 128]")
        if not 0.0 <= self.cutoff <= 90.0:
            raise ValueError(f"lightgap_spot: cutoff = {self.cutoff:g}: allowed: a number in [0, 90]")
        self.cos_cutoff = math.cos(math.radians(self.cutoff))
        self.I = mi.Color3f(*self.intensity_rgb)
        # a spectral variant: the intensity's spectrum (`intensity_spectrum`, else the RGB upsampled)
        self.I_texture = None if not mi.is_spectral else props.get_unbounded_texture(
            "intensity_spectrum" if "intensity_spectrum" in props else "intensity")
        self.p = mi.Point3f(*self.position_rgb)
        self.axis = mi.Vector3f(*self.direction_rgb)
        self.m_flags = mi.EmitterFlags.DeltaPosition

    def spot(self, d_from_light):
        """s^e inside the cone, 0 outside (`scenes.spot.spot_factor`)."""
        return spot_factor(dr.dot(d_from_light, self.axis), self.exponent, self.cos_cutoff, _DRJIT)

    # -- next-event estimation ---------------------------------------------------

    def sample_direction(self, it, sample, active=True):
        ds = dr.zeros(mi.DirectionSample3f)
        ds.p = mi.Point3f(self.p)
        ds.n = mi.Normal3f(0.0)
        ds.time = it.time
        ds.pdf = mi.Float(1.0)
        ds.delta = mi.Bool(True)
        ds.emitter = mi.EmitterPtr(self)
        to_light = ds.p - it.p
        dist2 = dr.squared_norm(to_light)
        ds.dist = dr.sqrt(dist2)
        ds.d = to_light / ds.dist
        weight = self._intensity(it) * self.spot(-ds.d) / dist2
        return ds, dr.select(active, weight, 0.0)

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)

    def eval_direction(self, it, ds, active=True):
        d = ds.p - it.p
        dist2 = dr.squared_norm(d)
        return dr.select(active, self._intensity(it) * self.spot(-d / dr.sqrt(dist2)) / dist2, 0.0)

    def _intensity(self, it):
        """I₀: the RGB constant, or in a spectral variant its spectrum at it.wavelengths."""
        if self.I_texture is None:
            return self.I
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wavelengths = it.wavelengths
        return self.I_texture.eval(si)

    def eval(self, si, active=True):
        return mi.Color3f(0.0)

    # -- light tracing -----------------------------------------------------------

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        """A uniform direction inside the cone; weight = I(ω)/pdf(ω)."""
        cos_t = 1.0 - sample3.x * (1.0 - self.cos_cutoff)
        sin_t = dr.safe_sqrt(1.0 - cos_t * cos_t)
        sp, cp = dr.sincos(2.0 * math.pi * sample3.y)
        d = mi.Frame3f(self.axis).to_world(mi.Vector3f(sin_t * cp, sin_t * sp, cos_t))
        solid_angle = 2.0 * math.pi * (1.0 - self.cos_cutoff)
        ray = mi.Ray3f(mi.Point3f(self.p), d, time, dr.zeros(mi.Color0f))
        return ray, dr.select(active, self.I * self.spot(d) * solid_angle, 0.0)

    def sample_position(self, time, sample, active=True):
        ps = dr.zeros(mi.PositionSample3f)
        ps.p = mi.Point3f(self.p)
        ps.time = time
        ps.pdf = mi.Float(1.0)
        ps.delta = mi.Bool(True)
        return ps, mi.Float(1.0)

    def bbox(self):
        return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(*self.position_rgb))

    def traverse(self, callback):
        pass

    def parameters_changed(self, keys):
        pass

    def to_string(self):
        return (f"SpotGL[intensity={self.intensity_rgb}, position={self.position_rgb}, "
                f"direction={self.direction_rgb}, exponent={self.exponent}, cutoff={self.cutoff}]")


def register() -> None:
    mi.register_emitter("lightgap_spot", lambda props: SpotGL(props))


register()
