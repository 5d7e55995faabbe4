"""scenes.atomic, the one atomic writer: a file appears whole or not at all, follows
the umask (not mkstemp's 0600 / mkdtemp's 0700), and a failed write leaves the old
file and no temporary behind; the writers that use it (frames, scene-from, the
reference cache, the export's staging, a report's folder) keep those properties."""

import os
import stat

import numpy as np
import pytest

from scenes import atomic


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield
    os.umask(old)


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


def test_a_file_is_written_whole_with_the_umask(tmp_path, umask_027):
    p = atomic.write_text(tmp_path / "sub" / "a.toml", "x = 1\n")
    assert p.read_text() == "x = 1\n" and _mode(p) == 0o640
    assert atomic.write_bytes(tmp_path / "b.bin", b"\0\1", sync=True).read_bytes() == b"\0\1"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["b.bin", "sub"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "a.exr"
    p.write_text("old")

    def fail(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic.write_file(p, fail)
    assert p.read_text() == "old" and [q.name for q in tmp_path.iterdir()] == ["a.exr"]


def test_the_temporary_file_keeps_the_suffix_unless_told(tmp_path):
    seen = []
    atomic.write_file(tmp_path / "f.png", lambda tmp: (seen.append(tmp), open(tmp, "wb").close()))
    atomic.write_file(tmp_path / "e.lgc", lambda tmp: (seen.append(tmp), open(tmp, "wb").close()), suffix=".tmp")
    assert seen[0].endswith(".png") and seen[1].endswith(".tmp")
    assert all(os.path.basename(s).startswith(".") for s in seen)


def test_a_staging_folder_follows_the_umask(tmp_path, umask_027):
    d = atomic.temp_dir(tmp_path / "new", ".out.tmp-")
    assert d.is_dir() and d.parent == tmp_path / "new" and d.name.startswith(".out.tmp-")
    assert _mode(d) == 0o750


def test_the_writers_use_it(tmp_path, umask_027):
    from reports.outdir import temp_dir_for
    from scenes.frame import Frame

    f = Frame(rgba=np.zeros((2, 3, 4), np.float32))
    exr, png = f.write(tmp_path / "f.exr")
    assert _mode(exr) == 0o640 and _mode(png) == 0o640
    assert _mode(temp_dir_for(tmp_path / "report")) == 0o750
    assert sorted(q.name for q in tmp_path.iterdir() if not q.name.startswith(".report")) == ["f.exr", "f.png"]


def test_scene_from_writes_its_toml_whole(tmp_path, umask_027):
    from scenes.objscene import write_scene_toml

    obj = tmp_path / "m.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    out = tmp_path / "m.toml"
    write_scene_toml(obj, out)
    assert _mode(out) == 0o640 and "[camera]" in out.read_text()
    assert sorted(q.name for q in tmp_path.iterdir()) == ["m.obj", "m.toml"]
