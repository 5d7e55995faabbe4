"""The renderer registry: each renderer's name, what it is, the options it takes and
the callable that renders a scene with them. `lightgap render --renderer` offers
these names and refuses another renderer's options from this table; `check`
baselines and the analysis' default renderers are looked up here too, so adding a
renderer is one entry.

    RENDERERS["phong"].render(scene, shading="flat")   # → scenes.Frame
    render("reference", scene, spp=64)                 # the same, options checked

Options are the keyword arguments of `render` (the command line's names with `_`);
`env_options` are the reference's options that reach it through the environment
(`--no-cache`, `--spectral`: read by `reference.cache` and `scenes.spectra`, in
worker processes too).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .errors import UsageError


def _phong(scene, **options):
    import phong

    return phong.render(scene, **options)


def _opengl(scene, **options):
    from phong import opengl

    return opengl.render(scene, **options)


def _reference(scene, **options):
    from reference import cache  # reference.render through the reference cache (--no-cache: off)

    return cache.render(scene, **options)


@dataclass(frozen=True)
class Renderer:
    name: str
    description: str  # a phrase: what it renders with
    options: tuple  # the keyword options `render` takes
    render: Callable  # render(scene, **options) → scenes.Frame
    local: bool  # the local model (phong's equations), not the path-traced reference
    env_options: tuple = ()  # options of the command line that reach it through the environment


LOCAL_OPTIONS = ("shading", "shadows", "supersampling")
RENDERERS: dict[str, Renderer] = {r.name: r for r in (
    Renderer("phong", "the local model: OpenGL's fixed-function lighting, ray-cast", LOCAL_OPTIONS, _phong,
             local=True),
    Renderer("opengl", "real OpenGL through EGL: fixed function, or a GLSL program (--shader)",
             LOCAL_OPTIONS + ("shader",), _opengl, local=True),
    Renderer("reference", "the Mitsuba 3 path-traced reference (through the reference cache)",
             ("spp", "max_depth", "bsdf", "seed", "target_error", "time_budget", "progress"), _reference,
             local=False, env_options=("no_cache", "spectral")),
)}


def get(name: str) -> Renderer:
    """The renderer called `name`; ValueError naming the ones there are."""
    try:
        return RENDERERS[name]
    except KeyError:
        raise ValueError(f"renderer {name!r}: allowed: {', '.join(RENDERERS)}") from None


def foreign_options(name: str, given: dict) -> list[str]:
    """The options in `given` (name → value, None: not given) that renderer `name`
    does not take but another one does."""
    r = get(name)
    known = {o for other in RENDERERS.values() for o in other.options + other.env_options}
    return [o for o, v in given.items() if v is not None and o in known and o not in r.options + r.env_options]


def refuse_foreign(name: str, given: dict) -> None:
    """UsageError when an option of another renderer is given: it would be silently
    ignored. The message names the renderers that take it."""
    foreign = foreign_options(name, given)
    if not foreign:
        return
    names = ", ".join("--" + o.replace("_", "-") for o in foreign)
    owners = [r.name for r in RENDERERS.values() if set(foreign) <= set(r.options + r.env_options)]
    owner = (f"--renderer {' or '.join(owners)}" if owners else
             "other renderers (" + ", ".join(r.name for r in RENDERERS.values() if r.name != name) + ")")
    raise UsageError(f"{names} {'is an option' if len(foreign) == 1 else 'are options'} of {owner}, "
                     f"not of --renderer {name}")


def render(name: str, scene, **options):
    """`scene` rendered by renderer `name` with the options given (None: the scene's
    own setting); an option it does not take is a UsageError."""
    r = get(name)
    refuse_foreign(name, options)
    unknown = [o for o in options if o not in r.options]
    if unknown:
        raise UsageError(f"{', '.join(unknown)}: not options of --renderer {name} "
                         f"(allowed: {', '.join(r.options)})")
    return r.render(scene, **{o: v for o, v in options.items() if v is not None})


__all__ = ["Renderer", "RENDERERS", "LOCAL_OPTIONS", "get", "foreign_options", "refuse_foreign", "render"]
