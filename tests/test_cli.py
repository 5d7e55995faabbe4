"""The command line, run as a user runs it: `.venv/bin/lightgap` in a subprocess.

Bad input ends in one paragraph on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import scenes

ROOT = Path(__file__).resolve().parent.parent
LIGHTGAP = ROOT / ".venv" / "bin" / "lightgap"
if not LIGHTGAP.exists():  # installed elsewhere: the console script beside this interpreter
    LIGHTGAP = Path(shutil.which("lightgap") or Path(sys.executable).parent / "lightgap")

GOOD = """\
description = "A grey sphere under one light."

[camera]
eye = [0.0, 0.0, 5.0]
target = [0.0, 0.0, 0.0]

[[lights]]
position = [1.0, 1.0, 1.0, 0.0]

[[objects]]
shape = "sphere"
tessellation = 8
"""


def no_traceback(out: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in out.stderr and "Traceback" not in out.stdout, out.stderr


def test_help(cli_process):
    out = cli_process("--help")
    assert out.returncode == 0, out.stderr
    for verb in ("render", "compare", "report", "check", "scenes", "validate", "export-mitsuba", "doctor"):
        assert verb in out.stdout
    assert out.stdout.startswith("usage: lightgap")


def test_no_verb_is_a_usage_error(cli_process):
    out = cli_process()
    assert out.returncode == 2 and "usage: lightgap" in out.stderr
    no_traceback(out)


def test_validate_a_good_file(tmp_path, cli_process):
    (tmp_path / "ok.toml").write_text(GOOD)
    out = cli_process("validate", tmp_path / "ok.toml")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok") and "ok.toml" in out.stdout
    assert "1 objects" in out.stdout and "96 triangles" in out.stdout and "1 lights" in out.stdout
    assert out.stderr == ""


@pytest.mark.parametrize("change, key", [
    (("position = [1.0, 1.0, 1.0, 0.0]", "spot_cutoff = 120.0"), "lights[0].spot_cutoff"),
    (("tessellation = 8", "difuse = [1, 0, 0]"), "objects[0].difuse"),
    (('shape = "sphere"', 'shape = "mesh"\nfile = "gone.ply"'), "objects[0].file"),
    (("eye = [0.0, 0.0, 5.0]", "eye = [0.0, 0.0, 0.0]"), "camera.target"),
])
def test_validate_a_bad_file(tmp_path, change, key, cli_process):
    (tmp_path / "bad.toml").write_text(GOOD.replace(*change))
    out = cli_process("validate", tmp_path / "bad.toml")
    assert out.returncode == 2
    no_traceback(out)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr  # one paragraph
    assert str(tmp_path / "bad.toml") in lines[0] and f"{key}:" in lines[0]
    assert "allowed:" in lines[0]
    assert out.stdout == ""


def test_validate_a_toml_syntax_error_names_the_line(tmp_path, cli_process):
    (tmp_path / "broken.toml").write_text(GOOD.replace("tessellation = 8", "tessellation = "))
    out = cli_process("validate", tmp_path / "broken.toml")
    assert out.returncode == 2
    no_traceback(out)
    assert f"{tmp_path / 'broken.toml'}:12:" in out.stderr  # tessellation's line


def test_validate_a_file_that_is_not_a_mesh_says_so_quietly(tmp_path, cli_process):
    (tmp_path / "junk.ply").write_text("not a mesh at all\n")
    (tmp_path / "bad.toml").write_text(GOOD.replace('shape = "sphere"', 'shape = "mesh"\nfile = "junk.ply"'))
    out = cli_process("validate", tmp_path / "bad.toml")
    assert out.returncode == 2
    no_traceback(out)
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr  # VTK's own noise stays quiet
    assert "objects[0].file" in out.stderr and "junk.ply" in out.stderr


def test_validate_a_geometry_error_found_only_by_building(tmp_path, cli_process):
    flat = 'shape = "mesh"\nvertices = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]\nfaces = [[0, 1, 2]]'
    (tmp_path / "flat.toml").write_text(GOOD.replace('shape = "sphere"', flat).replace("tessellation = 8", ""))
    out = cli_process("validate", tmp_path / "flat.toml")
    assert out.returncode == 2
    no_traceback(out)
    assert "objects[0]" in out.stderr and "no triangles" in out.stderr


def test_validate_many_files_reports_each(tmp_path, cli_process):
    (tmp_path / "a.toml").write_text(GOOD)
    (tmp_path / "b.toml").write_text(GOOD.replace("tessellation = 8", "tessellation = 0"))
    (tmp_path / "c.toml").write_text(GOOD)
    out = cli_process("validate", tmp_path / "a.toml", tmp_path / "b.toml", tmp_path / "c.toml")
    assert out.returncode == 2
    no_traceback(out)
    assert out.stdout.count("ok") == 2 and "a.toml" in out.stdout and "c.toml" in out.stdout
    assert "b.toml" in out.stderr and "objects[0].tessellation" in out.stderr


def test_validate_a_missing_file(tmp_path, cli_process):
    out = cli_process("validate", tmp_path / "nowhere.toml")
    assert out.returncode == 2
    no_traceback(out)
    assert "nowhere.toml" in out.stderr and "not found" in out.stderr


def test_scenes_lists_the_built_in_suite(cli_process):
    """One line per file of scenes.builtin_scenes(): its name and description."""
    paths = scenes.builtin_scenes()
    out = cli_process("scenes")
    no_traceback(out)
    if not paths:  # the suite is not written yet: the command says so
        assert out.returncode == 1 and "no built-in scenes" in out.stderr
        return
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(paths)
    for line, path in zip(lines, paths):
        s = scenes.load(path)
        assert line.split()[0] == s.name
        shown = line[len(s.name):].strip()
        if not s.description.strip():
            assert shown == "(no description)"
        else:  # the description's first sentence
            assert shown.endswith(".") and " ".join(s.description.split()).startswith(shown.rstrip("."))


def test_scenes_into_a_closed_pipe():
    out = subprocess.run(f"'{LIGHTGAP}' scenes | head -n 1", shell=True, capture_output=True, text=True,
                         timeout=120)
    no_traceback(out)
    assert out.stderr == ""


def test_scenes_listing_format(tmp_path, monkeypatch, capsys):
    """cmd_scenes on a suite of our own (in tmp_path, not scenes/suite): the name, then the
    description's first sentence."""
    from reports import cli

    (tmp_path / "a-sphere.toml").write_text(GOOD)
    (tmp_path / "b-bare.toml").write_text(GOOD.replace('description = "A grey sphere under one light."', ""))
    (tmp_path / "c-long.toml").write_text(GOOD.replace('"A grey sphere under one light."',
                                                       '"""Two\nlines."""'))
    (tmp_path / "d-two.toml").write_text(GOOD.replace('"A grey sphere under one light."',
                                                      '"First sentence. Second one."'))
    monkeypatch.setattr(scenes, "builtin_scenes", lambda: sorted(tmp_path.glob("*.toml")))
    assert cli.main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == ["a-sphere  A grey sphere under one light.", "b-bare    (no description)",
                     "c-long    Two lines.", "d-two     First sentence."]


def test_scenes_listing_keeps_abbreviations(tmp_path, monkeypatch, capsys):
    from reports import cli

    (tmp_path / "abbr.toml").write_text(GOOD.replace('"A grey sphere under one light."',
                                                     '"The figure of Foley et al. in one box. More."'))
    monkeypatch.setattr(scenes, "builtin_scenes", lambda: [tmp_path / "abbr.toml"])
    assert cli.main(["scenes"]) == 0
    assert capsys.readouterr().out.splitlines() == ["abbr  The figure of Foley et al. in one box."]


def test_a_built_in_scene_by_name(tmp_path, monkeypatch, capsys):
    from reports import cli

    (tmp_path / "mine.toml").write_text(GOOD)
    monkeypatch.setattr(scenes, "builtin_scenes", lambda: [tmp_path / "mine.toml"])
    monkeypatch.chdir(tmp_path.parent)
    assert cli.main(["validate", "mine"]) == 0
    assert "ok     mine" in capsys.readouterr().out


def test_doctor(cli_process):
    out = cli_process("doctor")
    assert out.returncode == 0, out.stderr
    no_traceback(out)
    keys = {line.split("  ")[0].strip(): line for line in out.stdout.splitlines() if line.strip()}
    assert "variant" in keys and "libLLVM" in keys
    variant = keys["variant"].split()[-1]
    assert variant in ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
    assert "python" in keys and "mitsuba" in keys and "OpenGL (EGL)" in keys


# -- bad command-line values, the runtime, export ------------------------------------


@pytest.mark.parametrize("option, value, says", [
    ("--time-budget", "0", "seconds > 0"), ("--time-budget", "-1", "seconds > 0"),
    ("--seed", "99999999999", "[0, 2147483647]"), ("--supersampling", "17", "[1, 16]"),
    ("--spp", "0", "[1, 1048576]"), ("--max-depth", "0", "-1"),
])
def test_bad_option_values_are_usage_errors(tmp_path, option, value, says, cli_process):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    r = cli_process("render", scene, "--renderer", "reference", option, value, "-o", tmp_path / "out" / "a.exr")
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_a_misspelt_builtin_scene_gets_a_suggestion(tmp_path, cli_process):
    r = cli_process("render", "foley-roomm", "-o", tmp_path / "a.exr")
    assert r.returncode == 2 and 'did you mean "foley-room"' in r.stderr and "lightgap scenes" in r.stderr


@pytest.mark.parametrize("variant, says", [
    ("scalar_rgb", "apt-get install libllvm19"), ("bogus_rgb", "allowed: cuda_ad_rgb"),
])
def test_an_unusable_variant_is_a_clear_error(tmp_path, variant, says):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    r = subprocess.run([str(LIGHTGAP), "render", str(scene), "--renderer", "reference", "-o", str(tmp_path / "a.exr")],
                       capture_output=True, text=True, timeout=120, env=dict(os.environ, LIGHTGAP_VARIANT=variant))
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "a.exr").exists()


def test_outputs_are_readable_by_others_as_the_umask_says(tmp_path, cli_process):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    assert cli_process("render", scene, "-o", tmp_path / "a.exr").returncode == 0
    for f in ("a.exr", "a.png"):
        assert (tmp_path / f).stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_export_of_a_bad_scene_leaves_nothing_and_bad_outputs_are_refused(tmp_path, cli_process):
    bad = tmp_path / "flat.toml"
    bad.write_text(GOOD.replace('shape = "sphere"\ntessellation = 8',
                                'shape = "mesh"\nvertices = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]\nfaces = [[0, 1, 2]]'))
    r = cli_process("export-mitsuba", bad, "-o", tmp_path / "out" / "flat.xml")
    assert r.returncode == 2 and "objects[0]" in r.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    good = tmp_path / "s.toml"
    good.write_text(GOOD)
    for target in (tmp_path, tmp_path / "scene.txt"):
        r = cli_process("export-mitsuba", good, "-o", target)
        assert r.returncode == 2 and ".xml" in r.stderr and "Traceback" not in r.stderr


def test_exported_xml_loads_after_import_reference(tmp_path, cli_process):
    """In a fresh process, `import reference` is all mi.load_file needs."""
    good = tmp_path / "s.toml"
    good.write_text(GOOD)
    assert cli_process("export-mitsuba", good, "-o", tmp_path / "s.xml").returncode == 0
    code = ("import reference, mitsuba as mi, numpy as np; "
            f"img = np.asarray(mi.render(mi.load_file({str(tmp_path / 's.xml')!r}), spp=4)); "
            "print(float(img.mean()))")
    r = subprocess.run([str(LIGHTGAP.parent / "python"), "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert float(r.stdout.strip().splitlines()[-1]) > 0.01


def test_an_option_of_the_other_renderer_is_refused(tmp_path, cli_process):
    scene = tmp_path / "s.toml"
    scene.write_text(GOOD)
    r = cli_process("render", scene, "--renderer", "phong", "--spp", "5", "-o", tmp_path / "a.exr")
    assert r.returncode == 2 and "--spp" in r.stderr and "reference" in r.stderr
    r = cli_process("render", scene, "--renderer", "reference", "--shading", "flat", "-o", tmp_path / "a.exr")
    assert r.returncode == 2 and "--shading" in r.stderr
    assert not (tmp_path / "a.exr").exists()


def test_options_passed_through_the_environment_last_only_as_long_as_the_command(tmp_path, monkeypatch):
    """--max-memory, --no-cache, --spectral … reach worker processes through LIGHTGAP_*
    variables; a second command in the same process must not inherit the first's."""
    import os

    from reports.cli import main

    for k in ("LIGHTGAP_MAX_MEMORY", "LIGHTGAP_NO_CACHE", "LIGHTGAP_SPECTRAL"):
        monkeypatch.delenv(k, raising=False)
    rc = main(["render", "two-directional-lights", "--renderer", "reference", "--spp", "4", "--max-memory", "8G",
               "--no-cache", "--spectral", "off", "-o", str(tmp_path / "a.exr")])
    assert rc == 0 and (tmp_path / "a.exr").is_file()
    assert not {"LIGHTGAP_MAX_MEMORY", "LIGHTGAP_NO_CACHE", "LIGHTGAP_SPECTRAL"} & set(os.environ)
