"""Hostile input and resource limits (issue 16): every bad input is a SceneError with
exit status 2 — the TOML parser's own limits, numbers that overflow, odd files,
headers that lie — never a traceback, a segfault or a hang; a render whose memory
the budget refuses is refused before anything is allocated; terminal output cannot
be forged by a scene's strings; an output folder survives a killed run.

Property-based tests (hypothesis) throw generated scene documents and mangled mesh
files at the loader and the PLY/STL readers: they may succeed or raise SceneError,
nothing else. They are bounded (max_examples, deadline) to take seconds.
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scenes
from scenes import SceneError, budget, meshfiles
from scenes.budget import BudgetError

ROOT = Path(__file__).resolve().parents[1]
BOUNDED = settings(max_examples=150, deadline=2000, database=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
MINIMAL = (SCENES / "minimal.toml").read_text()


def refused(out: subprocess.CompletedProcess, *says: str) -> str:
    """Exit 2, no traceback, one line on stderr saying each of `says`; that line."""
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr and "Traceback" not in out.stdout, out.stderr[-2000:]
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    for s in says:
        assert s in lines[0], lines[0]
    return lines[0]


def scene_file(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def error_of(text: str, tmp_path: Path | None = None) -> SceneError:
    with pytest.raises(SceneError) as info:
        if tmp_path is None:
            scenes.parse(text)
        else:
            scenes.load(scene_file(tmp_path, text))
    msg = info.value.message()
    assert "\n" not in msg and info.value.allowed, msg
    return info.value


# -- the TOML parser's own limits -------------------------------------------------


@pytest.mark.parametrize("nest", ["[" * 5000 + "]" * 5000, "{a = " * 3000 + "1" + "}" * 3000])
def test_deep_nesting_is_a_scene_error(tmp_path, nest, cli_process):
    path = scene_file(tmp_path, MINIMAL + f"\n[render]\nshading = {nest}\n")
    line = refused(cli_process("validate", path), str(path), "nested too deeply")
    assert ":9:" in line  # the line of the nesting


def test_nesting_just_below_the_parsers_limit_is_a_scene_error(tmp_path):
    for depth in (100, 400, 900):
        e = error_of(MINIMAL + "[[sweeps]]\nkey = \"render.shadow_bias\"\nvalues = " + "[" * depth + "]" * depth + "\n")
        assert e.key.startswith("sweeps[0]") or "nested" in e.problem


def test_an_integer_of_5000_digits(tmp_path, cli_process):
    path = scene_file(tmp_path, MINIMAL + "[render]\nshadow_map_size = " + "9" * 5000 + "\n")
    line = refused(cli_process("validate", path), "4300 digits", ":8:")
    assert len(line) < 400  # the number itself is not printed


@pytest.mark.parametrize("key, value", [("camera.fov", "1" + "0" * 400), ("camera.near", "-" + "9" * 400),
                                        ("lights[0].position", "[1, 2, 3, 1" + "0" * 400 + "]")])
def test_an_integer_beyond_the_largest_float(key, value):
    table, k = key.split(".")
    text = MINIMAL.replace("[camera]\n", f"[camera]\n{k} = {value}\n") if table == "camera" else \
        MINIMAL + f"[[lights]]\n{k} = {value}\n"
    e = error_of(text)
    assert e.key.startswith(key) and "too large" in e.problem and len(e.message()) < 300


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + MINIMAL.encode())
    assert scenes.load(path).objects[0].shape == "sphere"


def test_an_empty_key_is_named_as_such():
    e = error_of(MINIMAL.replace("[camera]\n", '[camera]\n"" = 1\n'))
    assert e.key == 'camera.""' and "empty key" in e.problem
    e = error_of('"" = 1\n' + MINIMAL)
    assert e.key == '""' and "empty key" in e.problem


# -- odd files ----------------------------------------------------------------------


def test_a_fifo_as_the_scene_does_not_hang(tmp_path, cli_process):
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    refused(cli_process("validate", fifo, timeout=30), "named pipe (FIFO)", "regular file")
    assert time.perf_counter() - t0 < 30


def test_a_fifo_as_a_mesh_file_does_not_hang(tmp_path, cli_process):
    os.mkfifo(tmp_path / "m.ply")
    path = scene_file(tmp_path, MINIMAL.replace('shape = "sphere"', 'shape = "mesh"\nfile = "m.ply"'))
    refused(cli_process("validate", path, timeout=30), "objects[0].file", "named pipe")


@pytest.mark.parametrize("make, says", [
    (lambda p: p.mkdir(), "folder"),
    (lambda p: p.symlink_to("/dev/zero"), "character device"),
    (lambda p: p.symlink_to("/dev/null"), "character device"),
])
def test_odd_files_as_scene_and_mesh(tmp_path, make, says):
    make(tmp_path / "odd.toml")
    e = error_of_load(tmp_path / "odd.toml")
    assert says in e.problem
    make(tmp_path / "odd.stl")
    e = error_of(MINIMAL.replace('shape = "sphere"', 'shape = "mesh"\nfile = "odd.stl"'), tmp_path)
    assert e.key == "objects[0].file" and says in e.problem


def error_of_load(path: Path) -> SceneError:
    with pytest.raises(SceneError) as info:
        scenes.load(path)
    return info.value


def test_a_nul_byte_in_a_mesh_file_name(tmp_path):
    e = error_of(MINIMAL.replace('shape = "sphere"', 'shape = "mesh"\nfile = "a\\u0000.obj"'), tmp_path)
    assert e.key == "objects[0].file" and "NUL" in e.problem and "\x00" not in e.message()


# -- derived quantities ------------------------------------------------------------------


@pytest.mark.parametrize("change, key", [
    ("far = 1e300", "camera.far"),  # finite in double precision, infinite in the renderers'
    ("near = 1e-20\nfar = 1e20", "camera.near"),  # the reference was blank, phong drew
    ("fov = 5e-324", "camera"),
    ("near = 1e-300\nfar = 1e-299", "camera"),
])
def test_a_projection_that_overflows_or_is_singular(change, key):
    e = error_of(MINIMAL.replace("[camera]\n", f"[camera]\n{change}\n"))
    assert e.key == key and ("projection" in e.problem or "single precision" in e.problem), e.message()


@pytest.mark.parametrize("eye, target", [("[1e308, 0, 5]", "[-1e308, 0, 0]"), ("[0, 0, 1e308]", "[0, 0, 0]")])
def test_an_eye_or_target_far_beyond_single_precision(eye, target):
    text = MINIMAL.replace("eye = [0.0, 0.0, 5.0]", f"eye = {eye}").replace("target = [0.0, 0.0, 0.0]",
                                                                          f"target = {target}")
    e = error_of(text)
    assert e.key.startswith("camera.") and "single precision" in e.problem


def test_a_light_at_w_1e_320_is_infinitely_far():
    e = error_of(MINIMAL + "[[lights]]\nposition = [1, 2, 3, 1e-320]\n")
    assert e.key == "lights[0].position" and "w" in e.allowed


@pytest.mark.parametrize("scale", ["-7e-119", "[1, 1e-200, 1]", "1e30"])
def test_a_transform_that_underflows_or_overflows(scale):
    e = error_of(MINIMAL + f"scale = {scale}\n")
    assert e.key == "objects[0]" and "transform" in e.problem


def test_a_tiny_mirror_that_still_fits_is_flipped():
    """The mirror's sign comes from slogdet: a determinant that underflows in double
    precision (scale 1e-110 on each axis: 1e-330) still flips the winding."""
    from scenes.geometry import build

    tri = ('shape = "mesh"\nvertices = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\nfaces = [[0, 1, 2]]\n'
           'normals = "faceted"\n')
    mesh = build(scenes.parse(MINIMAL.replace('shape = "sphere"\n', tri) + "scale = [-1e-12, 1e-12, 1e-12]\n")).meshes[0]
    assert np.allclose(mesh.normals, [0, 0, 1])  # the front still faces +z after the flip


@pytest.mark.parametrize("key, says", [("sweeps", "cannot be swept"), ("name", "cannot be swept"),
                                       ("camera", "not a key path of one setting"),
                                       ("render.nothing", "render has no key nothing"),
                                       ("objects[0].colour", "objects has no key colour")])
def test_a_sweep_over_what_cannot_vary(key, says):
    e = error_of(MINIMAL + f'[[sweeps]]\nkey = "{key}"\nvalues = [1, 2]\n')
    assert e.key == "sweeps[0].key" and says in e.problem


def test_a_sweep_over_an_element_and_a_material_is_fine():
    s = scenes.parse(MINIMAL.replace('shape = "sphere"', 'shape = "sphere"\nmaterial = "m"')
                     + '[materials.m]\nshininess = 4\n'
                     + '[[sweeps]]\nkey = "camera.eye[1]"\nvalues = [0.5, 1]\n'
                     + '[[sweeps]]\nkey = "materials.m.shininess"\nvalues = [8, 16]\n')
    assert [sw.key for sw in s.sweeps] == ["camera.eye[1]", "materials.m.shininess"]


def test_a_sweep_is_bounded_by_the_triangle_budget():
    e = error_of(MINIMAL + '[[sweeps]]\nkey = "objects[0].tessellation"\nvalues = [16, 2048]\n')
    assert e.key == "sweeps[0].values[1]" and "budget" in e.problem


def test_a_sweep_of_too_many_values():
    values = ", ".join(str(0.001 * i) for i in range(65))
    e = error_of(MINIMAL + f'[[sweeps]]\nkey = "render.shadow_bias"\nvalues = [{values}]\n')
    assert e.key == "sweeps[0].values" and "64" in e.allowed


# -- mesh files that lie -------------------------------------------------------------


def ply_header(fmt: str, vertices: int, faces: int) -> bytes:
    return (f"ply\nformat {fmt} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n").encode()


def mesh_scene(tmp_path: Path, name: str) -> Path:
    return scene_file(tmp_path, MINIMAL.replace('shape = "sphere"', f'shape = "mesh"\nfile = "{name}"'))


@pytest.mark.parametrize("fmt", ["binary_little_endian", "ascii"])
def test_a_ply_claiming_a_billion_vertices_is_refused_at_once(tmp_path, fmt, cli_process):
    (tmp_path / "big.ply").write_bytes(ply_header(fmt, 10**9, 1))
    t0 = time.perf_counter()
    out = cli_process("validate", mesh_scene(tmp_path, "big.ply"), timeout=60)
    refused(out, "big.ply", "1,000,000,000 vertices")
    assert time.perf_counter() - t0 < 30


@pytest.mark.parametrize("fmt, body, says", [
    ("binary_little_endian", struct.pack("<9f", *range(9)), "truncated"),  # 3 of 1000 vertices
    ("ascii", b"0 0 0\n1 0 0\n", "truncated"),
    ("ascii", b"0 0 0\n1 0 0\n0 1 0\n" * 334 + b"3 0 1 x\n", "line 1012: 'x' is not a number"),
])
def test_a_truncated_or_malformed_ply(tmp_path, fmt, body, says):
    (tmp_path / "t.ply").write_bytes(ply_header(fmt, 1000, 1) + body)
    e = error_of_load(mesh_scene(tmp_path, "t.ply"))
    assert e.key == "objects[0].file" and "t.ply" in e.problem and says in e.problem


def test_a_ply_face_index_outside_its_vertices(tmp_path):
    (tmp_path / "i.ply").write_bytes(ply_header("ascii", 3, 1) + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    e = error_of_load(mesh_scene(tmp_path, "i.ply"))
    assert "vertex index 7" in e.problem


def test_a_truncated_stl(tmp_path):
    (tmp_path / "t.stl").write_bytes(b"\0" * 80 + struct.pack("<I", 10**6) + b"\0" * 100)
    e = error_of_load(mesh_scene(tmp_path, "t.stl"))
    assert "t.stl" in e.problem and "50,000,084 bytes" in e.problem


def test_an_stl_of_more_triangles_than_the_budget(tmp_path):
    n = budget.MAX_TRIANGLES + 1
    with open(tmp_path / "b.stl", "wb") as f:  # sparse: the right size, no data written
        f.write(b"\0" * 80 + struct.pack("<I", n))
        f.truncate(84 + 50 * n)
    e = error_of_load(mesh_scene(tmp_path, "b.stl"))
    assert "budget" in e.problem and f"{n:,}" in e.problem


@pytest.mark.parametrize("suffix", [".ply", ".stl"])
def test_a_mesh_with_nan_names_its_file(tmp_path, suffix):
    import pyvista as pv

    s = pv.Sphere(theta_resolution=8, phi_resolution=8)
    pts = np.asarray(s.points).copy()
    pts[3] = np.nan
    pv.PolyData(pts, np.asarray(s.faces)).save(tmp_path / f"nan{suffix}")
    e = error_of_load(mesh_scene(tmp_path, f"nan{suffix}"))
    assert f"nan{suffix}" in e.problem and "NaN" in e.problem


def test_the_readers_agree_with_pyvista(tmp_path):
    import pyvista as pv

    s = pv.Sphere(theta_resolution=10, phi_resolution=7)
    s = pv.PolyData(np.asarray(s.points), np.asarray(s.faces))
    quads = pv.Plane(i_resolution=3, j_resolution=2)
    for mesh, name, binary in ((s, "a.ply", False), (s, "b.ply", True), (s, "c.stl", True), (s, "d.stl", False),
                               (quads, "q.ply", True), (quads, "qa.ply", False)):
        mesh.save(tmp_path / name, binary=binary)
        p, f, _ = meshfiles.read(tmp_path / name)
        tri = mesh.triangulate()
        assert len(f) == tri.n_cells
        np.testing.assert_allclose(np.sort(p, 0), np.sort(np.asarray(mesh.points, np.float64), 0), atol=1e-6)
        area = np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1).sum() / 2
        assert area == pytest.approx(tri.area, rel=1e-6)
        if mesh is s:  # triangles as they are: the same ones (quads may be split on the other diagonal)
            want = np.asarray(tri.points)[tri.regular_faces]
            np.testing.assert_allclose(np.sort(p[f].reshape(-1, 9), 0), np.sort(want.reshape(-1, 9), 0), atol=1e-6)


# -- the triangle and memory budgets ------------------------------------------------------


@pytest.mark.parametrize("shape", ["teapot", "sphere", "cube"])
def test_tessellation_2048_is_refused_by_the_triangle_budget(tmp_path, shape, cli_process):
    path = scene_file(tmp_path, MINIMAL.replace('shape = "sphere"', f'shape = "{shape}"\ntessellation = 2048'))
    t0 = time.perf_counter()
    refused(cli_process("validate", path), "objects[0].tessellation", "triangles", "budget")
    assert time.perf_counter() - t0 < 30


def test_the_triangle_estimate_bounds_the_shapes():
    from scenes.geometry import SHAPES

    for shape, fn in SHAPES.items():
        for n in (1, 3, 8, 33):
            assert len(fn(n)[1]) <= budget.shape_triangles(shape, n), (shape, n)


def big(res: int, extra: str = "") -> scenes.Scene:
    return scenes.parse(MINIMAL.replace("[camera]\n", f"[camera]\nresolution = [{res}, {res}]\n") + extra)


def test_the_budget_names_cause_estimate_limit_and_what_to_lower(monkeypatch):
    monkeypatch.setenv(budget.ENV, "1G")
    with pytest.raises(BudgetError) as info:
        budget.check(big(4096), "phong")
    msg = info.value.message()
    assert info.value.key == "camera.resolution"
    est = budget.estimate(big(4096), "phong").total
    assert est > 4096 * 4096 * 50 and budget.fmt(est) in msg and "1.07 GB" in msg and "LIGHTGAP_MAX_MEMORY=1G" in msg
    assert "lower camera.resolution or render.supersampling or raise --max-memory" in msg
    with pytest.raises(BudgetError, match="render.shadow_map_size"):
        budget.check(big(64, '[[lights]]\nposition = [0, 3, 0, 1]\n[render]\nshadows = "map"\n'
                             'shadow_map_size = 16384\n'), "phong")
    assert budget.check(big(64), "phong").total < 2**30


def test_supersampling_past_mitsubas_ray_count():
    with pytest.raises(BudgetError, match="2³²"):
        budget.check(big(8192, "[render]\nsupersampling = 16\n"), "phong")


def test_max_memory_on_the_command_line(tmp_path, cli_process):
    path = scene_file(tmp_path, MINIMAL.replace("[camera]\n", "[camera]\nresolution = [2048, 2048]\n"))
    line = refused(cli_process("render", path, "-o", tmp_path / "x.exr", "--max-memory", "100M"),
                   "phong would need about", "105 MB", "--max-memory")
    assert "camera.resolution" in line
    refused(cli_process("render", path, "-o", tmp_path / "x.exr", env={budget.ENV: "100M"}), "LIGHTGAP_MAX_MEMORY")
    refused(cli_process("render", path, "-o", tmp_path / "x.exr", env={budget.ENV: "lots"}),
            "LIGHTGAP_MAX_MEMORY=lots: is not a size", "4G")
    assert not (tmp_path / "x.exr").exists()


PEAK_SCRIPT = """
import resource, sys, warnings
warnings.simplefilter("ignore")
import scenes, phong, reference
from scenes import budget
kind, text, spp = sys.argv[1], sys.argv[2], int(sys.argv[3])
scene = scenes.parse(text)
small = scenes.parse(text.replace("resolution = [", "resolution = [16, 12] #"))
render = {"phong": lambda s: phong.render(s, shading="phong"),
          "opengl": lambda s: phong.render(s, backend="opengl"),
          "reference": lambda s: reference.render(s, spp=spp, max_depth=2)}[kind]
def status(field):  # kB in /proc/self/status
    return next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith(field + ":"))
render(small)  # imports, compiled kernels: not the frame's
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # reset the high-water mark (VmHWM) to the current resident size
base = status("VmRSS")
render(scene)
print(status("VmHWM") - base, budget.estimate(scene, kind).total)
"""


@pytest.mark.parametrize("kind, size, extra, spp", [
    ("phong", 1024, "", 1), ("phong", 512, "[render]\nsupersampling = 2\n", 1), ("reference", 512, "", 16),
    ("opengl", 256, '[render]\nshadows = "map"\nshadow_map_size = 2048\n', 1)])
def test_the_estimates_bound_the_measured_peaks(kind, size, extra, spp):
    text = (MINIMAL.replace("[camera]\n", f"[camera]\nresolution = [{size}, {size}]\n")
            + "[[lights]]\nposition = [1, 2, 3, 1]\n" + extra)
    out = subprocess.run([sys.executable, "-c", PEAK_SCRIPT, kind, text, str(spp)], capture_output=True,
                         text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    measured, estimated = map(float, out.stdout.split())
    assert measured <= estimated, (measured, estimated)
    assert estimated < 4 * measured + budget.FIXED_BYTES + 2**24, "an estimate from far above refuses renders that fit"


RLIMIT_SCRIPT = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({limit},) * 2)
import scenes, phong
from scenes.budget import BudgetError
small = scenes.parse({small!r})
phong.render(small)  # a render that fits runs under the limit
big = scenes.parse({big!r})
def status(field):  # bytes, from /proc/self/status
    return next(int(l.split()[1]) * 1024 for l in open("/proc/self/status") if l.startswith(field + ":"))
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # the high-water mark from here on
before = status("VmRSS")
try:
    phong.render(big)
except BudgetError as e:
    print("REFUSED", status("VmHWM") - before, e.message())
    sys.exit(0)
print("RENDERED")
"""


def test_the_estimate_refuses_before_allocating_under_an_address_space_limit():
    """In a process limited to 4 GB of address space, a 4096² × 4² render (~67 GB) is
    refused by the estimate: no MemoryError, no crash, and refusing it allocates
    nothing to speak of (the peak grows by less than 64 MB)."""
    small = MINIMAL.replace("[camera]\n", "[camera]\nresolution = [64, 48]\n")
    large = MINIMAL.replace("[camera]\n", "[camera]\nresolution = [4096, 4096]\n") + "[render]\nsupersampling = 4\n"
    code = RLIMIT_SCRIPT.format(limit=4 << 30, small=small, big=large)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.startswith("REFUSED"), out.stdout + out.stderr[-3000:]
    _, grown, msg = out.stdout.split(" ", 2)
    assert int(grown) < 64 << 20
    assert "address space left" in msg and budget.fmt(budget.estimate(scenes.parse(large), "phong").total) in msg


def test_reference_passes_stay_under_mitsubas_limit_and_the_memory_left(monkeypatch):
    import reference
    from reference.render import sampler_count, valid_floor

    s = scenes.parse(MINIMAL.replace("[camera]\n", "[camera]\nresolution = [320, 240]\n"))
    assert budget.pass_spp(s) * 320 * 240 <= 2**32 - 1
    sizes = budget.pass_sizes(1 << 20, budget.pass_spp(s), valid_floor)
    assert sum(sizes) == 1 << 20 and all(sampler_count(n) == n for n in sizes)
    assert max(sizes) * 320 * 240 < 2**32
    # a real render under a limit that leaves room for 4 samples a pixel per pass
    s = scenes.parse(MINIMAL.replace("[camera]\n", "[camera]\nresolution = [40, 30]\n")
                     + "[[lights]]\nposition = [0, 3, 3, 1]\n")
    est = budget.estimate(s, "reference")
    room = est.total + 3 * 40 * 30 * budget.REFERENCE_BYTES_PER_SAMPLE + 100
    monkeypatch.setenv(budget.ENV, str(int(room)))
    assert budget.pass_spp(s) == 4
    frame = reference.render(s, spp=16, max_depth=2)
    assert frame.metadata["spp"] == 16 and max(frame.metadata["pass_spp"]) <= 4
    assert frame.metadata["passes"] >= 4 and np.isfinite(frame.rgb).all()


def test_more_passes_than_seeds_is_refused(monkeypatch):
    import reference

    s = scenes.parse(MINIMAL.replace("[camera]\n", "[camera]\nresolution = [40, 30]\n"))
    est = budget.estimate(s, "reference")
    monkeypatch.setenv(budget.ENV, str(int(est.total + 100)))  # room for one sample a pixel a pass
    with pytest.raises(BudgetError, match="4,096 passes") as info:
        reference.render(s, spp=4096)
    assert info.value.key == "reference.spp" and "at most 1,000 spp" in info.value.allowed


def test_opengl_past_the_drivers_framebuffer_limit():
    from phong import opengl
    from phong.egl import context

    side = context().max_size
    s = scenes.parse(MINIMAL.replace("[camera]\n", f"[camera]\nresolution = [{min(side, 16384)}, 8]\n")
                     + "[render]\nsupersampling = 2\n")
    with pytest.raises(BudgetError, match="GL_MAX_RENDERBUFFER_SIZE") as info:
        opengl.render(s)
    assert "lower camera.resolution or render.supersampling" in info.value.message()


def test_opengl_at_16384_squared_is_a_clear_error(tmp_path, cli_process):
    """Within GL_MAX_RENDERBUFFER_SIZE, but more than llvmpipe allocates (its colour
    buffers stop at 2 GiB): "framebuffer incomplete" becomes a one-line exit 2."""
    path = scene_file(tmp_path, MINIMAL.replace("[camera]\n", "[camera]\nresolution = [16384, 16384]\n"))
    out = cli_process("render", path, "--renderer", "opengl", "-o", tmp_path / "x.exr", timeout=300)
    refused(out, "camera.resolution", "lower camera.resolution or render.supersampling")
    assert not (tmp_path / "x.exr").exists()


# -- the terminal ------------------------------------------------------------------


def test_control_characters_from_a_scene_never_reach_the_terminal(tmp_path, cli_process):
    forged = 'name = "x\\u001b[2J\\nok     forged.toml  (1 objects)"\n'
    path = scene_file(tmp_path, forged + MINIMAL)
    line = refused(cli_process("validate", path), "control characters", "\\x1b[2J\\nok")
    assert "\x1b" not in line
    path = scene_file(tmp_path, MINIMAL.replace('shape = "sphere"', 'shape = "mesh"\nfile = "a\\u001b]0;t\\u0007.ply"'))
    out = cli_process("validate", path)
    line = refused(out, "\\x1b]0;t\\x07.ply")
    assert "\x1b" not in out.stderr and "\x07" not in out.stderr


def test_printable_keeps_one_line():
    from scenes.errors import printable

    assert printable("a\nb\x1b[31m\u202ec\té") == "a\\nb\\x1b[31m\\u202ec\\té"
    assert printable("a\nb\x1b", keep="\n") == "a\nb\\x1b"
    e = SceneError("bad\nline", file="f\x1b.toml", key="k\n")
    assert "\n" not in e.message() and "\x1b" not in e.message()


# -- output folders -----------------------------------------------------------------


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def report_dir(path: Path, text: str) -> Path:
    from reports.outdir import MARKER, MARKER_TEXT

    path.mkdir(parents=True)
    (path / "index.html").write_text(text)
    (path / MARKER).write_text(MARKER_TEXT)
    return path


def test_a_killed_runs_temporary_folder_is_cleaned_by_the_next_run(tmp_path):
    from reports.outdir import check_output

    out = tmp_path / "rep"
    code = ("import sys, time; sys.path.insert(0, sys.argv[2]); from reports.outdir import temp_dir_for; "
            "t = temp_dir_for(sys.argv[1]); (t / 'half.html').write_text('x'); print(t, flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code, str(out), str(ROOT)], stdout=subprocess.PIPE, text=True)
    tmp = Path(p.stdout.readline().strip())
    assert tmp.is_dir() and tmp.name.startswith(".rep.tmp-")
    check_output(out)  # the run is alive: its folder is left alone
    assert tmp.is_dir()
    p.send_signal(signal.SIGKILL)
    p.wait()
    with pytest.warns(RuntimeWarning, match="unfinished report"):
        check_output(out)
    assert not tmp.exists()
    legacy = tmp_path / ".rep.tmp-k3j_x9a1"  # an older lightgap's, no pid: stale after an hour
    legacy.mkdir()
    os.utime(legacy, (time.time() - 7200,) * 2)
    with pytest.warns(RuntimeWarning):
        check_output(out)
    assert not legacy.exists()


def test_a_crash_between_the_renames_is_undone_by_the_next_run(tmp_path):
    from reports.outdir import check_output

    out = tmp_path / "rep"
    old = report_dir(tmp_path / f".rep.old-{dead_pid()}", "old")  # -o missing: the new one never arrived
    with pytest.warns(RuntimeWarning, match="restored the previous report"):
        check_output(out)
    assert (out / "index.html").read_text() == "old" and not old.exists()
    old = report_dir(tmp_path / f".rep.old-{dead_pid()}", "older")  # -o there: the swap went through
    with pytest.warns(RuntimeWarning, match="removed"):
        check_output(out)
    assert (out / "index.html").read_text() == "old" and not old.exists()


def test_the_old_report_comes_back_when_the_new_one_fails_to_arrive(tmp_path, monkeypatch):
    from reports import outdir

    out = report_dir(tmp_path / "rep", "old")
    tmp = outdir.temp_dir_for(out)
    (tmp / "index.html").write_text("new")
    monkeypatch.setattr(outdir, "exchange", lambda a, b: False)  # a file system without RENAME_EXCHANGE
    real = os.replace

    def second_rename_fails(src, dst):
        if Path(src) == tmp:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(outdir.os, "replace", second_rename_fails)
    with pytest.raises(OSError):
        outdir.replace_dir(tmp, out)
    assert (out / "index.html").read_text() == "old"
    monkeypatch.setattr(outdir.os, "replace", real)
    outdir.replace_dir(tmp, out)
    assert (out / "index.html").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_the_exchange_replaces_a_report_in_one_step(tmp_path):
    from reports import outdir

    out = report_dir(tmp_path / "rep", "old")
    tmp = outdir.temp_dir_for(out)
    (tmp / "index.html").write_text("new")
    assert outdir.exchange(tmp, tmp)  # renameat2 is there (Linux)
    outdir.replace_dir(tmp, out)
    assert (out / "index.html").read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


@pytest.mark.parametrize("previous", [None, "old"])
def test_output_into_the_working_folder(tmp_path, monkeypatch, previous):
    """`compare -o .`: the working folder (empty, or a previous report) takes the report."""
    from reports.outdir import MARKER, check_output, replace_dir, temp_dir_for

    here = report_dir(tmp_path / "here", previous) if previous else tmp_path / "here"
    here.mkdir(exist_ok=True)
    monkeypatch.chdir(here)
    check_output(Path("."))
    tmp = temp_dir_for(Path("."))
    assert tmp.parent == tmp_path  # beside the folder, not inside it
    (tmp / "index.html").write_text("new")
    replace_dir(tmp, Path("."))
    assert (here / "index.html").read_text() == "new" and (here / MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here"]
    assert Path(os.getcwd()) == here and here.exists()


# -- property-based: nothing but SceneError ---------------------------------------------


SETTINGS = {t: list(keys) for t, keys in scenes.loader.SCHEMAS.items()}
odd_text = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)
leaf = st.one_of(st.integers(min_value=-(10**30), max_value=10**30), st.floats(allow_nan=True, allow_infinity=True),
                 st.booleans(), odd_text, st.sampled_from(["sphere", "mesh", "smooth", "phong", "map", "x.ply"]))
value = st.recursive(leaf, lambda inner: st.lists(inner, max_size=5) | st.dictionaries(odd_text, inner, max_size=3),
                     max_leaves=12)


def toml_value(v) -> str:
    import json
    import math

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, (int, str)):
        return json.dumps(v) if isinstance(v, str) else str(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


EMPTY_KEY, SPHERE = '""', 'shape = "sphere"'


@st.composite
def scene_documents(draw) -> str:
    """A document near the schema: MINIMAL with some keys set to arbitrary values."""
    lines = [MINIMAL]
    for table in draw(st.lists(st.sampled_from(sorted(SETTINGS)), max_size=3, unique=True)):
        keys = draw(st.lists(st.sampled_from(SETTINGS[table] + ["", "bogus"]), min_size=1, max_size=3, unique=True))
        head = {"lights": "[[lights]]", "objects": "[[objects]]", "materials": "[materials.m]"}.get(table, f"[{table}]")
        body = "\n".join(f"{k or EMPTY_KEY} = {toml_value(draw(value))}" for k in keys)
        if table == "camera":
            lines[0] = MINIMAL.replace("[camera]\n", "[camera]\n" + "\n".join(
                ln for ln in body.splitlines() if not ln.startswith(("eye ", "target "))) + "\n")
        else:
            shape = SPHERE if table == "objects" and "shape" not in keys else ""
            lines.append(f"{head}\n{shape}\n{body}\n")
    if draw(st.booleans()):
        key = draw(st.sampled_from(["render.shadow_bias", "sweeps", "camera.fov", "objects[0].tessellation", "x"]))
        values = draw(st.lists(leaf, min_size=1, max_size=3))
        lines.append(f"[[sweeps]]\nkey = {toml_value(key)}\nvalues = {toml_value(values)}\n")
    return "\n".join(lines)


@BOUNDED
@given(scene_documents())
def test_generated_documents_load_or_raise_scene_error(text):
    try:
        s = scenes.parse(text)
    except SceneError as e:
        msg = e.message()
        assert "\n" not in msg and msg.isprintable(), msg
        return
    assert s.objects


@BOUNDED
@given(st.binary(max_size=200), st.integers(0, len(MINIMAL)))
def test_mangled_scene_bytes_raise_only_scene_error(tmp_path, junk, at):
    path = tmp_path / "m.toml"
    data = MINIMAL.encode()
    path.write_bytes(data[:at] + junk + data[at:])
    try:
        scenes.load(path)
    except SceneError as e:
        assert "\n" not in e.message()


def _valid_mesh_bytes():
    import pyvista as pv

    s = pv.Sphere(theta_resolution=5, phi_resolution=4)
    s = pv.PolyData(np.asarray(s.points), np.asarray(s.faces))
    out = {}
    folder = Path(os.environ.get("TMPDIR", "/tmp")) / f"lightgap-hostile-{os.getpid()}"
    folder.mkdir(exist_ok=True)
    for name, binary in (("a.ply", True), ("b.ply", False), ("c.stl", True), ("d.stl", False)):
        s.save(folder / name, binary=binary)
        out[name] = (folder / name).read_bytes()
        (folder / name).unlink()
    folder.rmdir()
    return out


VALID_MESHES = None


@st.composite
def mangled_meshes(draw):
    global VALID_MESHES
    if VALID_MESHES is None:
        VALID_MESHES = _valid_mesh_bytes()
    name = draw(st.sampled_from(sorted(VALID_MESHES)))
    data = bytearray(VALID_MESHES[name])
    for _ in range(draw(st.integers(1, 4))):
        how = draw(st.sampled_from(["cut", "flip", "insert", "number"]))
        i = draw(st.integers(0, max(len(data) - 1, 0)))
        if how == "cut":
            data = data[:i]
        elif how == "flip" and data:
            data[i] = draw(st.integers(0, 255))
        elif how == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=16))
        else:  # a header count or a binary count replaced by a large one
            big_n = draw(st.sampled_from([0, 1, 2**31 - 1, 10**9, 2**32 - 1]))
            if name.endswith(".stl") and len(data) >= 84 and draw(st.booleans()):
                data[80:84] = struct.pack("<I", big_n)
            else:
                data = bytearray(bytes(data).replace(b"vertex 3", f"vertex {big_n}".encode(), 1)
                                 .replace(b"face 6", f"face {big_n}".encode(), 1))
    return name, bytes(data)


@BOUNDED
@given(mangled_meshes())
def test_mangled_mesh_files_read_or_raise_scene_error(tmp_path, mesh):
    name, data = mesh
    path = tmp_path / name
    path.write_bytes(data)
    try:
        p, f, n = meshfiles.read(path)
    except SceneError as e:
        assert name in e.message() and "\n" not in e.message()
        return
    assert p.ndim == 2 and p.shape[1] == 3 and f.ndim == 2 and f.shape[1] == 3
    assert n is None or n.shape == p.shape
