"""lightgap's base layer: the scene model, its loader, geometry and the frame type,
and what they need (mesh readers, spectra, budgets, atomic writes, runtime set-up).

`scenes.load(path)` → `Scene` (a TOML scene or a bare .obj), `scenes.parse(text)`,
`builtin_scenes()` and `scene_files(folder)`. `phong` and `reference` import this
package and never each other; nothing here imports them.
"""

from .errors import SceneError
from .frame import Frame
from .loader import parse
from .model import (DEFAULT_MATERIAL, Camera, Light, LightModel, Material, Object, Reference,
                    Render, Scene)

__all__ = ["SceneError", "Frame", "load", "parse", "Scene", "Camera", "Light", "LightModel",
           "Material", "Object", "Render", "Reference", "DEFAULT_MATERIAL", "builtin_scenes",
           "scene_files"]


def load(path):
    """Read and validate a scene: a TOML scene file, or a bare Wavefront OBJ (`scenes.obj`
    infers its camera and lights). Raises `SceneError` on any problem."""
    from pathlib import Path

    if Path(path).suffix.lower() == ".obj":
        from .objscene import load_obj_scene

        return load_obj_scene(path)
    from .loader import load as load_toml

    return load_toml(path)


def scene_files(folder) -> list:
    """The scenes in a folder, in name order: its .toml files, and its .obj files that
    none of those names (an OBJ a TOML scene uses as a mesh is not a scene of its own)."""
    from pathlib import Path

    files = sorted((p for p in Path(folder).iterdir() if p.is_file()), key=lambda p: p.name)
    tomls = [p for p in files if p.suffix.lower() == ".toml"]
    said = "".join(p.read_text(encoding="utf-8", errors="replace") for p in tomls)
    objs = [p for p in files if p.suffix.lower() == ".obj" and p.name not in said]
    return sorted(tomls + objs, key=lambda p: p.name)


def builtin_scenes():
    """Paths of the built-in suite (TOML scenes and bare OBJ files), in name order."""
    from pathlib import Path

    return scene_files(Path(__file__).parent / "suite")
