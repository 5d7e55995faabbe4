"""Spectra in scenes: a colour given as a spectral distribution, and its linear sRGB.

A colour of a material (ambient, diffuse, specular, emission) or of a light (ambient,
diffuse, specular) may be a table instead of an RGB triple:

    { file = "x.csv" }                          two columns, nm and value; `#` comments
    { wavelengths = [...], values = [...] }     inline
    { illuminant = "D65" }                      colour-science's table (D65, FL11, A …)

each with an optional `scale`. Two kinds (`Spectrum.kind`):

- a **reflectance** (material ambient, diffuse, specular): values in [0, 1], times
  `scale`; its colour is the one it has under CIE D65, the sRGB white:
  XYZ = Σ R(λ)·S_D65(λ)·x̄ȳz̄(λ) / Σ S_D65(λ)·ȳ(λ), so a perfect white is (1, 1, 1);
- a **light** (material emission, every light colour): only its shape counts; it is
  scaled so that its luminance Y = Σ S(λ)·ȳ(λ) / Σ ȳ(λ) is `scale` (default 1), and its
  colour is XYZ = scale · Σ S·x̄ȳz̄ / Σ S·ȳ. A D65-shaped light of scale 1 is (1, 1, 1).

Then linear sRGB = M_XYZ→sRGB · XYZ (IEC 61966-2-1's matrix, D65 white, no transfer curve).
Sums run over 360–830 nm every 1 nm with the CIE 1931 2° observer (colour-science's
tables); every spectrum is interpolated linearly between its samples and holds its end
values outside them — the function the spectral reference integrates too
(`Spectrum.samples()`: the same samples extended to 360 and 830 nm for Mitsuba).

The RGB of every spectrum is computed once, at load (`split`): the scene model keeps the
RGB in the colour's field (the local model and the RGB reference read only that) and the
spectrum in the record's `spectra` (`Material.spectrum(field)`, `Light.spectrum(field)`).
`spectral_reference(scene, override)` decides whether the reference renders spectrally.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

GRID_NM = np.arange(360.0, 831.0)  # the observer's range, 1 nm
COVER_NM = (400.0, 700.0)  # a spectrum must cover at least this
MAX_SAMPLES = 100_000
MAX_SPECTRUM_BYTES = 4 << 20
MAX_RGB = 1e19  # what a colour may reach: its square stays finite in single precision (scenes.checks.COORD_MAX)
REFLECTANCE_FIELDS = ("ambient", "diffuse", "specular")  # a material's; emission is a light
KEYS = ("file", "wavelengths", "values", "illuminant", "scale")
ALLOWED = ('a spectrum table: { file = "x.csv" } (nm, value per line), '
           '{ wavelengths = [...], values = [...] } or { illuminant = "D65" }, each with an optional scale')
SPECTRAL_CHOICES = ("auto", "on", "off")  # --spectral; the scene's [reference] spectral: "auto", true, false
ENV = "LIGHTGAP_SPECTRAL"  # the CLI's --spectral, for every process below it


@dataclass(frozen=True)
class Spectrum:
    """A spectral distribution as the scene gives it, scaled: reflectance values ×
    scale, or a light's values normalized to luminance Y = scale. `rgb` is its linear
    sRGB (module docstring)."""

    wavelengths: tuple[float, ...]  # nm, increasing
    values: tuple[float, ...]
    kind: str  # "reflectance" | "light"
    source: str  # how the scene gave it: 'file "x.csv"', "inline", 'illuminant "D65"'
    rgb: tuple[float, float, float]  # ≥ 0: a colour outside the sRGB gamut is clipped (`clipped`)
    clipped: tuple[float, float, float] = (0.0, 0.0, 0.0)  # what clipping to ≥ 0 took off each channel

    def on_grid(self) -> np.ndarray:
        """The values on GRID_NM: linear between samples, end values held."""
        return np.interp(GRID_NM, self.wavelengths, self.values)

    def samples(self) -> list[tuple[float, float]]:
        """(λ, value) pairs over 360–830 nm, the end values repeated at the grid's ends:
        Mitsuba's irregular spectrum is linear between them, as `on_grid`."""
        wl, v = list(self.wavelengths), list(self.values)
        if wl[0] > GRID_NM[0]:
            wl, v = [float(GRID_NM[0])] + wl, [v[0]] + v
        if wl[-1] < GRID_NM[-1]:
            wl, v = wl + [float(GRID_NM[-1])], v + [v[-1]]
        return list(zip(map(float, wl), map(float, v)))


# -- colorimetry ----------------------------------------------------------------


@functools.cache
def _tables() -> tuple[np.ndarray, np.ndarray]:
    """x̄ȳz̄ on GRID_NM (N, 3) and CIE D65 on GRID_NM (N,), linear between its samples."""
    import colour

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz_bar = np.stack([np.interp(GRID_NM, cmfs.wavelengths, cmfs.values[:, k]) for k in range(3)], axis=1)
    d65 = colour.SDS_ILLUMINANTS["D65"]
    return xyz_bar, np.interp(GRID_NM, d65.wavelengths, d65.values)


@functools.cache
def _xyz_to_srgb() -> np.ndarray:
    import colour

    return np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB, float)


def XYZ_to_linear_sRGB(XYZ) -> np.ndarray:
    """Linear sRGB of CIE XYZ (Y = 1 is white's luminance), no transfer curve."""
    return np.asarray(XYZ, float) @ _xyz_to_srgb().T


def reflectance_XYZ(values_on_grid: np.ndarray) -> np.ndarray:
    """XYZ of a reflectance under D65: Σ R·S·x̄ȳz̄ / Σ S·ȳ."""
    xyz_bar, d65 = _tables()
    return (values_on_grid * d65) @ xyz_bar / (d65 @ xyz_bar[:, 1])


def light_XYZ(values_on_grid: np.ndarray) -> np.ndarray:
    """XYZ of a light (radiance or intensity): Σ S·x̄ȳz̄ / Σ ȳ, so Y is its luminance."""
    xyz_bar, _ = _tables()
    return values_on_grid @ xyz_bar / xyz_bar[:, 1].sum()


# -- reading a spectrum -----------------------------------------------------------


class _Bad(Exception):
    """A problem of a spectrum: (key suffix, problem, allowed)."""


def _illuminant(name: str) -> tuple[np.ndarray, np.ndarray]:
    import colour

    from .errors import did_you_mean

    table = colour.SDS_ILLUMINANTS
    if name not in table:
        raise _Bad("illuminant", f'"{name}" is not one of colour-science\'s illuminants{did_you_mean(name, table)}',
                   "a CIE illuminant name: " + ", ".join(list(table)[:21]) + " …")
    sd = table[name]
    return np.asarray(sd.wavelengths, float), np.asarray(sd.values, float)


def _csv(path: Path, name: str, scene_file: Path | None, key: str) -> tuple[np.ndarray, np.ndarray]:
    from .errors import SceneError
    from .files import read_regular

    if not os.path.lexists(path):
        raise SceneError(f'spectrum file "{name}" not found (looked for {path})', file=scene_file, key=key,
                         allowed="an existing CSV file of nm,value lines, relative to the scene file")
    data = read_regular(path, limit=MAX_SPECTRUM_BYTES, what=f'spectrum file "{name}"', scene_file=scene_file,
                        key=key)
    text = data.decode("utf-8", errors="replace")
    wl, v = [], []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.replace(";", ",").replace("\t", ",").split(",") if c.strip()] \
            if ("," in line or ";" in line or "\t" in line) else line.split()
        try:
            if len(cells) != 2:
                raise ValueError
            a, b = float(cells[0]), float(cells[1])
        except ValueError:
            raise SceneError(f'{name}:{n}: expected two numbers (wavelength in nm, value), got '
                             f'{line[:60]!r}', file=scene_file, key=key,
                             allowed="lines of nm,value; # starts a comment") from None
        wl.append(a)
        v.append(b)
        if len(wl) > MAX_SAMPLES:
            raise SceneError(f"{name}: more than {MAX_SAMPLES} samples", file=scene_file, key=key,
                             allowed=f"at most {MAX_SAMPLES} lines")
    return np.asarray(wl, float), np.asarray(v, float)


def _numbers(v: Any, key: str) -> np.ndarray:
    if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise _Bad(key, "expected an array of numbers", "an array of numbers")
    if len(v) > MAX_SAMPLES:
        raise _Bad(key, f"{len(v)} samples", f"at most {MAX_SAMPLES}")
    try:
        return np.asarray(v, float)
    except OverflowError:
        raise _Bad(key, "a number too large", "finite numbers") from None


def _check(wl: np.ndarray, v: np.ndarray, kind: str, where: str) -> None:
    """The rules of every spectrum; `where` is the sample's origin for messages."""
    if len(wl) != len(v):
        raise _Bad("values", f"{len(v)} values for {len(wl)} wavelengths", "one value per wavelength")
    if len(wl) < 2:
        raise _Bad("wavelengths", f"{len(wl)} sample(s)", "at least 2 samples covering 400–700 nm")
    if not np.isfinite(wl).all() or not np.isfinite(v).all():
        raise _Bad("values", f"{where}: a value is not finite", "finite numbers")
    if (wl <= 0).any():
        i = int(np.argmax(wl <= 0))
        raise _Bad("wavelengths", f"{where}: wavelength {wl[i]:g} nm (sample {i}) is not positive",
                   "wavelengths in nm, > 0, increasing")
    if (np.diff(wl) <= 0).any():
        i = int(np.argmax(np.diff(wl) <= 0)) + 1
        raise _Bad("wavelengths", f"{where}: wavelengths are not increasing ({wl[i - 1]:g} then {wl[i]:g} nm "
                   f"at sample {i})", "wavelengths in nm, strictly increasing")
    if wl[0] > COVER_NM[0] or wl[-1] < COVER_NM[1]:
        raise _Bad("wavelengths", f"{where}: the range {wl[0]:g}–{wl[-1]:g} nm does not cover "
                   f"{COVER_NM[0]:g}–{COVER_NM[1]:g} nm", "samples from ≤ 400 nm to ≥ 700 nm")
    if (v < 0).any():
        i = int(np.argmax(v < 0))
        raise _Bad("values", f"{where}: value {v[i]:g} at {wl[i]:g} nm is negative", "values ≥ 0")
    if kind == "reflectance" and (v > 1.0).any():
        i = int(np.argmax(v > 1.0))
        raise _Bad("values", f"{where}: reflectance {v[i]:g} at {wl[i]:g} nm is above 1 (times scale)",
                   "a reflectance in [0, 1] (an illuminant belongs to a light or an emission)")
    if kind == "light" and not (v > 0).any():
        raise _Bad("values", f"{where}: a light spectrum that is zero everywhere has no colour",
                   "a light spectrum with some value > 0 (or an RGB [0, 0, 0])")


def parse(raw: dict, *, kind: str, key: str, scene_file: Path | None) -> Spectrum:
    """A spectrum table of a scene (module docstring) → `Spectrum`; `SceneError` at
    `key` (or `key.file`, `key.values` …) with the file for every problem."""
    from .errors import SceneError

    def bad(sub: str, problem: str, allowed: str) -> SceneError:
        return SceneError(problem, file=scene_file, key=f"{key}.{sub}" if sub else key, allowed=allowed)

    for k in raw:
        if k not in KEYS:
            from .errors import did_you_mean

            raise bad(k, f"unknown key{did_you_mean(k, KEYS)}", ", ".join(KEYS))
    given = [k for k in ("file", "wavelengths", "illuminant") if k in raw]
    if len(given) != 1 or ("values" in raw) != ("wavelengths" in raw):
        raise bad("", f"gives {' and '.join(given) or 'no spectrum'}", ALLOWED)
    scale = raw.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale < 0:
        raise bad("scale", f"expected a number ≥ 0, got {scale!r}"[:80], "a finite number ≥ 0")
    try:
        if "file" in raw:
            name = raw["file"]
            if not isinstance(name, str) or "\0" in name:
                raise _Bad("file", "expected a file name", 'a CSV file name, e.g. "lamp.csv"')
            base = scene_file.parent if scene_file is not None else Path.cwd()
            path = Path(name) if Path(name).is_absolute() else (base / name).resolve()
            wl, v = _csv(path, name, scene_file, f"{key}.file")
            source, where, sub = f'file "{name}"', name, "file"
        elif "illuminant" in raw:
            name = raw["illuminant"]
            if not isinstance(name, str):
                raise _Bad("illuminant", "expected a name", 'e.g. "D65", "FL11", "A"')
            if kind == "reflectance":
                raise _Bad("illuminant", f'illuminant "{name}" is a light\'s spectrum, not a reflectance',
                           "an illuminant on an emission or a light's colour; a reflectance as file or values")
            wl, v = _illuminant(name)
            source, where, sub = f'illuminant "{name}"', f"illuminant {name}", "illuminant"
        else:
            wl, v = _numbers(raw["wavelengths"], "wavelengths"), _numbers(raw["values"], "values")
            source, where, sub = "inline", "inline", None
        try:
            _check(wl, v * (float(scale) if kind == "reflectance" else 1.0), kind, where)
        except _Bad as e:
            sub_key, problem, allowed = e.args
            raise _Bad(sub or sub_key, problem, allowed) from None
    except _Bad as e:
        raise bad(*e.args) from None

    if kind == "light":
        v = v / v.max()  # only the shape counts: no overflow or underflow below
    with np.errstate(over="ignore", invalid="ignore"):  # a scale too large is said below
        on_grid = np.interp(GRID_NM, wl, v)
        if kind == "reflectance":
            v = v * float(scale)
            rgb = XYZ_to_linear_sRGB(reflectance_XYZ(on_grid * float(scale)))
        else:
            Y = float(light_XYZ(on_grid)[1])
            if not Y > 0:
                raise bad(sub or "values", f"{where}: no luminance (zero across the visible range)",
                          "a light spectrum with some value > 0 where the eye sees (≈ 400–700 nm)")
            v = v * (float(scale) / Y)
            rgb = XYZ_to_linear_sRGB(light_XYZ(on_grid) * (float(scale) / Y))
    if not (np.isfinite(rgb).all() and np.isfinite(v).all() and np.abs(rgb).max() <= MAX_RGB):
        raise bad("scale", f"{where}: scale {scale:g} makes a colour beyond {MAX_RGB:g}", f"a scale that keeps "
                  f"the colour below {MAX_RGB:g} (the renderers' single precision)")
    clipped = np.maximum(-rgb, 0.0)  # outside the sRGB gamut: the renderers' RGB is ≥ 0
    return Spectrum(tuple(map(float, wl)), tuple(map(float, v)), kind, source,
                    tuple(float(c) for c in np.maximum(rgb, 0.0)), tuple(float(c) for c in clipped))


def gamut_warnings(scene) -> list[str]:
    """One line for each spectrum whose colour lies outside the sRGB gamut (scenes.lint):
    its RGB is clipped to ≥ 0 for the local model and the RGB reference; the spectral
    reference renders the spectrum as it is."""
    out = []
    for where, record in [(f"materials.{k}", m) for k, m in scene.materials.items()] + \
            [(f"lights[{i}]", l) for i, l in enumerate(scene.lights)]:
        for name, sp in record.spectra:
            if any(c > 0 for c in sp.clipped):
                out.append(f"{where}.{name}: the {sp.source} spectrum's colour lies outside the sRGB gamut "
                           f"(linear sRGB {tuple(round(r - c, 4) for r, c in zip(sp.rgb, sp.clipped))}): the local "
                           "model and the RGB reference take it clipped to ≥ 0, the spectral reference as it is")
    return out


def split(d: dict) -> dict:
    """A checked table (`scenes.loader`) whose colours may be `Spectrum`s → the same
    table with each spectrum's RGB in its field and the spectra under "spectra"
    ((field, Spectrum) pairs, in key order), for `Material(**d)` / `Light(**d)`."""
    found = tuple((k, v) for k, v in d.items() if isinstance(v, Spectrum))
    if not found:
        return d
    out = {k: (v.rgb if isinstance(v, Spectrum) else v) for k, v in d.items()}
    out["spectra"] = found
    return out


# -- which reference ------------------------------------------------------------------


def has_spectra(scene) -> bool:
    """Does the scene give any colour as a spectrum?"""
    return any(m.spectra for m in scene.materials.values()) or any(l.spectra for l in scene.lights)


def spectral_reference(scene, override: str | bool | None = None) -> bool:
    """Does the reference render `scene` spectrally? `override` ("auto" | "on" | "off",
    or a bool; None: $LIGHTGAP_SPECTRAL, the CLI's --spectral) beats the scene's
    `[reference] spectral`; "auto" is: when the scene gives any spectrum."""
    if override is None:
        override = os.environ.get(ENV) or None
    setting = scene.reference.spectral if override is None else override
    if setting in ("on", True):
        return True
    if setting in ("off", False):
        return False
    if setting != "auto":
        raise ValueError(f"spectral = {setting!r}: allowed: {', '.join(SPECTRAL_CHOICES)}, true, false")
    return has_spectra(scene)


__all__ = ["Spectrum", "parse", "split", "has_spectra", "spectral_reference", "XYZ_to_linear_sRGB",
           "reflectance_XYZ", "light_XYZ", "GRID_NM"]
