"""Two renders of the local model compared as an 8-bit window would show them: the
conformance measure of `tests/test_conformance.py` and the grading view of a
user's GLSL program against the exact local model (`lightgap compare --shader`).

Pixels within 1 px of a silhouette (a change of the ``object`` layer or of
coverage, in either image, or partly covered under supersampling) are left out:
there the two rasterizers may legitimately see different surfaces. Everywhere else
a pixel agrees when every channel of round(255·clamp(c)) is within `TOLERANCE_8BIT`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.frame import Frame

TOLERANCE_8BIT = 2  # per channel, in 1/255


def to_8bit(rgb: np.ndarray) -> np.ndarray:
    """What an 8-bit colour buffer would store: round(255·clamp(c, 0, 1))."""
    return np.rint(np.clip(np.nan_to_num(rgb, nan=-1.0), 0.0, 1.0) * 255.0).astype(np.int32)


def coverage(frame: Frame) -> np.ndarray:
    return frame.alpha > 0.5


def _changes(a: np.ndarray) -> np.ndarray:
    """Pixels whose value differs from a 4-neighbour's."""
    edge = np.zeros(a.shape, bool)
    dy = a[1:] != a[:-1]
    dx = a[:, 1:] != a[:, :-1]
    edge[1:] |= dy
    edge[:-1] |= dy
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    return edge


def _dilate(mask: np.ndarray, r: int = 1) -> np.ndarray:
    out = mask.copy()
    h, w = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out[max(dy, 0):h + min(dy, 0), max(dx, 0):w + min(dx, 0)] |= \
                mask[max(-dy, 0):h + min(-dy, 0), max(-dx, 0):w + min(-dx, 0)]
    return out


def silhouettes(*frames: Frame) -> np.ndarray:
    """Pixels within 1 px of a change of the object layer or of coverage (or partly
    covered, under supersampling) in any of the frames."""
    edge = np.zeros(frames[0].alpha.shape, bool)
    for f in frames:
        edge |= _changes(f.layers["object"]) | _changes(coverage(f))
        edge |= (f.alpha > 1e-6) & (f.alpha < 1 - 1e-6)
    return _dilate(edge, 1)


@dataclass
class Agreement:
    agreement: float  # fraction of compared pixels within tolerance
    iou: float
    compared: int  # covered pixels away from silhouettes
    mismatched: int
    max_diff: int  # 8-bit
    worst: list  # [(row, col, ours, theirs)] of the largest differences
    diff: np.ndarray  # (H, W) int: max 8-bit channel difference, −1 where not compared

    def __str__(self) -> str:
        return (f"{100 * self.agreement:.2f}% of {self.compared} interior pixels within "
                f"{TOLERANCE_8BIT}/255 ({self.mismatched} off, max {self.max_diff}/255), IoU {self.iou:.4f}")

    @property
    def off(self) -> np.ndarray:
        """(H, W) bool: the compared pixels that differ by more than the tolerance."""
        return self.diff > TOLERANCE_8BIT


def agreement(ours: Frame, theirs: Frame) -> Agreement:
    """How far `theirs` is from `ours`, away from silhouettes (module docstring)."""
    assert ours.rgba.shape == theirs.rgba.shape, f"frame shapes differ: {ours.rgba.shape} vs {theirs.rgba.shape}"
    cov_ours, cov_theirs = coverage(ours), coverage(theirs)
    union = cov_ours | cov_theirs
    iou = float((cov_ours & cov_theirs).sum() / max(union.sum(), 1))
    region = ~silhouettes(ours, theirs) & union
    a8, b8 = to_8bit(ours.rgb), to_8bit(theirs.rgb)
    diff = np.abs(a8 - b8).max(axis=2)
    bad = region & (diff > TOLERANCE_8BIT)
    compared = int(region.sum())
    order = np.argsort(np.where(bad, diff, -1), axis=None)[::-1][:5]
    worst = [(int(r), int(c), a8[r, c].tolist(), b8[r, c].tolist())
             for r, c in zip(*np.unravel_index(order, diff.shape)) if bad[r, c]]
    return Agreement(
        agreement=1.0 - bad.sum() / max(compared, 1), iou=iou, compared=compared,
        mismatched=int(bad.sum()), max_diff=int(diff[region].max()) if compared else 0, worst=worst,
        diff=np.where(region, diff, -1))
