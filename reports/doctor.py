"""`lightgap doctor`: what the machine offers the renderers, and what it means.

The base layer reports Python, libLLVM, the GPU and Mitsuba (`scenes.runtime.report`);
OpenGL through EGL is probed here, above `phong`, in a subprocess so that a broken
driver cannot take the command down.
"""

from __future__ import annotations

import os
import subprocess
import sys

from scenes import runtime


def report() -> dict[str, str]:
    """Every line `lightgap doctor` prints, name → what was found."""
    return {**runtime.report(), **egl_report()}


def egl_report() -> dict[str, str]:
    """OpenGL through EGL, in a subprocess (a broken driver must not take us down)."""
    code = (
        "from phong.opengl import context_info; i = context_info(); "
        "print(i['vendor']); print(i['renderer']); print(i['version'])"
    )
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", EGL_PLATFORM=os.environ.get("EGL_PLATFORM", "surfaceless"))
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    except (OSError, subprocess.TimeoutExpired) as e:
        return {"OpenGL (EGL)": f"unavailable: {e}"}
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return {"OpenGL (EGL)": f"unavailable: {last}"}
    vendor, renderer, version = (out.stdout.strip().splitlines() + ["", "", ""])[:3]
    return {"OpenGL (EGL)": f"{renderer} — {version} ({vendor})"}
