"""The key tables of docs/scene-format.md, written from the scene model.

Each table of the format (`scenes.loader.RECORDS`: `[camera]`, `[[lights]]` …) has its
rows between `<!-- generated: TABLE -->` and `<!-- end generated -->` in the page;
this script rewrites what is between them and leaves the prose around them as it is.
A row is one field the record declares with `scenes.checks.setting`: its key, type and
allowed values (the checker's, `checks.said`), its default (the dataclass default, or
the field's `default_text`), its OpenGL counterpart (`gl`) and meaning (`doc`).

    python tools/gen_scene_format.py          # rewrite the page
    python tools/gen_scene_format.py --check  # exit 1 if the page is not what it would write
    python tools/gen_scene_format.py [--check] PAGE  # another copy of the page

tests/test_docs.py checks that the page is what this writes.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from scenes.loader import RECORDS  # noqa: E402

PAGE = ROOT / "docs" / "scene-format.md"
BLOCK = re.compile(r"(<!-- generated: (\w+) -->\n)(.*?)(<!-- end generated -->)", re.S)


def toml_value(v) -> str:
    """A default as the scene file writes it: `[0, 1, 0]`, `false`, `"smooth"`, `0.0005`."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return f"{v:g}"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return str(v)


def default_of(f: dataclasses.Field) -> str:
    if "default_text" in f.metadata:
        return f.metadata["default_text"]
    if f.default is dataclasses.MISSING:
        return "*required*"
    if f.default is None or f.default == ():
        return "none"
    return f"`{toml_value(f.default)}`"


def _cell(text: str) -> str:
    """A table cell: its `|` escaped (those not escaped already)."""
    return re.sub(r"(?<!\\)\|", r"\\|", text)


def table(name: str) -> str:
    """The markdown table of one table of the format."""
    rows = ["| key | type | default | allowed | OpenGL | meaning |", "|---|---|---|---|---|---|"]
    for f in dataclasses.fields(RECORDS[name]):
        if "check" not in f.metadata:
            continue  # not a key of the file (Material.name, Object.group, …)
        m, check = f.metadata, f.metadata["check"]
        cells = (f"`{f.name}`", m.get("type") or check.type, default_of(f), m.get("allowed") or check.allowed,
                 m["gl"], m["doc"])
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(rows) + "\n"


def render(page: str) -> str:
    """`page` with every generated block rewritten (KeyError for a table the format lacks)."""
    return BLOCK.sub(lambda m: m.group(1) + table(m.group(2)) + m.group(4), page)


def main(argv: list[str]) -> int:
    files = [Path(a) for a in argv if not a.startswith("--")]
    path = files[0] if files else PAGE
    page = path.read_text(encoding="utf-8")
    new = render(page)
    if "--check" in argv:
        if new != page:
            print(f"{path} is not what tools/gen_scene_format.py writes: run it", file=sys.stderr)
            return 1
        return 0
    if new != page:
        tmp = path.with_suffix(".md.tmp")
        tmp.write_text(new, encoding="utf-8")
        tmp.replace(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
