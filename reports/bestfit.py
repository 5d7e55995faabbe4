"""The best-fit ambient scale: the constant k ≥ 0 of the local ambient term that
brings the local image closest to the reference (closed-form least squares)."""

from __future__ import annotations

import math

import numpy as np

from scenes import Frame, Scene

from .chain import ambient_layer, unclamped_colour
from .masks import masked


def best_fit_ambient(direct: np.ndarray, ambient: np.ndarray, ref: np.ndarray) -> dict:
    """The constant scale k ≥ 0 of the ambient term minimizing ‖D + k·A − R‖², per
    image and per channel, and the RMSE it leaves. Closed form, clamped: the
    objective is a parabola in k, so its minimum over k ≥ 0 is
    max(0, ⟨A, R − D⟩ / ⟨A, A⟩). A negative scale would be a negative ambient, which
    no scene may have; where the unconstrained optimum is negative, k* = 0 (no
    ambient term helps: the local direct light alone is already too bright) and
    `clamped` says so, with the unconstrained value in `k_unconstrained`."""
    D, A, R = (np.asarray(x, np.float64) for x in (direct, ambient, ref))
    aa = float(np.sum(A * A))
    k_free = float(np.sum(A * (R - D)) / aa) if aa > 0 else math.nan
    kc_free = [float(np.sum(A[..., c] * (R[..., c] - D[..., c])) / np.sum(A[..., c] ** 2))
               if np.sum(A[..., c] ** 2) > 0 else math.nan for c in range(3)]
    k = max(0.0, k_free) if math.isfinite(k_free) else math.nan
    kc = [max(0.0, x) if math.isfinite(x) else math.nan for x in kc_free]

    def err(img):
        return float(np.sqrt(np.mean((img - R) ** 2)))

    out = {"k": k, "k_rgb": kc, "k_unconstrained": k_free, "k_rgb_unconstrained": kc_free,
           "clamped": math.isfinite(k_free) and k_free < 0,
           "clamped_rgb": [math.isfinite(x) and x < 0 for x in kc_free],
           "error_as_is": err(D + A), "error_none": err(D)}
    out["error_best"] = err(D + k * A) if math.isfinite(k) else math.nan
    out["error_best_rgb"] = (err(D + np.array([0 if math.isnan(x) else x for x in kc]) * A)
                             if any(math.isfinite(x) for x in kc) else math.nan)
    return out


def scene_best_fit(scene: Scene, local: Frame, ref_rgb: np.ndarray, *, mask: np.ndarray | None = None) -> dict:
    """`best_fit_ambient` of the local frame's own terms against the reference (the pixels of
    `mask` left out), with the scene's ambient and the ambient that k implies."""
    own = unclamped_colour(local)
    best = best_fit_ambient(masked(own - ambient_layer(local), mask), masked(ambient_layer(local), mask),
                            masked(ref_rgb, mask))
    best["scene_ambient"] = list(scene.light_model.ambient)
    best["implied_ambient"] = [best["k"] * c for c in scene.light_model.ambient]
    return best
