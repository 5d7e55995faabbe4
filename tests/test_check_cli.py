"""`lightgap check` end to end on tiny scenes: bad geometry, baseline names, the
pooled test of the reference, where drift images go."""

from pathlib import Path

import pytest

import scenes
from reports import check
from reports.cli import main

TWO_PERCENT = "diffuse = [1.02, 1.02, 1.02]\nspecular = [1.02, 1.02, 1.02]"

NO_TRIANGLES = """
[camera]
eye = [0.0, 1.0, 4.0]
target = [0.0, 0.0, 0.0]
resolution = [32, 24]
[[objects]]
shape = "mesh"
vertices = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
faces = [[0, 1, 2]]
"""


@pytest.fixture
def variant(tiny_text):
    """`variant(name, light)`: the shared tiny scene (a sphere on a plane: indirect light,
    noise in every pixel) named `name`, the reference at its own 256 spp, `light` added
    to its light's keys."""
    def make(name="tiny", light=""):
        text = tiny_text.replace('name = "tiny"', f'name = "{name}"').replace("spp = 16", "spp = 256")
        at = "position = [2.0, 4.0, 3.0, 1.0]\n"
        return text.replace(at, at + light + "\n")
    return make


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


# -- F6: a scene whose geometry does not build ----------------------------------------


def test_geometry_error_is_a_scene_error_not_a_missing_baseline(tmp_path, capsys):
    bad = write(tmp_path / "notris.toml", NO_TRIANGLES)
    assert main(["check", str(bad), "--baseline", str(tmp_path / "base")]) == 2
    cap = capsys.readouterr()
    assert "objects[0]" in cap.err and "MISSING" not in cap.out
    assert not (tmp_path / "base").exists() and not (tmp_path / "base-drift").exists()


def test_missing_only_does_not_claim_difference_maps(tmp_path, capsys, variant):
    one = write(tmp_path / "one.toml", variant())
    assert main(["check", str(one), "--baseline", str(tmp_path / "none")]) == 1
    out = capsys.readouterr().out
    assert "MISSING" in out and "2 missing" in out and "difference maps" not in out
    assert not (tmp_path / "none-drift").exists()


# -- F12 / F13: baseline names ------------------------------------------------------------


def test_baseline_names_come_from_the_file_not_the_scene_name(tmp_path, capsys, variant):
    evil = write(tmp_path / "scenes" / "evil.toml", variant(name="../../evil dir/x"))
    base = tmp_path / "deep" / "base"
    assert main(["check", str(evil), "--baseline", str(base), "--update"]) == 0
    assert sorted(p.name for p in base.iterdir()) == ["evil.phong.exr", "evil.reference.exr"]
    assert not (tmp_path / "evil dir").exists() and not (tmp_path / "deep" / "evil dir").exists()
    capsys.readouterr()
    assert main(["check", str(evil), "--baseline", str(base)]) == 0
    assert "all 2 checks pass" in capsys.readouterr().out


def test_baseline_name_is_a_safe_slug():
    assert check.baseline_name("a/b/red.toml") == "red"
    assert check.baseline_name("my scene (v2).toml") == "my_scene_v2_"
    assert check.baseline_name("..hidden.toml") == "hidden"
    assert "/" not in check.baseline_name("x/../..toml") and check.baseline_name("x/../..toml")


def test_two_scenes_with_one_baseline_name_are_refused(tmp_path, capsys, variant):
    a = write(tmp_path / "a" / "red.toml", variant(name="red"))
    b = write(tmp_path / "b" / "red.toml", variant(name="red").replace("[48, 32]", "[32, 24]"))
    base = tmp_path / "base"
    for extra in (["--update"], []):
        assert main(["check", str(a), str(b), "--baseline", str(base), *extra]) == 2
        err = capsys.readouterr().err
        assert "would share the baselines red" in err and str(a) in err and str(b) in err
    assert not base.exists()
    # the same file twice (a folder and a file in it) is checked once, not refused
    assert main(["check", str(a), str(tmp_path / "a"), "--baseline", str(base), "--update"]) == 0
    assert "1 scene(s), 2 baselines" in capsys.readouterr().out


# -- F8: the pooled test of the reference -----------------------------------------------------


def test_two_percent_brighter_light_fails_the_reference_check_at_the_scenes_own_spp(tmp_path, variant):
    """At 256 spp the per-pixel Z-test cannot see a 2 % change of a light; the pooled
    test of the image means does, and passes the unchanged scene."""
    same = scenes.parse(variant())
    brighter = scenes.parse(variant(light=TWO_PERCENT))
    baseline = check.render(same, "reference")
    unchanged = check.compare_reference(check.render(same, "reference", seed_offset=1), baseline)
    assert unchanged.passed, unchanged.summary
    drifted = check.compare_reference(check.render(brighter, "reference", seed_offset=1), baseline)
    assert not drifted.passed, drifted.summary
    assert not drifted.stats["mean_passed"] and "image mean: +2" in drifted.summary
    assert drifted.stats["pixels_passed"], "the per-pixel test alone was expected to miss it"


def test_cli_check_reports_the_pooled_test_and_writes_drift_beside_the_baseline(tmp_path, capsys, monkeypatch, variant):
    monkeypatch.chdir(tmp_path)
    scene = write(tmp_path / "scenes" / "tiny.toml", variant())
    base = tmp_path / "refs" / "base"
    assert main(["check", str(scene), "--baseline", str(base), "--update"]) == 0
    capsys.readouterr()
    assert main(["check", str(scene), "--baseline", str(base)]) == 0
    out = capsys.readouterr().out
    assert "all 2 checks pass" in out and "image mean" in out

    write(scene, variant(light=TWO_PERCENT))
    assert main(["check", str(scene), "--baseline", str(base)]) == 1
    out = capsys.readouterr().out
    rows = {line.split()[1]: line for line in out.splitlines() if line.startswith("tiny ")}
    assert "DRIFT" in rows["phong"] and "DRIFT" in rows["reference"]
    drift = tmp_path / "refs" / "base-drift"
    assert str(drift) in out
    assert (drift / "tiny.reference.diff.png").is_file() and (drift / "tiny.phong.diff.png").is_file()
    assert not (tmp_path / "out").exists()

    # back to the baseline's scene: the drift images are stale and go
    write(scene, variant())
    assert main(["check", str(scene), "--baseline", str(base)]) == 0
    assert not drift.exists()


def test_update_clears_stale_drift_images(tmp_path, variant):
    scene = write(tmp_path / "tiny.toml", variant())
    base = tmp_path / "base"
    drift = check.drift_dir(base)
    assert drift == tmp_path / "base-drift"
    write(drift / "tiny.phong.diff.png", "stale")
    write(drift / "other.phong.diff.png", "another scene's")
    assert main(["check", str(scene), "--baseline", str(base), "--update"]) == 0
    assert sorted(p.name for p in drift.iterdir()) == ["other.phong.diff.png"]


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(pytest.main([__file__, "-v"]))
