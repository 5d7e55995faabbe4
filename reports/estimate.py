"""The reference as an estimate: independent renders of one image merged by their
samples (and the two halves into the reference), its relative error, and why a
reference is not to be trusted (`reference_problems`)."""

from __future__ import annotations

import math

import numpy as np

from scenes import Frame, Scene


def merge_frames(frames: list) -> Frame:
    """One estimate from independent renders of the same image, weighted by their
    samples: the weighted mean of each layer, the variances as Σ wᵢ² Varᵢ."""
    if len(frames) == 1:
        return frames[0]
    n = np.array([float(f.metadata.get("spp") or 1) for f in frames])
    w = n / n.sum()
    layers = {}
    for k in set.intersection(*(set(f.layers) for f in frames)):
        p = 2 if k == "variance" else 1
        layers[k] = sum(wi ** p * f.layers[k].astype(np.float64) for wi, f in zip(w, frames))
    meta = dict(frames[0].metadata)
    meta["spp"] = int(n.sum())
    meta["time_s"] = round(sum(float(f.metadata.get("time_s") or 0.0) for f in frames), 4)
    meta["seeds"] = [f.metadata.get("seed") for f in frames]
    if any("cached" in f.metadata for f in frames):
        meta["cached"] = all(bool(f.metadata.get("cached")) for f in frames)
    if any("converged" in f.metadata for f in frames):
        meta["converged"] = all(f.metadata.get("converged", True) for f in frames)
    notes = _merged_notes([f.metadata.get("convergence_notes") or [] for f in frames])
    if notes:
        meta["convergence_notes"] = notes
    out = Frame(sum(wi * f.rgba.astype(np.float64) for wi, f in zip(w, frames)), layers, meta)
    out.metadata["relative_error"] = _relative_error(out)
    return out


def _merged_notes(per_frame: list[list[str]]) -> list[str]:
    """The renders' convergence notes, one per kind (the words before the first colon:
    "fireflies", "did not converge" …): the first render's sentence, and in how many of
    the merged renders it was said — not one sentence per half and round."""
    kinds: dict[str, list[str]] = {}
    for notes in per_frame:
        for n in dict.fromkeys(str(x) for x in notes):
            kinds.setdefault(n.split(":")[0], []).append(n)
    return [said[0] + (f" (said of {len(said)} of the {len(per_frame)} renders merged)" if len(said) > 1 else "")
            for said in kinds.values()]


def mean_frame(a: Frame, b: Frame) -> Frame:
    """The reference from its two independent halves: the mean of each layer; the
    variance of the mean is a quarter of the sum of the halves' variances."""
    out = merge_frames([a, b])
    out.metadata["halves"] = [a.metadata.get("seed"), b.metadata.get("seed")]
    return out


def _relative_error(frame: Frame) -> float | None:
    """ε = sqrt(mean Var[L̂]) / mean L̂ over covered pixels and channels (as reference.render)."""
    var = frame.layers.get("variance")
    covered = frame.alpha > 0
    if var is None or not covered.any():
        return frame.metadata.get("relative_error")
    mean = float(np.mean(frame.rgb[covered]))
    return round(float(np.sqrt(np.mean(var[covered])) / mean), 6) if mean > 0 else None


# Where a reference counts as converged when the scene sets no target error: its
# relative standard error ε (reference.render's) at most this — a quarter of the
# signal; beyond it the noise is part of every number on the page.
CONVERGED_EPSILON = 0.25


def reference_problems(ref: Frame, scene: Scene) -> list[str]:
    """Why this reference is not to be trusted, in words; empty when it converged.
    Reads reference.render's metadata defensively (`converged`, `convergence_notes`,
    `relative_error`) and checks the pixels themselves."""
    md = ref.metadata
    out = []
    finite = np.isfinite(ref.rgba)
    if not finite.all():
        out.append(f"the reference has {int((~finite).sum())} non-finite values (NaN or ∞)")
    target = scene.reference.target_error or CONVERGED_EPSILON
    eps = md.get("relative_error")
    if isinstance(eps, (int, float)) and (not math.isfinite(eps) or eps > target):
        out.append(f"its relative error {eps:.4g} is above the target {target:g}")
    elif eps is None:
        out.append("its relative error is unknown (too few samples to estimate it)")
    if md.get("converged") is False:
        # a half's own target error is judged above on the whole reference (both halves,
        # every round); the renderer's other reasons (fireflies, no estimate) stand
        why = [str(n) for n in (md.get("convergence_notes") or []) if "relative error" not in str(n)]
        if why or not md.get("convergence_notes"):
            out.append("the renderer says it did not converge" + (": " + "; ".join(why) if why else ""))
    return out
