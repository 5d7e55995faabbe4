"""`lightgap --help`: every verb and option says what it is, every verb shows an
example; the choices come from the packages (the renderer registry, scenes.model,
scenes.spectra), not retyped; the registry's dispatch refuses another renderer's
options."""

import argparse

import pytest

from reports import renderers
from reports.cli import parser
from reports.errors import UsageError
from scenes import model
from scenes.spectra import SPECTRAL_CHOICES


def _verbs():
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub, sub.choices


def test_every_verb_has_a_summary_a_description_and_an_example():
    sub, verbs = _verbs()
    summaries = {a.dest: a.help for a in sub._choices_actions}
    for name, p in verbs.items():
        assert summaries.get(name), name
        assert p.description, name
        assert p.epilog.startswith("example:\n  lightgap " + name), name


def test_every_option_has_help():
    _, verbs = _verbs()
    for name, p in verbs.items():
        for a in p._actions:
            assert a.help and a.help.strip(), (name, a.dest)


def _choices(verb: str, dest: str):
    _, verbs = _verbs()
    return next(a.choices for a in verbs[verb]._actions if a.dest == dest)


def test_choices_come_from_the_packages():
    assert tuple(_choices("render", "renderer")) == tuple(renderers.RENDERERS)
    assert tuple(_choices("render", "shading")) == model.SHADINGS
    assert tuple(_choices("render", "shadows")) == model.SHADOWS
    assert tuple(_choices("render", "bsdf")) == model.BSDFS
    for verb in ("render", "compare", "report", "check"):
        assert tuple(_choices(verb, "spectral")) == SPECTRAL_CHOICES


def test_the_render_help_names_every_renderer():
    _, verbs = _verbs()
    text = verbs["render"].format_help()
    for r in renderers.RENDERERS.values():
        assert r.name in text and r.description in text


def test_the_registry_refuses_another_renderers_option():
    with pytest.raises(UsageError, match=r"--spp is an option of --renderer reference, not of --renderer phong"):
        renderers.refuse_foreign("phong", {"spp": 4})
    with pytest.raises(UsageError, match=r"--shader is an option of --renderer opengl, not of --renderer phong"):
        renderers.refuse_foreign("phong", {"shader": ("a.vert", "b.frag")})
    with pytest.raises(UsageError, match=r"--shading is an option of --renderer phong or opengl"):
        renderers.refuse_foreign("reference", {"shading": "flat"})
    with pytest.raises(UsageError, match=r"--no-cache is an option of --renderer reference"):
        renderers.refuse_foreign("opengl", {"no_cache": True})
    renderers.refuse_foreign("reference", {"spp": 4, "shading": None, "no_cache": True})  # None: not given
    with pytest.raises(ValueError, match="allowed: phong, opengl, reference"):
        renderers.get("raytracer")


def test_the_registry_renders_with_the_options_given():
    import scenes

    scene = scenes.load(scenes.builtin_scenes()[0])
    w, h = scene.camera.resolution
    frame = renderers.render("phong", scene, shading="flat", shadows=None, supersampling=None)
    assert frame.rgb.shape[:2] == (h, w)
    assert frame.metadata["shading"] == "flat" and frame.metadata["renderer"] == "phong"
    with pytest.raises(UsageError, match="--spp"):
        renderers.render("phong", scene, spp=4)
