"""The local model: OpenGL's fixed-function lighting (2.1 §2.14), exactly.

`render(scene)` ray-casts the primary visibility with Mitsuba and runs the one
lighting function (`phong.lighting.light`) at faces, vertices or fragments;
`phong.opengl` renders the same scene through real OpenGL.
"""

from __future__ import annotations

from scenes import budget

from . import shading as _shading
from .shading import render as _render

BACKENDS = ("phong", "opengl")


def render(scene, *, shading=None, shadows=None, supersampling=None, cull=None, layers=None, backend="phong"):
    """Render `scene` with the local model (see `phong.shading.render`); backend
    "opengl" draws it through real fixed-function OpenGL instead.

    Keyword options override the scene's [render] table; `shading` applies to every
    object, those with a shading of their own included. `layers` names the frame's
    layers wanted (default: all; ``()``: the RGBA image alone — the local model then
    computes and stores nothing else)."""
    if backend == "phong":
        # Before any allocation; once per scene and options: a later frame of the same
        # scene reuses what the first one allocated.
        st, key = _shading.known_state(scene), (supersampling, shadows)
        if st is None or key not in st.fitted:
            budget.check(scene, "phong", supersampling=supersampling, shadows=shadows)
        frame = _render(scene, shading=shading, shadows=shadows, supersampling=supersampling, cull=cull,
                        layers=layers)
        _shading.scene_state(scene).fitted.add(key)
        return frame
    if backend == "opengl":
        from . import opengl

        frame = opengl.render(scene, shading=shading, shadows=shadows, supersampling=supersampling, cull=cull)
        if layers is not None:
            frame.layers = {k: v for k, v in frame.layers.items() if k in layers}
        return frame
    raise ValueError(f"backend={backend!r}: allowed: {', '.join(BACKENDS)}")


__all__ = ["render", "BACKENDS"]
