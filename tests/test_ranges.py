"""One range per render option (scenes.model.RANGES), said one way by the loader, the
command line and the renderers ("<value> is out of range; allowed: …"); one spot
factor (scenes.spot) for the local model, the reference's emitter and the
translation, the same numbers on NumPy, Dr.Jit and plain floats."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

import scenes
from scenes.model import MAX_DEPTH, RANGES
from scenes.spot import spot_factor

SCENE = ("[camera]\neye = [0.0, 0.0, 4.0]\ntarget = [0.0, 0.0, 0.0]\nresolution = [8, 6]\n"
         "[[objects]]\nshape = \"sphere\"\n[reference]\n{key} = {value}\n")


@pytest.mark.parametrize("name, bad, good", [
    ("spp", 0, 4), ("seed", -1, 0), ("max_depth", 0, -1), ("max_depth", MAX_DEPTH + 1, 2),
    ("target_error", 0.0, 0.1), ("time_budget", 0.0, 1.0),
])
def test_the_loader_and_the_renderer_say_the_same_range(name, bad, good):
    r = RANGES[name]
    assert r.contains(good) and not r.contains(bad)
    with pytest.raises(scenes.SceneError) as e:
        scenes.parse(SCENE.format(key=name, value=bad))
    assert e.value.key == f"reference.{name}" and e.value.problem == f"{bad:g} is out of range"
    assert e.value.allowed == r.allowed
    with pytest.raises(ValueError, match=rf"^{name}: {bad:g} is out of range; allowed: {r.allowed}$".replace("(", r"\(")
                       .replace(")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        r.check(name, bad)
    assert scenes.parse(SCENE.format(key=name, value=good)).reference.__getattribute__(name) == good


def test_the_command_line_says_it_as_the_scene_file_does(tmp_path):
    from reports.cli import main

    for option, value, name in (("--spp", "0", "spp"), ("--max-depth", str(MAX_DEPTH + 1), "max_depth"),
                                ("--time-budget", "0", "time_budget")):
        with pytest.raises(SystemExit) as e:
            main(["render", "x", "--renderer", "reference", option, value, "-o", str(tmp_path / "a.exr")])
        assert e.value.code == 2


def test_the_command_lines_message(capsys, tmp_path):
    from reports.cli import main

    with pytest.raises(SystemExit):
        main(["render", "x", "--renderer", "reference", "--max-depth", "0", "-o", str(tmp_path / "a.exr")])
    assert f"argument --max-depth: 0 is out of range; allowed: {RANGES['max_depth'].allowed}" in capsys.readouterr().err


def test_translation_and_integrator_check_max_depth_against_the_range():
    from reference.translate import translate

    scene = scenes.parse(SCENE.format(key="spp", value=4))
    with pytest.raises(ValueError, match=r"^max_depth: 0 is out of range; allowed: -1 \(unbounded\)"):
        translate(scene, max_depth=0)
    with pytest.raises(ValueError, match="max_depth: 1025 is out of range"):
        translate(scene, max_depth=MAX_DEPTH + 1)
    assert translate(scene, max_depth=MAX_DEPTH).max_depth in (2, MAX_DEPTH)  # allowed (a lone sphere: exact at 2)
    import reference  # noqa: F401  (registers lightgap_path)
    from scenes.runtime import mitsuba

    mi = mitsuba()
    with pytest.raises(Exception, match="lightgap_path: max_depth: 0 is out of range"):
        mi.load_dict({"type": "lightgap_path", "max_depth": 0})
    assert mi.load_dict({"type": "lightgap_path", "max_depth": 3}) is not None


# -- the spot factor -------------------------------------------------------------------


def test_the_spot_factor_is_opengls():
    c = math.cos(math.radians(30.0))
    s = np.array([-1.0, 0.0, 0.5, c - 1e-9, c, 0.95, 1.0])
    out = spot_factor(s, 2.0, c)
    np.testing.assert_array_equal(out, np.where(s >= c, np.maximum(s, 0) ** 2.0, 0.0))
    assert spot_factor(1.0, 0.0, c) == 1.0 and spot_factor(0.8, 0.0, c) == 0.0  # e = 0: 1 inside, 0 outside
    assert float(spot_factor(0.9, 3.0, c)) == 0.9 ** 3.0


def test_the_spot_factor_is_the_same_on_drjit_and_numpy():
    from scenes.runtime import mitsuba

    mi = mitsuba()  # before drjit's import (libLLVM)
    import drjit as dr

    ns = SimpleNamespace(where=dr.select, power=dr.power, maximum=dr.maximum)
    c = np.float32(math.cos(math.radians(45.0)))
    s = np.linspace(-1, 1, 257, dtype=np.float32)
    for e in (0.0, 1.0, 7.5, 128.0):
        jit = np.asarray(spot_factor(mi.Float(s), e, float(c), ns))
        ref = spot_factor(s.astype(np.float64), e, float(c))
        np.testing.assert_allclose(jit, ref, rtol=2e-5, atol=1e-30)
        assert ((jit > 0) == (ref > 0)).all()


def test_the_renderers_say_their_options_as_the_loader_does():
    import phong
    from phong import opengl

    scene = scenes.parse(SCENE.format(key="spp", value=4))
    with pytest.raises(ValueError, match=r'^shading: "gouraud" is not one of them; allowed: "flat", "smooth", "phong"$'):
        phong.render(scene, shading="gouraud")
    with pytest.raises(ValueError, match=r"^supersampling: 17 is out of range; allowed: an integer in \[1, 16\]$"):
        phong.render(scene, supersampling=17)
    with pytest.raises(ValueError, match=r'^cull: "side" is not one of them; allowed: "none", "back", "front"$'):
        opengl.render(scene, cull="side")
    with pytest.raises(ValueError, match=r"^supersampling: expected an integer, got True"):
        opengl.render(scene, supersampling=True)
    with pytest.raises(scenes.SceneError) as e:  # the scene file says the same range
        scenes.parse(SCENE.format(key="spp", value=4).replace("[reference]", "[render]\nsupersampling = 17\n[reference]"))
    assert e.value.problem == "17 is out of range" and e.value.allowed == RANGES["supersampling"].allowed
