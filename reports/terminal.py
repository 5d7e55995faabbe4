"""Text for the terminal: tables (rich) and scene strings made safe to print.

Everything a verb prints in columns goes through `table`; no verb pads columns
by hand.
"""

from __future__ import annotations

import io
import shutil

from rich import box
from rich.console import Console
from rich.table import Table


def table(rows: list[tuple[str, ...]], *, width: int | None = None, justify: str = "",
          indent: int = 0) -> str:
    """`rows[0]` is the header; every cell is plain text (no markup is read from it).
    `justify`: a letter per column, l(eft, the default) or r(ight: numbers); `indent`:
    spaces before every line. Returns the table as plain text, a rule under the
    header, no colour."""
    t = Table(box=box.SIMPLE_HEAD, pad_edge=False, show_edge=False, highlight=False)
    for i, name in enumerate(rows[0]):
        side = justify[i] if i < len(justify) else "l"
        t.add_column(str(name), overflow="fold", justify="right" if side == "r" else "left")
    for r in rows[1:]:
        t.add_row(*(str(c) for c in r))
    buf = io.StringIO()
    width = width or max(shutil.get_terminal_size((160, 24)).columns, 100)
    Console(file=buf, width=width, color_system=None, markup=False, emoji=False,
            highlight=False, soft_wrap=False).print(t)
    return "\n".join(" " * indent + line.rstrip() for line in buf.getvalue().splitlines() if line.strip())
