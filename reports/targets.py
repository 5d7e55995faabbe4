"""What a command line names: scene files, folders of scenes and built-in scene
names, turned into paths (`scene_paths`) or a loaded scene (`load_scene`), and the
safe file name a scene's output gets (`slug`). The built-in names are looked up in
one place, `builtin_names`.
"""

from __future__ import annotations

import re
from pathlib import Path

import scenes
from scenes import SceneError
from scenes.errors import did_you_mean

from .errors import UsageError


def builtin_names() -> dict:
    """Built-in scene name → its file, in name order."""
    return {p.stem: p for p in scenes.builtin_scenes()}


def load_scene(path: str):
    """A scene file (.toml or .obj), or a built-in scene's name, loaded; SceneError when
    it is neither (with the nearest built-in names)."""
    p = Path(path)
    if not p.exists() and not p.suffix:
        names = builtin_names()
        if path in names:
            return scenes.load(names[path])
        raise SceneError(f"no such scene file or built-in scene{did_you_mean(path, names)}",
                         file=path, allowed="a .toml scene file, an .obj file, or a built-in scene's name "
                         "(lightgap scenes lists them)")
    return scenes.load(p)


def scene_paths(items: list[str]) -> list[Path]:
    """The scene files named on a command line: files, folders of scenes (*.toml, and
    *.obj that no TOML there names: `scenes.scene_files`), built-in names; none means the
    built-in suite. A name that is none of these, or a folder with no scene, is a
    UsageError. A file that exists is kept even if it is not a valid scene (loading it
    says what is wrong)."""
    builtin = builtin_names()
    if not items:
        return list(builtin.values())
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = scenes.scene_files(p)
            if not found:
                raise UsageError(f"{item}: a folder with no .toml or .obj scene files")
            out.extend(found)
        elif p.exists():
            out.append(p)
        elif not p.suffix and item in builtin:
            out.append(builtin[item])
        else:
            raise UsageError(f"{item}: no such scene file, folder or built-in scene "
                             f"(`lightgap scenes` lists the built-in ones)")
    return out


def slug(text: str) -> str:
    """A safe file or folder name: runs of anything but letters, digits, `._-`
    become `_`; no leading dot (no `..`, no hidden files)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).lstrip(".") or "scene"


__all__ = ["builtin_names", "load_scene", "scene_paths", "slug"]
