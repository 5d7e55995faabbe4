"""`lightgap compare` and `lightgap report` end to end on a tiny scene."""

import os
from pathlib import Path

import pytest

from reports.cli import main

TINY = """
name = "tiny"
description = "A 48×32 test scene: a sphere on a plane, one positional light."
[camera]
eye = [0.0, 1.0, 4.0]
target = [0.0, 0.4, 0.0]
resolution = [48, 32]
[[lights]]
position = [2.0, 4.0, 3.0, 1.0]
[materials.red]
diffuse = [0.7, 0.1, 0.1]
specular = [0.3, 0.3, 0.3]
shininess = 20
[[objects]]
shape = "sphere"
material = "red"
translate = [0.0, 0.5, 0.0]
scale = 0.5
tessellation = 10
[[objects]]
shape = "plane"
scale = 2.0
[reference]
spp = 8
[[sweeps]]
key = "objects[0].tessellation"
values = [6, 12]
"""


@pytest.fixture
def tiny(tmp_path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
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


def test_report_records_a_failure_and_goes_on(tiny, tmp_path, capsys):
    bad = tmp_path / "broken.toml"
    bad.write_text('name = "broken"\n[camera]\neye = [0, 0, 1]\n')  # no target, no objects
    out = tmp_path / "rep"
    (out).mkdir()
    (out / "old.txt").write_text("the previous report")
    rc = main(["report", str(tiny), str(bad), "-o", str(out), "--quick"])
    assert rc == 1
    text = capsys.readouterr().out
    assert "FAILED broken" in text and "camera.target" in text and "ok     tiny" in text
    index = (out / "index.html").read_text()
    assert "broken" in index and "failed" in index and "camera.target" in index
    assert "tiny/index.html" in index
    assert (out / "tiny" / "index.html").is_file()
    assert "camera.target" in (out / "broken" / "index.html").read_text()
    assert not (out / "old.txt").exists()  # replaced as a whole
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_report_interrupted_leaves_no_half_written_folder(tiny, tmp_path, monkeypatch):
    from reports import batch, html

    out = tmp_path / "rep"
    out.mkdir()
    (out / "index.html").write_text("the old report")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(html, "write_index", boom)
    with pytest.raises(RuntimeError):
        batch.run_report(type("A", (), {"scenes": [str(tmp_path / "missing.toml")], "output": str(out),
                                        "jobs": 1, "quick": True})())
    assert (out / "index.html").read_text() == "the old report"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    _ = os
