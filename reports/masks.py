"""What an analysis measures an image by: its error against another, with the pixels
the analysis leaves out (`seen_bright_emitters`) passed as an explicit mask.

Pixels left out of every error of one analysis: where the camera sees a light
source brighter than 1 (a lamp drawn as an emissive surface). The local model can
only clamp it to 1, and it would dominate every linear error (foley-room's lamp is
46 times brighter than white), while the comparison is about how the scene is lit.
"""

from __future__ import annotations

import numpy as np

from scenes import Frame, Scene

from . import metrics as M
from .metrics import ERROR


def seen_bright_emitters(scene: Scene, local: Frame) -> np.ndarray | None:
    """(H, W) bool: pixels whose visible object emits more than 1 in some channel."""
    bright = [i for i, o in enumerate(scene.objects)
              if max(scene.material_of(o).emission) > 1.0 or max(scene.back_material_of(o).emission) > 1.0]
    obj = local.layers.get("object")
    if not bright or obj is None:
        return None
    mask = np.isin(np.rint(obj).astype(np.int64), bright)
    if not mask.any():
        return None
    # and the pixels around it: the reference's pixels are box-filtered areas, so its
    # edge pixels hold part of the light where the local model's centre sample missed it
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, iterations=1)

def masked(img, mask: np.ndarray | None):
    """`img` with the pixels of `mask` set to 0 (when it has the mask's size; None: all kept)."""
    img = np.asarray(img)
    if mask is None or img.shape[:2] != mask.shape:
        return img
    out = np.array(img, dtype=np.float64, copy=True)
    out[mask] = 0.0
    return out


def measure(test, ref, exposures, names=(ERROR,), *, mask: np.ndarray | None = None) -> dict:
    """The metrics `names` of `test` against `ref`, the pixels of `mask` left out of both."""
    test, ref = masked(test, mask), masked(ref, mask)
    out = {}
    for name in names:
        kw = {"full": False}
        if name == "flip":
            kw["exposures"] = exposures
        out[name] = M.METRICS[name](test, ref, **kw).value
    return out
