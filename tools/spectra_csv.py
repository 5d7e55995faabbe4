"""Write the suite's spectrum files (scenes/suite/spectra/*.csv) from their sources.

    .venv/bin/python tools/spectra_csv.py

- cornell-{white,green,red}.csv: the Cornell box's measured reflectances, and
  cornell-lamp.csv its light's emission spectrum (scenes/data/cornell_box.json);
- ohta-{orange,green}.csv: the "orange" and "green" patches of the ColorChecker
  (N. Ohta's measurements, colour-science's SDS_COLOURCHECKERS["ColorChecker N Ohta"]).

Two columns, wavelength in nm and value, with a `#` header saying where they come from.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "scenes" / "suite" / "spectra"


def write(name: str, source: str, wavelengths, values) -> None:
    lines = [f"# {source}", "# wavelength_nm, value"]
    lines += [f"{w:g}, {v:.6g}" for w, v in zip(wavelengths, values)]
    (OUT / name).write_text("\n".join(lines) + "\n")
    print(OUT / name)


def main() -> None:
    import colour

    OUT.mkdir(parents=True, exist_ok=True)
    data = json.loads((ROOT / "scenes" / "data" / "cornell_box.json").read_text())
    r = data["reflectance_spectra"]
    for n in ("white", "green", "red"):
        write(f"cornell-{n}.csv", f"Cornell box, {n} reflectance (scenes/data/cornell_box.json)",
              r["wavelength_nm"], r[n])
    em = data["light"]["emission_spectrum"]
    write("cornell-lamp.csv", "Cornell box, the light's emission spectrum, relative (scenes/data/cornell_box.json)",
          em["wavelength_nm"], em["value"])
    cc = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]
    for n in ("orange", "green"):
        write(f"ohta-{n}.csv", f'ColorChecker "{n}" reflectance, N. Ohta (colour-science)',
              cc[n].wavelengths, cc[n].values)


if __name__ == "__main__":
    main()
