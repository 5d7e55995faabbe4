"""Speed and memory of the local model against fixed-function OpenGL at its best.

    .venv/bin/python benchmarks/bench_phong.py            # the full table
    .venv/bin/python benchmarks/bench_phong.py --quick    # 1k and 100k triangles at 512² only

The baseline is not `phong.opengl.render` (which re-uploads the geometry every call,
reads back floats and draws id/depth passes for its layers) but OpenGL at its best,
`StaticGL` below: geometry uploaded once (static VBO/IBO, GL_STATIC_DRAW), one lit
fixed-function pass per frame, back faces culled (GL_CULL_FACE) on objects whose back
faces are never seen — closed and beyond the near plane, the rule by which the local
model leaves them out; the benchmark checks that the image is the same byte for byte —
only the 8-bit RGBA colour read back, on the same EGL context as the `opengl` backend.
(Earlier rounds culled nothing in the baseline: 1.3–1.6× slower for the sphere; that
frame is timed too, "nothing culled".) Fixed function has no per-pixel shading: its
"phong" rows draw smooth (its fallback: a cheaper image), and are timed too against
OpenGL making the same image, per-pixel — `StaticGLSL`, the built-in per-pixel GLSL
program on the same static buffers ("ratio RGBA, same image"; for flat and smooth rows
that is fixed function's own frame).

For 1k, 100k and 1M triangles (a sphere: built-in shape, the same mesh read from a
PLY file with its own normals, the sphere before a wall that fills the frame — two
fragments at every sample the sphere covers; the two lie apart in depth, and plain
writes far to near are the depth test (`phong.scanline.Scanline._painter`) — and the
sphere cut by such a wall turned through it, whose depths interleave with the
sphere's — no painter's order in one buffer: each object goes to a depth buffer of its
own, the test their per-sample maximum; alone the sphere covers each sample once, and
has none), 512² (and 1024² in the full run), flat /
smooth / per-pixel with 1 and 8 lights: the warm milliseconds per frame (best of
--repeat after one warm-up; the three sides timed in turn, so that each sees the
machine's same spells) of `phong.render` with all its layers and with the RGBA
image alone (``layers=()``, what the baseline produces), of the baseline, and the
ratios. Then, each in a fresh process: the first frame (100k triangles, 512²) and
the peak memory (VmHWM) at 2048², with all layers and RGBA only, as bytes per pixel
(the growth from 256² to 2048², over the pixels added).

Then the local model against OpenGL's GLSL programs (issue 12), the same way at
its best (`StaticGLSL`: static buffers, the built-in programs of `phong.opengl`, shadow
maps rendered by OpenGL once per scene as `phong` keeps its own): per-pixel lighting,
and Gouraud and per-pixel shading with shadow maps (the sphere over a floor, a cube
map per point light), 1 and 8 lights, 512²; with the local model's first frame of
each (cold: the scene's shadow maps are rendered in its first row, each row records
its frame kernels). Goal (issue 10): warm shadow-mapped frames ≤ 1.0× OpenGL's.

Goals (issue 10): RGBA-only ≤ 1.0× OpenGL making the same image at 1k triangles, ≤ 0.5×
at 100k, ≤ 0.3× at 1M, every row; the verdicts say too how many rows are over against
fixed function's frame alone. Issue 16: bytes per pixel down to what the layers need
(RGBA 16, every layer 84).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# A sphere of 2·t·(t−2) triangles: t = 24 → ~1k, 224 → ~100k, 708 → ~1M.
TESSELLATION = {"1k": 24, "100k": 224, "1M": 708}
GOALS = {"1k": 1.0, "100k": 0.5, "1M": 0.3}  # RGBA-only phong / static-buffer OpenGL, at most
# the built-in sphere; read from a PLY file; the sphere before a wall; a wall through the sphere
SOURCES = ("shape", "file", "wall", "cut")
MESH_NAMES = {"shape": "sphere", "file": "PLY file", "wall": "sphere + wall", "cut": "sphere cut by a wall"}
# Drawn after the sphere and behind it, filling the frame: every sample the sphere covers
# has two fragments (the depth test decides, the farther one drawn last); alone, the
# sphere's fragments cover each sample once and the local model needs no depth test.
WALL = """
[[objects]]
material = "m"
shape = "plane"
rotate = [[90.0, 1.0, 0.0, 0.0]]
translate = [0.0, 0.0, -1.5]
scale = 4.0
tessellation = 1
"""
# Through the sphere's centre, turned 45° about the vertical: in front of the sphere on one
# side, behind it on the other, its depths and the sphere's interleave — no painter's order
# in one buffer (`phong.scanline.Scanline._painter`, which the wall behind the sphere has):
# each covers a sample once, and each is written into a depth buffer of its own, the test
# their per-sample maximum. (Before that round: the depth test in full — a plain pass, the
# check, the atomic rewrite of what the first lost.)
CUT = """
[[objects]]
material = "m"
shape = "plane"
rotate = [[45.0, 0.0, 1.0, 0.0], [90.0, 1.0, 0.0, 0.0]]
scale = 4.0
tessellation = 1
"""
_MESH_DIR = tempfile.TemporaryDirectory(prefix="bench_phong-")


def scene_text(tessellation: int, lights: int, width: int, height: int, mesh_file: str | None = None,
               wall: bool = False, cut: bool = False) -> str:
    import math

    shape = (f'shape = "mesh"\nfile = "{mesh_file}"' if mesh_file
             else f'shape = "sphere"\ntessellation = {tessellation}')
    parts = [f"""
[camera]
eye = [0.0, 0.3, 3.2]
target = [0.0, 0.0, 0.0]
resolution = [{width}, {height}]
[materials.m]
diffuse = [0.7, 0.5, 0.3]
specular = [0.5, 0.5, 0.5]
shininess = 24.0
[[objects]]
material = "m"
{shape}
"""]
    if wall:
        parts.append(WALL)
    if cut:
        parts.append(CUT)
    for k in range(lights):
        a = 2 * math.pi * k / max(lights, 1)
        parts.append(f"""
[[lights]]
position = [{3 * math.cos(a):.4f}, 2.0, {3 * math.sin(a) + 1:.4f}, 1.0]
diffuse = [{0.8 / lights:.4f}, {0.8 / lights:.4f}, {0.8 / lights:.4f}]
specular = [{0.5 / lights:.4f}, {0.5 / lights:.4f}, {0.5 / lights:.4f}]
""")
    return "".join(parts)


def mesh_file(size: str) -> str:
    """The built-in sphere of `size` written once as a binary PLY with its vertex normals."""
    import numpy as np

    from scenes import geometry, parse

    path = Path(_MESH_DIR.name) / f"sphere-{size}.ply"
    if not path.exists():
        g = geometry.build(parse(scene_text(TESSELLATION[size], 1, 8, 8)))
        v = np.hstack([g.positions, g.normals]).astype("<f4")
        f = np.empty(len(g.faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
        f["n"], f["i"] = 3, g.faces
        header = ("ply\nformat binary_little_endian 1.0\n"
                  f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
                  "property float nx\nproperty float ny\nproperty float nz\n"
                  f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
        path.write_bytes(header.encode() + v.tobytes() + f.tobytes())
    return str(path)


def make_scene(size: str, lights: int, res: int, source: str = "shape"):
    from scenes import parse

    return parse(scene_text(TESSELLATION[size], lights, res, res, mesh_file(size) if source == "file" else None,
                            wall=source == "wall", cut=source == "cut"))


# -- OpenGL at its best -------------------------------------------------------------------


class StaticGL:
    """The baseline: fixed-function OpenGL at its best, written here, not `opengl.render`.

    The geometry goes to the driver once (static VBO and IBO, GL_STATIC_DRAW); each
    frame sets the scene's lights, light model and materials, draws one lit pass into
    an RGBA8 framebuffer and reads back only the 8-bit colour — no id or depth passes,
    no float read-back, no re-upload. The EGL context and the GL state are those of
    `phong.opengl` (`phong.egl` where that module exists). With `cull` (and a scene
    that culls nothing itself) an object whose back faces are never seen
    (`SceneState.back_faces_hidden`: closed, beyond the near plane — the local model
    leaves them out by the same rule) is drawn with GL_CULL_FACE on: the same image,
    which `culling_keeps_image` checks, for less work."""

    def __init__(self, scene, cull: bool = True):
        import ctypes

        import numpy as np

        from phong import opengl  # first: it picks EGL as PyOpenGL's platform
        from scenes import geometry
        from OpenGL import GL

        self.gl, self.opengl, self.ctypes, self.scene = GL, opengl, ctypes, scene
        opengl._context()  # the same EGL display, context and current surface as the backend
        g = geometry.build(scene)
        self.w, self.h = scene.camera.width, scene.camera.height
        self.fbo = GL.glGenFramebuffers(1)
        self.color, self.depth = GL.glGenRenderbuffers(2)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        for rb, fmt, att in ((self.color, GL.GL_RGBA8, GL.GL_COLOR_ATTACHMENT0),
                             (self.depth, GL.GL_DEPTH_COMPONENT24, GL.GL_DEPTH_ATTACHMENT)):
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, self.w, self.h)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, att, GL.GL_RENDERBUFFER, rb)
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError("static-buffer baseline: framebuffer incomplete")
        self.vbo, self.ibo = GL.glGenBuffers(2)
        ranges = opengl.upload(g, self.vbo, self.ibo, GL.GL_STATIC_DRAW)  # once
        self.meshes = [(m, first, count) for m, (first, count) in zip(g.meshes, ranges)]
        self.pixels = np.empty((self.h, self.w, 4), np.uint8)
        self.hidden = None
        if cull and scene.render.cull == "none":
            from phong.shading import scene_state

            self.hidden = scene_state(scene).back_faces_hidden()

    def frame(self, shading: str, programs: list | None = None):
        """One frame: lit pass, 8-bit colour read back (bottom row first, as GL has it).
        `programs`: per object a built-in GLSL program (`StaticGLSL`), None: fixed function."""
        GL, gl, c = self.gl, self.opengl, self.ctypes
        sc = self.scene
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glDrawBuffer(GL.GL_COLOR_ATTACHMENT0)
        GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
        GL.glViewport(0, 0, self.w, self.h)
        gl._set_common_state(sc, sc.render.cull)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.ibo)
        GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
        GL.glVertexPointer(3, GL.GL_FLOAT, 24, c.c_void_p(0))
        GL.glEnableClientState(GL.GL_NORMAL_ARRAY)
        GL.glNormalPointer(GL.GL_FLOAT, 24, c.c_void_p(12))
        bg = sc.camera.background
        GL.glClearColor(bg[0], bg[1], bg[2], 0.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_LIGHTING)
        GL.glDisable(GL.GL_BLEND)
        gl._set_lighting(sc)
        mode = GL.GL_FLAT if shading == "flat" else GL.GL_SMOOTH  # per-pixel: smooth, its fallback
        for m, first, count in self.meshes:
            GL.glUseProgram(programs[m.index].id if programs and programs[m.index] else 0)
            if self.hidden is not None:  # back faces never seen: culled, as the local model leaves them out
                (GL.glEnable if self.hidden[m.index] else GL.glDisable)(GL.GL_CULL_FACE)
                GL.glCullFace(GL.GL_BACK)
            GL.glShadeModel(mode)
            gl._set_material(GL.GL_FRONT, m.material)
            gl._set_material(GL.GL_BACK, m.back_material)
            GL.glDrawElements(GL.GL_TRIANGLES, count, GL.GL_UNSIGNED_INT, c.c_void_p(4 * first))
        GL.glUseProgram(0)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        GL.glReadPixels(0, 0, self.w, self.h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, self.pixels)
        return self.pixels

    def culling_keeps_image(self, shading: str) -> bool:
        """The frame with this baseline's culling is the frame without, byte for byte."""
        if self.hidden is None or not self.hidden.any():
            return True
        return bool((self.frame(shading).copy() == self.unculled(shading)).all())

    def unculled(self, shading: str):
        """The frame with no face culled (unless the scene culls): earlier rounds' baseline."""
        hidden, self.hidden = self.hidden, None
        try:
            return self.frame(shading)
        finally:
            self.hidden = hidden

    def close(self):
        GL = self.gl
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        GL.glDeleteBuffers(2, [self.vbo, self.ibo])
        GL.glDeleteRenderbuffers(2, [self.color, self.depth])
        GL.glDeleteFramebuffers(1, [self.fbo])


class StaticGLSL(StaticGL):
    """The same baseline drawing with `phong.opengl`'s built-in GLSL programs: per-pixel
    lighting, and shadow maps rendered by OpenGL once (as `phong` keeps its own per
    scene) and tested per fragment."""

    def __init__(self, scene, cull: bool = True):
        super().__init__(scene, cull)
        from phong import glsl

        self.glsl = glsl
        self.maps = None
        if scene.render.shadows == "map":
            GL, c = self.gl, self.ctypes
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo)
            GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.ibo)
            GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
            GL.glVertexPointer(3, GL.GL_FLOAT, 24, c.c_void_p(0))
            ranges = {m.index: (first, count) for m, first, count in self.meshes}
            draw = lambda m: GL.glDrawElements(GL.GL_TRIANGLES, ranges[m.index][1], GL.GL_UNSIGNED_INT,  # noqa: E731
                                               c.c_void_p(4 * ranges[m.index][0]))
            from scenes import geometry

            g = geometry.build(scene)
            self.maps = glsl.shadow_maps(scene, g, draw, [m for m in g.meshes if scene.objects[m.index].cast_shadows])

    def frame(self, shading: str, programs=None):
        sc = self.scene
        programs, _ = self.opengl._programs(sc, [shading] * len(sc.objects), self.maps is not None, None)
        for prog in {id(p): p for p in programs if p is not None}.values():
            self.glsl.set_builtin_uniforms(prog, sc, self.maps)
        if self.maps is not None:
            self.glsl.bind_maps(self.maps)
        return super().frame(shading, programs)

    def close(self):
        if self.maps is not None:
            self.glsl.delete_maps(self.maps)
        super().close()


# -- timing ---------------------------------------------------------------------------------


def best_ms(frame, repeat: int) -> float:
    """Best of `repeat` warm calls, after one warm-up (geometry, BVH, kernels, buffers)."""
    return best_ms_side_by_side([frame], repeat)[0]


def best_ms_side_by_side(frames: list, repeat: int) -> list:
    """Per frame function (None: skipped, None out), the best of `repeat` warm calls after
    one warm-up each, the calls taken in turn (a, b, c, a, b, c, …): on a 2-core machine
    whose speed drifts over seconds, every side sees the same spells."""
    for f in frames:
        if f is not None:
            f()
    best = [float("inf")] * len(frames)
    for _ in range(repeat):
        for k, f in enumerate(frames):
            if f is not None:
                t = time.perf_counter()
                f()
                best[k] = min(best[k], time.perf_counter() - t)
    return [None if f is None else b * 1000.0 for f, b in zip(frames, best)]


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               "?")
    try:
        from phong import opengl

        gl = opengl.context_info()["renderer"]
    except Exception as e:  # no driver, no EGL
        gl = f"unavailable ({type(e).__name__}: {e})"
    return f"{cpu}, {os.cpu_count()} CPUs; OpenGL: {gl}"


def table(sizes, resolutions, repeat: int) -> list[dict]:
    import warnings

    import phong
    from scenes import geometry

    warnings.filterwarnings("ignore", message=".*not fixed function.*")
    print("| triangles | mesh | size | lights | shading | phong, all layers | phong, RGBA only | OpenGL static "
          "| ratio all | ratio RGBA | OpenGL per-pixel program | ratio RGBA, same image "
          "| OpenGL static, nothing culled | ratio RGBA to it |")
    print("|---:|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|", flush=True)
    rows = []
    for size in sizes:
        for source in SOURCES:
            for res in resolutions:
                for lights in (1, 8):
                    sc = make_scene(size, lights, res, source)
                    tris = geometry.build(sc).triangle_count
                    gl, glsl = _baseline(StaticGL, sc), _baseline(StaticGLSL, sc)
                    for shading in ("flat", "smooth", "phong"):
                        for b in (gl, glsl):
                            if b and not b.culling_keeps_image(shading):  # then it is no baseline: cull nothing
                                print(f"# {MESH_NAMES[source]}, {shading}: OpenGL's culling changed its image; "
                                      "timed with nothing culled", file=sys.stderr)
                                b.hidden = None
                        per_pixel = (lambda: glsl.frame(shading)) if glsl and shading == "phong" else None
                        ms_all, ms_rgba, ms_gl, ms_glsl, ms_plain = best_ms_side_by_side(
                            [lambda: phong.render(sc, shading=shading),
                             lambda: phong.render(sc, shading=shading, layers=()),
                             (lambda: gl.frame(shading)) if gl else None, per_pixel,
                             (lambda: gl.unculled(shading)) if gl else None], repeat)
                        # the same image's baseline: fixed function's own frame for flat and smooth,
                        # OpenGL's per-pixel program for per-pixel shading (fixed function has none)
                        same = ms_glsl if shading == "phong" else ms_gl
                        row = dict(triangles=tris, size=size, mesh=source, resolution=res, lights=lights,
                                   shading=shading, phong_all_ms=ms_all, phong_rgba_ms=ms_rgba, opengl_ms=ms_gl,
                                   opengl_glsl_ms=ms_glsl, ratio_all=ms_all / ms_gl if ms_gl else None,
                                   ratio_rgba=ms_rgba / ms_gl if ms_gl else None,
                                   ratio_same=ms_rgba / same if same else None, opengl_unculled_ms=ms_plain,
                                   ratio_unculled=ms_rgba / ms_plain if ms_plain else None)
                        rows.append(row)
                        print(_row(row), flush=True)
                    for b in (gl, glsl):
                        if b:
                            b.close()
    return rows


def _baseline(kind, sc):
    """The OpenGL baseline of `sc`, or None (said) where there is no driver or EGL."""
    try:
        return kind(sc)
    except Exception as e:
        print(f"# OpenGL baseline ({kind.__name__}) unavailable: {type(e).__name__}: {e}", file=sys.stderr)
        return None


SHADOW_FLOOR = """
[[objects]]
shape = "plane"
material = "m"
translate = [0.0, -1.05, 0.0]
scale = 3.0
[render]
shadows = "map"
shadow_map_size = 512
"""


def glsl_table(sizes, res: int, repeat: int) -> list[dict]:
    """The local model (RGBA only) against OpenGL's built-in GLSL programs at their best
    (`StaticGLSL`): per-pixel lighting, and shadow maps (the sphere over a floor; a
    cube map per point light), side by side."""
    import phong
    from scenes import geometry, parse

    print(f"\n| triangles | lights | configuration | phong, RGBA only | OpenGL GLSL | ratio | phong, first frame "
          f"|  ({res}²)")
    print("|---:|---:|---|---:|---:|---:|---:|", flush=True)
    rows = []
    for size in sizes:
        for lights in (1, 8):
            for shadows in (False, True):
                sc = parse(scene_text(TESSELLATION[size], lights, res, res) + (SHADOW_FLOOR if shadows else ""))
                tris = geometry.build(sc).triangle_count
                gl = _baseline(StaticGLSL, sc)
                for shading in (("smooth", "phong") if shadows else ("phong",)):
                    t = time.perf_counter()  # cold: the scene's shadow maps (first row) and the frame's recording
                    phong.render(sc, shading=shading, layers=())
                    ms_first = (time.perf_counter() - t) * 1000.0
                    ms_p, ms_g = best_ms_side_by_side([lambda: phong.render(sc, shading=shading, layers=()),
                                                       (lambda: gl.frame(shading)) if gl else None], repeat)
                    label = {"smooth": "Gouraud", "phong": "per-pixel"}[shading] + (" + shadow maps" if shadows else "")
                    row = dict(triangles=tris, size=size, lights=lights, configuration=label, phong_rgba_ms=ms_p,
                               opengl_glsl_ms=ms_g, ratio=ms_p / ms_g if ms_g else None, phong_first_ms=ms_first)
                    rows.append(row)
                    f = lambda x: "n/a" if x is None else f"{x:.1f}"  # noqa: E731
                    ratio = "n/a" if row["ratio"] is None else f"{row['ratio']:.2f}×"
                    print(f"| {tris} | {lights} | {label} | {f(ms_p)} | {f(ms_g)} | {ratio} | {f(ms_first)} |",
                          flush=True)
                if gl:
                    gl.close()
    return rows


def _row(r: dict) -> str:
    f = lambda x: "n/a" if x is None else f"{x:.1f}"  # noqa: E731
    g = lambda x: "n/a" if x is None else f"{x:.2f}×"  # noqa: E731
    return (f"| {r['triangles']} | {MESH_NAMES[r['mesh']]} | {r['resolution']}² "
            f"| {r['lights']} | {r['shading']} | {f(r['phong_all_ms'])} | {f(r['phong_rgba_ms'])} "
            f"| {f(r['opengl_ms'])} | {g(r['ratio_all'])} | {g(r['ratio_rgba'])} "
            f"| {'' if r['shading'] != 'phong' else f(r.get('opengl_glsl_ms'))} | {g(r.get('ratio_same'))} "
            f"| {f(r.get('opengl_unculled_ms'))} | {g(r.get('ratio_unculled'))} |")


def verdicts(rows: list[dict]) -> list[str]:
    """Per size, the goal judged against the same image's baseline (`ratio_same`), and the
    rows over it against fixed function's own frame (per-pixel rows: its smooth one, a
    cheaper image) said too."""
    out = []
    for size, goal in GOALS.items():
        mine = [r for r in rows if r["size"] == size and r.get("ratio_same") is not None]
        if not mine:
            continue
        worst = max(mine, key=lambda r: r["ratio_same"])
        worst_all = max(r["ratio_all"] for r in mine if r["ratio_all"] is not None)
        over = sum(r["ratio_same"] > goal for r in mine)
        met = "met" if not over else f"NOT met in {over} of {len(mine)} rows"
        ff = [r for r in mine if r["ratio_rgba"] is not None and r["ratio_rgba"] > goal]
        out.append(f"{size} triangles: RGBA-only ≤ {goal}× OpenGL making the same image: {met} "
                   f"(worst {worst['ratio_same']:.2f}×: {worst['mesh']}, {worst['resolution']}², "
                   f"{worst['lights']} light(s), {worst['shading']}; with all layers worst {worst_all:.2f}× fixed "
                   f"function's frame); against fixed function's frame alone (per-pixel rows: its smooth one) "
                   f"{len(ff)} row(s) over {goal}×"
                   + (f", worst {max(r['ratio_rgba'] for r in ff):.2f}×" if ff else "")
                   + _unculled(mine, goal))
    return out


def _unculled(rows: list[dict], goal: float) -> str:
    """The same goal against the frame with nothing culled (earlier rounds' baseline), for
    flat and smooth rows — a few words for the verdict line."""
    ratios = [r["ratio_unculled"] for r in rows if r["shading"] != "phong" and r.get("ratio_unculled") is not None]
    if not ratios:
        return ""
    return (f"; flat and smooth against fixed function with nothing culled: {sum(x > goal for x in ratios)} of "
            f"{len(ratios)} over, worst {max(ratios):.2f}×")


# -- a fresh process ------------------------------------------------------------------------

FRESH = """
import json, sys, time, resource
t0 = time.perf_counter()
sys.path.insert(0, {root!r})
from benchmarks.bench_phong import make_scene
import phong
from scenes.runtime import mitsuba
mitsuba()  # Mitsuba and Dr.Jit are imported on first use; count them with the imports
sc = make_scene({size!r}, 1, {res})
t1 = time.perf_counter()
phong.render(sc, shading="smooth", layers={layers!r})
t2 = time.perf_counter()
# VmHWM, not ru_maxrss: Linux carries ru_maxrss over exec, so it would report the
# forking benchmark's own size; the high-water mark is this process's alone.
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")]
peak_mb = int(hwm[0].split()[1]) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(dict(import_s=t1 - t0, first_frame_s=t2 - t1, peak_mb=peak_mb)))
"""


def fresh(size: str, res: int, layers=None) -> dict:
    """One frame in a new interpreter: imports (Python, phong, Mitsuba/Dr.Jit), the
    first frame after them (geometry, BVH, kernels — Dr.Jit's on-disk kernel cache
    is warm after the first run on a machine) and, measured from outside, the whole
    process from spawn to exit."""
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", FRESH.format(root=str(ROOT), size=size, res=res, layers=layers)],
                         capture_output=True, text=True, cwd=ROOT)
    process_s = time.perf_counter() - t
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["?"])[-1]}
    return dict(json.loads(out.stdout.strip().splitlines()[-1]), process_s=process_s)


def _fmt_fresh(d: dict) -> str:
    if "error" in d:
        return d["error"]
    return (f"first frame {d['first_frame_s']:.3f} s after imports of {d['import_s']:.3f} s; "
            f"process spawn→exit {d['process_s']:.3f} s; peak memory {d['peak_mb']:.0f} MB")


def memory(size: str = "100k", small: int = 256, big: int = 2048) -> dict:
    """Peak memory of one smooth frame at `big`², all layers and RGBA only, and the bytes
    per pixel: (peak at big² − peak at small²) / (big² − small²)."""
    out = {}
    for name, layers in (("all layers", None), ("RGBA only", ())):
        lo, hi = fresh(size, small, layers), fresh(size, big, layers)
        if "error" in lo or "error" in hi:
            out[name] = {"error": lo.get("error") or hi.get("error")}
            continue
        per_px = (hi["peak_mb"] - lo["peak_mb"]) * 2 ** 20 / (big * big - small * small)
        out[name] = dict(peak_mb=hi["peak_mb"], bytes_per_pixel=per_px)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1k and 100k triangles at 512² only")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--fresh-repeat", type=int, default=3, help="fresh processes for the first frame (best)")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    a = ap.parse_args(argv)
    sizes = ("1k", "100k") if a.quick else ("1k", "100k", "1M")
    resolutions = (512,) if a.quick else (512, 1024)
    load0 = _load()
    print(f"# {machine()}")
    print("# baseline: OpenGL at its best — static VBO/IBO uploaded once, one lit fixed-function pass, "
          "back faces culled where they are never seen (closed objects; the local model's rule; the image "
          "checked the same), 8-bit RGBA read back (per-pixel rows: fixed function draws smooth; the same "
          "image, per pixel, by OpenGL's built-in GLSL program on the same buffers)")
    print(f"# warm ms per frame, best of {a.repeat} after one warm-up; load average at the start {load0}\n")
    rows = table(sizes, resolutions, a.repeat)
    print()
    for line in verdicts(rows):
        print(line)
    glsl_rows = glsl_table(("1k", "100k") if a.quick else ("1k", "100k", "1M"), 512, a.repeat)
    first = min((fresh("100k", 512) for _ in range(a.fresh_repeat)), key=lambda d: d.get("first_frame_s", 1e9))
    print(f"fresh process, 100k triangles, 512² (best of {a.fresh_repeat}): {_fmt_fresh(first)}")
    mem = memory()
    for name, d in mem.items():
        print(f"peak memory, 100k triangles, 2048², smooth, {name}: " + (
            d["error"] if "error" in d else f"{d['peak_mb']:.0f} MB, {d['bytes_per_pixel']:.0f} bytes per pixel"))
    load1 = _load()
    # the start's: by the end the benchmark's own threads (two) are in the average
    busy = float(load0.split()[0]) > 1.0
    print(f"load average at the end {load1} (this benchmark's own threads in it)"
          + (" — the machine was busy at the start: timings are noisy" if busy else ""))
    if a.json:
        a.json.write_text(json.dumps(dict(rows=rows, glsl_rows=glsl_rows, first=first, memory=mem, load=[load0, load1]),
                                     indent=1))


if __name__ == "__main__":
    main()
