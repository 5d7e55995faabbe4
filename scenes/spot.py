"""OpenGL's spot factor (2.1 §2.14.1), written once for every renderer:

    spot = max(s, 0)^e   where s ≥ cos(cutoff), else 0      s = −l · d̂  (0^0 = 1)

`s` is the cosine between the spot's axis d̂ and the direction from the light to the
lit point, `e` the spot exponent. The local model (`phong.lighting`, on NumPy or
Dr.Jit), the reference's spot emitter (`reference.emitters`, Dr.Jit) and the
translation's constant factor of a directional light with a cutoff
(`reference.translate`, plain floats) all call `spot_factor`; each passes its own
threshold for cos(cutoff) (phong's is float32-exact) and its array namespace.
"""

from __future__ import annotations

import numpy as np


def spot_factor(s, exponent, cos_cutoff, xp=np):
    """max(s, 0)^exponent where s ≥ cos_cutoff, else 0 (cutoff ≤ 90°: cos_cutoff > 0).

    `xp`: the namespace of `where`, `power` and `maximum` over `s` — NumPy (the default:
    arrays or plain floats), phong's Dr.Jit namespace, or any with those three."""
    return xp.where(s >= cos_cutoff, xp.power(xp.maximum(s, 0.0), exponent), 0.0)


__all__ = ["spot_factor"]
