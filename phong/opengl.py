"""The `opengl` backend: the scene drawn by real fixed-function OpenGL.

The same `Scene` the software renderer reads, handed to the driver as glLight,
glMaterial, glLightModel, glShadeModel, culling and blending state (OpenGL 2.1
§2.14), on a headless EGL context (Mesa's llvmpipe here, a GPU driver elsewhere).
It is a feature — users see their own driver's result — and the oracle of
`tests/test_conformance.py`.

=====================  ==========================================================
scene                  OpenGL state
=====================  ==========================================================
camera                 GL_PROJECTION = ``camera.clip_from_eye()`` (gluPerspective),
                       GL_MODELVIEW = ``camera.eye_from_world()`` (gluLookAt)
light_model            GL_LIGHT_MODEL_AMBIENT / _LOCAL_VIEWER / _TWO_SIDE /
                       _COLOR_CONTROL
lights[i]              GL_LIGHTi: POSITION and SPOT_DIRECTION set under an identity
                       modelview (``space = "camera"``) or the view (``"world"``)
materials              glMaterial(GL_FRONT, …) and glMaterial(GL_BACK, back material)
shading                glShadeModel(GL_FLAT | GL_SMOOTH), per object
render.cull            glCullFace(GL_BACK | GL_FRONT)
alpha < 1              after the opaque objects, in scene order, depth writes off,
                       glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA)
camera.background      glClearColor(r, g, b, 0)
supersampling n        drawn at n× the resolution, box-filtered down (a regular
                       n×n grid per pixel, as the software renderer samples)
=====================  ==========================================================

What fixed function cannot do is named, never silently approximated: per-pixel
("phong") shading falls back to smooth, the lecture's r·v specular to OpenGL's n·h,
shadow maps to no shadows; each substitution is listed in ``metadata["unsupported"]``
and warned about, or raised as `Unsupported` with ``strict=True``.

The colour buffer is RGBA32F so nothing is quantized to 8 bits, with fragment
colour clamping on (GL_CLAMP_FRAGMENT_COLOR), so every stored value is what an
8-bit window would hold before rounding. GL_CLAMP_VERTEX_COLOR keeps its default
(on): lit colours are clamped per vertex, as OpenGL 2.1 specifies.

Frame layers: ``depth`` (eye-space distance along −z) and ``object`` (scene
index) of what the depth buffer holds after the lit pass — the nearest opaque
surface, or the nearest transparent one where no opaque surface is — 0 and −1
where nothing is seen, from unlit id passes; alpha is their coverage. Under
supersampling, depth is the mean over the covered samples and the object that of
the nearest sample, as in the software renderer.
"""

from __future__ import annotations

import ctypes
import time
import warnings

import numpy as np

from scenes import Frame
from scenes.model import Light, Material, Scene, check_options

from . import glsl
from .egl import GL
from .egl import context as _context
from .egl import context_info
from .lighting import EyeLight

__all__ = ["render", "context_info", "Unsupported", "ShaderError"]

ShaderError = glsl.ShaderError

_SHADE_MODEL = {"flat": GL.GL_FLAT, "smooth": GL.GL_SMOOTH, "phong": GL.GL_SMOOTH}
_CULL_FACE = {"back": GL.GL_BACK, "front": GL.GL_FRONT}
# Object ids are written as red = (index + 1) / _ID_SCALE into the float buffer: exact.
_ID_SCALE = 65536.0


class Unsupported(ValueError):
    """A scene feature fixed-function OpenGL does not have (``render(strict=True)``)."""


# -- the scene as OpenGL state ----------------------------------------------------


def _rgba(rgb, alpha: float = 1.0) -> np.ndarray:
    return np.array([*rgb, alpha], np.float32)


def _column_major(m: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(m, np.float64).T)


def _set_light(i: int, light: Light, eye_from_world: np.ndarray) -> None:
    """glLight for GL_LIGHTi. POSITION and SPOT_DIRECTION are transformed by the
    modelview current when they are set: identity fixes the light to the camera."""
    gl_light = GL.GL_LIGHT0 + i
    GL.glMatrixMode(GL.GL_MODELVIEW)
    GL.glLoadMatrixd(_column_major(np.eye(4) if light.space == "camera" else eye_from_world))
    GL.glLightfv(gl_light, GL.GL_POSITION, np.asarray(light.position, np.float32))
    GL.glLightfv(gl_light, GL.GL_SPOT_DIRECTION, np.asarray(light.spot_direction, np.float32))
    GL.glLightfv(gl_light, GL.GL_AMBIENT, _rgba(light.ambient))
    GL.glLightfv(gl_light, GL.GL_DIFFUSE, _rgba(light.diffuse))
    GL.glLightfv(gl_light, GL.GL_SPECULAR, _rgba(light.specular))
    GL.glLightf(gl_light, GL.GL_SPOT_EXPONENT, light.spot_exponent)
    GL.glLightf(gl_light, GL.GL_SPOT_CUTOFF, light.spot_cutoff)
    kc, kl, kq = light.attenuation
    GL.glLightf(gl_light, GL.GL_CONSTANT_ATTENUATION, kc)
    GL.glLightf(gl_light, GL.GL_LINEAR_ATTENUATION, kl)
    GL.glLightf(gl_light, GL.GL_QUADRATIC_ATTENUATION, kq)
    GL.glEnable(gl_light)


def _set_material(face, m: Material) -> None:
    """glMaterial; the lit colour's alpha is the diffuse alpha (OpenGL 2.1 §2.14.1)."""
    GL.glMaterialfv(face, GL.GL_AMBIENT, _rgba(m.ambient))
    GL.glMaterialfv(face, GL.GL_DIFFUSE, _rgba(m.diffuse, m.alpha))
    GL.glMaterialfv(face, GL.GL_SPECULAR, _rgba(m.specular))
    GL.glMaterialfv(face, GL.GL_EMISSION, _rgba(m.emission))
    GL.glMaterialf(face, GL.GL_SHININESS, m.shininess)


def _set_common_state(scene: Scene, cull: str) -> None:
    """Everything that is not per light or per object. Every call sets all of it:
    the context is shared between renders."""
    GL.glDisable(GL.GL_DITHER)
    GL.glDisable(GL.GL_MULTISAMPLE)
    GL.glDisable(GL.GL_COLOR_MATERIAL)
    GL.glDisable(GL.GL_TEXTURE_2D)
    GL.glDisable(GL.GL_RESCALE_NORMAL)
    GL.glEnable(GL.GL_NORMALIZE)
    GL.glClampColor(GL.GL_CLAMP_VERTEX_COLOR, GL.GL_TRUE)
    GL.glClampColor(GL.GL_CLAMP_FRAGMENT_COLOR, GL.GL_TRUE)
    GL.glPolygonMode(GL.GL_FRONT_AND_BACK, GL.GL_FILL)
    GL.glFrontFace(GL.GL_CCW)
    GL.glEnable(GL.GL_DEPTH_TEST)
    GL.glDepthFunc(GL.GL_LESS)
    GL.glDepthRange(0.0, 1.0)
    GL.glClearDepth(1.0)
    if cull == "none":
        GL.glDisable(GL.GL_CULL_FACE)
    else:
        GL.glEnable(GL.GL_CULL_FACE)
        GL.glCullFace(_CULL_FACE[cull])
    GL.glMatrixMode(GL.GL_PROJECTION)
    GL.glLoadMatrixd(_column_major(scene.camera.clip_from_eye()))


def _set_lighting(scene: Scene) -> None:
    lm = scene.light_model
    GL.glLightModelfv(GL.GL_LIGHT_MODEL_AMBIENT, _rgba(lm.ambient))
    GL.glLightModeli(GL.GL_LIGHT_MODEL_LOCAL_VIEWER, int(lm.local_viewer))
    GL.glLightModeli(GL.GL_LIGHT_MODEL_TWO_SIDE, int(lm.two_side))
    GL.glLightModeli(GL.GL_LIGHT_MODEL_COLOR_CONTROL,
                     GL.GL_SEPARATE_SPECULAR_COLOR if lm.separate_specular else GL.GL_SINGLE_COLOR)
    eye_from_world = scene.camera.eye_from_world()
    for i in range(8):
        GL.glDisable(GL.GL_LIGHT0 + i)
    for i, light in enumerate(scene.lights):
        _set_light(i, light, eye_from_world)
    for i in range(len(scene.lights), 8):  # GL's defaults: a program reads no earlier scene's lights
        _set_light(i, Light(position=(0.0, 0.0, 1.0, 0.0), space="camera", ambient=(0.0, 0.0, 0.0),
                            diffuse=(1.0, 1.0, 1.0) if i == 0 else (0.0, 0.0, 0.0),
                            specular=(1.0, 1.0, 1.0) if i == 0 else (0.0, 0.0, 0.0)), eye_from_world)
        GL.glDisable(GL.GL_LIGHT0 + i)
    GL.glMatrixMode(GL.GL_MODELVIEW)
    GL.glLoadMatrixd(_column_major(eye_from_world))  # geometry is in world space


# -- drawing ----------------------------------------------------------------------------


def _upload(geom) -> list[tuple[int, int]]:
    ctx = _context()
    return upload(geom, ctx.vbo, ctx.ibo, GL.GL_STREAM_DRAW)


def upload(geom, vbo, ibo, usage) -> list[tuple[int, int]]:
    """Every vertex and index of the scene into one VBO and one IBO (`usage`: the backend
    re-uploads each frame, GL_STREAM_DRAW; the benchmark's baseline once, GL_STATIC_DRAW),
    the vertex and normal arrays pointed at them; returns (first index, index count) of
    each mesh, in scene order."""
    vertices = np.ascontiguousarray(np.hstack([geom.positions, geom.normals]), np.float32)
    indices = np.ascontiguousarray(geom.faces, np.uint32)
    GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
    GL.glBufferData(GL.GL_ARRAY_BUFFER, vertices.nbytes, vertices, usage)
    GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, ibo)
    GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, indices.nbytes, indices, usage)
    stride = 6 * 4
    GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
    GL.glVertexPointer(3, GL.GL_FLOAT, stride, ctypes.c_void_p(0))
    GL.glEnableClientState(GL.GL_NORMAL_ARRAY)
    GL.glNormalPointer(GL.GL_FLOAT, stride, ctypes.c_void_p(12))
    ranges, first = [], 0
    for mesh in geom.meshes:
        ranges.append((first, 3 * len(mesh.faces)))
        first += 3 * len(mesh.faces)
    return ranges


def _draw(first: int, count: int) -> None:
    GL.glDrawElements(GL.GL_TRIANGLES, count, GL.GL_UNSIGNED_INT, ctypes.c_void_p(4 * first))


def _opaque_and_transparent(geom, two_side: bool) -> tuple[list, list]:
    """The meshes drawn first, and those blended after them (in scene order)."""
    blended = [m.material.transparent or (two_side and m.back_material.transparent) for m in geom.meshes]
    return ([m for m, b in zip(geom.meshes, blended) if not b],
            [m for m, b in zip(geom.meshes, blended) if b])


def _lit_pass(scene: Scene, geom, ranges, shadings: list[str], programs: list) -> None:
    """The image: opaque objects, then transparent ones in scene order, blended
    C = α·C_src + (1−α)·C_dst with depth writes off. Each object is drawn by its
    program (`programs[i]`, None: fixed function)."""
    bg = scene.camera.background
    GL.glClearColor(bg[0], bg[1], bg[2], 0.0)
    GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
    GL.glEnable(GL.GL_LIGHTING)
    _set_lighting(scene)
    opaque, transparent = _opaque_and_transparent(geom, scene.light_model.two_side)
    GL.glDisable(GL.GL_BLEND)
    GL.glDepthMask(GL.GL_TRUE)
    for group, blended in ((opaque, False), (transparent, True)):
        if blended:
            GL.glEnable(GL.GL_BLEND)
            GL.glBlendFunc(GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA)
            GL.glDepthMask(GL.GL_FALSE)
        for mesh in group:
            prog = programs[mesh.index]
            GL.glUseProgram(prog.id if prog is not None else 0)
            GL.glShadeModel(_SHADE_MODEL[shadings[mesh.index]])
            _set_material(GL.GL_FRONT, mesh.material)
            _set_material(GL.GL_BACK, mesh.back_material)
            if prog is not None and prog.user:
                glsl.set_user_material(prog, mesh.material, mesh.back_material)
            _draw(*ranges[mesh.index])
    GL.glUseProgram(0)
    GL.glDisable(GL.GL_BLEND)
    GL.glDepthMask(GL.GL_TRUE)


def _id_pass(meshes, ranges) -> None:
    """Unlit, opaque, in id colours: the nearest of `meshes` at each sample (its
    object index and depth), rasterized exactly as the lit pass (same vertices,
    same culling)."""
    GL.glClearColor(0.0, 0.0, 0.0, 0.0)
    GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
    GL.glDisable(GL.GL_LIGHTING)
    GL.glDisable(GL.GL_BLEND)
    GL.glDepthMask(GL.GL_TRUE)
    GL.glShadeModel(GL.GL_FLAT)
    for mesh in meshes:
        GL.glColor4f((mesh.index + 1) / _ID_SCALE, 0.0, 0.0, 1.0)
        _draw(*ranges[mesh.index])


def _ids_and_depth(meshes, ranges, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(object index, window depth) per sample, −1 / 1 where none of `meshes` is."""
    _id_pass(meshes, ranges)
    ids = np.rint(_read(width, height, GL.GL_RGBA, 4)[..., 0] * _ID_SCALE).astype(np.int64) - 1
    return ids, _read(width, height, GL.GL_DEPTH_COMPONENT, 1)[..., 0]


def _read(width: int, height: int, fmt, channels: int) -> np.ndarray:
    """glReadPixels, flipped so row 0 is the top row."""
    GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
    data = GL.glReadPixels(0, 0, width, height, fmt, GL.GL_FLOAT)
    a = np.frombuffer(data, np.float32) if isinstance(data, bytes) else np.asarray(data, np.float32)
    return a.reshape(height, width, channels)[::-1].copy()


def _eye_distance(depth01: np.ndarray, near: float, far: float) -> np.ndarray:
    """Window depth in [0, 1] → eye-space distance along −z (gluPerspective)."""
    z_ndc = 2.0 * depth01.astype(np.float64) - 1.0
    return 2.0 * far * near / ((far + near) - z_ndc * (far - near))


def _box(a: np.ndarray, n: int) -> np.ndarray:
    """Mean over each n×n block (the pixel's regular grid of samples)."""
    if n == 1:
        return a
    h, w = a.shape[0] // n, a.shape[1] // n
    return a.reshape(h, n, w, n, *a.shape[2:]).mean(axis=(1, 3))


def _nearest_sample(values: np.ndarray, depth: np.ndarray, n: int) -> np.ndarray:
    """Per pixel, the value of its nearest sample (the pixel's object under supersampling)."""
    if n == 1:
        return values
    h, w = values.shape[0] // n, values.shape[1] // n
    blocks = lambda a: a.reshape(h, n, w, n).transpose(0, 2, 1, 3).reshape(h, w, n * n)  # noqa: E731
    nearest = np.argmin(blocks(depth), axis=2)
    return np.take_along_axis(blocks(values), nearest[..., None], axis=2)[..., 0]


# -- render ---------------------------------------------------------------------------


def render(scene: Scene, *, shading: str | None = None, supersampling: int | None = None,
           cull: str | None = None, shadows: str | None = None, shader=None, strict: bool = False) -> Frame:
    """Render `scene` with the driver's OpenGL: fixed function where it can, the
    built-in GLSL programs (`phong.glsl`) where it cannot, or the user's program.

    Parameters
    ----------
    scene : the scene; its `[render]` table gives the defaults of the options below.
    shading : "flat" | "smooth" | "phong" for every object (default: each object's
        own). Flat and smooth are fixed function; "phong" (per-pixel) is the built-in
        per-pixel program.
    supersampling : n, for n×n samples per pixel, box-filtered.
    cull : "none" | "back" | "front".
    shadows : "none" | "map": shadow maps rendered by OpenGL and tested in the
        built-in programs (flat and smooth objects then drawn by the vertex-lit one).
    shader : (vertex path, fragment path) of a GLSL program drawing every object
        instead (default: the scene's ``[render] shader``; False: none, whatever the
        scene names); `ShaderError` when it does not compile or link, or writes no colour.
    strict : raise `Unsupported` instead of substituting for what cannot be drawn.

    Returns
    -------
    Frame with linear RGBA in [0, 1] (A = coverage), layers ``depth`` (eye-space
    distance, 0 for the background) and ``object`` (index, −1 for the background),
    metadata ``renderer="opengl"``, ``gl_vendor``, ``gl_renderer``, ``gl_version``,
    ``programs`` (per object: what drew it), ``time_s``, ``unsupported`` (list of
    substitutions made), and for a user program ``shader``, ``nonfinite_pixels``
    and ``layers_not_given``.
    """
    from scenes import budget, geometry

    t0 = time.perf_counter()
    check_options(shading=shading, supersampling=supersampling, cull=cull, shadows=shadows)
    n = scene.render.supersampling if supersampling is None else int(supersampling)
    cull = scene.render.cull if cull is None else cull
    shadows = scene.render.shadows if shadows is None else shadows
    if shader is None and scene.render.shader is not None:
        shader = (scene.render.shader.vertex, scene.render.shader.fragment)
    shader = shader or None  # False: fixed function and the built-ins, whatever the scene names

    unsupported: list[str] = []
    shadings = [shading or scene.shading_of(obj) for obj in scene.objects]
    if shader is not None and shadows == "map":
        unsupported.append("shadows: a user program does its own lighting and is given no shadow maps; "
                           "drawn without shadows")
        shadows = "none"
    if unsupported:
        if strict:
            raise Unsupported("opengl: " + "; ".join(unsupported))
        warnings.warn("opengl: " + "; ".join(unsupported), RuntimeWarning, stacklevel=2)

    ctx = _context()
    budget.check(scene, "opengl", supersampling=n, shadows=shadows, max_size=ctx.max_size)  # before any allocation
    geom = geometry.build(scene)
    width, height = scene.camera.width * n, scene.camera.height * n
    ranges = _upload(geom)
    use_maps = shadows == "map" and bool(scene.lights)
    programs, drawn_by = _programs(scene, shadings, use_maps, shader)
    maps = None
    if use_maps:
        casters = [m for m in geom.meshes if scene.objects[m.index].cast_shadows]
        maps = glsl.shadow_maps(scene, geom, lambda mesh: _draw(*ranges[mesh.index]), casters)
    with budget.driver_refusal(scene, f"a {width}×{height} RGBA32F framebuffer ({width * height * 20 / 1e9:.2g} GB)"):
        ctx.framebuffer(width, height)
    _set_common_state(scene, cull)
    for prog in {id(p): p for p in programs if p is not None}.values():
        if prog.user:
            glsl.set_user_scene(prog, scene, [EyeLight.of(li, scene.camera.eye_from_world()) for li in scene.lights])
        else:
            glsl.set_builtin_uniforms(prog, scene, maps)
    enabled = glsl.attributes_on(programs[0], 6 * 4) if shader is not None else []
    if maps is not None:
        glsl.bind_maps(maps)

    nonfinite = None
    if shader is not None:  # what the program writes, before clamping: NaN or ±inf anywhere?
        GL.glClampColor(GL.GL_CLAMP_FRAGMENT_COLOR, GL.GL_FALSE)
        _lit_pass(scene, geom, ranges, shadings, programs)
        raw = _read(width, height, GL.GL_RGBA, 4)
        nonfinite = int((~np.isfinite(raw[..., :3]).all(axis=2)).sum())
        GL.glClampColor(GL.GL_CLAMP_FRAGMENT_COLOR, GL.GL_TRUE)
    _lit_pass(scene, geom, ranges, shadings, programs)
    rgba = _read(width, height, GL.GL_RGBA, 4)
    for loc in enabled:
        GL.glDisableVertexAttribArray(loc)
    if maps is not None:
        glsl.delete_maps(maps)
    # The layers name what the depth buffer holds after the lit pass: the nearest
    # opaque surface; where there is none, the nearest transparent one.
    opaque, transparent = _opaque_and_transparent(geom, scene.light_model.two_side)
    ids, depth01 = _ids_and_depth(opaque, ranges, width, height)
    if transparent:
        ids_t, depth01_t = _ids_and_depth(transparent, ranges, width, height)
        behind = ids < 0
        ids, depth01 = np.where(behind, ids_t, ids), np.where(behind, depth01_t, depth01)
    err = GL.glGetError()
    if err != GL.GL_NO_ERROR:
        raise RuntimeError(f"opengl: GL error {hex(err)} while rendering {scene.name!r}")

    covered = ids >= 0
    cam = scene.camera
    depth = np.where(covered, _eye_distance(depth01, cam.near, cam.far), 0.0)
    metadata = {
        "renderer": "opengl",
        "gl_vendor": ctx.info["vendor"],
        "gl_renderer": ctx.info["renderer"],
        "gl_version": ctx.info["version"],
        "shading": shadings,
        "programs": drawn_by,
        "supersampling": n,
        "cull": cull,
        "shadows": "map" if use_maps else "none",
        "unsupported": unsupported,
        "triangles": int(geom.triangle_count),
        "resolution": [cam.width, cam.height],
    }
    if shader is not None:
        metadata.update(shader=[str(shader[0]), str(shader[1])], nonfinite_pixels=nonfinite,
                        layers_not_given=list(USER_LAYERS_NOT_GIVEN))
        bad = ~np.isfinite(rgba[..., :3]).all(axis=2)
        if nonfinite:
            warnings.warn(f"opengl: the program {programs[0].name} writes NaN or infinity on {nonfinite} "
                          f"of {width * height} pixels (drawn black there)", RuntimeWarning, stacklevel=2)
        rgba[..., :3] = np.where(bad[..., None], 0.0, rgba[..., :3])
    rgba[..., 3] = covered
    metadata["time_s"] = time.perf_counter() - t0
    return Frame(
        rgba=_box(rgba, n),
        layers={
            "depth": _box(depth, n) / np.maximum(_box(covered.astype(np.float64), n), 1e-12),
            "object": _nearest_sample(ids, np.where(covered, depth, np.inf), n).astype(np.float32),
        },
        metadata=metadata,
    )


# What a frame drawn by a user program lacks against phong's: its terms and normal
# are the program's own business; said in the metadata, never made up.
USER_LAYERS_NOT_GIVEN = ("emission", "ambient", "diffuse", "specular", "normal")


def _programs(scene: Scene, shadings: list[str], shadows: bool, shader) -> tuple[list, list[str]]:
    """Per object the program that draws it (None: fixed function) and its name."""
    if shader is not None:
        prog = glsl.user_program(*shader)
        return [prog] * len(scene.objects), [f"user {prog.name}"] * len(scene.objects)
    lm = scene.light_model
    programs, names = [], []
    for s in shadings:
        vertex_lit = s != "phong" and (shadows or lm.specular == "phong")
        if s != "phong" and not vertex_lit:
            programs.append(None)
            names.append(f"fixed function ({s})")
            continue
        cfg = glsl.Config(kind="perpixel" if s == "phong" else "vertexlit", lights=len(scene.lights),
                          local_viewer=lm.local_viewer, two_side=lm.two_side,
                          separate_specular=lm.separate_specular, specular_phong=lm.specular == "phong",
                          shadows=shadows, interp="flat" if s == "flat" else "smooth")
        programs.append(glsl.builtin(cfg))
        names.append(f"built-in {cfg.kind}" + ("" if s == "phong" else f" ({s})") + (" + shadow maps" if shadows else ""))
    return programs, names
