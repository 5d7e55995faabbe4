"""The memory and work budget of a render, decided before anything is allocated.

`check(scene, renderer, ...)` estimates the render's peak memory from what the
scene asks for — the frame (resolution × supersampling samples and the layers kept
per sample), shadow maps, the triangles and their ray-tracing BVH, the path
tracer's sample passes — and raises `BudgetError` (a `SceneError`: exit status 2)
naming the cause, the estimate, the limit and what to lower when it exceeds the
memory available (`/proc/meminfo` MemAvailable, the address-space limit) or the
user's limit (`--max-memory`, `LIGHTGAP_MAX_MEMORY`). The loader bounds
tessellation and mesh files by the triangle budget (`MAX_TRIANGLES`) the same way.

The bytes-per-unit figures are measured peaks (resident set, this machine), rounded
up; tests/test_hostile.py checks that they stay estimates from above.
"""

from __future__ import annotations

import contextlib
import os
import re
from dataclasses import dataclass

from .errors import SceneError
from .files import MAX_TRIANGLES  # per scene; the mesh readers check it too

BYTES_PER_TRIANGLE = 320  # scenes.geometry.build (positions, normals, faces, temporaries): 300 measured
BVH_BYTES_PER_TRIANGLE = 120  # Mitsuba's scene (vertex buffers and BVH) for the ray casts
FIXED_BYTES = 96 << 20  # a render's working set whatever its size (Mitsuba's scene, kernels, buffers)
PHONG_BYTES_PER_SAMPLE = 160  # phong.shading at its peak, per sample (84 measured at 2048², 133 at 1024² × 2²)
SHADOW_BYTES_PER_TEXEL = 180  # phong.shadowmap: one view being cast (4096² → 2.7–3.2 GB)
SHADOW_STORED_BYTES_PER_TEXEL = 8  # each finished view kept: depth + slope
GL_SHADOW_BYTES_PER_TEXEL = 8  # phong.opengl's shadow maps: a depth texture per view and its framebuffer
OPENGL_BYTES_PER_SAMPLE = 64  # RGBA32F + depth renderbuffers and the float read-backs of each pass
REFERENCE_BYTES_PER_PIXEL = 320  # film, accumulator and layers (measured 242 at 1024², 1 spp)
REFERENCE_BYTES_PER_SAMPLE = 8  # one pass, per sample: Dr.Jit's loops keep little per sample (2–6 measured)
MITSUBA_MAX_PASS_SAMPLES = 2**32 - 1  # a pass's sample count is a 32-bit index in Mitsuba
ENV = "LIGHTGAP_MAX_MEMORY"


class BudgetError(SceneError):
    """A render the budget refuses before it starts."""


@dataclass(frozen=True)
class Limit:
    bytes: int
    source: str  # what set it, in words
    user: bool  # set by --max-memory / LIGHTGAP_MAX_MEMORY (raising it helps)


def parse_size(text: str) -> int:
    """'2G', '512MiB', '1.5 GB', '1000000' → bytes (K, M, G, T are powers of 1024)."""
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?)\s*([kKmMgGtT]?)(?:i?[bB])?\s*", text)
    if not m:
        raise ValueError(f"{text!r} is not a size")
    value = float(m.group(1)) * 1024 ** " KMGT".index(m.group(2).upper() or " ")
    if not 0 < value < 2**62:
        raise ValueError(f"{text!r} is out of range")
    return int(value)


def fmt(n: float) -> str:
    """Bytes for a message: '66.1 GB', '512 MB'."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _address_space_left() -> int | None:
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        used = 0
    return max(soft - used, 0)


def memory_limit() -> Limit:
    """The smallest of: the user's limit, the memory available, the address space left."""
    limits = []
    text = os.environ.get(ENV, "").strip()
    if text:
        try:
            limits.append(Limit(parse_size(text), f"{ENV}={text}", True))
        except ValueError:  # said for the variable, where a file would be named
            raise SceneError("is not a size", file=f"{ENV}={text}",
                             allowed="a size such as 4G, 512M or a number of bytes") from None
    if (avail := _meminfo_available()) is not None:
        limits.append(Limit(avail, "the memory available (MemAvailable)", False))
    if (left := _address_space_left()) is not None:
        limits.append(Limit(left, "the address space left (ulimit -v)", False))
    return min(limits, key=lambda lim: lim.bytes) if limits else Limit(2**62, "no limit known", False)


# -- what a scene costs ------------------------------------------------------------


def shape_triangles(shape: str, n: int) -> int:
    """Triangles of a built-in shape at tessellation n (scenes.geometry's, from above)."""
    n = max(int(n), 1)
    return {"sphere": 2 * max(n, 3) ** 2, "cube": 12 * n * n, "plane": 2 * n * n,
            "cylinder": 4 * max(n, 3), "cone": 2 * max(n, 3),
            "torus": 2 * (max(n, 3) + 1) * (max(n // 2, 3) + 1), "teapot": 64 * n * n}.get(shape, 0)


def object_triangles(obj) -> int:
    if obj.shape != "mesh":
        return shape_triangles(obj.shape, obj.tessellation)
    if obj.file is not None and getattr(obj, "group", None) is not None:  # one usemtl group of an OBJ
        from .obj import group_faces, read_obj

        return len(group_faces(read_obj(obj.file), obj.group))
    if obj.file is not None:
        from .geometry import read_mesh_file

        return len(read_mesh_file(obj.file)[1])
    return sum(max(len(f) - 2, 0) for f in obj.faces or ())


def scene_triangles(scene) -> int:
    return sum(object_triangles(o) for o in scene.objects)


def check_triangles(file, objects) -> None:
    """BudgetError when the objects' triangles exceed MAX_TRIANGLES (said for the
    largest object: its tessellation or its file)."""
    counts = [object_triangles(o) for o in objects]
    total = sum(counts)
    if total <= MAX_TRIANGLES:
        return
    i = max(range(len(counts)), key=counts.__getitem__)
    o = objects[i]
    lower = (f"objects[{i}].tessellation" if o.shape != "mesh" else
             f"the mesh of objects[{i}] (decimate it)")
    raise BudgetError(f"the scene has about {total:,} triangles ({counts[i]:,} of them objects[{i}]'s), more "
                      f"than the budget of {MAX_TRIANGLES:,}", file=file,
                      key=f"objects[{i}].tessellation" if o.shape != "mesh" else f"objects[{i}]",
                      allowed=f"at most {MAX_TRIANGLES:,} triangles in all: lower {lower}")


@dataclass(frozen=True)
class Estimate:
    renderer: str
    parts: tuple[tuple[str, float, str], ...]  # (what, bytes, the key that sets it)

    @property
    def total(self) -> float:
        return sum(b for _, b, _ in self.parts)

    def describe(self) -> str:
        return ", ".join(f"{what} {fmt(b)}" for what, b, _ in sorted(self.parts, key=lambda p: -p[1]))


def _shadow_views(scene) -> int:
    """Views of the shadow maps: one per directional or narrow spot light, six per point light."""
    return sum(1 if light.directional or (light.spot and light.spot_cutoff <= 60.0) else 6
               for light in scene.lights)


def estimate(scene, renderer: str, *, supersampling: int | None = None, shadows: str | None = None,
             spp: int | None = None) -> Estimate:
    """The peak memory of one render, by part."""
    w, h = scene.camera.resolution
    tris = scene_triangles(scene)
    parts = [("geometry and BVH", tris * (BYTES_PER_TRIANGLE + BVH_BYTES_PER_TRIANGLE), "objects"),
             ("working set", FIXED_BYTES, "")]
    if renderer in ("phong", "opengl"):
        n = scene.render.supersampling if supersampling is None else int(supersampling)
        samples = w * h * n * n
        per = PHONG_BYTES_PER_SAMPLE if renderer == "phong" else OPENGL_BYTES_PER_SAMPLE
        parts.append((f"frame {w}×{h} × {n}² samples", samples * per, "camera.resolution"))
        if (scene.render.shadows if shadows is None else shadows) == "map" and scene.lights:
            s = scene.render.shadow_map_size
            views = _shadow_views(scene)
            per_texel = (SHADOW_BYTES_PER_TEXEL + views * SHADOW_STORED_BYTES_PER_TEXEL if renderer == "phong"
                         else views * GL_SHADOW_BYTES_PER_TEXEL)
            parts.append((f"shadow maps {s}² × {views} views", s * s * per_texel, "render.shadow_map_size"))
    else:
        parts.append((f"film {w}×{h}", w * h * REFERENCE_BYTES_PER_PIXEL, "camera.resolution"))
        parts.append(("one sample pass (1 spp)", w * h * REFERENCE_BYTES_PER_SAMPLE, "camera.resolution"))
    return Estimate(renderer, tuple(parts))


LOWER = {"camera.resolution": "camera.resolution", "render.shadow_map_size": "render.shadow_map_size",
         "objects": "the objects' tessellation or mesh sizes", "": "nothing in the scene"}


def check(scene, renderer: str, *, supersampling: int | None = None, shadows: str | None = None,
          spp: int | None = None, max_size: int | None = None) -> Estimate:
    """The estimate, or BudgetError when it exceeds `memory_limit()`; `max_size` is an
    OpenGL driver's largest framebuffer side."""
    if renderer in ("phong", "opengl"):
        n = scene.render.supersampling if supersampling is None else int(supersampling)
        w, h = scene.camera.resolution
        if max_size is not None and max(w, h) * n > max_size:
            raise BudgetError(f"opengl: a {w * n}×{h * n} framebuffer (resolution × supersampling {n}) exceeds "
                              f"this driver's limit of {max_size} per side (GL_MAX_RENDERBUFFER_SIZE, "
                              f"GL_MAX_VIEWPORT_DIMS)", file=scene.path, key="camera.resolution",
                              allowed=f"resolution × supersampling ≤ {max_size} per side: lower "
                                      f"camera.resolution or render.supersampling")
        if renderer == "phong" and w * h * n * n > MITSUBA_MAX_PASS_SAMPLES:
            raise BudgetError(f"phong: {w}×{h} pixels × {n}² samples = {w * h * n * n:,} rays, more than one "
                              f"Mitsuba ray cast takes ({MITSUBA_MAX_PASS_SAMPLES:,})", file=scene.path,
                              key="render.supersampling",
                              allowed="width × height × supersampling² < 2³²: lower render.supersampling "
                                      "or camera.resolution")
    est = estimate(scene, renderer, supersampling=supersampling, shadows=shadows, spp=spp)
    limit = memory_limit()
    if est.total > limit.bytes:
        what, _, key = max(est.parts, key=lambda p: p[1])
        lower = LOWER[key]
        if key == "camera.resolution" and renderer != "reference":
            lower = "camera.resolution or render.supersampling"
        raise BudgetError(
            f"{renderer} would need about {fmt(est.total)} at its peak ({est.describe()}), more than the "
            f"{fmt(limit.bytes)} of {limit.source}; the largest part is the {what}",
            file=scene.path, key=key if key != "objects" else "",  # "": the whole scene
            allowed=(f"lower {lower}" if key else "a limit above a render's working set") +
                    (" or raise --max-memory" if limit.user else " (or free memory; --max-memory only lowers the limit)"))
    return est


@contextlib.contextmanager
def driver_refusal(scene, what: str):
    """An OpenGL driver that cannot allocate what the budget let through (Mesa's
    llvmpipe refuses a colour buffer over 2 GiB: "framebuffer incomplete") is a
    BudgetError saying what to lower, not a RuntimeError."""
    try:
        yield
    except RuntimeError as e:
        if "incomplete" not in str(e) and "out of memory" not in str(e).lower():
            raise
        raise BudgetError(f"opengl: the driver could not allocate {what} ({e})", file=scene.path,
                          key="camera.resolution",
                          allowed="a smaller framebuffer: lower camera.resolution or render.supersampling") from None


def pass_spp(scene) -> int:
    """The most samples per pixel one reference pass may take: under Mitsuba's 2³²
    samples a pass and under the memory left once the film is allocated (≥ 1)."""
    w, h = scene.camera.resolution
    pixels = w * h
    by_index = MITSUBA_MAX_PASS_SAMPLES // pixels
    est = estimate(scene, "reference")
    room = memory_limit().bytes - (est.total - pixels * REFERENCE_BYTES_PER_SAMPLE)
    by_memory = int(room // (pixels * REFERENCE_BYTES_PER_SAMPLE))
    return max(1, min(by_index, by_memory))


def pass_sizes(n: int, cap: int, valid_floor) -> list[int]:
    """n samples per pixel as passes of at most `cap`, each a count the sampler takes
    as it is (`valid_floor`): their sum is n."""
    sizes = []
    while n > 0:
        m = valid_floor(min(n, cap))
        sizes.append(m)
        n -= m
    return sizes


MAX_PASSES = 1000  # a render's passes take seeds seed·1024 + k: they must not reach seed + 1's


def check_reference(scene, spp: int | None = None) -> int:
    """`check` for the reference; the most samples per pixel a pass may take (BudgetError
    when the passes that leaves would be more than MAX_PASSES)."""
    check(scene, "reference", spp=spp)
    cap = pass_spp(scene)
    spp = scene.reference.spp if spp is None else int(spp)
    if -(-spp // cap) > MAX_PASSES:
        limit = memory_limit()
        raise BudgetError(f"reference: the {fmt(limit.bytes)} of {limit.source} leave room for {cap} samples a "
                          f"pixel a pass; {spp} spp would take {-(-spp // cap):,} passes, more than "
                          f"{MAX_PASSES}", file=scene.path, key="reference.spp",
                          allowed=f"at most {cap * MAX_PASSES:,} spp at this resolution and limit: lower "
                                  f"reference.spp or camera.resolution")
    return cap


__all__ = ["BudgetError", "MAX_TRIANGLES", "check", "driver_refusal", "check_reference", "estimate", "memory_limit",
           "parse_size", "pass_spp", "pass_sizes", "check_triangles"]
