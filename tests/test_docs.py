"""docs/scene-format.md's key tables are the scene model's (tools/gen_scene_format.py
writes them from the records' fields), so the page cannot drift from the code."""

from __future__ import annotations

import dataclasses
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

from scenes.loader import RECORDS, SCHEMAS

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "scene-format.md"
TOOL = ROOT / "tools" / "gen_scene_format.py"


def _generator():
    spec = importlib.util.spec_from_file_location("gen_scene_format", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_page_is_what_the_generator_writes():
    page = PAGE.read_text(encoding="utf-8")
    assert _generator().render(page) == page, "run: python tools/gen_scene_format.py"


def test_every_table_of_the_format_has_its_generated_block():
    page = PAGE.read_text(encoding="utf-8")
    assert re.findall(r"<!-- generated: (\w+) -->", page) == list(RECORDS)


def test_each_row_says_the_models_default_and_the_checkers_range():
    """A changed default or range changes the page (so the page check above fails)."""
    gen = _generator()
    rows = {line.split(" | ")[0].strip("| `"): line for line in gen.table("render").splitlines()[2:]}
    assert list(rows) == list(SCHEMAS["render"])
    assert "| `1024` | an integer in [1, 16384] |" in rows["shadow_map_size"]
    assert "an integer in [1, 16]" in rows["supersampling"]  # scenes.model.RANGES
    default = {f.name: f for f in dataclasses.fields(RECORDS["render"])}["shadow_map_size"].default
    assert f"`{default}`" in rows["shadow_map_size"]


def test_a_stale_row_is_rewritten():
    page = PAGE.read_text(encoding="utf-8")
    stale = page.replace("| `shadow_pcf` | integer | `1` |", "| `shadow_pcf` | integer | `2` |", 1)
    assert stale != page
    assert _generator().render(stale) == page


def test_the_check_option_fails_on_a_stale_page_only(tmp_path):
    page = PAGE.read_text(encoding="utf-8")
    stale = tmp_path / "scene-format.md"
    stale.write_text(page.replace("| `spp` | integer | `256` |", "| `spp` | integer | `128` |", 1), encoding="utf-8")
    for path, rc in ((PAGE, 0), (stale, 1)):
        out = subprocess.run([sys.executable, str(TOOL), "--check", str(path)], capture_output=True, text=True)
        assert out.returncode == rc, out.stderr
    assert subprocess.run([sys.executable, str(TOOL), str(stale)]).returncode == 0
    assert stale.read_text(encoding="utf-8") == page
