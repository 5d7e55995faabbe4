"""The physically based reference: the same scene, path traced with Mitsuba 3.

`reference.render(scene, ...)` → `scenes.Frame` (layers direct, indirect, variance);
`reference.export.export_mitsuba(scene, out_xml, portable=False)` → notes.
See lighting-model.md §2 for how OpenGL's terms map to physical ones.
"""

from .render import render

__all__ = ["render"]
