"""The physically based reference: the same scene, path traced with Mitsuba 3.

`reference.render(scene, ...)` → `scenes.Frame` (layers direct, indirect, variance);
`reference.cache.render(scene, ...)` → the same Frame, from the reference cache by content;
`reference.export.export_mitsuba(scene, out_xml, portable=False)` → notes; after
`import reference`, `mi.load_file` reads the exported XML (its plugins are registered).
See docs/lighting-model.md §2 for how OpenGL's terms map to physical ones.
"""

from . import bsdfs, emitters, integrator  # noqa: F401  (importing registers the Python plugins:
from .render import render    # lightgap_gl, lightgap_physical, lightgap_spot, lightgap_path)

__all__ = ["render"]
