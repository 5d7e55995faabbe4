"""The one error type for bad scenes (`SceneError`: file, key path, line, what is
allowed), and the two helpers its messages use: `printable` (a string from a scene
made safe for a terminal, on one line) and `did_you_mean` (the nearest allowed names).
"""

from __future__ import annotations

import difflib
import unicodedata
from pathlib import Path

_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def printable(text: str, keep: str = "") -> str:
    """`text` safe for a terminal, on one line: control and format characters (escape
    sequences, newlines, bidirectional overrides) written as Python escapes, so a
    string from a scene can neither move the cursor nor print a line of its own.
    Characters in `keep` (e.g. "\\n" for a stream of whole lines) stay as they are."""
    if text.isprintable():
        return text
    out = []
    for c in text:
        if c in keep:
            out.append(c)
        elif c in _ESCAPES:
            out.append(_ESCAPES[c])
        elif unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
            out.append(f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}" if ord(c) < 0x10000
                       else f"\\U{ord(c):08x}")
        else:
            out.append(c)
    return "".join(out)


class SceneError(ValueError):
    """A scene file that cannot be rendered: what is wrong, where, and what is allowed.

    Attributes
    ----------
    file : the scene file (or None for a scene built in code)
    key : the key path, e.g. ``lights[2].spot_cutoff`` ("" for the whole file)
    problem : what was found
    allowed : what would be accepted ("" when the problem says it)
    line : the line in the file, when known (TOML syntax errors)
    """

    def __init__(self, problem: str, *, file: Path | str | None = None, key: str = "",
                 allowed: str = "", line: int | None = None):
        self.file = Path(file) if file is not None else None
        self.key = key
        self.problem = problem
        self.allowed = allowed
        self.line = line
        super().__init__(self.message())

    def message(self) -> str:
        """One line: file[:line], key path, problem, what is allowed, with control
        characters escaped (`printable`)."""
        where = str(self.file) if self.file else "<scene>"
        if self.line is not None:
            where += f":{self.line}"
        text = f"{where}: "
        if self.key:
            text += f"{self.key}: "
        text += self.problem
        if self.allowed:
            text += f"; allowed: {self.allowed}"
        return printable(text)


def did_you_mean(word: str, choices) -> str:
    """' (did you mean "x"?)' for the closest choice, or ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f' (did you mean "{close[0]}"?)' if close else ""
