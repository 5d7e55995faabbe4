"""The packages import downward only and in no circle (tools/check_imports.py), and
the checker finds what it is there to find: a cycle through a lazy import, an upward
import inside a function or a code string, phong ⇄ reference, an import of the CLI."""

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import check_imports  # noqa: E402


def test_the_packages_have_no_cycle_and_no_upward_import():
    bad, loops = check_imports.report()
    assert bad == []
    assert loops == []


def test_the_checker_reads_every_module():
    modules, edges = check_imports.graph()
    assert {"scenes", "scenes.loader", "phong.shading", "reference.render", "reports.cli"} <= set(modules)
    # it sees imports inside functions: reports.cli imports the verbs' modules lazily
    assert "reports.compare" in {b for _, b, _ in edges["reports.cli"]}


def test_the_script_says_so_and_exits_0():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "check_imports.py")], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "no layer violation, no import cycle" in out.stdout


def _tree(tmp_path, files: dict) -> Path:
    for name, text in files.items():
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))
    for pkg in check_imports.PACKAGES:
        (tmp_path / pkg).mkdir(exist_ok=True)
        (tmp_path / pkg / "__init__.py").touch()
    return tmp_path


def test_a_lazy_cycle_and_upward_imports_are_found(tmp_path):
    root = _tree(tmp_path, {
        "reference/a.py": """
            def f():
                from . import b  # lazy: still a cycle
            """,
        "reference/b.py": "from .a import f\n",
        "scenes/up.py": """
            import subprocess, sys
            CODE = "from phong.opengl import render"
            def probe():
                subprocess.run([sys.executable, "-c", CODE])
            def g():
                import reports.metrics
            """,
        "phong/cross.py": "def h():\n    from reference import a\n",
        "reports/verb.py": "from .cli import main\n",
        "reports/cli.py": "from . import verb\n",
        "phong/opengl.py": "",
        "reports/metrics.py": "",
    })
    bad, loops = check_imports.report(root)
    said = "\n".join(bad)
    assert "scenes.up imports phong.opengl (code string)" in said
    assert "scenes.up imports reports.metrics (import)" in said
    assert "phong.cross imports reference.a" in said
    assert "reports.verb imports reports.cli (import); nothing imports reports.cli" in said
    assert ["reference.a", "reference.b"] in loops
    assert ["reports.cli", "reports.verb"] in loops


def test_allowed_imports_are_not_flagged(tmp_path):
    root = _tree(tmp_path, {
        "scenes/low.py": "import numpy\n",
        "phong/p.py": "from scenes import low\n",
        "reference/r.py": "from scenes.low import numpy\nimport importlib\nimportlib.import_module('scenes.low')\n",
        "reports/top.py": "from phong import p\nfrom reference import r\n",
    })
    assert check_imports.report(root) == ([], [])


def test_the_readme_layout_lists_every_module():
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Layout"):]
    section = section[:section.index("\n## ", 1)]
    listed, package = set(), None
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or cells[0].startswith("---"):
            continue
        m = re.match(r"`(\w+)/`", cells[0])
        package = m.group(1) if m else package
        listed |= {f"{package}/{name}" for name in re.findall(r"`([\w/]+(?:\.py)?)`", cells[1])}
    on_disk = {str(p.relative_to(ROOT)) for pkg in check_imports.PACKAGES for p in (ROOT / pkg).glob("*.py")
               if p.name != "__init__.py"}
    assert on_disk - listed == set()
    assert {m for m in listed if m.endswith(".py")} - on_disk - {f"{p}/__init__.py" for p in check_imports.PACKAGES} == set()


def test_every_module_says_what_it_holds():
    import ast

    for path in check_imports.module_files().values():
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
        assert doc and len(doc) >= 60, f"{path.relative_to(ROOT)}: no opening docstring saying what it holds"
