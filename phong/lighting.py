"""The one lighting function of the local model: OpenGL 2.1 §2.14.1, whole arrays.

    color = e_m + a_m·A_global
          + Σ_i att_i·spot_i·[ a_m·a_li + max(n·L_i,0)·d_m·d_li + f_i·max(n·h_i,0)^s·s_m·s_li ]

in eye space (camera at the origin, looking down −z), as `shared/docs/lighting-model.md`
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

from dataclasses import dataclass, field

import numpy as np

from scenes.model import Light, LightModel, Material

ATT_DENOMINATOR_MIN = 1e-6  # kc + kl·d + kq·d² below this is taken as this (att ≤ 1e6)
DTYPE = np.float32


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


@dataclass
class Lit:
    """What `light` returns.

    primary, secondary : (N, 3) the colours OpenGL interpolates, each clamped to [0, 1]
        (secondary is the separate specular colour, zero unless GL_SEPARATE_SPECULAR_COLOR).
    alpha : (N,) the diffuse material's alpha.
    emission, ambient, diffuse, specular : (N, 3) the terms before clamping (ambient =
        global + per-light); they add up to primary + secondary before the clamp.
    per_light : when asked, per light the unshadowed (diffuse_i, specular_i) pair, for
        fragment-stage shadowing of vertex-lit colours.
    """

    primary: np.ndarray
    secondary: np.ndarray
    alpha: np.ndarray
    emission: np.ndarray
    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    per_light: list[tuple[np.ndarray, np.ndarray]] | None = None

    @property
    def color(self) -> np.ndarray:
        """The fragment colour: primary + secondary, clamped (the colour sum)."""
        return clamp01(self.primary + self.secondary)


# -- helpers -------------------------------------------------------------------------


def clamp01(x: np.ndarray) -> np.ndarray:
    return np.clip(x, 0.0, 1.0, out=np.empty_like(x))


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product, (N, 3)·(N, 3) or (N, 3)·(3,) → (N,)."""
    return np.einsum("ij,ij->i", a, np.broadcast_to(b, a.shape)) if np.ndim(b) == 2 else a @ b


def normalize(v: np.ndarray) -> np.ndarray:
    """v/|v| row-wise; a zero vector stays zero (not NaN)."""
    n = np.sqrt(dot(v, v))
    return v * np.divide(1.0, n, out=np.zeros_like(n), where=n > 0)[:, None]


# -- the equation ----------------------------------------------------------------------


def light(p_eye: np.ndarray, n_eye: np.ndarray, table: MaterialTable, front: np.ndarray,
          back: np.ndarray | None, facing_back: np.ndarray | None, lights: list[EyeLight],
          model: LightModel, *, shadow: list[np.ndarray] | None = None,
          per_light: bool = False) -> Lit:
    """OpenGL 2.1 §2.14.1 fixed-function lighting at N points (see the module docstring)."""
    V = np.asarray(p_eye, DTYPE)
    n = normalize(np.asarray(n_eye, DTYPE))
    N = len(V)

    # Two-sided lighting: back faces use the back material and −n (§2.14.1, "two-sided").
    mat = np.asarray(front)
    if model.two_side and facing_back is not None and back is not None:
        mat = np.where(facing_back, back, front)
        n = np.where(facing_back[:, None], -n, n)
    a_m, d_m, s_m = table.ambient[mat], table.diffuse[mat], table.specular[mat]
    shininess = table.shininess[mat]

    # -- emission ------------------------------------------------------------------
    emission = table.emission[mat]
    # -- global ambient ---------------------------------------------------------------
    ambient = a_m * np.asarray(model.ambient, DTYPE)
    diffuse = np.zeros((N, 3), DTYPE)
    specular = np.zeros((N, 3), DTYPE)
    pairs = [] if per_light else None

    # The viewer: (0, 0, 1) at infinity, or the eye at the origin (local viewer).
    v = normalize(-V) if model.local_viewer else np.array([0.0, 0.0, 1.0], DTYPE)

    for i, li in enumerate(lights):
        P = li.position
        att_spot = None
        if li.directional:
            L = np.broadcast_to(normalize(P[None, :3].astype(DTYPE)), (N, 3))
        else:
            to_light = (P[:3] / P[3]).astype(DTYPE) - V
            d = np.sqrt(dot(to_light, to_light))
            L = to_light * np.divide(1.0, d, out=np.zeros_like(d), where=d > 0)[:, None]
            # -- attenuation (positional lights only) -----------------------------------
            kc, kl, kq = li.attenuation
            if (kc, kl, kq) != (1.0, 0.0, 0.0):
                att_spot = 1.0 / np.maximum(kc + kl * d + kq * d * d, ATT_DENOMINATOR_MIN)
        # -- spot: §2.14.1 applies it whenever the cutoff is not 180, directional
        #    lights included (Mesa does too; their L is the same everywhere) ------------
        if li.spot_cutoff != 180.0:
            s = np.maximum(-dot(L, li.spot_direction), 0.0)
            cone = np.where(s >= np.cos(np.radians(li.spot_cutoff)),
                            np.power(s, li.spot_exponent, dtype=DTYPE), 0.0).astype(DTYPE)
            att_spot = cone if att_spot is None else att_spot * cone

        # -- per-light ambient (scaled by attenuation and spot, not by shadow) ------------
        a_i = a_m * li.ambient
        ambient += a_i if att_spot is None else a_i * att_spot[:, None]

        # -- diffuse -----------------------------------------------------------------------
        nl = dot(n, L)
        d_i = (np.maximum(nl, 0.0)[:, None] * d_m) * li.diffuse

        # -- specular: Blinn's n·h (OpenGL) or Phong's r·v (the lecture) -------------------
        if model.specular == "phong":
            r = 2.0 * nl[:, None] * n - L
            cos_spec = dot(r, v)
        else:
            cos_spec = dot(n, normalize(L + v))
        f = nl > 0.0  # no highlight on the unlit side
        spec = np.where(f, np.power(np.maximum(cos_spec, 0.0), shininess), 0.0).astype(DTYPE)
        s_i = (spec[:, None] * s_m) * li.specular

        if att_spot is not None:
            d_i *= att_spot[:, None]
            s_i *= att_spot[:, None]
        if pairs is not None:
            pairs.append((d_i, s_i))
        if shadow is not None and shadow[i] is not None:
            lit = shadow[i][:, None].astype(DTYPE)
            d_i, s_i = d_i * lit, s_i * lit
        diffuse += d_i
        specular += s_i

    # -- clamping: each colour on its own (separate specular keeps a second colour) -------
    base = emission + ambient + diffuse
    if model.separate_specular:
        primary, secondary = clamp01(base), clamp01(specular)
    else:
        primary, secondary = clamp01(base + specular), np.zeros_like(base)
    return Lit(primary=primary, secondary=secondary, alpha=table.alpha[mat],
               emission=emission, ambient=ambient, diffuse=diffuse, specular=specular, per_light=pairs)
