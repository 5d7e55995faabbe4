"""The checkers of the scene format: each turns one TOML value into the model's type
or raises `SceneError` with the key path and what is allowed.

A checker is called as `check(ctx, key, value)`; `ctx` knows the file. The records of
`scenes.model` name their field's checker next to the field (`setting(checker, default)`), and
`table_of(Record)` collects a table's keys from them, so the format's key lists are
written once. This module knows no record: those it builds are passed in
(`program(Shader)`), as are the ranges (`ranged(RANGES["spp"])`).
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import SceneError, did_you_mean

MAX_RESOLUTION = 16384  # per side; more is surely a typo
COORD_MAX = 1e19  # what a derived number may reach: its square stays finite in single precision
#                   (the renderers' precision: Mitsuba, OpenGL)

_repr = reprlib.Repr()  # a value in a message: short, whatever it is (deep, long, huge)
_repr.maxlevel, _repr.maxstring, _repr.maxother, _repr.maxlong, _repr.maxlist = 3, 60, 60, 40, 6


class Ctx:
    """Where we are: the file and the key path, for error messages."""

    def __init__(self, file: Path | None):
        self.file = file

    def error(self, key: str, problem: str, allowed: str = "") -> SceneError:
        return SceneError(problem, file=self.file, key=key, allowed=allowed)


Checker = Callable[[Ctx, str, Any], Any]


def said(check: Checker, type_: str, allowed: str) -> Checker:
    """`check`, carrying how the format's page names its type and what it allows
    (`tools/gen_scene_format.py` writes them into docs/scene-format.md)."""
    check.type, check.allowed = type_, allowed
    return check


def type_name(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def show(v: Any) -> str:
    """A value as a message shows it: its repr, shortened (nested arrays, long strings)."""
    try:
        return _repr.repr(v)
    except (RecursionError, ValueError):
        return f"<{type_name(v)}>"


def key_name(k: str) -> str:
    """A key as a message names it: an empty or odd key quoted, so it is seen."""
    import re

    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else f'"{k}"'


def to_number(ctx: Ctx, key: str, v: Any, *, lo=None, hi=None, allowed="a number") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ctx.error(key, f"expected a number, got {type_name(v)} {show(v)}", allowed)
    try:
        v = float(v)
    except OverflowError:  # an integer beyond the largest float (10**400)
        raise ctx.error(key, f"{show(v)} is too large to be a number", allowed) from None
    if not math.isfinite(v):
        raise ctx.error(key, f"{v} is not a finite number", allowed)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ctx.error(key, f"{v:g} is out of range", allowed)
    return v


def number(lo=None, hi=None, allowed=None, *, lo_open=False) -> Checker:
    text = allowed or (
        f"a number {'>' if lo_open else '≥'} {lo:g}" if hi is None and lo is not None
        else f"a number in [{lo:g}, {hi:g}]" if lo is not None else "a finite number")

    def check(ctx, key, v):
        x = to_number(ctx, key, v, lo=lo, hi=hi, allowed=text)
        if lo_open and x <= lo:
            raise ctx.error(key, f"{x:g} is out of range", text)
        return x
    return said(check, "number", text)


def integer(lo: int, hi: int, allowed=None) -> Checker:
    text = allowed or f"an integer in [{lo}, {hi}]"

    def check(ctx, key, v):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ctx.error(key, f"expected an integer, got {type_name(v)} {show(v)}", text)
        if not lo <= v <= hi:
            raise ctx.error(key, f"{v} is out of range", text)
        return v
    return said(check, "integer", text)


def boolean(ctx, key, v):
    if not isinstance(v, bool):
        raise ctx.error(key, f"expected true or false, got {type_name(v)} {show(v)}", "true, false")
    return v


def text(ctx, key, v):
    if not isinstance(v, str):
        raise ctx.error(key, f"expected a string, got {type_name(v)} {show(v)}", "a string")
    return v


def one_line(ctx, key, v):
    """A name: a string with no control characters (no newline, no escape sequence),
    since names are printed on the terminal and on pages."""
    v = text(ctx, key, v)
    if not v.isprintable():
        raise ctx.error(key, f"{show(v)} contains control characters (a newline, tab or escape)",
                        "a name on one line, without control characters")
    return v


def choice(options) -> Checker:
    allowed = ", ".join(f'"{o}"' for o in options)

    def check(ctx, key, v):
        if not isinstance(v, str):
            raise ctx.error(key, f"expected a string, got {type_name(v)} {show(v)}", allowed)
        if v not in options:
            raise ctx.error(key, f'"{v}" is not one of them{did_you_mean(v, options)}', allowed)
        return v
    return said(check, " | ".join(f'"{o}"' for o in options), allowed)


def vector(n: int | tuple[int, ...], *, lo=None, what="numbers") -> Checker:
    lengths = (n,) if isinstance(n, int) else n
    allowed = " or ".join(str(k) for k in lengths) + f" {what}"
    if lo is not None:
        allowed += f", each ≥ {lo:g}"

    def check(ctx, key, v):
        if not isinstance(v, list):
            raise ctx.error(key, f"expected an array, got {type_name(v)} {show(v)}", allowed)
        if len(v) not in lengths:
            raise ctx.error(key, f"has {len(v)} elements", allowed)
        out = []
        for i, x in enumerate(v):
            x = to_number(ctx, f"{key}[{i}]", x, allowed=allowed)
            if lo is not None and x < lo:
                raise ctx.error(f"{key}[{i}]", f"{x:g} is negative" if lo == 0 else
                                f"{x:g} is out of range", allowed)
            out.append(x)
        return tuple(out)
    return said(check, " or ".join(str(k) for k in lengths) + " numbers", allowed)


color = said(vector(3, lo=0.0, what="non-negative numbers (linear RGB)"), "colour",
             "3 non-negative numbers (linear RGB)")


def spectrum_or(kind: str) -> Checker:
    """A colour: an RGB triple, or a spectrum table (`scenes.spectra`: a reflectance or
    a light's) whose RGB `spectra.split` puts in the field."""
    def check(ctx, key, v):
        if not isinstance(v, dict):
            return color(ctx, key, v)
        from . import spectra

        return spectra.parse(v, kind=kind, key=key, scene_file=ctx.file)
    return said(check, "colour or spectrum", f"3 non-negative numbers (linear RGB), or a {kind} spectrum table")


reflectance = spectrum_or("reflectance")
radiance = spectrum_or("light")


def spectral_setting(ctx, key, v):
    if isinstance(v, bool) or v == "auto":
        return v
    raise ctx.error(key, f"expected true, false or \"auto\", got {show(v)}", 'true, false, "auto" (when the scene gives a spectrum)')


said(spectral_setting, '"auto" | boolean', 'true, false, "auto" (when the scene gives a spectrum)')
point = said(vector(3), "point", "3 numbers")


def position(ctx, key, v):
    p = vector((3, 4))(ctx, key, v)
    if len(p) == 3:
        p = (*p, 1.0)
    if p[3] not in (0.0, 1.0):
        # OpenGL accepts any w; the format keeps the two cases it names, and a
        # homogeneous point is divided out here so the renderers see w ∈ {0, 1}.
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            p = tuple(float(x) for x in np.divide(p[:3], p[3])) + (1.0,)
        single(ctx, key, p[:3], "the position divided by w",
                "a light position whose xyz / w is finite in single precision (|w| not tiny)")
    if p[3] == 0.0 and p[:3] == (0.0, 0.0, 0.0):
        raise ctx.error(key, "a directional light needs a direction (xyz is zero)",
                        "a non-zero xyz when w = 0")
    return p


def single(ctx: Ctx, key: str, values, what: str, allowed: str) -> None:
    """SceneError unless every value is finite in single precision (what the
    renderers compute in: an input can be finite and its result overflow there)."""
    a = np.asarray(values, np.float64)
    if not np.all(np.abs(a) <= COORD_MAX):  # NaN fails too
        raise ctx.error(key, f"{what} is not finite in single precision ({show(a.tolist())})",
                        allowed + f" (magnitudes ≤ {COORD_MAX:.0e})")


def direction(ctx, key, v):
    d = point(ctx, key, v)
    if d == (0.0, 0.0, 0.0):
        raise ctx.error(key, "is the zero vector", "a non-zero direction")
    return d


def spot_cutoff(ctx, key, v):
    c = to_number(ctx, key, v, allowed="a number in [0, 90], or 180")
    if not (0.0 <= c <= 90.0 or c == 180.0):
        raise ctx.error(key, f"{c:g} is out of range (OpenGL raises GL_INVALID_VALUE)",
                        "a number in [0, 90], or 180 (not a spot light)")
    return c


def resolution(ctx, key, v):
    allowed = f"two integers [width, height], each in [1, {MAX_RESOLUTION}]"
    if not isinstance(v, list) or len(v) != 2:
        raise ctx.error(key, f"expected [width, height], got {show(v)}", allowed)
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, int):
            raise ctx.error(f"{key}[{i}]", f"expected an integer, got {type_name(x)} {show(x)}", allowed)
        if not 1 <= x <= MAX_RESOLUTION:
            raise ctx.error(f"{key}[{i}]", f"{x} is out of range", allowed)
    return (v[0], v[1])


def scale(ctx, key, v):
    allowed = "one number or three, none zero"
    s = (to_number(ctx, key, v, allowed=allowed),) * 3 if not isinstance(v, list) else \
        vector(3, what="numbers, none zero")(ctx, key, v)
    if any(x == 0.0 for x in s):
        raise ctx.error(key, "a zero scale flattens the object (its normals are undefined)", allowed)
    return s


def rotations(ctx, key, v):
    allowed = "an array of [angle, x, y, z] steps (glRotatef), with a non-zero axis"
    if not isinstance(v, list):
        raise ctx.error(key, f"expected an array, got {type_name(v)} {show(v)}", allowed)
    if len(v) == 4 and all(not isinstance(x, list) for x in v):
        v = [v]  # a single step written without the outer brackets
    steps = []
    for i, step in enumerate(v):
        r = vector(4)(ctx, f"{key}[{i}]", step)
        if r[1:] == (0.0, 0.0, 0.0):
            raise ctx.error(f"{key}[{i}]", "the rotation axis is zero", allowed)
        steps.append(r)
    return tuple(steps)


def ranged(r) -> Checker:
    """The checker of a render option whose range is `r`, one of `scenes.model.RANGES`
    (the command line and the renderers check the same range)."""
    if not r.integer:
        return number(r.lo, r.hi, r.allowed, lo_open=r.lo_open)
    within = integer(r.lo, r.hi, r.allowed)

    def check(ctx, key, v):
        v = within(ctx, key, v)
        if v in r.excluded:  # max_depth 0: Mitsuba's renders nothing; the reference's integrator refuses it
            raise ctx.error(key, r.problem(v), r.allowed)
        return v
    return said(check, "integer", r.allowed)


def program(make) -> Checker:
    """`{ vertex = "x.vert", fragment = "x.frag" }`, files relative to the scene's folder,
    made into `make(vertex=…, fragment=…)` (`scenes.model.Shader`)."""
    def check(ctx, key, v):
        return make(**_program_files(ctx, key, v))
    return said(check, 'table { vertex = "x.vert", fragment = "x.frag" }',
                "both keys, each an existing GLSL file, relative to the scene file")


def _program_files(ctx, key, v) -> dict:
    allowed = '{ vertex = "FILE.vert", fragment = "FILE.frag" }, paths relative to the scene file'
    if not isinstance(v, dict):
        raise ctx.error(key, f"expected a table, got {type_name(v)} {v!r}", allowed)
    for k in v:
        if k not in ("vertex", "fragment"):
            raise ctx.error(f"{key}.{k}", f"unknown key{did_you_mean(k, ('vertex', 'fragment'))}", "vertex, fragment")
    base = ctx.file.parent if ctx.file is not None else Path.cwd()
    paths = {}
    for stage in ("vertex", "fragment"):
        if stage not in v:
            raise ctx.error(f"{key}.{stage}", "is required", allowed)
        path = base / text(ctx, f"{key}.{stage}", v[stage])
        if not path.is_file():
            raise ctx.error(f"{key}.{stage}", f'"{v[stage]}" is not a file (looked for {path})',
                            "a GLSL file, relative to the scene file")
        paths[stage] = path
    return paths


def normals(ctx, key, v):
    allowed = '"smooth", "faceted", or a crease angle in degrees in [0, 180]'
    if isinstance(v, str):
        if v not in ("smooth", "faceted"):
            raise ctx.error(key, f'"{v}" is not one of them{did_you_mean(v, ("smooth", "faceted"))}', allowed)
        return v
    return to_number(ctx, key, v, lo=0.0, hi=180.0, allowed=allowed)


# How the format's page names the plain checkers' types and what they allow.
said(boolean, "boolean", "true, false")
said(text, "string", "a string")
said(one_line, "string", "a name on one line, without control characters")
said(position, "3 or 4 numbers", "w = 0: towards the light, xyz non-zero; w = 1 (or 3 numbers): a point; "
     "any other w is divided out")
said(direction, "direction", "3 numbers, not all zero")
said(spot_cutoff, "number, degrees", "a number in [0, 90], or 180 (not a spot light)")
said(resolution, "2 integers [width, height]", f"each in [1, {MAX_RESOLUTION}]")
said(scale, "number, or 3 numbers", "one number or three, none zero")
said(rotations, "array of [angle, x, y, z]", "glRotatef steps, each with a non-zero axis")
said(normals, '"smooth" | "faceted" | number', '"smooth", "faceted", or a crease angle in degrees in [0, 180]')


def setting(check: Checker | None, default=dataclasses.MISSING, *, gl: str = "", doc: str = "", **page):
    """A record's field that a scene file sets: the checker of its TOML value (None:
    checked with the whole table, as an object's inline mesh), its OpenGL counterpart
    (`gl`), what it means (`doc`), and what the format's page says instead of what the
    checker or the default would (`page`: type, default_text, allowed)."""
    return dataclasses.field(default=default, metadata={"check": check, "gl": gl, "doc": doc, **page})


def table_of(record) -> dict[str, Checker | None]:
    """A table's keys, in the record's field order, and their checkers: the fields
    declared with `setting` (the others, such as `Material.name`, are not in the file)."""
    return {f.name: f.metadata["check"] for f in dataclasses.fields(record) if "check" in f.metadata}
