"""Regenerate the stored references of tests/test_regression.py.

    .venv/bin/python tools/make_references.py [SCENE ...]

Reads tests/references/manifest.toml (which scenes, how wide, how many samples),
renders each scene's small variant with the local model and the reference, and
writes tests/references/<scene>.phong.exr and <scene>.reference.exr (RGBA, plus the
variance layer for the reference) with `reports.check.write_baseline`, the same
files `lightgap check --update` writes. Prints how long each took and the total.
"""

from __future__ import annotations

import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

REFERENCES = ROOT / "tests" / "references"


def manifest() -> dict:
    """The manifest with "suite" expanded to the built-in scenes' names."""
    import scenes

    m = tomllib.loads((REFERENCES / "manifest.toml").read_text())
    for r in ("phong", "reference"):
        if m[r] == "suite":
            m[r] = [p.stem for p in scenes.builtin_scenes()]
    return m


def main(argv: list[str]) -> int:
    import scenes
    from reports import check

    m = manifest()
    suite = {p.stem: p for p in scenes.builtin_scenes()}
    only = set(argv)
    unknown = only - set(m["phong"]) - set(m["reference"])
    if unknown:
        print(f"not in tests/references/manifest.toml: {', '.join(sorted(unknown))}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    n = 0
    for renderer in check.RENDERERS:
        for name in m[renderer]:
            if only and name not in only:
                continue
            scene = check.resized(scenes.load(suite[name]), m["width"])
            t = time.perf_counter()
            frame = check.render(scene, renderer, spp=m["reference_spp"] if renderer == "reference" else None)
            path = check.write_baseline(frame, REFERENCES, name, renderer)
            n += 1
            print(f"{time.perf_counter() - t:7.2f} s  {path.relative_to(ROOT)}"
                  f"  ({frame.width}×{frame.height}"
                  + (f", {frame.metadata.get('spp')} spp" if renderer == "reference" else "") + ")",
                  flush=True)
    print(f"{n} references in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
