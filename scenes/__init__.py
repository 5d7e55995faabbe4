"""lightgap's base layer: the scene model, its loader, geometry and the frame type.

`phong` and `reference` import this package and never each other.
"""

from .errors import SceneError
from .frame import Frame
from .loader import parse
from .model import (DEFAULT_MATERIAL, Camera, Light, LightModel, Material, Object, Reference,
                    Render, Scene)

__all__ = ["SceneError", "Frame", "load", "parse", "Scene", "Camera", "Light", "LightModel",
           "Material", "Object", "Render", "Reference", "DEFAULT_MATERIAL", "builtin_scenes"]


def load(path):
    """Read and validate a scene: a TOML scene file, or a bare Wavefront OBJ (`scenes.obj`
    infers its camera and lights). Raises `SceneError` on any problem."""
    from pathlib import Path

    if Path(path).suffix.lower() == ".obj":
        from .obj import load_obj_scene

        return load_obj_scene(path)
    from .loader import load as load_toml

    return load_toml(path)


def builtin_scenes():
    """Paths of the built-in suite (TOML scenes and bare OBJ files), in name order."""
    from pathlib import Path

    suite = Path(__file__).parent / "suite"
    return sorted([*suite.glob("*.toml"), *suite.glob("*.obj")], key=lambda p: p.name)
