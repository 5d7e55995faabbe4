"""Speed of the local model against real OpenGL (the `opengl` backend), side by side.

    .venv/bin/python benchmarks/bench_phong.py            # the full table
    .venv/bin/python benchmarks/bench_phong.py --quick    # 1k and 100k triangles at 512² only

For 1k, 100k and 1M triangles at 512² and 1024², flat / smooth / per-pixel with 1
and 8 lights: the warm milliseconds per frame (best of --repeat after one warm-up)
of `phong` and of `opengl`, and their ratio; then the first frame of a fresh
process (100k triangles) and the peak memory of a 1M-triangle frame at 1024², each
in a subprocess. OpenGL has no per-pixel shading: its "phong" column draws smooth
(its fallback). A backend that cannot run prints "n/a".

Goals (issue 3): warm ≤ 0.6× llvmpipe at 100k / 512² / 1 light (smooth, per-pixel);
≤ 1.0× with 8 lights and all layers; first frame ≤ 0.5 s; peak ≤ 2 GB at 1024² / 1M.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# A sphere of 2·t·(t−2) triangles: t = 24 → ~1k, 224 → ~100k, 708 → ~1M.
TESSELLATION = {"1k": 24, "100k": 224, "1M": 708}


def scene_text(tessellation: int, lights: int, width: int, height: int) -> str:
    import math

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
shape = "sphere"
material = "m"
tessellation = {tessellation}
"""]
    for k in range(lights):
        a = 2 * math.pi * k / max(lights, 1)
        parts.append(f"""
[[lights]]
position = [{3 * math.cos(a):.4f}, 2.0, {3 * math.sin(a) + 1:.4f}, 1.0]
diffuse = [{0.8 / lights:.4f}, {0.8 / lights:.4f}, {0.8 / lights:.4f}]
specular = [{0.5 / lights:.4f}, {0.5 / lights:.4f}, {0.5 / lights:.4f}]
""")
    return "".join(parts)


def make_scene(size: str, lights: int, res: int):
    from scenes import parse

    return parse(scene_text(TESSELLATION[size], lights, res, res))


def backends():
    import warnings

    warnings.filterwarnings("ignore", message=".*not fixed function.*")
    import phong

    found = {"phong": phong.render}
    try:
        from phong import opengl

        opengl.context_info()
        found["opengl"] = opengl.render
    except Exception as e:  # no driver, no EGL, or not written yet
        print(f"# opengl backend unavailable: {type(e).__name__}: {e}", file=sys.stderr)
        found["opengl"] = None
    return found


def warm_ms(render, scene, shading: str, repeat: int) -> float:
    render(scene, shading=shading)  # warm-up: geometry, BVH, kernels, contexts
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        render(scene, shading=shading)
        best = min(best, time.perf_counter() - t)
    return best * 1000.0


def fmt(x):
    return "n/a" if x is None else f"{x:8.1f}"


def table(sizes, resolutions, repeat: int):
    from scenes import geometry

    found = backends()
    print(f"{'tris':>6} {'res':>5} {'lights':>6} {'shading':>8} {'phong ms':>9} {'opengl ms':>9} {'ratio':>6}")
    rows = []
    for size in sizes:
        for res in resolutions:
            for lights in (1, 8):
                sc = make_scene(size, lights, res)
                tris = geometry.build(sc).triangle_count
                for shading in ("flat", "smooth", "phong"):
                    ms = {}
                    for name, render in found.items():
                        try:
                            ms[name] = None if render is None else warm_ms(render, sc, shading, repeat)
                        except Exception as e:
                            print(f"# {name} failed: {type(e).__name__}: {e}", file=sys.stderr)
                            ms[name] = None
                    ratio = (ms["phong"] / ms["opengl"]) if ms.get("opengl") and ms.get("phong") else None
                    print(f"{tris:>6} {res:>5} {lights:>6} {shading:>8} {fmt(ms['phong']):>9} "
                          f"{fmt(ms['opengl']):>9} {'n/a' if ratio is None else f'{ratio:6.2f}':>6}", flush=True)
                    rows.append(dict(triangles=tris, resolution=res, lights=lights, shading=shading,
                                     phong_ms=ms["phong"], opengl_ms=ms["opengl"], ratio=ratio))
    return rows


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
phong.render(sc, shading="smooth")
t2 = time.perf_counter()
# VmHWM, not ru_maxrss: Linux carries ru_maxrss over exec, so it would report the
# forking benchmark's own size; the high-water mark is this process's alone.
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")]
peak_mb = int(hwm[0].split()[1]) / 1024 if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(dict(import_s=t1 - t0, first_frame_s=t2 - t1, peak_mb=peak_mb)))
"""


def fresh(size: str, res: int) -> dict:
    """One frame in a new interpreter: imports (Python, phong, Mitsuba/Dr.Jit), the
    first frame after them (geometry, BVH, kernels — Dr.Jit's on-disk kernel cache
    is warm after the first run on a machine) and, measured from outside, the whole
    process from spawn to exit."""
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", FRESH.format(root=str(ROOT), size=size, res=res)],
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="1k and 100k triangles at 512² only")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--fresh-repeat", type=int, default=3, help="fresh processes for the first frame (best)")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    a = ap.parse_args(argv)
    sizes = ("1k", "100k") if a.quick else ("1k", "100k", "1M")
    resolutions = (512,) if a.quick else (512, 1024)
    rows = table(sizes, resolutions, a.repeat)
    first = min((fresh("100k", 512) for _ in range(a.fresh_repeat)), key=lambda d: d.get("first_frame_s", 1e9))
    print(f"fresh process, 100k triangles, 512² (best of {a.fresh_repeat}): {_fmt_fresh(first)}")
    peak = None
    if not a.quick:
        peak = fresh("1M", 1024)
        print(f"fresh process, 1M triangles, 1024²: {_fmt_fresh(peak)}")
    if a.json:
        a.json.write_text(json.dumps(dict(rows=rows, first=first, peak=peak), indent=1))


if __name__ == "__main__":
    main()
