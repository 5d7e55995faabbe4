"""lightgap's base layer: the scene model, its loader, geometry and the frame type.

`phong` and `reference` import this package and never each other.
"""

from .errors import SceneError
from .frame import Frame
from .loader import load, parse
from .model import (DEFAULT_MATERIAL, Camera, Light, LightModel, Material, Object, Reference,
                    Render, Scene)

__all__ = ["SceneError", "Frame", "load", "parse", "Scene", "Camera", "Light", "LightModel",
           "Material", "Object", "Render", "Reference", "DEFAULT_MATERIAL", "builtin_scenes"]


def builtin_scenes():
    """Paths of the built-in suite, in name order."""
    from pathlib import Path

    return sorted((Path(__file__).parent / "suite").glob("*.toml"))
