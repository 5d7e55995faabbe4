"""`lightgap compare` and `lightgap report` end to end on a tiny scene."""

import os
import re
from pathlib import Path

import pytest

from reports.cli import main

# the shared tiny scene (conftest) with one sweep
SWEEP = '\n[[sweeps]]\nkey = "objects[0].tessellation"\nvalues = [6, 12]\n'


@pytest.fixture
def tiny(tmp_path, tiny_text) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(tiny_text + SWEEP)
    return p


def test_compare_end_to_end(tiny, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(tiny), "-o", str(out), "--quick"]) == 0
    text = capsys.readouterr().out
    for word in ("RMSE", "FLIP", "SSIM", "noise floor", "interpolation", "indirect vs ambient", "best-fit ambient"):
        assert word in text
    page = (out / "index.html").read_text()
    assert "quick run" in page and "One cause at a time" in page and "Speed against accuracy" in page
    for f in ("local.png", "local.exr", "reference.png", "reference.exr", "data.js", "waterfall.png",
              "speed.png", "chromaticity.png", "assets/style.css", "assets/viewer.js"):
        assert (out / f).is_file(), f
    # no absolute or remote links: the folder works anywhere, offline
    assert "http://" not in page and "https://" not in page and 'src="/' not in page and 'href="/' not in page
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".cmp")]
    assert (out / ".lightgap-report").is_file()  # so the next run may replace it


def test_report_records_a_failure_and_goes_on(tiny, tmp_path, capsys):
    bad = tmp_path / "broken.toml"
    bad.write_text('name = "broken"\n[camera]\neye = [0, 0, 1]\n')  # no target, no objects
    out = tmp_path / "rep"
    (out).mkdir()
    (out / ".lightgap-report").write_text("")  # a previous report
    (out / "old.txt").write_text("the previous report")
    rc = main(["report", str(tiny), str(bad), "-o", str(out), "--quick"])
    assert rc == 1
    text = capsys.readouterr().out
    assert "FAILED broken" in text and "camera.target" in text and "ok     tiny" in text
    index = (out / "index.html").read_text()
    assert "broken" in index and "failed" in index and "camera.target" in index
    assert "tiny/index.html" in index
    assert (out / "tiny" / "index.html").is_file()
    page = (out / "broken" / "index.html").read_text()
    assert "camera.target" in page
    assert "eye = [0, 0, 1]" in page  # the scene file, though it did not load
    # the failed scene's time: the same on its page and in the index
    took = re.search(r"after ([0-9.]+ m?s)<", page).group(1)
    row = re.search(r'<tr class="failed">(.*?)</tr>', index, re.S).group(1)
    assert f">{took}</td>" in row, (took, row)
    assert not (out / "old.txt").exists()  # replaced as a whole
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_report_interrupted_leaves_no_half_written_folder(tiny, tmp_path, monkeypatch):
    from reports import batch, html

    out = tmp_path / "rep"
    out.mkdir()
    (out / ".lightgap-report").write_text("")
    (out / "index.html").write_text("the old report")
    broken = tmp_path / "broken.toml"
    broken.write_text("[camera]\n")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(html, "write_index", boom)
    with pytest.raises(RuntimeError):
        batch.run_report(type("A", (), {"scenes": [str(broken)], "output": str(out),
                                        "jobs": 1, "quick": True})())
    assert (out / "index.html").read_text() == "the old report"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    _ = os


# -- -o never deletes what is not a lightgap report (F14) -----------------------------------


def test_output_refuses_a_user_folder_and_a_file(tiny, tmp_path, capsys):
    user = tmp_path / "userdir"
    user.mkdir()
    (user / "thesis.tex").write_text("keep")
    nested = tmp_path / "userdir2"
    (nested / "sub").mkdir(parents=True)
    (nested / "sub" / "notes.md").write_text("keep")
    precious = tmp_path / "precious.txt"
    precious.write_text("precious")
    for argv, target in ((["compare", str(tiny), "-o", str(user), "--quick"], user),
                         (["report", str(tiny), "-o", str(nested), "--quick"], nested),
                         (["compare", str(tiny), "-o", str(precious), "--quick"], precious),
                         (["report", str(tiny), "-o", str(precious), "--quick"], precious)):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(target) in err and ".lightgap-report" in err, err
    assert (user / "thesis.tex").read_text() == "keep"
    assert (nested / "sub" / "notes.md").read_text() == "keep"
    assert precious.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["precious.txt", "tiny.toml", "userdir", "userdir2"]


def test_replace_dir_takes_a_new_path_an_empty_folder_or_a_previous_report(tmp_path):
    from reports.outdir import MARKER, OutputRefused, replace_dir, temp_dir_for

    def finished(out):
        tmp = temp_dir_for(out)
        (tmp / "index.html").write_text("new")
        return tmp

    new = tmp_path / "a" / "new"
    replace_dir(finished(new), new)
    assert (new / "index.html").read_text() == "new" and (new / MARKER).is_file()
    (new / "stale.png").write_text("old")
    replace_dir(finished(new), new)  # a previous report: replaced as a whole
    assert not (new / "stale.png").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    replace_dir(finished(empty), empty)
    assert (empty / MARKER).is_file()
    user = tmp_path / "user"
    user.mkdir()
    (user / "x").write_text("keep")
    tmp = finished(user)
    with pytest.raises(OutputRefused, match="not a lightgap report"):
        replace_dir(tmp, user)
    assert (user / "x").read_text() == "keep"
    link = tmp_path / "link"
    link.symlink_to(new)
    with pytest.raises(OutputRefused, match="symbolic link"):
        replace_dir(tmp, link)


# -- report: bad scene arguments are usage errors (F16) --------------------------------------


def test_report_bad_paths_are_usage_errors(tmp_path, capsys):
    empty = tmp_path / "emptydir"
    empty.mkdir()
    for what, says in ((tmp_path / "emptydir_X", "no such scene file"), (empty, "no .toml")):
        assert main(["report", str(what), "-o", str(tmp_path / "rep")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and says in err and str(what) in err, err
    assert not (tmp_path / "rep").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["emptydir"]


def test_shorten_cuts_at_a_word_with_an_ellipsis():
    from reports.batch import shorten

    msg = "objects[0]: has no triangles with any area; allowed: a mesh with at least one non-degenerate triangle"
    assert shorten(msg, 200) == msg
    short = shorten(msg, 80)
    assert short.endswith("…") and len(short) <= 80 and msg.startswith(short[:-1])
    assert msg[len(short) - 1] == " "  # the cut is between words
    assert shorten("first line\nsecond", 80) == "first line"


# -- sweeps of reference.spp above the plan's reference (F17) --------------------------------


def test_spp_sweep_leaves_out_counts_above_the_reference(tiny_text):
    import numpy as np

    import scenes
    from reports.analysis import Plan
    from reports.sweeps import sweep_curves
    from scenes import Frame

    scene = scenes.parse(tiny_text + '[[sweeps]]\nkey = "reference.spp"\nvalues = [2, 4, 64, 128]\nseeds = 2\n')
    plan = Plan.make(scene, quick=True)
    assert plan.ref_spp == 16
    asked = []

    def reference(s, spp=None, seed=0, **_):
        asked.append(spp)
        rng = np.random.default_rng(seed)
        return Frame(np.dstack([0.5 + rng.normal(0, 0.1 / np.sqrt(spp), (32, 48, 3)), np.ones((32, 48))])
                     .astype(np.float32), {})

    notes = []
    (curve,) = sweep_curves(scene, plan, type("R", (), {"reference": staticmethod(reference), "local": None})(),
                            np.full((32, 48, 3), 0.5), None, notes)
    assert curve.values == [2, 4] and max(asked) <= plan.ref_spp
    assert "64, 128 spp left out" in curve.note and "--quick" in curve.note and "no band" in curve.note
    only_high = scenes.parse(tiny_text + '[[sweeps]]\nkey = "reference.spp"\nvalues = [64, 128]\n')
    assert sweep_curves(only_high, plan, None, None, None, notes) == []
    assert "not plotted" in notes[-1]


def test_the_page_keeps_the_scene_file_with_its_meshes(tmp_path, capsys):
    """scene.toml in the report folder renders again: its mesh files lie beside it."""
    import pyvista as pv

    import scenes

    (tmp_path / "meshes").mkdir()
    pv.Sphere(theta_resolution=8, phi_resolution=8).save(str(tmp_path / "meshes" / "ball.ply"))
    scene = tmp_path / "m.toml"
    scene.write_text('[camera]\neye = [0, 0, 4]\ntarget = [0, 0, 0]\nresolution = [32, 24]\n'
                     '[[lights]]\nposition = [1, 1, 1, 0]\n'
                     '[[objects]]\nshape = "mesh"\nfile = "meshes/ball.ply"\n[reference]\nspp = 4\n')
    out = tmp_path / "cmp"
    assert main(["compare", str(scene), "-o", str(out), "--quick"]) == 0
    assert (out / "meshes" / "ball.ply").is_file()
    assert len(scenes.load(out / "scene.toml").objects) == 1
