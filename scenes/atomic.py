"""Atomic writes: a file or a folder is made under a temporary name beside its
target and renamed into place, so a reader (or a killed run) never sees half of it.

Every writer of lightgap goes through here — frames (`scenes.frame`), a bare OBJ's
scene (`lightgap scene-from`), the reference cache's entries, the Mitsuba export's
staging folder, a report's output folder — and so every one follows the umask:
`mkstemp`'s 0600 and `mkdtemp`'s 0700 would otherwise outlive the rename.

    write_file(path, write)      # write(tmp) fills a temporary file; renamed to path
    write_bytes(path, data)      # the same for bytes (sync=True: fsync before the rename)
    write_text(path, text)
    temp_dir(parent, prefix)     # a new folder beside a target, mode 0777 & ~umask
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_file(path, write, *, suffix: str | None = None) -> Path:
    """Call `write(tmp)` on a temporary file beside `path` (mode 0666 & ~umask), then
    rename it to `path`; on any failure the temporary file is removed and `path` is
    left as it was. `suffix`: the temporary file's (default `path`'s own, for writers
    that go by it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-",
                               suffix=path.suffix if suffix is None else suffix)
    os.fchmod(fd, 0o666 & ~umask())
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes(path, data: bytes, *, sync: bool = False, suffix: str | None = None) -> Path:
    """`data` as the file `path`, atomically (`sync`: on disk before the rename)."""
    def write(tmp):
        with open(tmp, "wb") as fh:
            fh.write(data)
            if sync:
                fh.flush()
                os.fsync(fh.fileno())

    return write_file(path, write, suffix=suffix)


def write_text(path, text: str) -> Path:
    """`text` (UTF-8) as the file `path`, atomically."""
    return write_bytes(path, text.encode("utf-8"))


def temp_dir(parent, prefix: str) -> Path:
    """A new folder in `parent` (made if missing) named `prefix` + random, mode
    0777 & ~umask: the staging place of something renamed into `parent` later."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=prefix))
    os.chmod(tmp, 0o777 & ~umask())
    return tmp


__all__ = ["umask", "write_file", "write_bytes", "write_text", "temp_dir"]
