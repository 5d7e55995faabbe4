"""Output folders (`compare -o`, `report -o`): what may be replaced, and replacing it
so that an interruption at any instant leaves the old report or the new one.

Only a new path, an empty folder or a folder lightgap wrote (it holds `MARKER`) is
replaced; anything else is refused (`OutputRefused`), never deleted. A report is
written into a hidden sibling `.<name>.tmp-<pid>-…` (`temp_dir_for`) and swapped in
(`replace_dir`): where the system can, the two folders are exchanged in one step
(renameat2 RENAME_EXCHANGE), so `-o` always holds a whole report; elsewhere the old
one is renamed aside to `.<name>.old-<pid>` first and put back if the new one fails
to arrive. When `-o` is the working folder (`-o .`), which cannot be renamed under
the shell that stands in it, the entries are moved instead, the old ones kept in
`.<name>.aside-<pid>` until the new ones are all in, the marker last.

Whatever a killed run leaves — its temporary folder, an old report renamed aside —
carries its process id; the next run into the same `-o` finds the ones whose
process is gone (`recover`) and cleans them up, restoring the old report where the
new one never arrived.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import shutil
import time
import warnings
from pathlib import Path

from scenes.atomic import temp_dir

MARKER = ".lightgap-report"  # in every folder `compare` and `report` write; only such folders are replaced
MARKER_TEXT = "written by lightgap; a folder holding this file is replaced by the next report written to it\n"
LEGACY_STALE_S = 3600.0  # a temporary folder without a process id (older lightgap) is stale after this


class OutputRefused(Exception):
    """-o names something that is not ours to replace."""


def target(out: Path | str) -> Path:
    """`out` as an absolute path, `.` and `..` resolved but not symbolic links (a link
    at `out` is refused, not followed)."""
    return Path(os.path.abspath(out))


def _refusal(out: Path) -> str | None:
    """Why `out` may not be replaced by a report folder, or None when it may: it does
    not exist, or it is an empty folder, or a folder lightgap wrote (it has MARKER)."""
    allowed = (f"allowed: a new path, an empty folder, or a folder lightgap wrote before "
               f"(it holds {MARKER})")
    if out.is_symlink():
        return f"-o {out}: is a symbolic link, not replaced; {allowed}"
    if out.parent == out:
        return f"-o {out}: is the root folder; {allowed}"
    if not out.exists():
        return None
    if not out.is_dir():
        return f"-o {out}: is a file, not replaced; {allowed}"
    if (out / MARKER).is_file():
        return None
    try:
        empty = next(out.iterdir(), None) is None
    except OSError as e:
        return f"-o {out}: cannot be read ({e.strerror}); {allowed}"
    return None if empty else f"-o {out}: exists and is not a lightgap report, not replaced; {allowed}"


def check_output(out: Path) -> None:
    """Clean up after a killed run into `out` (`recover`), then raise OutputRefused (a
    one-line message) unless `out` may take a report."""
    out = target(out)
    recover(out)
    if (why := _refusal(out)) is not None:
        raise OutputRefused(why)


# -- what a killed run leaves ----------------------------------------------------


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except OSError:
        return True
    return True


def _leftovers(out: Path) -> list[tuple[str, Path, int | None]]:
    """(kind, path, pid) of the hidden siblings a run into `out` makes: "tmp", "old", "aside"."""
    pattern = re.compile(rf"\.{re.escape(out.name)}\.(tmp|old|aside)-(?:(\d+)(?:-.*)?|.*)", re.S)
    found = []
    try:
        entries = list(os.scandir(out.parent))
    except OSError:
        return []
    for e in entries:
        m = pattern.fullmatch(e.name)
        if m and e.is_dir(follow_symlinks=False):
            found.append((m.group(1), Path(e.path), int(m.group(2)) if m.group(2) else None))
    return found


def _stale(path: Path, pid: int | None) -> bool:
    if pid is not None:
        return not _alive(pid)
    try:  # mkdtemp's random suffix, no process id: an older lightgap's
        return time.time() - path.stat().st_mtime > LEGACY_STALE_S
    except OSError:
        return False


def recover(out: Path) -> list[str]:
    """Clean up what killed runs into `out` left beside it; returns (and warns) what was
    done. A temporary folder is removed; an old report renamed aside is put back when
    `out` is missing (the new report never arrived), removed when `out` is there."""
    out = target(out)
    done = []
    for kind, path, pid in _leftovers(out):
        if not _stale(path, pid):
            continue
        try:
            if kind == "tmp":
                shutil.rmtree(path)
                done.append(f"removed {path.name} (an unfinished report)")
            elif kind == "old" and not os.path.lexists(out):
                os.replace(path, out)
                done.append(f"restored the previous report from {path.name} (the new one never arrived)")
            elif kind == "old":
                shutil.rmtree(path)
                done.append(f"removed {path.name} (a replaced report)")
            elif kind == "aside":
                _restore_entries(path, out)
                done.append(f"finished the swap of {out.name}'s entries from {path.name}")
        except OSError as e:
            done.append(f"could not clean up {path.name}: {e.strerror}")
    if done:
        warnings.warn(f"-o {out}: a killed run's leftovers: " + "; ".join(done), RuntimeWarning, stacklevel=3)
    return done


def _restore_entries(aside: Path, out: Path) -> None:
    """An interrupted entry-by-entry swap: if the new report's marker arrived, the old
    entries go; else they are moved back (their marker with them), so the folder is
    lightgap's again and the next run replaces it whole."""
    if not (out / MARKER).is_file():
        for e in os.scandir(aside):
            dest = out / e.name
            if os.path.lexists(dest):
                shutil.rmtree(dest) if dest.is_dir() and not dest.is_symlink() else dest.unlink()
            os.replace(e.path, dest)
    shutil.rmtree(aside)


# -- writing ---------------------------------------------------------------------


def temp_dir_for(out: Path) -> Path:
    """A new hidden folder beside `out` (same file system: the swap is a rename), named
    with this process's id so that a later run can tell it is stale."""
    out = target(out)
    return temp_dir(out.parent, f".{out.name}.tmp-{os.getpid()}-")  # mode 0777 & ~umask: it outlives the swap


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2); False where it is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _holds_cwd(out: Path) -> bool:
    try:
        cwd = Path(os.getcwd())
    except OSError:
        return False
    return cwd == out or out in cwd.parents


def replace_dir(tmp: Path, out: Path) -> None:
    """Move the finished folder `tmp` to `out`, replacing a previous report (or an empty
    folder) there, so that at every instant `out` holds the old report or the new one
    (see the module docstring). Anything else at `out` is refused (OutputRefused),
    never deleted."""
    out = target(out)
    check_output(out)
    (Path(tmp) / MARKER).write_text(MARKER_TEXT, encoding="utf-8")
    if not out.exists():
        os.replace(tmp, out)
        return
    if _holds_cwd(out):
        _replace_entries(Path(tmp), out)
        return
    if exchange(Path(tmp), out):  # tmp now holds the old report
        shutil.rmtree(tmp, ignore_errors=True)
        return
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    if os.path.lexists(old):
        shutil.rmtree(old)
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)


def _replace_entries(tmp: Path, out: Path) -> None:
    """`out` is the working folder: its entries are swapped, not the folder."""
    aside = out.with_name(f".{out.name}.aside-{os.getpid()}")
    aside.mkdir()
    for e in os.scandir(out):  # the old report, marker included
        os.replace(e.path, aside / e.name)
    for e in sorted(os.scandir(tmp), key=lambda e: e.name == MARKER):  # the marker last
        os.replace(e.path, out / e.name)
    shutil.rmtree(aside, ignore_errors=True)
    shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def staged(out: Path):
    """A temporary folder beside `out` to write a report into, swapped in whole when the
    block ends (`replace_dir`); removed, and `out` left as it was, when the block raises.
    `OutputRefused` comes out of it when something appeared at `out` meanwhile."""
    tmp = temp_dir_for(out)
    try:
        yield tmp
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

