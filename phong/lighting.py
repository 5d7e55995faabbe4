"""The one lighting function of the local model: OpenGL 2.1 §2.14.1, whole arrays.

    color = e_m + a_m·A_global
          + Σ_i att_i·spot_i·[ a_m·a_li + max(n·L_i,0)·d_m·d_li + f_i·max(n·h_i,0)^s·s_m·s_li ]

in eye space (camera at the origin, looking down −z), as `docs/lighting-model.md`
§1 writes it. Flat, Gouraud and per-pixel shading differ only in *where* `light` runs
(at the provoking vertex, at every vertex, at every fragment); the function is the same.

Inputs (all eye space, linear RGB, any number N of points):

==================  ============  ==========================================================
name                shape         meaning
==================  ============  ==========================================================
p_eye               (N, 3)        the point V being lit
n_eye               (N, 3)        its normal (renormalized here; a zero normal gets no light)
front, back         (N,) int      rows of `MaterialTable` for front and back faces
facing_back         (N,) bool     the point belongs to a back face (window-space signed area)
lights              list          `EyeLight` records, ≤ 8
model               LightModel    glLightModel: ambient, local viewer, two-sided, …
shadow              list | None   per light a (N,) factor in [0, 1] (1 = lit) scaling the
                                  diffuse and specular terms; ambient and emission are kept
==================  ============  ==========================================================

Guards (no NaN or inf ever leaves): a zero normal or a light exactly on the surface
gives a zero vector instead of NaN, an attenuation denominator of 0 is clamped to
`ATT_DENOMINATOR_MIN`, powers never see a negative base.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

import numpy as np

from scenes.model import Light, LightModel, Material
from scenes.spot import spot_factor

ATT_DENOMINATOR_MIN = 1e-6  # kc + kl·d + kq·d² below this is taken as this (att ≤ 1e6)
DTYPE = np.float32

# `JitOps.power`'s numbers: the smallest normal float, √2, 1/ln 2, the atanh series of
# ln m (2/1, 2/3, 2/5, 2/7) and 2^f on [−½, ½] (Chebyshev fit, degree 5, 2.3e-7 relative).
_FLT_MIN = float(np.finfo(np.float32).tiny)
_SQRT2 = float(np.sqrt(2.0))
_INV_LN2 = float(1.0 / np.log(2.0))
_LN_ATANH = (2.0, 2.0 / 3.0, 2.0 / 5.0, 2.0 / 7.0)
_EXP2_POLY = (1.000000052, 0.6931472001, 0.2402221174, 0.05550340681, 0.009670763129, 0.00133952798)


# -- records -----------------------------------------------------------------------


@dataclass(frozen=True)
class EyeLight:
    """One glLight in eye space, as the lighting equation reads it."""

    position: np.ndarray  # (4,) homogeneous, eye space
    ambient: np.ndarray  # (3,)
    diffuse: np.ndarray
    specular: np.ndarray
    attenuation: tuple[float, float, float]  # kc, kl, kq
    spot_direction: np.ndarray  # (3,) unit, eye space
    spot_exponent: float
    spot_cutoff: float  # degrees; 180: not a spot light

    @property
    def directional(self) -> bool:
        return self.position[3] == 0.0

    @property
    def spot(self) -> bool:
        """A spot factor applies (OpenGL applies it to directional lights too)."""
        return self.spot_cutoff != 180.0

    @classmethod
    def of(cls, light: Light, eye_from_world: np.ndarray) -> "EyeLight":
        """glLightfv(GL_POSITION / GL_SPOT_DIRECTION) under the modelview current when
        the light is set: the view matrix, or the identity for a camera light."""
        d = light.spot_direction_in(eye_from_world)
        norm = np.linalg.norm(d)
        return cls(position=light.position_in(eye_from_world).astype(float),
                   ambient=np.asarray(light.ambient, DTYPE), diffuse=np.asarray(light.diffuse, DTYPE),
                   specular=np.asarray(light.specular, DTYPE), attenuation=tuple(light.attenuation),
                   spot_direction=(d / norm if norm > 0 else np.array([0.0, 0.0, -1.0])).astype(DTYPE),
                   spot_exponent=float(light.spot_exponent), spot_cutoff=float(light.spot_cutoff))


@dataclass(frozen=True)
class MaterialTable:
    """glMaterial of every material in use, one row each (row k ↔ `materials[k]`)."""

    materials: tuple[Material, ...]
    ambient: np.ndarray = field(init=False)  # (K, 3)
    diffuse: np.ndarray = field(init=False)
    specular: np.ndarray = field(init=False)
    emission: np.ndarray = field(init=False)
    shininess: np.ndarray = field(init=False)  # (K,)
    alpha: np.ndarray = field(init=False)  # (K,)

    def __post_init__(self):
        ms = self.materials
        for name in ("ambient", "diffuse", "specular", "emission"):
            object.__setattr__(self, name, np.asarray([getattr(m, name) for m in ms], DTYPE).reshape(-1, 3))
        object.__setattr__(self, "shininess", np.asarray([m.shininess for m in ms], DTYPE))
        object.__setattr__(self, "alpha", np.asarray([m.alpha for m in ms], DTYPE))

    def row(self, material: Material) -> int:
        return next(k for k, m in enumerate(self.materials) if m is material or m == material)

    def jit(self, xp: "JitOps") -> dict:
        """The same table as Dr.Jit arrays (made once)."""
        cache = self.__dict__.setdefault("_jit", {})
        if not cache:
            for name in ("ambient", "diffuse", "specular", "emission"):
                cache[name] = xp.Vector3f(np.ascontiguousarray(getattr(self, name).T))
            cache["shininess"], cache["alpha"] = xp.Float(self.shininess), xp.Float(self.alpha)
        return cache


@dataclass
class Lit:
    """What `light` returns (NumPy arrays, or Dr.Jit arrays from the Dr.Jit namespace).

    primary, secondary : (N, 3) the colours OpenGL interpolates, each clamped to [0, 1]
        (secondary is the separate specular colour, zero unless GL_SEPARATE_SPECULAR_COLOR).
    alpha : (N,) the diffuse material's alpha.
    emission, ambient, diffuse, specular : (N, 3) the terms before clamping (ambient =
        global + per-light); they add up to primary + secondary before the clamp.
    per_light : when asked, per light the unshadowed (diffuse_i, specular_i) pair, for
        fragment-stage shadowing of vertex-lit colours.
    """

    primary: object
    secondary: object
    alpha: object
    emission: object
    ambient: object
    diffuse: object
    specular: object
    per_light: list | None = None
    xp: object = None

    @property
    def color(self):
        """The fragment colour: primary + secondary, clamped (the colour sum)."""
        return (self.xp or NUMPY).clamp01(self.primary + self.secondary)


# -- helpers (NumPy, (N, 3) rows) ------------------------------------------------------


def clamp01(x: np.ndarray) -> np.ndarray:
    return np.clip(x, 0.0, 1.0, out=np.empty_like(x))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product, (N, 3)·(N, 3) or (N, 3)·(3,) → (N,)."""
    return np.einsum("ij,ij->i", a, np.broadcast_to(b, a.shape)) if np.ndim(b) == 2 else a @ b


def normalize(v: np.ndarray) -> np.ndarray:
    """v/|v| row-wise; a zero vector stays zero (not NaN)."""
    n = np.sqrt(dot(v, v))
    return v * np.divide(1.0, n, out=np.zeros_like(n), where=n > 0)[:, None]


def _unit(xp, v):
    """v/|v| in either namespace; a zero vector stays zero."""
    return v * xp.safe_rsqrt(xp.dot(v, v))


def cos_threshold(cutoff_deg: float) -> np.float32:
    """The float32 c with  s ≥ c  ⇔  s ≥ cos(cutoff) (exact, in double) for every float32 s."""
    c64 = np.cos(np.radians(cutoff_deg))
    c32 = np.float32(c64)
    return np.nextafter(c32, np.float32(np.inf)) if c32 < c64 else c32


# -- two array namespaces, one equation ---------------------------------------------------
#
# `light` is written once against a tiny namespace `xp`, so that the same lines run
# on NumPy (points given as (N, 3) arrays; the lighting tests, any caller with arrays)
# and on Dr.Jit (the renderer's vertex and fragment stages, fused into one kernel on
# the LLVM backend). A *field* is one value per point, a *vector* three: NumPy holds
# fields as (N, 1) columns so that they broadcast against (N, 3) vectors the way a
# Dr.Jit Float broadcasts against an Array3f.


class NumpyOps:
    """The namespace over NumPy arrays: fields (N, 1), vectors (N, 3), constants (3,)."""

    name = "numpy"

    @staticmethod
    def vectors(x):
        return np.asarray(x, DTYPE)

    @staticmethod
    def rows(x):
        return np.asarray(x)

    @staticmethod
    def mask(b):
        return np.asarray(b, bool)[:, None]

    @staticmethod
    def size(v) -> int:
        return len(v)

    @staticmethod
    def vec(c):
        return np.asarray(c, DTYPE)

    @staticmethod
    def scalar(x):
        return DTYPE(x)

    @staticmethod
    def zeros3(n: int):
        return np.zeros((n, 3), DTYPE)

    @staticmethod
    def dot(a, b):
        if np.ndim(a) == 1:
            a, b = b, a
        if np.ndim(a) == 1:  # two constants
            return np.asarray(a @ b)
        return (np.einsum("ij,ij->i", a, np.broadcast_to(b, a.shape)) if np.ndim(b) == 2 else a @ b)[:, None]

    @staticmethod
    def z(v):
        return v[:, 2:3]

    @staticmethod
    def sqrt(x):
        return np.sqrt(x)

    @staticmethod
    def safe_rcp(x):
        """1/x, and 0 where x is 0 (a zero vector stays zero, not NaN)."""
        return np.divide(DTYPE(1.0), x, out=np.zeros_like(x), where=x > 0)

    @staticmethod
    def fma(a, b, c):
        return a * b + c

    @staticmethod
    def safe_rsqrt(x):
        """1/√x, and 0 where x is 0."""
        return np.divide(DTYPE(1.0), np.sqrt(x), out=np.zeros_like(x), where=x > 0)

    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def power(x, y):
        return np.power(x, y, dtype=DTYPE)

    @staticmethod
    def power_of(x, k: float):
        return np.power(x, DTYPE(k), dtype=DTYPE)

    @staticmethod
    def clamp01(x):
        return np.clip(x, 0.0, 1.0, out=np.empty_like(x))

    @staticmethod
    def select_rows(b, x, y):
        return np.where(b, x, y)

    @staticmethod
    def material(table: "MaterialTable", rows, gather=None):
        col = lambda a: a[rows][:, None]  # noqa: E731
        return (table.ambient[rows], table.diffuse[rows], table.specular[rows], table.emission[rows],
                col(table.shininess), col(table.alpha))

    @staticmethod
    def field_in(x):
        return np.asarray(x, DTYPE)[:, None]

    @staticmethod
    def field_out(x):
        return x[:, 0]


class JitOps:
    """The namespace over Dr.Jit arrays (Mitsuba's variant): Float fields, Vector3f
    vectors. Scene constants (light colours, positions, model ambient) become
    opaque values, so one compiled kernel serves every scene of the same structure."""

    name = "drjit"

    def __init__(self):
        import drjit as dr

        from scenes.runtime import mitsuba

        mi = mitsuba()
        self.dr, self.Float, self.Vector3f, self.UInt32, self.Bool = dr, mi.Float, mi.Vector3f, mi.UInt32, mi.Bool
        self.Vector4f, self.Float64, self.Int32, self.Array3f64 = mi.Vector4f, mi.Float64, mi.Int32, mi.Array3f64
        self.UInt64 = mi.UInt64
        self.ArrayXf = getattr(importlib.import_module(type(mi.Float(0)).__module__), "ArrayXf")
        self._consts: dict = {}

    def vectors(self, x):
        return x

    def rows(self, x):
        return x

    def mask(self, b):
        return b

    def size(self, v) -> int:
        return self.dr.width(v)

    def vec(self, c):
        key = ("v",) + tuple(float(x) for x in c)
        if key not in self._consts:
            self._consts[key] = self.dr.opaque(self.Vector3f, key[1:])
        return self._consts[key]

    def scalar(self, x):
        key = ("s", float(x))
        if key not in self._consts:
            self._consts[key] = self.dr.opaque(self.Float, key[1])
        return self._consts[key]

    def constant(self, T, x):
        """An opaque constant of type T (Float64, UInt32, …), made once per value."""
        key = (T.__name__, x)
        if key not in self._consts:
            self._consts[key] = self.dr.opaque(T, x)
        return self._consts[key]

    def zeros3(self, n: int):
        return self.dr.zeros(self.Vector3f, n)

    def row_col(self, i, width: int):
        """(i // width, i % width) of UInt32 indices without an integer division (a
        vector of those is a loop of scalar ones: ten times the rest of a small kernel):
        the quotient in single precision, off by at most one below 2^22 rows, then
        mended. `width` is opaque, so one kernel serves every width."""
        dr, UInt32, Int32 = self.dr, self.UInt32, self.Int32
        w = self.constant(UInt32, int(width))
        row = UInt32(self.Float(i) * self.constant(self.Float, 1.0 / width))
        col = Int32(i) - Int32(row * w)
        row = dr.select(col < 0, row - 1, dr.select(col >= Int32(w), row + 1, row))
        return row, i - row * w

    def dot(self, a, b):
        return self.dr.dot(a, b)

    def z(self, v):
        return v.z

    def sqrt(self, x):
        return self.dr.sqrt(x)

    def safe_rcp(self, x):
        """1/x, and 0 where x is not positive: Dr.Jit's rcp (an estimate and a Newton step,
        about 1e-7 relative), not a division (a tenth of a small kernel)."""
        return self.dr.select(x > 0, self.dr.rcp(x), 0.0)

    def fma(self, a, b, c):
        """a·b + c, rounded once (Dr.Jit does not fuse a product and a sum by itself)."""
        return self.dr.fma(a, b, c)

    def safe_rsqrt(self, x):
        """1/√x, and 0 where x is 0: Dr.Jit's rsqrt (an estimate and a Newton step, about
        1e-7 relative), not a square root and a division (each ten times an addition)."""
        return self.dr.select(x > 0, self.dr.rsqrt(x), 0.0)

    def where(self, m, a, b):
        return self.dr.select(m, a, b)

    # max, min and clip as a compare and a select: Dr.Jit's own (llvm.maximum, NaN-
    # propagating) take six times as long on x86 — in the lighting and the rasterizer
    # they were a third of the kernels. A NaN operand gives the other one (the guards
    # keep NaN out; the frame arrays drop any non-finite value).
    def maximum(self, a, b):
        return self.dr.select(a > b, a, b)

    def minimum(self, a, b):
        return self.dr.select(a < b, a, b)

    def clip(self, x, lo, hi):
        return self.minimum(self.maximum(x, lo), hi)

    def power(self, x, y):
        """x^y for x ≥ 0 as `pow` on a GPU: exp2(y·log2 x) in single precision, with
        0^y = 0 for y > 0 and 0^0 = 1 (OpenGL's and NumPy's answers; exp2(y·log2 0) is
        undefined). log2 and exp2 are short polynomials on the reduced argument
        (`_log2`, `_exp2`, each within 3e-7 relative); the power is within 1.4e-5 of the
        exact one at y = 128 (y·log2 x in single precision, as powf's own argument), far
        below one 8-bit step. Dr.Jit's own full-range log2 and exp2 cost about 100
        operations a call: with eight lights they were two thirds of the per-pixel
        kernel."""
        dr = self.dr
        p = self._exp2(y * self._log2(self.maximum(x, _FLT_MIN)))
        return dr.select(x > 0, p, dr.select(y == 0, 1.0, 0.0))

    def power_of(self, x, k: float):
        """x^k for x ≥ 0 and a constant k: a whole k up to 128 (OpenGL's largest shininess)
        by repeated squaring — at most 14 products where exp2(k·log2 x) takes about 45
        operations, and nearer the exact power (6e-6 relative at k = 128, against 1.4e-5) —
        any other k by `power`."""
        if k != int(k) or not 0 <= k <= 128:
            return self.power(x, self.scalar(k))
        k = int(k)
        out, sq = None, x
        while True:
            if k & 1:
                out = sq if out is None else out * sq
            k >>= 1
            if not k:
                break
            sq = sq * sq
        return self.dr.full(self.Float, 1.0, self.dr.width(x)) if out is None else out

    def _log2(self, x):
        """log2 of a positive normal float: x = m·2^e with m in [√½, √2), and
        ln m = 2·atanh(u), u = (m − 1)/(m + 1), |u| ≤ 0.172, to u⁷ (truncation below 3e-8)."""
        dr, Float, UInt32 = self.dr, self.Float, self.UInt32
        bits = dr.reinterpret_array(UInt32, x)
        m = dr.reinterpret_array(Float, (bits & 0x007FFFFF) | 0x3F800000)  # [1, 2)
        e = Float(self.Int32(bits >> 23)) - 127.0
        big = m > _SQRT2
        m = dr.select(big, m * 0.5, m)
        e = dr.select(big, e + 1.0, e)
        u = (m - 1.0) / (m + 1.0)
        u2 = u * u
        return dr.fma(u * dr.fma(u2, dr.fma(u2, dr.fma(u2, _LN_ATANH[3], _LN_ATANH[2]), _LN_ATANH[1]),
                                 _LN_ATANH[0]), _INV_LN2, e)

    def _exp2(self, t):
        """2^t: t = k + f with k = round(t) (clamped to [−127, 128]) and f in [−½, ½]; 2^f by a
        degree-5 polynomial (2.3e-7 relative), 2^k by the exponent bits. Below 2^−126: 0, from 2^128: inf."""
        dr, Float, Int32 = self.dr, self.Float, self.Int32
        t = self.clip(t, -127.0, 128.0)
        k = dr.round(t)
        f = t - k
        p = _EXP2_POLY[5]
        for c in _EXP2_POLY[4::-1]:
            p = dr.fma(p, f, c)
        return p * dr.reinterpret_array(Float, self.UInt32(Int32(k) + 127) << 23)

    def clamp01(self, x):
        """x clamped to [0, 1], NaN to 0 (`maximum` keeps its second argument where the
        comparison fails): what every colour a frame writes is made finite by."""
        return self.clip(x, 0.0, 1.0)

    def select_rows(self, b, x, y):
        return self.dr.select(b, x, y)

    def material(self, table: "MaterialTable", rows, gather=None):
        if len(table.materials) == 1:  # one material (a scene of one object, say): its numbers, no gathers
            return (self.vec(table.ambient[0]), self.vec(table.diffuse[0]), self.vec(table.specular[0]),
                    self.vec(table.emission[0]), self.scalar(table.shininess[0]), self.scalar(table.alpha[0]))
        t = table.jit(self)
        gather = gather or (lambda T, a, i: self.dr.gather(T, a, i))
        g = lambda T, a: gather(T, a, rows)  # noqa: E731
        V, F = self.Vector3f, self.Float
        return (g(V, t["ambient"]), g(V, t["diffuse"]), g(V, t["specular"]), g(V, t["emission"]),
                g(F, t["shininess"]), g(F, t["alpha"]))

    def field_in(self, x):
        return x

    def field_out(self, x):
        return x


NUMPY = NumpyOps()
_JIT: list = []


def jit_ops() -> JitOps:
    """The Dr.Jit namespace (made on first use: it imports Mitsuba)."""
    if not _JIT:
        _JIT.append(JitOps())
    return _JIT[0]


# -- the equation ----------------------------------------------------------------------


def light(p_eye, n_eye, table: MaterialTable, front, back, facing_back, lights: list[EyeLight],
          model: LightModel, *, shadow: list | None = None, per_light: bool = False, xp=None,
          gather=None) -> Lit:
    """OpenGL 2.1 §2.14.1 fixed-function lighting at N points (see the module docstring).

    `xp` is the array namespace (`NUMPY`, the default, or `jit_ops()` for Dr.Jit arrays:
    p_eye, n_eye Vector3f, front/back UInt32, facing_back Bool, shadow Floats);
    `gather(T, array, rows)` reads the material rows there (Dr.Jit's own by default)."""
    xp = xp or NUMPY
    V = xp.vectors(p_eye)
    n = _unit(xp, xp.vectors(n_eye))
    N = xp.size(V)

    # Two-sided lighting: back faces use the back material and −n (§2.14.1, "two-sided").
    mat = xp.rows(front)
    if model.two_side and facing_back is not None and back is not None:
        mat = xp.select_rows(facing_back, xp.rows(back), mat)
        n = xp.where(xp.mask(facing_back), -n, n)
    a_m, d_m, s_m, e_m, shininess, alpha = xp.material(table, mat, gather)

    # -- emission ------------------------------------------------------------------
    emission = e_m
    # -- global ambient ---------------------------------------------------------------
    ambient = a_m * xp.vec(model.ambient)
    diffuse = xp.zeros3(N)
    specular = xp.zeros3(N)
    pairs = [] if per_light else None

    # One shininess for every material (the usual case): its power as a constant exponent.
    shine = np.unique(table.shininess)
    if len(shine) == 1:
        power = lambda x: xp.power_of(x, float(shine[0]))  # noqa: E731
    else:
        power = lambda x: xp.power(x, shininess)  # noqa: E731

    # The viewer: (0, 0, 1) at infinity, or the eye at the origin (local viewer).
    v = _unit(xp, -V) if model.local_viewer else xp.vec((0.0, 0.0, 1.0))

    for i, li in enumerate(lights):
        P = li.position
        att_spot = None
        if li.directional:
            L_dir = normalize(P[None, :3].astype(DTYPE))[0]
            L = xp.vec(L_dir)
            nl = xp.dot(n, L)
        else:
            to_light = xp.vec((P[:3] / P[3]).astype(DTYPE)) - V
            dd = xp.dot(to_light, to_light)
            inv_d = xp.safe_rsqrt(dd)
            L = to_light * inv_d  # (Dr.Jit builds only the parts used: n·L below takes one product)
            nl = xp.dot(n, to_light) * inv_d
            d = dd * inv_d  # |V → P|
            # -- attenuation (positional lights only) -----------------------------------
            kc, kl, kq = li.attenuation
            if (kc, kl, kq) != (1.0, 0.0, 0.0):
                kc, kl, kq = xp.scalar(kc), xp.scalar(kl), xp.scalar(kq)
                att_spot = 1.0 / xp.maximum(kc + kl * d + kq * d * d, xp.scalar(ATT_DENOMINATOR_MIN))
        # -- spot: §2.14.1 applies it whenever the cutoff is not 180, directional
        #    lights included (Mesa does too; their L is the same everywhere) ------------
        if li.spot_cutoff != 180.0:
            cone = spot_factor(-xp.dot(L, xp.vec(li.spot_direction)), xp.scalar(li.spot_exponent),
                               xp.scalar(cos_threshold(li.spot_cutoff)), xp)
            att_spot = cone if att_spot is None else att_spot * cone

        # -- per-light ambient (scaled by attenuation and spot, not by shadow); a light
        #    with none (OpenGL's default) adds nothing ----------------------------------------
        if any(li.ambient):
            a_i = a_m * xp.vec(li.ambient)
            ambient = ambient + (a_i if att_spot is None else a_i * att_spot)

        # -- diffuse: max(n·L, 0)·d_m·d_l ------------------------------------------------------
        w_d = xp.maximum(nl, 0.0)

        # -- specular: f·max(n·h, 0)^s·s_m·s_l, Blinn's n·h (OpenGL) or Phong's r·v (the
        #    lecture); a light with no specular colour has no highlight to work out -----------
        w_s = None
        if any(li.specular):
            if model.specular == "phong":
                r = 2.0 * nl * n - L
                cos_spec = xp.dot(r, v)
            elif model.local_viewer:
                cos_spec = xp.dot(n, _unit(xp, L + v))
            elif li.directional:  # L and v the same everywhere: so is h
                h = L_dir + np.array([0.0, 0.0, 1.0])
                norm = np.linalg.norm(h)
                cos_spec = xp.dot(n, xp.vec((h / norm if norm > 0 else h).astype(DTYPE)))
            else:  # v = (0, 0, 1) and |L| = 1: n·(L + v) = n·L + n_z, |L + v|² = 2 + 2·L_z
                cos_spec = (nl + xp.z(n)) * xp.safe_rsqrt(xp.fma(2.0, xp.z(L), 2.0))
            f = nl > 0.0  # no highlight on the unlit side
            w_s = xp.where(f, power(xp.maximum(cos_spec, 0.0)), 0.0)

        # The point's factors multiply first, the colours' product (d_m·d_l: one number
        # for all points of a material) last: one vector product a term, not three.
        if att_spot is not None:
            w_d = w_d * att_spot
            w_s = None if w_s is None else w_s * att_spot
        dl, sl = d_m * xp.vec(li.diffuse), s_m * xp.vec(li.specular)
        if pairs is not None:
            pairs.append((dl * w_d, xp.zeros3(N) if w_s is None else sl * w_s))
        if shadow is not None and shadow[i] is not None:
            lit = xp.field_in(shadow[i])
            w_d = w_d * lit
            w_s = None if w_s is None else w_s * lit
        diffuse = xp.fma(dl, w_d, diffuse)
        if w_s is not None:
            specular = xp.fma(sl, w_s, specular)

    # -- clamping: each colour on its own (separate specular keeps a second colour) -------
    base = emission + ambient + diffuse
    if model.separate_specular:
        primary, secondary = xp.clamp01(base), xp.clamp01(specular)
    else:
        primary, secondary = xp.clamp01(base + specular), xp.zeros3(N)
    return Lit(primary=primary, secondary=secondary, alpha=xp.field_out(alpha), emission=emission,
               ambient=ambient, diffuse=diffuse, specular=specular, per_light=pairs, xp=xp)
