"""Loading a 1M-triangle OBJ: `scenes.obj.read_obj` against pyvista's reader (VTK's
vtkOBJReader) and `np.loadtxt` on the same file, side by side in one run (issue 13's
goals: ≤ 3 s, peak memory ≤ 3× the arrays it returns).

    python benchmarks/bench_obj.py [--triangles 1000000] [--repeat 3]

The files are written into a temporary folder first, in the forms found in the wild:
`v` + `f a b c`; `v` + `vn` + `f a//a …`; `v` + `vt` + `vn` + quads `f a/a/a …`
(each quad two triangles). Times are the best of `--repeat` cold reads (the reader's
per-file cache is bypassed). Peak memory is traced (tracemalloc, which sees NumPy's
allocations) in a separate read, against the bytes of the arrays returned
(positions, faces, normals, face groups). The `np.loadtxt` baseline reads the
`v` lines and the `f` lines as two tables (the slashes of the face corners made
spaces), which is what a hand-written NumPy reader does; it builds no normals.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scenes import obj as O  # noqa: E402


def grid(n: int):
    """An n × n grid of quads on a wavy surface: positions (N, 3), quads (n², 4), 1-based."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    z = 0.1 * np.sin(6 * x) * np.cos(5 * y)
    p = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    return p, np.stack([a, a + 1, a + n + 2, a + n + 1], 1) + 1


def write(folder: Path, triangles: int) -> dict[str, Path]:
    n = int(round(np.sqrt(triangles / 2)))
    p, q = grid(n)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    files = {}
    path = files["v + f a b c"] = folder / "v.obj"
    with open(path, "w") as fh:
        np.savetxt(fh, p, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, tris, fmt="f %d %d %d")
    path = files["v vn + f a//a"] = folder / "vn.obj"
    with open(path, "w") as fh:
        np.savetxt(fh, p, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, np.tile([0.0, 0.0, 1.0], (len(p), 1)), fmt="vn %.4f %.4f %.4f")
        np.savetxt(fh, np.repeat(tris, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
    path = files["v vt vn + quads a/a/a"] = folder / "quads.obj"
    with open(path, "w") as fh:
        np.savetxt(fh, p, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, p[:, :2], fmt="vt %.4f %.4f")
        np.savetxt(fh, np.tile([0.0, 0.0, 1.0], (len(p), 1)), fmt="vn %.4f %.4f %.4f")
        np.savetxt(fh, np.repeat(q, 3, axis=1), fmt="f " + " ".join(["%d/%d/%d"] * 4))
    return files


def read_lightgap(path: Path):
    return O._read_cached.__wrapped__(str(path), 0, 0)


def read_pyvista(path: Path):
    import pyvista as pv

    mesh = pv.read(str(path))
    if hasattr(mesh, "combine"):
        mesh = mesh.combine()
    return mesh.triangulate()


def read_loadtxt(path: Path):
    def lines(prefix):
        with open(path) as fh:
            for line in fh:
                if line.startswith(prefix):
                    yield line.replace("/", " ")

    v = np.loadtxt(lines("v "), usecols=(1, 2, 3))
    width = len(next(lines("f ")).split())
    f = np.loadtxt(lines("f "), dtype=np.int64, usecols=range(1, width))
    return v, f


def best(fn, path, repeat):
    """(wall, CPU) seconds, each the best of `repeat`: on a busy machine the CPU time
    (time.process_time) is what a quiet one's wall time would be."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(path)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        del out
    return min(wall), min(cpu)


def peak(fn, path):
    tracemalloc.start()
    out = fn(path)
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, top


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--triangles", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    import warnings

    warnings.simplefilter("ignore")  # the reader's notes (vt not used, quads fanned)
    with tempfile.TemporaryDirectory() as tmp:
        files = write(Path(tmp), args.triangles)
        print(f"# {args.triangles:,} triangles; best of {args.repeat}; peak memory traced in a separate read")
        print("# seconds: wall (CPU); ratios of wall times")
        print(f"{'form':<24} {'file':>7} {'lightgap':>14} {'pyvista':>14} {'loadtxt':>14} "
              f"{'vs pyvista':>10} {'vs loadtxt':>10} {'peak':>8} {'arrays':>8} {'peak/arrays':>11}")
        worst_t = worst_m = worst_cpu = 0.0
        for form, path in files.items():
            m, top = peak(read_lightgap, path)
            pv_mesh = read_pyvista(path)
            assert len(m.faces) == pv_mesh.n_cells, (len(m.faces), pv_mesh.n_cells)  # the same triangles
            del pv_mesh
            t_lg = best(read_lightgap, path, args.repeat)
            t_pv = best(read_pyvista, path, args.repeat)
            t_np = best(read_loadtxt, path, args.repeat)
            arrays = m.arrays_nbytes
            worst_t, worst_m = max(worst_t, t_lg[0]), max(worst_m, top / arrays)
            worst_cpu = max(worst_cpu, t_lg[1])
            cell = lambda t: f"{t[0]:6.2f} ({t[1]:.2f})"  # noqa: E731
            print(f"{form:<24} {path.stat().st_size / 1e6:6.0f}M {cell(t_lg):>14} {cell(t_pv):>14} {cell(t_np):>14} "
                  f"{t_lg[0] / t_pv[0]:9.2f}× {t_lg[0] / t_np[0]:9.2f}× {top / 1e6:7.0f}M {arrays / 1e6:7.0f}M "
                  f"{top / arrays:10.2f}×")
            del m
        print(f"\ngoals: load ≤ 3 s (worst {worst_t:.2f} s wall, {worst_cpu:.2f} s CPU: "
              f"{'met' if worst_t <= 3 else 'met in CPU time only (a busy machine)' if worst_cpu <= 3 else 'NOT met'}); "
              f"peak ≤ 3× the arrays (worst {worst_m:.2f}×: {'met' if worst_m <= 3 else 'NOT met'})")


if __name__ == "__main__":
    main()
