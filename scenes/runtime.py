"""Runtime set-up of the native parts: libLLVM for Dr.Jit, the Mitsuba variant, EGL.

Dr.Jit's LLVM backend needs libLLVM ≥ 16 (Debian's LLVM 15 makes the current drjit
abort with "Cannot select: fminimum"), so `DRJIT_LIBLLVM_PATH` must point at a good
one *before* drjit is first imported. One function decides the Mitsuba variant
(`variant()`); everything that needs Mitsuba calls `mitsuba()`.
"""

from __future__ import annotations

import functools
import glob
import os
import re
import shutil
import subprocess
import sys
import warnings

MIN_LLVM = 16
_LLVM_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
    "/opt/homebrew/opt/llvm/lib/libLLVM.dylib",
)
VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
# The spectral reference's (issue 14): a process renders in one variant, so a spectral render
# runs in a process of its own with LIGHTGAP_VARIANT set to one of these (`reference.spectral`).
SPECTRAL_VARIANTS = ("cuda_ad_spectral", "llvm_ad_spectral")
INSTALL_LLVM = "apt-get install libllvm19, or set DRJIT_LIBLLVM_PATH to a libLLVM >= 16"


class RuntimeSetupError(RuntimeError):
    """The native parts cannot run what was asked: what is missing and how to get it.
    The CLI prints it as one paragraph and exits with status 2."""


def _llvm_version(path: str) -> int | None:
    m = re.search(r"libLLVM[-.]?(\d+)", os.path.basename(path))
    if m:
        return int(m.group(1))
    m = re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else None


def find_libllvm() -> tuple[str, int] | None:
    """The newest libLLVM ≥ 16 on this machine: (path, major version), or None.

    A `DRJIT_LIBLLVM_PATH` already set by the user wins when the file exists."""
    given = os.environ.get("DRJIT_LIBLLVM_PATH")
    if given and os.path.exists(given):
        return given, _llvm_version(given) or 0
    found = []
    for pattern in _LLVM_GLOBS:
        for path in glob.glob(pattern):
            v = _llvm_version(path)
            if v is not None and v >= MIN_LLVM:
                found.append((v, path))
    if not found:
        return None
    v, path = max(found)
    return path, v


@functools.cache
def setup_llvm() -> tuple[str, int] | None:
    """Point Dr.Jit at a usable libLLVM (idempotent). Must run before drjit's import."""
    hit = find_libllvm()
    if hit is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = hit[0]
    return hit


@functools.cache
def cuda_usable() -> bool:
    """A CUDA GPU with a driver: nvidia-smi lists one."""
    smi = shutil.which("nvidia-smi")
    if smi is None:
        return False
    try:
        out = subprocess.run([smi, "-L"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and "GPU" in out.stdout


@functools.cache
def variant() -> str:
    """The Mitsuba variant everything uses: `LIGHTGAP_VARIANT` if set, else
    cuda_ad_rgb with a usable CUDA GPU, else llvm_ad_rgb with libLLVM ≥ 16, else
    scalar_rgb with a warning that names what to install."""
    forced = os.environ.get("LIGHTGAP_VARIANT")
    if forced:
        if forced not in VARIANTS + SPECTRAL_VARIANTS:
            raise RuntimeSetupError(f"LIGHTGAP_VARIANT={forced!r} is not a variant lightgap uses; "
                                    f"allowed: {', '.join(VARIANTS + SPECTRAL_VARIANTS)}")
        if forced.startswith("llvm"):
            setup_llvm()
        return forced
    llvm = setup_llvm()
    if cuda_usable():
        return "cuda_ad_rgb"
    if llvm is not None:
        return "llvm_ad_rgb"
    warnings.warn(
        "lightgap: no libLLVM >= 16 found, so Mitsuba falls back to its scalar variant. "
        f"Install one: {INSTALL_LLVM}.", RuntimeWarning, stacklevel=2)
    return "scalar_rgb"


@functools.cache
def mitsuba(vectorized: bool = True):
    """Mitsuba, imported with the variant set. `import mitsuba as mi` elsewhere is
    fine after this has run once.

    Both renderers work on whole arrays (ray casting, Python BSDFs traced into
    kernels), which the scalar variant cannot run: unless `vectorized` is False (what
    `lightgap doctor` asks), a scalar fallback raises `RuntimeSetupError` that says
    what to install, instead of failing deep inside a render."""
    v = variant()
    try:
        import mitsuba as mi  # noqa: E402  (drjit sees DRJIT_LIBLLVM_PATH now)

        mi.set_variant(v)
        if v.startswith("cuda"):
            import drjit as dr

            dr.eval(dr.cuda.Float(1.0))  # a CUDA backend that cannot start fails here, clearly
    except (ImportError, RuntimeError, AttributeError) as e:
        raise RuntimeSetupError(f"Mitsuba's {v} variant cannot start here ({e}); "
                                "LIGHTGAP_VARIANT=llvm_ad_rgb uses the CPU") from None
    if vectorized and v.startswith("scalar"):
        raise RuntimeSetupError(f"the renderers need a vectorized Mitsuba variant (llvm_ad_rgb or "
                                f"cuda_ad_rgb), and only {v} is available: {INSTALL_LLVM} "
                                "(the opengl backend runs without Mitsuba)")
    return mi


def spectral_variant() -> str:
    """The spectral counterpart of `variant()`: cuda_ad_spectral or llvm_ad_spectral."""
    v = variant()
    return v if v in SPECTRAL_VARIANTS else ("cuda_ad_spectral" if v.startswith("cuda") else "llvm_ad_spectral")


def setup_egl() -> None:
    """Headless OpenGL through EGL (Mesa's llvmpipe, or a GPU driver)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")


def report() -> dict[str, str]:
    """Python, libLLVM, GPU and Mitsuba: what `lightgap doctor` prints of this layer."""
    info: dict[str, str] = {"python": sys.version.split()[0]}
    llvm = setup_llvm()
    info["libLLVM"] = f"{llvm[0]} (version {llvm[1]})" if llvm else f"none ≥ {MIN_LLVM} found (apt-get install libllvm19)"
    info["CUDA GPU"] = "yes" if cuda_usable() else "no"
    try:
        info["variant"] = variant()
        mi = mitsuba(vectorized=False)
        import drjit as dr

        info["mitsuba"] = mi.__version__
        info["drjit"] = dr.__version__
        if info["variant"].startswith("scalar"):
            info["renderers"] = f"phong and reference need llvm_ad_rgb or cuda_ad_rgb: {INSTALL_LLVM}"
    except Exception as e:  # doctor reports, it does not fail
        info["mitsuba"] = f"unusable: {e}"
    return info
