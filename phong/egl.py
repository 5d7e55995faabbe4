"""The headless OpenGL context: EGL display discovery, one compatibility-profile
context per process and the framebuffer object every `phong.opengl` frame is
drawn into.

`context()` makes the context on first use and returns it current; nothing else
in the project talks to EGL. Mesa (llvmpipe) answers through its default or
surfaceless display, a GPU driver without X through an EGL device.
"""

from __future__ import annotations

import ctypes

import numpy as np

from scenes import runtime

runtime.setup_egl()  # before OpenGL is first imported: it picks its platform then

from OpenGL import EGL  # noqa: E402
from OpenGL import GL  # noqa: E402

__all__ = ["Context", "context", "context_info"]


class Context:
    """One EGL display and OpenGL compatibility context per process, made current
    once and reused, with one framebuffer object resized on demand."""

    def __init__(self):
        self.display = _egl_display()
        config = _egl_config(self.display)
        if not EGL.eglBindAPI(EGL.EGL_OPENGL_API):
            raise RuntimeError("EGL: eglBindAPI(EGL_OPENGL_API) failed: this EGL has no desktop OpenGL")
        # No attributes: OpenGL 1.0 compatible, which Mesa and NVIDIA answer with
        # their highest compatibility profile (Mesa 22: 4.5 compatibility).
        self.context = EGL.eglCreateContext(self.display, config, EGL.EGL_NO_CONTEXT, None)
        if not self.context:
            raise RuntimeError(f"EGL: eglCreateContext failed (error {hex(EGL.eglGetError())})")
        self.surface = EGL.EGL_NO_SURFACE
        if not EGL.eglMakeCurrent(self.display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, self.context):
            # No EGL_KHR_surfaceless_context: a 1×1 pbuffer to be current on.
            attrs = (EGL.EGLint * 5)(EGL.EGL_WIDTH, 1, EGL.EGL_HEIGHT, 1, EGL.EGL_NONE)
            self.surface = EGL.eglCreatePbufferSurface(self.display, config, attrs)
            if not EGL.eglMakeCurrent(self.display, self.surface, self.surface, self.context):
                raise RuntimeError(f"EGL: eglMakeCurrent failed (error {hex(EGL.eglGetError())})")
        self.info = {
            "vendor": _gl_string(GL.GL_VENDOR),
            "renderer": _gl_string(GL.GL_RENDERER),
            "version": _gl_string(GL.GL_VERSION),
        }
        self.glsl_version = _gl_string(GL.GL_SHADING_LANGUAGE_VERSION)
        self.max_size = int(min(GL.glGetIntegerv(GL.GL_MAX_RENDERBUFFER_SIZE),
                                *np.ravel(GL.glGetIntegerv(GL.GL_MAX_VIEWPORT_DIMS))))
        self.fbo = GL.glGenFramebuffers(1)
        self.color, self.depth = GL.glGenRenderbuffers(2)
        self.vbo, self.ibo = GL.glGenBuffers(2)
        self.size = (0, 0)
        self.cache: dict = {}  # compiled built-in programs and the like, by key

    def framebuffer(self, width: int, height: int) -> None:
        """Bind the FBO with an RGBA32F colour and a 24-bit depth buffer of this size."""
        if width > self.max_size or height > self.max_size:
            raise ValueError(f"opengl: a {width}×{height} framebuffer (resolution × supersampling) "
                             f"exceeds this driver's limit of {self.max_size} per side; "
                             "lower the resolution or the supersampling")
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        if self.size != (width, height):
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self.color)
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA32F, width, height)
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self.depth)
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, width, height)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0,
                                         GL.GL_RENDERBUFFER, self.color)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT,
                                         GL.GL_RENDERBUFFER, self.depth)
            status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
            if status != GL.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"opengl: framebuffer incomplete (status {hex(status)})")
            self.size = (width, height)
        GL.glDrawBuffer(GL.GL_COLOR_ATTACHMENT0)
        GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
        GL.glViewport(0, 0, width, height)


_CONTEXT: Context | None = None


def context() -> Context:
    """The process's context, made on first use, and current: made current again
    when another library (VTK's scene view, say) has made its own current since."""
    global _CONTEXT
    if _CONTEXT is None:
        _CONTEXT = Context()
    elif _address(EGL.eglGetCurrentContext()) != _address(_CONTEXT.context):
        if not EGL.eglMakeCurrent(_CONTEXT.display, _CONTEXT.surface, _CONTEXT.surface, _CONTEXT.context):
            raise RuntimeError(f"EGL: eglMakeCurrent failed (error {hex(EGL.eglGetError())})")
    return _CONTEXT


def _address(handle) -> int | None:
    """An EGL handle's value (ctypes pointers compare by identity, not by value)."""
    return ctypes.cast(handle, ctypes.c_void_p).value if handle else None


def context_info() -> dict[str, str]:
    """The driver: ``{"vendor", "renderer", "version"}`` (``lightgap doctor`` prints it)."""
    return dict(context().info)


def _gl_string(name) -> str:
    s = GL.glGetString(name)
    return s.decode() if isinstance(s, bytes) else str(s)


def _egl_display():
    """The default display (Mesa honours EGL_PLATFORM=surfaceless), else Mesa's
    surfaceless platform, else the first EGL device (NVIDIA without X)."""
    tried = []
    for get in (_default_display, _surfaceless_display, _device_display):
        try:
            display = get()
        except Exception as e:  # an entry point this EGL lacks
            tried.append(f"{get.__name__.strip('_')}: {e}")
            continue
        if not display:
            tried.append(f"{get.__name__.strip('_')}: no display")
            continue
        major, minor = EGL.EGLint(), EGL.EGLint()
        if EGL.eglInitialize(display, ctypes.pointer(major), ctypes.pointer(minor)):
            return display
        tried.append(f"{get.__name__.strip('_')}: eglInitialize failed")
    raise RuntimeError("EGL: no usable display (" + "; ".join(tried) + "). "
                       "Headless OpenGL needs Mesa (libegl-mesa0) or a GPU driver with EGL")


def _default_display():
    return EGL.eglGetDisplay(EGL.EGL_DEFAULT_DISPLAY)


def _surfaceless_display():
    from OpenGL.EGL.MESA.platform_surfaceless import EGL_PLATFORM_SURFACELESS_MESA
    from OpenGL.EGL.EXT.platform_base import eglGetPlatformDisplayEXT

    return eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL.EGL_DEFAULT_DISPLAY, None)


def _device_display():
    from OpenGL.EGL.EXT.device_base import egl_get_devices
    from OpenGL.EGL.EXT.platform_base import eglGetPlatformDisplayEXT
    from OpenGL.EGL.EXT.platform_device import EGL_PLATFORM_DEVICE_EXT

    devices = egl_get_devices()
    return eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devices[0], None) if devices else None


def _egl_config(display):
    attrs = [EGL.EGL_SURFACE_TYPE, EGL.EGL_PBUFFER_BIT, EGL.EGL_RENDERABLE_TYPE, EGL.EGL_OPENGL_BIT,
             EGL.EGL_RED_SIZE, 8, EGL.EGL_GREEN_SIZE, 8, EGL.EGL_BLUE_SIZE, 8, EGL.EGL_NONE]
    config, count = EGL.EGLConfig(), EGL.EGLint()
    ok = EGL.eglChooseConfig(display, (EGL.EGLint * len(attrs))(*attrs), ctypes.pointer(config), 1,
                             ctypes.pointer(count))
    if not ok or count.value < 1:
        raise RuntimeError("EGL: no config with desktop OpenGL and pbuffers")
    return config
