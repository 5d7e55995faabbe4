"""Write the Cornell box as an OBJ + MTL pair, `scenes/suite/cornell-box.obj` and `.mtl`,
from its measured data (`scenes/data/cornell_box.json`):

    .venv/bin/python tools/cornell_obj.py

The published quads, each its own `o` with `usemtl`, in metres (the data are in
millimetres) and turned 180° about y, so that the box's open side faces +z: a bare
OBJ's inferred camera sits on the +z side looking along −z (`scenes.obj`), and the
red wall stays on the camera's left. The lamp is the published 130 × 105 mm quad,
lowered 0.1 mm below the ceiling as foley-room does (the data note that renderers
lower it slightly against z-fighting). Albedos are those of `tools/cornell_rgb.py`
(the reflectance spectra under the box's own light, white balanced to it), as `Kd`
and `Ka` (the ambient term stands in for the interreflection with the albedo, as in
foley-room); `illum 1`, no specular: the walls are Lambertian. The lamp's `Ke` is the
radiance that sends the power of foley-room's stand-in into the room:
L·A·cos θ = π·d_l·cos θ with d_l = 0.15, so Ke = π·0.15 / A.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "scenes" / "data" / "cornell_box.json"
OUT = ROOT / "scenes" / "suite" / "cornell-box"
LAMP_DROP_MM = 0.1
STAND_IN_DIFFUSE = 0.15  # foley-room's d_l for the lamp's stand-in


def albedos(data: dict) -> dict[str, np.ndarray]:
    """Linear sRGB albedo of each measured reflectance under the box's light (cornell_rgb)."""
    sys.path.insert(0, str(Path(__file__).parent))
    import colour
    from cornell_rgb import XYZ_to_linear_sRGB, on_grid

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz_bar = np.stack([on_grid(cmfs.wavelengths, cmfs.values[:, k]) for k in range(3)], axis=1)
    em = data["light"]["emission_spectrum"]
    s_lamp = on_grid(em["wavelength_nm"], em["value"])
    rgb_lamp = XYZ_to_linear_sRGB(s_lamp @ xyz_bar)
    spectra = data["reflectance_spectra"]
    return {name: XYZ_to_linear_sRGB((on_grid(spectra["wavelength_nm"], spectra[name]) * s_lamp) @ xyz_bar) / rgb_lamp
            for name in ("white", "green", "red")}


def to_scene(p_mm) -> np.ndarray:
    """Millimetres → metres, turned 180° about y (x → −x, z → −z; orientation kept)."""
    p = np.asarray(p_mm, float) * 0.001
    return p * [-1.0, 1.0, -1.0]


def main() -> None:
    data = json.loads(DATA.read_text())
    groups = []  # (name, material, quads)
    for name, s in data["surfaces"].items():
        groups.append((name, s["material"], s["faces"] if "faces" in s else [s["quad"]]))
    lamp = [[x, y - LAMP_DROP_MM, z] for x, y, z in data["light"]["quad"]]
    groups.append(("lamp", "lamp", [lamp]))
    q = to_scene(lamp)
    area = float(np.linalg.norm(np.cross(q[1] - q[0], q[2] - q[0])))  # a rectangle
    ke = math.pi * STAND_IN_DIFFUSE / area

    obj = ["# The Cornell box read straight from an OBJ + MTL pair: foley-room's walls, blocks,",
           "# albedos and lamp, lit and framed as lightgap does any bare OBJ. Written by",
           "# tools/cornell_obj.py from scenes/data/cornell_box.json (Cornell University Program of",
           "# Computer Graphics): metres, turned 180° about y (the open side faces +z), the lamp",
           "# 0.1 mm below the ceiling.",
           "mtllib cornell-box.mtl",
           "s off  # every wall and block face flat (no vn): faceted normals"]
    n = 0
    for name, material, quads in groups:
        obj += ["", f"o {name}", f"usemtl {material}"]
        for quad in quads:
            obj += [f"v {x + 0.0:.4f} {y + 0.0:.4f} {z + 0.0:.4f}" for x, y, z in np.round(to_scene(quad), 4)]
            obj.append("f " + " ".join(str(n + i + 1) for i in range(len(quad))))
            n += len(quad)
    rgb = albedos(data)
    mtl = ["# The Cornell box's materials (tools/cornell_obj.py): albedos of the measured spectra",
           "# under the box's light, white balanced to it (tools/cornell_rgb.py); Lambertian."]
    for name in ("white", "green", "red"):
        c = " ".join(f"{x:.4f}" for x in rgb[name])
        mtl += ["", f"newmtl {name}", f"Ka {c}", f"Kd {c}", "Ks 0 0 0", "illum 1"]
    mtl += ["", f"# the lamp: Ke = π·{STAND_IN_DIFFUSE} / A, A = {area:.6f} m²", "newmtl lamp",
            "Ka 0 0 0", "Kd 0 0 0", "Ks 0 0 0", f"Ke {ke:.4f} {ke:.4f} {ke:.4f}", "illum 1"]
    OUT.with_suffix(".obj").write_text("\n".join(obj) + "\n", encoding="utf-8")
    OUT.with_suffix(".mtl").write_text("\n".join(mtl) + "\n", encoding="utf-8")
    print(f"wrote {OUT.with_suffix('.obj')} ({n} vertices) and {OUT.with_suffix('.mtl')} (lamp Ke = {ke:.4f})")


if __name__ == "__main__":
    main()
