"""Reports on a dask.distributed cluster: a LocalCluster of 2 single-threaded
worker processes, tiny scenes (32×24, a few samples), real Mitsuba renders."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import scenes
from reference import chunks
from reports import cluster
from reports.cli import main

ROOT = Path(__file__).resolve().parents[1]
LIGHTGAP = str(Path(sys.executable).parent / "lightgap")

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
TET_PLY = (SCENES / "cluster-tet.ply").read_text()
TET = (SCENES / "cluster-tet.toml").read_text()


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory) -> Path:
    """Two tiny scenes: the suite's tube at 32×24, and a tetrahedron read from a PLY file."""
    d = tmp_path_factory.mktemp("scenes")
    (d / "meshes").mkdir()
    (d / "meshes" / "tet.ply").write_text(TET_PLY)
    (d / "tet.toml").write_text(TET)
    tube, n = re.subn(r"(?m)^resolution = \[.*\]$", "resolution = [32, 24]",
                      (ROOT / "scenes" / "suite" / "two-sided.toml").read_text())
    assert n == 1
    (d / "tube.toml").write_text(tube)
    return d


@pytest.fixture(scope="module")
def local_cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def session(local_cluster):
    s = cluster.connect(scheduler=local_cluster.scheduler_address)
    yield s
    s.close()


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


# -- the chunk plan ------------------------------------------------------------------


def test_chunk_plan_is_a_function_of_spp_alone():
    p = chunks.plan(70)  # 70 → the sampler's 8 × 9 = 72
    assert [c.spp for c in p] == [16, 16, 16, 16, 8] and [c.k for c in p] == [0, 1, 2, 3, 4]
    assert sum(c.spp for c in chunks.plan(10 ** 6)) >= 10 ** 6 and len(chunks.plan(10 ** 6)) < 1024


def test_one_chunk_is_the_in_process_render(scene_dir):
    import reference

    s = scenes.load(scene_dir / "tube.toml")
    a, b = reference.render(s, spp=16, seed=3), chunks.render(s, spp=16, seed=3)
    assert np.array_equal(a.rgba, b.rgba) and np.array_equal(a.layers["variance"], b.layers["variance"])


def test_the_cluster_renders_the_chunk_plan_to_the_bit(session, scene_dir):
    s = scenes.load(scene_dir / "tet.toml")
    here = chunks.render(s, spp=48, seed=5)
    there = session.reference(s, spp=48, seed=5)
    assert there.metadata["chunks"] == 3 and there.metadata["spp"] == 48
    for k in ("direct", "indirect", "variance"):
        assert np.array_equal(here.layers[k], there.layers[k]), k
    assert np.array_equal(here.rgba, there.rgba)
    # a different seed is another estimate of the same image
    other = session.reference(s, spp=48, seed=6)
    assert not np.array_equal(other.rgba, there.rgba)


def test_mesh_files_travel_as_bytes(session, scene_dir):
    s = scenes.load(scene_dir / "tet.toml")
    payload = cluster.pack(s)
    assert list(payload["files"]) == ["tet.ply"] and payload["files"]["tet.ply"].startswith(b"ply")
    where = session.client.submit(lambda p: str(cluster.unpack(p).objects[0].file), payload).result()
    assert "lightgap-worker-files" in where and Path(where).read_bytes() == (scene_dir / "meshes" / "tet.ply").read_bytes()


# -- reports -----------------------------------------------------------------------------


def test_cluster_report_equals_the_in_process_report(local_cluster, scene_dir, tmp_path, monkeypatch):
    from reference import cache

    here, there = tmp_path / "here", tmp_path / "there"
    assert main(["report", str(scene_dir), "--quick", "-o", str(here)]) == 0
    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    assert main(["report", str(scene_dir), "--quick", "-o", str(there),
                 "--scheduler", local_cluster.scheduler_address]) == 0
    assert {e.scene for e in cache.entries()} == {"tube", "tet"}  # the client stored the cluster's references
    files = _files(here)
    assert "results.json" in files and "tube/index.html" in files and "tet/index.html" in files
    assert files == _files(there)
    for name in ("tube", "tet"):
        a, b = (json.loads((r / name / "results.json").read_text()) for r in (here, there))
        assert a["status"] == b["status"] and len(a["chain"]) == len(b["chain"]) and a["speed"] and b["speed"]
        for metric in ("rmse", "relmse", "flip", "ciede2000"):  # errors: their noise floor is a distance too
            x, y = a["metrics"][metric], b["metrics"][metric]
            assert abs(x["value"] - y["value"]) <= max(x["noise_floor"], y["noise_floor"]), (name, metric)
    page = (there / "tet" / "index.html").read_text()
    assert "speed–accuracy timed on worker tcp://" in page and local_cluster.scheduler_address in page
    assert local_cluster.scheduler_address in (there / "index.html").read_text()


def test_a_worker_killed_mid_report_still_gives_a_complete_report(local_cluster, session, scene_dir, tmp_path,
                                                                   monkeypatch):
    monkeypatch.setenv("LIGHTGAP_NO_CACHE", "1")  # every reference is rendered: there is work to interrupt
    out = tmp_path / "r"
    rc = {}
    t = threading.Thread(target=lambda: rc.setdefault("rc", main(
        ["report", str(scene_dir / "tet.toml"), "--quick", "-o", str(out),
         "--scheduler", local_cluster.scheduler_address])))
    t.start()
    client = session.client
    deadline = time.time() + 60
    busy = None  # a worker seen with a task (one look: a task may end between two)
    while busy is None and time.time() < deadline:
        busy = next((w for w, tasks in client.processing().items() if tasks), None)
        time.sleep(0 if busy else 0.02)
    assert busy is not None, "no worker ever had a task"
    pid = client.run(os.getpid, workers=[busy])[busy]
    os.kill(pid, signal.SIGKILL)
    t.join(timeout=300)
    assert not t.is_alive() and rc["rc"] == 0
    assert {"index.html", "results.json", "tet/index.html", "tet/reference.exr"} <= _files(out)
    index = (out / "index.html").read_text()
    assert "failed" not in [s["status"] for s in json.loads((out / "results.json").read_text())["scenes"]]
    assert "tet" in index and "ran by" in index
    client.wait_for_workers(2, timeout=60)  # the nanny starts a new one


def test_an_unreachable_scheduler_is_exit_2_naming_it(scene_dir, tmp_path):
    out = tmp_path / "r"
    t0 = time.perf_counter()
    p = subprocess.run([LIGHTGAP, "report", str(scene_dir / "tube.toml"), "-o", str(out),
                        "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "tcp://127.0.0.1:9" in p.stderr and "cannot reach" in p.stderr and "Traceback" not in p.stderr
    assert time.perf_counter() - t0 < 30  # the connection gives up after 5 s; Python and imports the rest
    assert not out.exists() and not list(tmp_path.glob(".r.tmp-*"))


def test_a_missing_scheduler_file_is_exit_2(scene_dir, tmp_path, capsys):
    assert main(["report", str(scene_dir / "tube.toml"), "-o", str(tmp_path / "r"),
                 "--scheduler-file", str(tmp_path / "nowhere.json")]) == 2
    assert "nowhere.json" in capsys.readouterr().err


def test_a_mismatched_version_is_a_clear_error(session, scene_dir):
    with pytest.raises(cluster.ClusterError, match=r"client runs 0\.0\.0-other; tcp://.* runs "):
        cluster.check_versions(session.client, "0.0.0-other")
    # and a task checks it on the worker, before it renders anything
    payload = cluster.pack(scenes.load(scene_dir / "tube.toml"))
    fut = session.client.submit(cluster.chunk_task, payload, {"spp": 16, "seed": 0}, 0, 16, "0.0.0-other")
    with pytest.raises(cluster.ClusterError, match=rf"runs lightgap {cluster.version()}, the client 0\.0\.0-other"):
        fut.result()


def test_compare_and_check_take_the_cluster_options(local_cluster, scene_dir, tmp_path, capsys):
    addr = local_cluster.scheduler_address
    page = tmp_path / "c"
    assert main(["compare", str(scene_dir / "tet.toml"), "--quick", "-o", str(page), "--scheduler", addr]) == 0
    html = (page / "index.html").read_text()
    assert addr in html and "speed–accuracy timed on worker tcp://" in html
    # baselines written here, checked against fresh renders on the cluster (another estimate: the Z-test)
    base = str(tmp_path / "b")
    assert main(["check", str(scene_dir / "tube.toml"), "--baseline", base, "--update"]) == 0
    assert main(["check", str(scene_dir / "tube.toml"), "--baseline", base, "--scheduler", addr]) == 0
    assert "all 2 checks pass" in capsys.readouterr().out


def test_ctrl_c_cancels_the_cluster_and_leaves_no_report(scene_dir, tmp_path):
    out = tmp_path / "r"
    p = subprocess.Popen([LIGHTGAP, "report", str(scene_dir), "--quick", "-o", str(out), "--workers", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, LIGHTGAP_NO_CACHE="1"),
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = ""
    while "reference chunks" not in seen:  # the cluster is up and has work
        ch = p.stderr.read(1)
        assert ch, f"the report ended before it rendered: {seen}"
        seen += ch
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".r.*"))


def test_a_scene_failing_on_every_retry_is_a_failed_scene(local_cluster, scene_dir, tmp_path, monkeypatch):
    """A worker that cannot write a scene's mesh files (a file stands where their
    folder goes) fails that scene's tasks on every retry: a failed scene, the other written."""
    import shutil
    import tempfile

    monkeypatch.setenv("LIGHTGAP_NO_CACHE", "1")
    tet = scene_dir / "tet.toml"
    blocker = Path(tempfile.gettempdir()) / "lightgap-worker-files" / cluster.pack(scenes.load(tet))["key"]
    blocker.parent.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(blocker, ignore_errors=True)
    blocker.write_text("not a folder")
    out = tmp_path / "r"
    try:
        rc = main(["report", str(tet), str(scene_dir / "tube.toml"), "--quick", "-o", str(out),
                   "--scheduler", local_cluster.scheduler_address])
    finally:
        blocker.unlink()
    assert rc == 1
    status = {s["name"]: s["status"] for s in json.loads((out / "results.json").read_text())["scenes"]}
    assert status["tet"] == "failed" and status["tube"] != "failed"
    assert "FileExistsError" in (out / "tet" / "index.html").read_text()
    assert (out / "tube" / "reference.exr").is_file()
