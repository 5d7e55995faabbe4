"""GLSL programs for the `opengl` backend: the built-in ones that give every mode of
the local model a real-OpenGL oracle, the user's own, and shadow maps in OpenGL.

=================  ==============================================================
program            draws
=================  ==============================================================
built-in perpixel  ``shading = "phong"``: the whole §2.14 equation per fragment
                   (phong/shaders/perpixel.*, lighting.glsl), shadow-mapped or not
built-in vertexlit flat or smooth objects fixed function cannot draw: with shadow
                   maps (the per-light multipass, masked per fragment) or with
                   Phong's r·v specular (phong/shaders/vertexlit.*)
depth              a shadow map's depth pass, bias and slope bias as phong's
user               ``--shader VERT FRAG`` / ``[render] shader``: every object
=================  ==============================================================

Every program reads the fixed-function state `phong.opengl` sets with glLight,
glMaterial, glLightModel and the matrix stacks — the same calls the fixed-function
path makes — so a program sees exactly what fixed function sees. Core-style
programs (``#version 330`` and later without ``compatibility``) get the same state
as the ``lightgap_*`` uniforms and attributes listed in `USER_UNIFORMS` and
`USER_ATTRIBUTES` (docs/shaders.md).

A program that does not compile or link is the user's bug: `ShaderError` (a
`scenes.SceneError`, so the command line exits 2) with one ``FILE:LINE: text`` line
per message of the driver's info log, both stages' logs, a link error named so.
"""

from __future__ import annotations

import ctypes
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenes.errors import SceneError

from . import shadowmap
from .egl import GL, context
from .lighting import cos_threshold

SHADER_DIR = Path(__file__).parent / "shaders"
BUILTIN_VERSION = "#version 130"  # compatibility: gl_LightSource, … and texelFetch, flat

# Core-style programs: attributes (world space, as the scene's geometry) …
USER_ATTRIBUTES = {"lightgap_position": 0, "lightgap_normal": 12}  # name → byte offset in a vertex
# … and uniforms, each what the fixed-function state holds (eye space where glLight is).
USER_UNIFORMS = (
    "lightgap_model_view", "lightgap_projection", "lightgap_model_view_projection", "lightgap_normal_matrix",
    "lightgap_light_count", "lightgap_light_position", "lightgap_light_ambient", "lightgap_light_diffuse",
    "lightgap_light_specular", "lightgap_light_spot_direction", "lightgap_light_spot_exponent",
    "lightgap_light_spot_cutoff", "lightgap_light_spot_cos_cutoff", "lightgap_light_attenuation",
    "lightgap_scene_ambient", "lightgap_local_viewer", "lightgap_two_side", "lightgap_separate_specular",
    "lightgap_front_ambient", "lightgap_front_diffuse", "lightgap_front_specular", "lightgap_front_emission",
    "lightgap_front_shininess", "lightgap_back_ambient", "lightgap_back_diffuse", "lightgap_back_specular",
    "lightgap_back_emission", "lightgap_back_shininess",
)


class ShaderError(SceneError):
    """A GLSL program that cannot be used: one ``FILE:LINE: text`` line per message."""

    def __init__(self, lines: list[str]):
        self.lines = list(lines)
        super().__init__("; ".join(self.lines))

    def message(self) -> str:
        return "\n".join(self.lines)


# -- info logs --------------------------------------------------------------------

# Mesa "0:5(31): error: …", Intel/AMD "ERROR: 0:5: …", NVIDIA "0(5) : error C0000: …".
_LOG_FORMS = (
    re.compile(r"^\s*(?:(ERROR|WARNING):\s*)?\d+:(\d+)(?:\(\d+\))?\s*:\s*(.*)$"),
    re.compile(r"^\s*()\d+\((\d+)\)\s*:\s*(.*)$"),
)


def info_lines(log: str, name: str) -> list[str]:
    """The driver's info log of one stage as ``name:LINE: text`` lines (``name: text``
    for a message without a line; continuation lines joined to their message)."""
    out: list[str] = []
    for raw in log.splitlines():
        if not raw.strip():
            continue
        for form in _LOG_FORMS:
            m = form.match(raw)
            if m:
                kind, line, text = m.groups()
                if kind and not text.lower().startswith(kind.lower()):
                    text = f"{kind.lower()}: {text}"
                out.append(f"{name}:{line}: {text.strip()}")
                break
        else:
            if out and raw[:1].isspace():
                out[-1] += " " + raw.strip()
            else:
                out.append(f"{name}: {raw.strip()}")
    return out


def _link_lines(log: str) -> list[str]:
    """A link log's messages, each once (Mesa repeats them, each after a "."),
    without the "error: " that "link error" already says."""
    out: list[str] = []
    for raw in log.splitlines():
        text = re.sub(r"^(error|ERROR):\s*", "", raw.strip().lstrip(".").strip())
        if text and text not in out:
            out.append(text)
    return out


def _text(log) -> str:
    return log.decode(errors="replace") if isinstance(log, bytes) else str(log or "")


# -- programs ----------------------------------------------------------------------


@dataclass
class Program:
    """A linked program and its uniform locations (looked up once)."""

    id: int
    name: str
    user: bool = False  # the user's pair (gets the lightgap_* uniforms)
    _locations: dict = field(default_factory=dict)

    def location(self, name: str) -> int:
        if name not in self._locations:
            self._locations[name] = GL.glGetUniformLocation(self.id, name)
        return self._locations[name]

    def has(self, name: str) -> bool:
        return self.location(name) >= 0

    def set(self, name: str, value, kind: str = "f", *, scalars: bool = False) -> None:
        """glUniform of a float/int scalar or vector, an array of vectors (rows) or,
        with `scalars`, of scalars, or matrices (kind "m", row-major in, column-major
        to GL); names the program does not use are skipped."""
        loc = self.location(name)
        if loc < 0:
            return
        a = np.asarray(value, np.float32 if kind in "fm" else np.int32)
        if kind == "m":
            n = a.shape[-1]
            fn = {3: GL.glUniformMatrix3fv, 4: GL.glUniformMatrix4fv}[n]
            fn(loc, a.size // (n * n), GL.GL_TRUE, np.ascontiguousarray(a.reshape(-1)))
            return
        width = 1 if a.ndim == 0 or scalars else a.shape[-1]
        count = a.size // width
        fns = {"f": (GL.glUniform1fv, GL.glUniform2fv, GL.glUniform3fv, GL.glUniform4fv),
               "i": (GL.glUniform1iv, GL.glUniform2iv, GL.glUniform3iv, GL.glUniform4iv)}[kind]
        fns[width - 1](loc, count, np.ascontiguousarray(a.reshape(-1)))


def link(stages: list[tuple[object, str, str]], *, attributes: dict[str, int] | None = None) -> Program:
    """Compile and link (GL stage, source, name shown in messages) pairs; raise
    `ShaderError` with every stage's messages, or the link log, when they fail.
    Warnings of a program that builds are warned about, each as FILE:LINE: text."""
    shaders, errors, notes = [], [], []
    for stage, source, name in stages:
        sh = GL.glCreateShader(stage)
        shaders.append(sh)
        GL.glShaderSource(sh, source)
        GL.glCompileShader(sh)
        lines = info_lines(_text(GL.glGetShaderInfoLog(sh)), name)
        if GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS) != GL.GL_TRUE:
            errors += [ln for ln in lines if "warning" not in ln.split(":", 2)[-1][:12].lower()] or \
                [f"{name}: does not compile (the driver gave no message)"]
        else:
            notes += lines
    names = " + ".join(name for _, _, name in stages)
    if errors:
        for sh in shaders:
            GL.glDeleteShader(sh)
        raise ShaderError(errors)
    prog = GL.glCreateProgram()
    for sh in shaders:
        GL.glAttachShader(prog, sh)
    for attr, loc in (attributes or {}).items():
        GL.glBindAttribLocation(prog, loc, attr)
    GL.glLinkProgram(prog)
    for sh in shaders:
        GL.glDetachShader(prog, sh)
        GL.glDeleteShader(sh)
    log = _text(GL.glGetProgramInfoLog(prog))
    if GL.glGetProgramiv(prog, GL.GL_LINK_STATUS) != GL.GL_TRUE:
        GL.glDeleteProgram(prog)
        raise ShaderError([f"{names}: link error: {ln}" for ln in _link_lines(log)]
                          or [f"{names}: link error: (the driver gave no message)"])
    notes += [f"{names}: link: {ln}" for ln in _link_lines(log)]
    if notes:
        warnings.warn("GLSL: " + "; ".join(notes), RuntimeWarning, stacklevel=3)
    return Program(prog, names)


# -- the built-in programs ---------------------------------------------------------------


def _read(name: str) -> str:
    return (SHADER_DIR / name).read_text()


@dataclass(frozen=True)
class Config:
    """What a built-in program is compiled for (one program per distinct Config)."""

    kind: str  # "perpixel" | "vertexlit"
    lights: int
    local_viewer: bool
    two_side: bool
    separate_specular: bool
    specular_phong: bool
    shadows: bool
    interp: str = "smooth"  # vertexlit: "flat" | "smooth"

    def header(self) -> str:
        defines = {"LG_LIGHTS": self.lights, "LG_VIEWS": max(6 * self.lights, 1),
                   "LG_COLORS": self.lights + 1, "LG_LOCAL_VIEWER": int(self.local_viewer),
                   "LG_TWO_SIDE": int(self.two_side), "LG_SEPARATE_SPECULAR": int(self.separate_specular),
                   "LG_SPECULAR_PHONG": int(self.specular_phong), "LG_SHADOWS": int(self.shadows),
                   "LG_INTERP": self.interp}
        return BUILTIN_VERSION + "\n" + "".join(f"#define {k} {v}\n" for k, v in defines.items())


def _light_blocks(cfg: Config) -> str:
    """The fragment stage's per-light lines (samplers cannot be indexed by a loop
    variable in GLSL 1.30, so each light is written out)."""
    out = []
    for i in range(cfg.lights):
        lit = f"lg_shadow(lg_map_{i}, {i}, lg_p_world)" if cfg.shadows else "1.0"
        if cfg.kind == "perpixel":
            out.append(f"lg_light({i}, lg_p_eye, n, v, m, a_i, d_i, s_i); lit = {lit}; "
                       "ambient += a_i; diffuse += lit * d_i; specular += lit * s_i;")
        elif cfg.shadows:
            out.append(f"color += {lit} * lg_color({i + 1});")
    return "\n    ".join(out)


def builtin(cfg: Config) -> Program:
    """The built-in program of `cfg`, compiled once per process."""
    cache = context().cache
    key = ("builtin", cfg)
    if key not in cache:
        head = cfg.header() + _read("lighting.glsl")
        frag_head = head
        if cfg.shadows and cfg.lights:
            frag_head += "".join(f"uniform sampler2DArray lg_map_{i};\n" for i in range(cfg.lights))
            frag_head += _read("shadow.glsl")
        frag = _read(f"{cfg.kind}.frag").replace("// @LIGHTS@", _light_blocks(cfg))
        cache[key] = link([(GL.GL_VERTEX_SHADER, head + _read(f"{cfg.kind}.vert"), f"{cfg.kind}.vert"),
                           (GL.GL_FRAGMENT_SHADER, frag_head + frag, f"{cfg.kind}.frag")])
    return cache[key]


def set_builtin_uniforms(prog: Program, scene, maps: "list[LightMap] | None") -> None:
    """What a built-in program reads beyond the fixed-function state."""
    GL.glUseProgram(prog.id)
    cos = [float(cos_threshold(li.spot_cutoff)) if li.spot_cutoff != 180.0 else -2.0 for li in scene.lights]
    prog.set("lg_spot_cos", (cos + [-2.0] * 8)[:8], scalars=True)
    if maps is None or not scene.lights:
        return
    r = scene.render
    n = len(scene.lights)
    kinds, origins = np.zeros(n, np.int32), np.zeros((n, 3), np.float32)
    mats, frusta = np.tile(np.eye(4, dtype=np.float32), (6 * n, 1, 1)), np.ones((6 * n, 4), np.float32)
    for i, lm in enumerate(maps):
        prog.set(f"lg_map_{i}", i, "i")
        if lm is None:
            continue
        kinds[i] = 3 if lm.cube_origin is not None else (2 if lm.views[0].ortho else 1)
        if lm.cube_origin is not None:
            origins[i] = lm.cube_origin
        for k, view in enumerate(lm.views):
            mats[6 * i + k] = view.light_from_world
            frusta[6 * i + k] = (*view.half, view.near, view.far)
    prog.set("lg_shadow_kind", kinds, "i", scalars=True)
    prog.set("lg_cube_origin", origins)
    prog.set("lg_view_from_world", mats, "m")
    prog.set("lg_view_frustum", frusta)
    prog.set("lg_shadow_size", int(r.shadow_map_size), "i")
    prog.set("lg_pcf", int(r.shadow_pcf), "i")


# -- shadow maps -------------------------------------------------------------------------


@dataclass
class LightMap:
    """One light's shadow map in OpenGL: a depth texture array of one layer (one
    view) or six (the cube), laid out by `phong.shadowmap.build`."""

    texture: int
    views: list
    cube_origin: np.ndarray | None


def _projection(view) -> np.ndarray:
    """glOrtho / glFrustum of a `shadowmap.View` (row-major)."""
    (hx, hy), n, f = view.half, view.near, view.far
    if view.ortho:
        return np.array([[1 / hx, 0, 0, 0], [0, 1 / hy, 0, 0],
                         [0, 0, -2 / (f - n), -(f + n) / (f - n)], [0, 0, 0, 1]])
    return np.array([[1 / hx, 0, 0, 0], [0, 1 / hy, 0, 0],
                     [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)], [0, 0, -1, 0]])


def shadow_maps(scene, geom, draw, casters: list) -> list[LightMap | None]:
    """Render every light's shadow map from `casters` (meshes; `draw(mesh)` draws one),
    with phong's layout, bias and slope bias. The caller deletes the textures
    (`delete_maps`) and rebinds its framebuffer afterwards."""
    ctx = context()
    key = "depth"
    if key not in ctx.cache:
        ctx.cache[key] = link([(GL.GL_VERTEX_SHADER, BUILTIN_VERSION + "\n" + _read("depth.vert"), "depth.vert"),
                               (GL.GL_FRAGMENT_SHADER, BUILTIN_VERSION + "\n" + _read("depth.frag"), "depth.frag")])
        ctx.cache["shadow_fbo"] = GL.glGenFramebuffers(1)
    prog = ctx.cache[key]
    r = scene.render
    S = int(r.shadow_map_size)
    V = scene.camera.eye_from_world()
    out: list[LightMap | None] = []
    GL.glUseProgram(prog.id)
    prog.set("lg_bias", r.shadow_bias)
    prog.set("lg_slope_bias", r.shadow_slope_bias)
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, ctx.cache["shadow_fbo"])
    GL.glDrawBuffer(GL.GL_NONE)
    GL.glReadBuffer(GL.GL_NONE)
    GL.glViewport(0, 0, S, S)
    GL.glDisable(GL.GL_CULL_FACE)
    GL.glDisable(GL.GL_BLEND)
    GL.glEnable(GL.GL_DEPTH_TEST)
    GL.glDepthFunc(GL.GL_LESS)
    GL.glDepthMask(GL.GL_TRUE)
    for light in scene.lights:
        world_from = np.eye(4) if light.space == "world" else np.linalg.inv(V)
        # `build` lays the views out (depth=False: it renders nothing and reads no casters)
        sm = shadowmap.build(light, world_from, casters or None, geom.bounds(), r, geom.positions, geom.faces,
                             depth=False)
        if sm is None:
            out.append(None)
            continue
        tex = GL.glGenTextures(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D_ARRAY, tex)
        GL.glTexImage3D(GL.GL_TEXTURE_2D_ARRAY, 0, GL.GL_DEPTH_COMPONENT32F, S, S, len(sm.views), 0,
                        GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, None)
        for pname, value in ((GL.GL_TEXTURE_MIN_FILTER, GL.GL_NEAREST), (GL.GL_TEXTURE_MAG_FILTER, GL.GL_NEAREST),
                             (GL.GL_TEXTURE_MAX_LEVEL, 0), (GL.GL_TEXTURE_COMPARE_MODE, GL.GL_NONE)):
            GL.glTexParameteri(GL.GL_TEXTURE_2D_ARRAY, pname, value)
        for layer, view in enumerate(sm.views):
            GL.glFramebufferTextureLayer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, tex, 0, layer)
            status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
            if status != GL.GL_FRAMEBUFFER_COMPLETE:
                raise RuntimeError(f"opengl: shadow-map framebuffer incomplete (status {hex(status)})")
            GL.glClearDepth(1.0)
            GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
            GL.glMatrixMode(GL.GL_PROJECTION)
            GL.glLoadMatrixd(np.ascontiguousarray(_projection(view).T))
            GL.glMatrixMode(GL.GL_MODELVIEW)
            GL.glLoadMatrixd(np.ascontiguousarray(np.asarray(view.light_from_world, np.float64).T))
            for mesh in casters:
                draw(mesh)
        out.append(LightMap(tex, sm.views, sm.cube_origin))
    GL.glUseProgram(0)
    return out


def bind_maps(maps: list[LightMap | None]) -> None:
    """Each light's map on texture unit i (the programs' lg_map_i)."""
    for i, lm in enumerate(maps):
        GL.glActiveTexture(GL.GL_TEXTURE0 + i)
        GL.glBindTexture(GL.GL_TEXTURE_2D_ARRAY, lm.texture if lm is not None else 0)
    GL.glActiveTexture(GL.GL_TEXTURE0)


def delete_maps(maps: list[LightMap | None]) -> None:
    bind_maps([None] * len(maps))
    textures = [lm.texture for lm in maps if lm is not None]
    if textures:
        GL.glDeleteTextures(textures)


# -- user programs ----------------------------------------------------------------------


def user_program(vertex: Path, fragment: Path) -> Program:
    """The user's pair, compiled and linked as written (nothing is prepended, so the
    driver's line numbers are the file's). Raises `ShaderError`."""
    sources = []
    for stage, path in ((GL.GL_VERTEX_SHADER, vertex), (GL.GL_FRAGMENT_SHADER, fragment)):
        path = Path(path)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise ShaderError([f"{path}: cannot be read ({e.strerror or e})"]) from None
        sources.append((stage, text, str(path)))
    prog = link(sources)
    prog.user = True
    if not _writes_colour(prog, sources[1][1]):
        GL.glDeleteProgram(prog.id)
        raise ShaderError([f"{fragment}: the fragment shader writes no colour (no gl_FragColor, "
                           "gl_FragData or out variable)"])
    return prog


def _writes_colour(prog: Program, fragment_source: str) -> bool:
    """The linked program has a fragment output (GL 4.3 program interface), or a
    GLSL ≤ 1.20 fragment shader names gl_FragColor / gl_FragData."""
    try:
        count = GL.glGetProgramInterfaceiv(prog.id, GL.GL_PROGRAM_OUTPUT, GL.GL_ACTIVE_RESOURCES)
        if int(np.ravel(count)[0]) > 0:
            return True
    except Exception:  # a driver before GL 4.3: read the source
        pass
    code = re.sub(r"//[^\n]*|/\*.*?\*/", "", fragment_source, flags=re.S)
    return bool(re.search(r"\bgl_Frag(Color|Data)\b", code))


def attributes_on(prog: Program, stride: int) -> list[int]:
    """Point the program's lightgap_* attributes at the vertex buffer; returns the
    locations enabled (to disable after the draw)."""
    on = []
    for name, offset in USER_ATTRIBUTES.items():
        loc = GL.glGetAttribLocation(prog.id, name)
        if loc >= 0:
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, 3, GL.GL_FLOAT, GL.GL_FALSE, stride, ctypes.c_void_p(offset))
            on.append(loc)
    return on


def set_user_scene(prog: Program, scene, eye_lights) -> None:
    """The lightgap_* uniforms that do not change between objects (core-style
    programs' copy of the fixed-function state; eye space as glLight stores it)."""
    GL.glUseProgram(prog.id)
    V = scene.camera.eye_from_world()
    P = scene.camera.clip_from_eye()
    prog.set("lightgap_model_view", V, "m")
    prog.set("lightgap_projection", P, "m")
    prog.set("lightgap_model_view_projection", P @ V, "m")
    prog.set("lightgap_normal_matrix", np.linalg.inv(V[:3, :3]).T, "m")
    lm = scene.light_model
    n = len(eye_lights)
    prog.set("lightgap_light_count", n, "i")
    prog.set("lightgap_scene_ambient", (*lm.ambient, 1.0))
    prog.set("lightgap_local_viewer", int(lm.local_viewer), "i")
    prog.set("lightgap_two_side", int(lm.two_side), "i")
    prog.set("lightgap_separate_specular", int(lm.separate_specular), "i")
    if not n:
        return
    prog.set("lightgap_light_position", [e.position for e in eye_lights])
    prog.set("lightgap_light_ambient", [(*e.ambient, 1.0) for e in eye_lights])
    prog.set("lightgap_light_diffuse", [(*e.diffuse, 1.0) for e in eye_lights])
    prog.set("lightgap_light_specular", [(*e.specular, 1.0) for e in eye_lights])
    prog.set("lightgap_light_spot_direction", [e.spot_direction for e in eye_lights])
    prog.set("lightgap_light_spot_exponent", [e.spot_exponent for e in eye_lights], scalars=True)
    prog.set("lightgap_light_spot_cutoff", [e.spot_cutoff for e in eye_lights], scalars=True)
    prog.set("lightgap_light_spot_cos_cutoff", [np.cos(np.radians(e.spot_cutoff)) for e in eye_lights], scalars=True)
    prog.set("lightgap_light_attenuation", [e.attenuation for e in eye_lights])


def set_user_material(prog: Program, front, back) -> None:
    """The lightgap_front_* / lightgap_back_* uniforms of one object."""
    for side, m in (("front", front), ("back", back)):
        prog.set(f"lightgap_{side}_ambient", (*m.ambient, 1.0))
        prog.set(f"lightgap_{side}_diffuse", (*m.diffuse, m.alpha))
        prog.set(f"lightgap_{side}_specular", (*m.specular, 1.0))
        prog.set(f"lightgap_{side}_emission", (*m.emission, 1.0))
        prog.set(f"lightgap_{side}_shininess", m.shininess)
