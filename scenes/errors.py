"""The one error type for bad scenes."""

from __future__ import annotations

import difflib
from pathlib import Path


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
        """One paragraph: file[:line], key path, problem, what is allowed."""
        where = str(self.file) if self.file else "<scene>"
        if self.line is not None:
            where += f":{self.line}"
        text = f"{where}: "
        if self.key:
            text += f"{self.key}: "
        text += self.problem
        if self.allowed:
            text += f"; allowed: {self.allowed}"
        return text


def did_you_mean(word: str, choices) -> str:
    """' (did you mean "x"?)' for the closest choice, or ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f' (did you mean "{close[0]}"?)' if close else ""
