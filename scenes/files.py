"""Reading the files a scene names (the scene itself, its mesh files): regular files
only, looked at before they are read, with size limits (bytes; the triangle budget).

A FIFO would block `open` forever, a device (or a link to `/dev/zero`) never ends,
a folder is no file: each is found by the file's type — taken from the descriptor
opened without blocking, so nothing can be swapped in between the look and the
read — and refused with a `SceneError` that says what the path is.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import SceneError

MAX_SCENE_BYTES = 64 << 20  # a scene file's text; inline meshes larger than this belong in a mesh file
MAX_MESH_BYTES = 2 << 30  # a mesh file
MAX_TRIANGLES = 1 << 22  # per scene (4,194,304): ~1.3 GB of geometry and BVH (scenes.budget checks it)


def kind(mode: int) -> str:
    """What a file of this st_mode is, in words."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def open_regular(path: Path, *, limit: int, what: str, scene_file: Path | None = None,
                 key: str = "") -> tuple[int, int]:
    """(descriptor, size) of the regular file at `path`, or SceneError: missing,
    unreadable, not a regular file, larger than `limit` bytes. The error names the
    file `what` describes (e.g. 'mesh file "x.ply"'); it is raised for `scene_file`
    at `key` when given, else for `path` itself. The caller closes the descriptor."""
    where = {"file": scene_file if scene_file is not None else path, "key": key}
    allowed = f"a readable {what.split(' ')[0]} file" if scene_file is None else "a readable regular file"
    if "\0" in str(path):
        raise SceneError(f"{what}: the path contains a NUL character", allowed="a path without NUL", **where)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise SceneError(f"{what} not found ({path})", allowed=allowed, **where) from None
    except IsADirectoryError:
        raise SceneError(f"{what} is a folder, not a file ({path})", allowed=allowed, **where) from None
    except OSError as e:
        raise SceneError(f"{what} cannot be read: {e.strerror} ({path})", allowed=allowed, **where) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SceneError(f"{what} is {kind(st.st_mode)}, not a regular file ({path})", allowed=allowed,
                             **where)
        if st.st_size > limit:
            raise SceneError(f"{what} is {st.st_size / 2**20:.0f} MiB, more than the {limit / 2**20:.0f} MiB "
                             f"allowed ({path})", allowed=f"a file of at most {limit / 2**20:.0f} MiB", **where)
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd, st.st_size


def read_regular(path: Path, *, limit: int, what: str, scene_file: Path | None = None, key: str = "") -> bytes:
    """The bytes of a regular file (see `open_regular`), at most `limit` of them."""
    fd, size = open_regular(path, limit=limit, what=what, scene_file=scene_file, key=key)
    try:
        with os.fdopen(fd, "rb", closefd=True) as f:
            data = f.read(limit + 1)
    except OSError as e:
        raise SceneError(f"{what} cannot be read: {e.strerror} ({path})", file=scene_file or path, key=key,
                         allowed="a readable regular file") from None
    if len(data) > limit:  # it grew since fstat
        raise SceneError(f"{what} is more than the {limit / 2**20:.0f} MiB allowed ({path})",
                         file=scene_file or path, key=key, allowed=f"a file of at most {limit / 2**20:.0f} MiB")
    return data
