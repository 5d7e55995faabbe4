"""Shadow maps (Williams 1978), as a fixed-function OpenGL program would make them.

Per light, a depth image rendered from the light, only objects that cast shadows:

==============  =====================================================================
light           map
==============  =====================================================================
directional     one orthographic map, fitted to the scene's bounding box
spot ≤ 60°      one perspective map of field of view 2·cutoff (+ a texel's margin)
point, wide     a cube map: six 90° perspective maps
spot
==============  =====================================================================

Depth is rendered by casting one ray through each texel centre, which is what
rasterizing the casters at texel centres gives. Stored depth is window depth in
[0, 1] (linear for orthographic, OpenGL's hyperbolic z_w for perspective) with the
polygon offset of the depth pass added, glPolygonOffset(factor, units) style:

    stored = z_w + shadow_slope_bias·m + shadow_bias,   m = max(|∂z_w/∂x_w|, |∂z_w/∂y_w|)

(m from the plane of the triangle hit in that texel). A receiver is lit when its
own z_w ≤ stored; percentage-closer filtering averages that test over the
shadow_pcf × shadow_pcf texels around it (`ShadowMap.lit_jit`, in Dr.Jit, inside the
frame's kernel). Too little bias gives acne, too much
peter-panning, a small map jagged edges: the project shows those, so none of them
is hidden here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.model import look_at

from scenes.runtime import mitsuba

from .lighting import jit_ops
from .raster import EDGE_NUDGE, RayScene

SPOT_MAP_MAX_CUTOFF = 60.0  # wider spots use a cube map
SLOPE_MAX = 1.0  # m of an edge-on triangle (the whole depth range in one texel)


def _times(xp, v, k):
    """v·k for a Dr.Jit Float or Float64 `v` and a number `k`, in the precision NumPy's
    promotion gives a float32 or float64 array times `k` (a Python float keeps float32,
    a NumPy float64 does not)."""
    if isinstance(v, xp.Float64) or np.result_type(np.zeros(1, np.float32), k) == np.float64:
        return xp.Float64(v) * xp.constant(xp.Float64, float(k))
    return v * xp.scalar(np.float32(k))


def _look(forward: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """light_from_world: a rigid frame at `origin` looking down −z along `forward`."""
    f = forward / np.linalg.norm(forward)
    up = (0.0, 1.0, 0.0) if abs(f[1]) < 0.9 else (1.0, 0.0, 0.0)
    return look_at(origin, np.asarray(origin, float) + f, up)


@dataclass
class View:
    """One depth map: light_from_world, projection and the stored depth (S, S)."""

    light_from_world: np.ndarray
    ortho: bool
    half: tuple[float, float]  # ortho: half extents; perspective: tan of the half angles
    near: float
    far: float
    size: int
    depth: np.ndarray | None = None  # (S, S) float32, row 0 at the top; inf = nothing

    def window_depth(self, lam, xp=None):
        """z_w ∈ [0, 1] (float32) of eye-space distance λ = −z along the view: NumPy, or
        Dr.Jit (`xp`, λ a Float64)."""
        n, f = self.near, self.far
        if xp is not None:
            c = lambda v: xp.constant(xp.Float64, float(v))  # noqa: E731
            if self.ortho:
                return xp.Float((lam - c(n)) / c(f - n))
            return xp.Float(c(f / (f - n)) - c(f * n) / (c(f - n) * xp.maximum(lam, 1e-30)))
        if self.ortho:
            return ((lam - n) / (f - n)).astype(np.float32)
        with np.errstate(divide="ignore"):
            return (f / (f - n) - f * n / ((f - n) * np.maximum(lam, 1e-30))).astype(np.float32)

    def render(self, casters: RayScene, bias: float, slope_bias: float, positions, faces):
        """The stored depth (see the module doc), in one Dr.Jit kernel: a ray through
        every texel centre made in the kernel (float32 texel coordinates, the light's
        frame applied in double, as a float64 NumPy product with fused multiply-adds
        gives it), traced, its window depth and polygon offset (the hit triangle's slope
        from `positions`, `faces`: Dr.Jit arrays, see `build`); to NumPy once."""
        xp = jit_ops()
        dr, F64, F32 = xp.dr, xp.Float64, np.float32
        c = lambda v: xp.constant(F64, float(v))  # noqa: E731
        S = self.size
        i = dr.arange(xp.UInt32, S * S)
        row, col = xp.row_col(i, S)
        x = xp.Float(2.0 * ((F64(col) + 0.5) + c(EDGE_NUDGE[0])) / c(S) - 1.0)  # `sample_grid`'s, texel centres
        y = xp.Float(1.0 - 2.0 * ((F64(row) + 0.5) + c(EDGE_NUDGE[1])) / c(S))
        hx, hy = self.half
        world_from_light = np.linalg.inv(self.light_from_world)
        R, t = world_from_light[:3, :3], world_from_light[:3, 3]

        def to_world(v, offset):  # Σ_k v_k·R[j, k] (+ t_j): float64, fused as a BLAS product is
            return [dr.fma(F64(v[2]), c(R[j, 2]), dr.fma(F64(v[1]), c(R[j, 1]), F64(v[0]) * c(R[j, 0])))
                    + (c(t[j]) if offset else 0.0) for j in range(3)]

        if self.ortho:
            o_w = to_world([_times(xp, x, hx), _times(xp, y, hy), xp.scalar(F32(-self.near))], True)
            d_w = xp.vec((np.broadcast_to(np.array([0.0, 0.0, -1.0]), (2, 3)) @ R.T)[0].astype(F32))
        else:
            d_l = [_times(xp, x, hx), _times(xp, y, hy), xp.scalar(F32(-1.0))]
            if any(isinstance(v, F64) for v in d_l[:2]):  # one float64 column: NumPy's stack is float64
                d_l = [F64(v) for v in d_l]
            o_w = to_world([_times(xp, v, self.near) for v in d_l], True)
            d_w = xp.Vector3f(*(xp.Float(v) for v in to_world(d_l, False)))
        mi = mitsuba()
        face, _, _, hit, t_hit = casters.trace_jit(mi.Point3f(*(xp.Float(v) for v in o_w)), mi.Vector3f(d_w),
                                                    F32(self.far - self.near))
        z = self.window_depth(c(self.near) + F64(t_hit), xp)
        m = self._slope_jit(xp, positions, faces, face, hit)
        stored = dr.select(hit, xp.Float(F64(z) + c(slope_bias) * m + c(bias)), np.inf)
        self.depth = stored.numpy().reshape(S, S)
        return self

    def _slope_jit(self, xp, positions, faces, face, hit):
        """m of the plane of triangle `face` (global index, Dr.Jit UInt32, where `hit`) in
        this view's window coordinates: max(|∂z_w/∂x_w|, |∂z_w/∂y_w|) per texel, capped at
        SLOPE_MAX; in double, the products with the view's rotation fused as a BLAS
        product rounds them. `positions`, `faces`: the scene's (Array3f64, flat UInt32)."""
        dr, F64 = xp.dr, xp.Float64
        c = lambda v: xp.constant(F64, float(v))  # noqa: E731
        p0, p1, p2 = (dr.gather(xp.Array3f64, positions, dr.gather(xp.UInt32, faces, 3 * face + k, hit), hit)
                      for k in range(3))
        a, b = p1 - p0, p2 - p0
        cross = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]  # as np.cross
        M = self.light_from_world
        rot = lambda v, j: dr.fma(v[2], c(M[j, 2]), dr.fma(v[1], c(M[j, 1]), v[0] * c(M[j, 0])))  # noqa: E731
        ng = [rot(cross, j) for j in range(3)]
        nx, ny, nz = (dr.abs(v) for v in ng)
        S = self.size
        hx, hy = self.half
        n_, f_ = self.near, self.far
        if self.ortho:
            num = xp.maximum(nx * 2.0 * c(hx) / c(S), ny * 2.0 * c(hy) / c(S))
            den = nz * c(f_ - n_)
        else:
            p_l = [rot([p0[0], p0[1], p0[2]], j) + c(M[j, 3]) for j in range(3)]
            num = c(f_ * n_ * (2.0 / S)) * xp.maximum(nx * c(hx), ny * c(hy))
            den = c(f_ - n_) * dr.abs(ng[0] * p_l[0] + ng[1] * p_l[1] + ng[2] * p_l[2])
        return xp.minimum(dr.select(den > 0, num / den, SLOPE_MAX), SLOPE_MAX)

    def lit_jit(self, xp, p, rows, depth, base, pcf: int, active):
        """Fraction of the pcf × pcf comparisons that find world points `p` (three
        Float64) lit, as a Dr.Jit Float (1 outside the view's frustum). `rows`: the top
        three rows of light_from_world, twelve Float64 (opaque constants, or per point
        for a cube map); `depth`: the stored depth (Float), this view's texels from
        `base` (None: 0) on. In double up to z_w, which is rounded to float32 and
        compared with the stored float32 depth, as a NumPy float64 projection would."""
        dr, F64 = xp.dr, xp.Float64
        c = lambda v: xp.constant(F64, float(v))  # noqa: E731
        q = [dr.fma(p[2], rows[4 * k + 2], dr.fma(p[1], rows[4 * k + 1], p[0] * rows[4 * k])) + rows[4 * k + 3]
             for k in range(3)]  # as a float64 BLAS product (NumPy's p @ R.T) rounds it
        lam = -q[2]
        hx, hy = self.half
        n_, f_, S = self.near, self.far, self.size
        if self.ortho:
            xn, yn = q[0] / c(hx), q[1] / c(hy)
        else:
            safe = dr.select(lam > 0, lam, 1.0)
            xn, yn = q[0] / (safe * c(hx)), q[1] / (safe * c(hy))
        z = self.window_depth(lam, xp)
        inside = (lam >= c(n_)) & (lam <= c(f_)) & (dr.abs(xn) <= 1.0) & (dr.abs(yn) <= 1.0)
        # the texel under the point (continuous column, row; row 0 at the top)
        Int, size = xp.Int32, xp.constant(xp.Int32, S)
        ci = Int(dr.floor(dr.select(inside, (xn + 1.0) * 0.5 * c(S), 0.0)))
        ri = Int(dr.floor(dr.select(inside, (1.0 - yn) * 0.5 * c(S), 0.0)))
        lo = -((pcf - 1) // 2)
        acc = None
        for dr_ in range(lo, lo + pcf):
            for dc in range(lo, lo + pcf):
                r, col = ri + dr_, ci + dc
                on_map = (r >= 0) & (r < size) & (col >= 0) & (col < size)
                idx = xp.UInt32(r * size + col)
                stored = dr.gather(xp.Float, depth, idx if base is None else base + idx, active & inside & on_map)
                one = dr.select(~on_map | (z <= stored), 1.0, 0.0)
                acc = one if acc is None else acc + one
        if pcf > 1:
            acc = acc / xp.constant(xp.Float, float(pcf * pcf))
        return dr.select(inside, acc, 1.0)


@dataclass
class ShadowMap:
    """One light's map: one view, or six (a cube map) chosen by the major axis."""

    views: list[View]
    cube_origin: np.ndarray | None = None  # point light position (world) for cube maps
    _jit: dict | None = None  # `jit()`'s arrays

    def jit(self, xp) -> dict:
        """The map as Dr.Jit arrays (made once): every view's depth, one after another
        (Float), and for a cube map the top three rows of each view's light_from_world
        (Float64, twelve a view)."""
        if self._jit is None:
            self._jit = {"depth": xp.Float(np.concatenate([v.depth.ravel() for v in self.views]))}
            if self.cube_origin is not None:
                self._jit["rows"] = xp.Float64(np.concatenate([v.light_from_world[:3].ravel() for v in self.views]))
        return self._jit

    def lit_jit(self, xp, p, pcf: int, active):
        """The shadow test (1 = lit, a Dr.Jit Float) of world points `p` (three Float64);
        a cube map picks each point's view by the major axis of its direction from the
        light (ties to the first axis: +x −x +y −y +z −z)."""
        dr, F64, U32 = xp.dr, xp.Float64, xp.UInt32
        a = self.jit(xp)
        view = self.views[0]
        if self.cube_origin is None:
            rows = [xp.constant(F64, float(v)) for v in view.light_from_world[:3].ravel()]
            return view.lit_jit(xp, p, rows, a["depth"], None, pcf, active)
        d = [p[k] - xp.constant(F64, float(self.cube_origin[k])) for k in range(3)]
        m = [dr.abs(x) for x in d]
        x_major, y_major = (m[0] >= m[1]) & (m[0] >= m[2]), m[1] >= m[2]
        axis = dr.select(x_major, U32(0), dr.select(y_major, U32(1), U32(2)))
        neg = dr.select(x_major, d[0], dr.select(y_major, d[1], d[2])) < 0
        face = 2 * axis + dr.select(neg, U32(1), U32(0))
        rows = [dr.gather(F64, a["rows"], 12 * face + k, active) for k in range(12)]
        base = face * xp.constant(U32, view.size * view.size)
        return view.lit_jit(xp, p, rows, a["depth"], base, pcf, active)


_CUBE_AXES = [np.array(v, float) for v in
              ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])]


def build(light, world_from_eye_light: np.ndarray, casters: RayScene | None, bounds, render,
          positions, faces, *, depth: bool = True) -> ShadowMap | None:
    """The shadow map of one `scenes.model.Light`. `world_from_eye_light` maps the
    light's own coordinates to world (identity for world lights, world_from_eye for
    camera lights); `positions`, `faces`: the scene's world vertices and triangles as
    Dr.Jit arrays (Array3f64, flat UInt32). None when nothing casts shadows. With
    ``depth=False`` only the views are laid out, not rendered (`phong.glsl` renders
    them with OpenGL; `positions` and `faces` are not read)."""
    if casters is None:
        return None
    lo, hi = (np.asarray(b, float) for b in bounds)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    S = int(render.shadow_map_size)
    P = world_from_eye_light @ np.asarray(light.position, float)
    args = (casters, render.shadow_bias, render.shadow_slope_bias, positions, faces)
    made = (lambda view: view.render(*args)) if depth else (lambda view: view)  # noqa: E731

    if P[3] == 0.0:  # directional: orthographic, fitted to the bounds
        L = P[:3] / np.linalg.norm(P[:3])
        centre = 0.5 * (lo + hi)
        m = _look(-L, centre)
        c = corners @ m[:3, :3].T + m[:3, 3]
        pad = 1e-3 * max(np.ptp(corners, axis=0).max(), 1e-9)
        hx, hy = np.abs(c[:, 0]).max() + pad, np.abs(c[:, 1]).max() + pad
        near, far = (-c[:, 2]).min() - pad, (-c[:, 2]).max() + pad
        return ShadowMap([made(View(m, True, (hx, hy), near, far, S))])

    origin = P[:3] / P[3]
    far = np.linalg.norm(corners - origin, axis=1).max() * 1.01
    gap = np.linalg.norm(np.maximum(np.maximum(lo - origin, origin - hi), 0.0))  # distance to the box
    near = max(0.9 * gap, 1e-3 * far)
    spot_dir = world_from_eye_light[:3, :3] @ np.asarray(light.spot_direction, float)
    if light.spot_cutoff <= SPOT_MAP_MAX_CUTOFF:
        t = np.tan(np.radians(light.spot_cutoff)) * (1.0 + 2.0 / S)
        return ShadowMap([made(View(_look(spot_dir, origin), False, (t, t), near, far, S))])
    near = 1e-3 * far if gap == 0.0 else near
    views = [made(View(_look(a, origin), False, (1.0, 1.0), near, far, S)) for a in _CUBE_AXES]
    return ShadowMap(views, cube_origin=origin)
