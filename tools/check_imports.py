"""The import layering of lightgap's packages, checked from their sources.

Every import is collected with `ast` — at module level, inside functions and classes,
`importlib.import_module("…")` with a constant name, and Python code held in string
constants (a `python -c` program, a worker's script): a string that parses as Python
and imports something counts as an import of the module that holds it.

The layers (a module may import its own package and those listed):

    scenes     → (nothing above it)
    phong      → scenes
    reference  → scenes
    reports    → scenes, phong, reference

and nothing imports `reports.cli` (the command line imports everything). Cycles are
found among modules, every import counted (a lazy import inside a function still
ties two modules into one).

    python tools/check_imports.py          # prints violations and cycles; exit 1 if any
"""

from __future__ import annotations

import ast
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("scenes", "phong", "reference", "reports")
ALLOWED = {"scenes": {"scenes"},
           "phong": {"scenes", "phong"},
           "reference": {"scenes", "reference"},
           "reports": set(PACKAGES)}
TOP = "reports.cli"  # nothing imports it


def module_files(root=ROOT) -> dict:
    """Module name → source path for every module of the four packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _code_strings(tree):
    """Import statements of the Python programs held in the string constants of `tree`."""
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):  # an f-string: its text, each {…} a placeholder name
            text = "".join(v.value if isinstance(v, ast.Constant) else "_" for v in node.values)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            text = node.value
        else:
            continue
        if "import" in text:
            try:
                inner = ast.parse(textwrap.dedent(text))
            except (SyntaxError, ValueError):
                continue
            for stmt in ast.walk(inner):
                if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                    yield node.lineno, stmt


def imports_of(name: str, path: Path, modules: dict) -> list:
    """(line, imported module, how) for each import of a project module in `path`.
    `from pkg import x` names the submodule `pkg.x` when there is one, else `pkg`."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []

    def add(line, target, how):
        while target and target not in modules:  # a name inside a module: the module
            target = target.rpartition(".")[0]
        if target and target != name:
            found.append((line, target, how))

    def visit(line, node, how):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(line, alias.name, how)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            for alias in node.names:
                sub = f"{stem}.{alias.name}"
                add(line, sub if sub in modules else stem, how)

    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            visit(node.lineno, node, "import")
        elif (isinstance(node, ast.Call) and isinstance(node.func, (ast.Attribute, ast.Name))
              and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            add(node.lineno, node.args[0].value, "import_module")
    for line, stmt in _code_strings(tree):
        visit(line, stmt, "code string")
    return found


def graph(root=ROOT) -> tuple:
    """(modules, edges): edges[a] = [(line, b, how), …] for every project import in a."""
    modules = module_files(root)
    return modules, {name: imports_of(name, path, modules) for name, path in modules.items()}


def violations(modules: dict, edges: dict, root=ROOT) -> list:
    """Sentences for each import that goes up a layer, across phong/reference, or to the CLI."""
    out = []
    for name, found in edges.items():
        layer = name.split(".")[0]
        for line, target, how in found:
            where = f"{modules[name].relative_to(root)}:{line}"
            if target.split(".")[0] not in ALLOWED[layer]:
                out.append(f"{where}: {name} imports {target} ({how}); {layer} may import only "
                           f"{', '.join(sorted(ALLOWED[layer]))}")
            if target == TOP or target.startswith(TOP + "."):
                out.append(f"{where}: {name} imports {target} ({how}); nothing imports {TOP}")
    return out


def cycles(edges: dict) -> list:
    """The import cycles: each strongly connected component of two or more modules
    (Tarjan), listed as its sorted module names."""
    adj = {a: sorted({b for _, b, _ in found if b in edges}) for a, found in edges.items()}
    index, low, stack, on, comps = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(adj)))
    for v in sorted(adj):
        if v not in index:
            strong(v)
    return sorted(comps)


def report(root=ROOT) -> tuple:
    """(violations, cycles) of the tree at `root`."""
    modules, edges = graph(root)
    return violations(modules, edges, root), cycles(edges)


def main() -> int:
    bad, loops = report()
    for line in bad:
        print(line)
    modules, edges = graph()
    for comp in loops:
        ties = sorted({f"{a} → {b} (line {line})" for a in comp for line, b, _ in edges[a] if b in comp})
        print(f"cycle: {' ⇄ '.join(comp)}: {'; '.join(ties)}")
    if not bad and not loops:
        print(f"{len(edges)} modules: no layer violation, no import cycle")
    return 1 if bad or loops else 0


if __name__ == "__main__":
    sys.exit(main())
