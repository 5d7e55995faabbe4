"""Linear sRGB values of the Cornell box's measured spectra, white balanced to its lamp.

    .venv/bin/python tools/cornell_rgb.py

`scenes/suite/foley-room.toml` gives the spectra themselves now (scenes/suite/spectra/,
tools/spectra_csv.py; their RGB under D65 by `scenes.spectra`); the OBJ version of the box
(tools/cornell_obj.py) still takes these white-balanced albedos. Each measured reflectance R(λ) (white, green, red; 400–700 nm
every 4 nm) lit by the box's own light, S(λ) (its emission spectrum, 4 samples):

    XYZ_surface = Σ R(λ)·S(λ)·x̄ȳz̄(λ),   XYZ_light = Σ S(λ)·x̄ȳz̄(λ)
    albedo      = M_XYZ→sRGB·XYZ_surface / M_XYZ→sRGB·XYZ_light   (per channel)

so that albedo × light colour reproduces the spectral product R·S exactly for
light that bounces once, and the light itself can be white: the image is white
balanced to the lamp, as photographs of the box are (the lamp alone is about
3100 K, a strong orange in sRGB). The albedos under CIE D65 (the sRGB white, a
perfect reflector = 1, 1, 1) are printed too, for comparison.

Colour matching: CIE 1931 2° observer on a 1 nm grid over 360–830 nm; each
spectrum is interpolated linearly and holds its end value outside 400–700 nm.
Linear sRGB: colour-science's XYZ → sRGB matrix, no transfer curve.
"""

from __future__ import annotations

import json
from pathlib import Path

import colour
import numpy as np

DATA = Path(__file__).resolve().parents[1] / "scenes" / "data" / "cornell_box.json"
GRID_NM = np.arange(360.0, 831.0)


def on_grid(wavelengths_nm, values) -> np.ndarray:
    """Linear interpolation onto GRID_NM, end values held outside the measured range."""
    return np.interp(GRID_NM, wavelengths_nm, values)


def XYZ_to_linear_sRGB(XYZ: np.ndarray) -> np.ndarray:
    cs = colour.RGB_COLOURSPACES["sRGB"]
    return colour.XYZ_to_RGB(XYZ, cs, illuminant=cs.whitepoint, chromatic_adaptation_transform=None,
                             apply_cctf_encoding=False)


def fmt(rgb) -> str:
    return "[" + ", ".join(f"{c:.4f}" for c in rgb) + "]"


def main() -> None:
    data = json.loads(DATA.read_text())
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz_bar = np.stack([on_grid(cmfs.wavelengths, cmfs.values[:, k]) for k in range(3)], axis=1)
    d65 = colour.SDS_ILLUMINANTS["D65"]
    s_d65 = on_grid(d65.wavelengths, d65.values)
    em = data["light"]["emission_spectrum"]
    s_lamp = on_grid(em["wavelength_nm"], em["value"])
    rgb_lamp = XYZ_to_linear_sRGB(s_lamp @ xyz_bar)
    spectra = data["reflectance_spectra"]

    print("# foley-room albedos: reflectance x the box's light spectrum, white balanced to the lamp")
    for name in ("white", "green", "red"):
        R = on_grid(spectra["wavelength_nm"], spectra[name])
        print(f"{name:<6} diffuse = {fmt(XYZ_to_linear_sRGB((R * s_lamp) @ xyz_bar) / rgb_lamp)}")
    print("# for comparison: under CIE D65 (Y is the luminous reflectance)")
    for name in ("white", "green", "red"):
        R = on_grid(spectra["wavelength_nm"], spectra[name])
        XYZ = (R * s_d65) @ xyz_bar / (s_d65 @ xyz_bar[:, 1])
        print(f"{name:<6} diffuse = {fmt(XYZ_to_linear_sRGB(XYZ))}   (Y = {XYZ[1]:.4f})")
    XYZ = s_lamp @ xyz_bar
    xy = XYZ[:2] / XYZ.sum()
    cct = colour.xy_to_CCT(xy, method="McCamy 1992")
    print(f"# the lamp unbalanced, linear sRGB at Y = 1: {fmt(rgb_lamp / XYZ[1])} "
          f"(xy = {xy[0]:.4f}, {xy[1]:.4f}, about {cct:.0f} K)")


if __name__ == "__main__":
    main()
