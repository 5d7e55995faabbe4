"""The speed axis' stored timings: a report's speed–accuracy section measured on this
machine once and reused by the next report of the same configuration, said so.

A timing is a measurement of a machine, not a property of a scene, so an entry is
reused only where everything that makes its figures is the same:

| part of the key  | what                                                                  |
|------------------|-----------------------------------------------------------------------|
| scene            | the parsed scene's content (not its name, description, path or text) and its mesh files' bytes |
| plan             | every field of the analysis' `Plan` (ladder, tessellations, shadow maps) |
| reference        | the converged reference's pixels and its noise floor (the points' errors) |
| code             | lightgap's source under phong/, reference/, scenes/ and reports/; Mitsuba, Dr.Jit and the variant |
| machine          | host name, CPU model, core count (and those this process may use), Dr.Jit's thread count |

Entries are `speed/<key>.json` in the reference cache's folder (`reference.cache.location`),
written atomically with a checksum; a bad one is said in one line, timed again and
replaced. `LIGHTGAP_NO_CACHE=1` (`--no-cache`) neither reads nor writes them;
`LIGHTGAP_RETIME=1` (`--retime`) times again and replaces the entry. A reused
section says on the page when and where it was timed (`reused_note`).
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import os
import platform
import warnings
from pathlib import Path

import numpy as np

from .timing import cpu_model

SCHEMA = 1
ROOT = Path(__file__).resolve().parents[1]
CODE_DIRS = ("phong", "reference", "scenes", "reports")


def enabled() -> bool:
    from reference import cache

    return cache.enabled()


def retime() -> bool:
    """True when LIGHTGAP_RETIME is set to anything but "" or "0" (`--retime`)."""
    return os.environ.get("LIGHTGAP_RETIME", "") not in ("", "0")


def machine() -> dict:
    """What makes this machine's timings its own."""
    import drjit as dr

    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    return {"host": platform.node(), "cpu": cpu_model(), "cores": os.cpu_count(), "usable_cores": usable,
            "drjit_threads": int(dr.thread_count())}


def code_version() -> str:
    """SHA-256 of lightgap's source (`CODE_DIRS`' *.py) and the reference cache's
    code version (the reference's source, Mitsuba, Dr.Jit, the variant)."""
    from reference import cache

    h = hashlib.sha256()
    for d in CODE_DIRS:
        for p in sorted((ROOT / d).rglob("*.py")):
            h.update(str(p.relative_to(ROOT)).encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(cache.code_version().encode())
    return h.hexdigest()


def scene_content(scene) -> str:
    """The scene as its pixels and timings see it: its records without name,
    description, path or text, and its mesh files' bytes."""
    plain = scene.replace(name="", description="", path=None, source="")
    h = hashlib.sha256(repr(plain).encode())
    for o in scene.objects:
        if getattr(o, "file", None) is not None:
            h.update(Path(o.file).read_bytes())
    return h.hexdigest()


def key(scene, plan, reference_rgb, floor: float) -> str:
    h = hashlib.sha256()
    h.update(scene_content(scene).encode())
    h.update(repr(plan).encode())
    ref = np.ascontiguousarray(reference_rgb)
    h.update(f"{ref.dtype} {ref.shape} {float(floor)!r}".encode() + ref.tobytes())
    h.update(code_version().encode())
    h.update(json.dumps(machine(), sort_keys=True).encode())
    return h.hexdigest()


def _path(key_: str) -> Path:
    from reference import cache

    return cache.location() / "speed" / f"{key_}.json"


def _checksum(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def read(key_: str, point):
    """(points, headline, context) stored under `key_`, or None; a bad entry is
    warned about and removed. `point`: the record a stored point becomes
    (`reports.speed.Point`, passed in: this module does not import `reports.speed`)."""
    p = _path(key_)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        body = data["body"]
        if data.get("sha256") != _checksum(body) or body.get("schema") != SCHEMA or body.get("key") != key_:
            raise ValueError("its checksum, schema or key does not match")
        points = [point(**{**d, "time_spread": tuple(d["time_spread"])}) for d in body["points"]]
        context = dict(body["context"], reused={"timed_on": body["timed_on"], "entry": str(p)})
        return points, body["headline"], context
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError) as e:
        warnings.warn(f"speed cache: entry {p.name} cannot be used ({type(e).__name__}: {e}): timing again "
                      "and replacing it")
        p.unlink(missing_ok=True)
        return None


def write(key_: str, points: list, headline: str, context: dict) -> Path | None:
    from scenes.atomic import write_text

    body = {"schema": SCHEMA, "key": key_, "machine": machine(),
            "timed_on": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "points": [dataclasses.asdict(p) for p in points], "headline": headline,
            "context": {k: v for k, v in context.items() if k != "reused"}}
    try:
        return write_text(_path(key_), json.dumps({"sha256": _checksum(body), "body": body}))
    except OSError as e:
        warnings.warn(f"speed cache: cannot write to {_path(key_).parent} ({e.strerror}): the timings are not kept")
        return None


def reused_note(context: dict) -> str:
    """The words a reused section carries ("" when it was timed in this run)."""
    r = context.get("reused")
    if not r:
        return ""
    return f"timed on {r['timed_on']} on this machine; reused from the cache — run with --retime to measure again"


def entries() -> list:
    """The stored timings' files (`lightgap cache` lists their count and size)."""
    from reference import cache

    folder = cache.location() / "speed"
    return sorted(folder.glob("*.json")) if folder.is_dir() else []


def clear() -> tuple[int, int]:
    """Remove every stored timing (and stale temporary files); returns (entries, bytes) removed
    (`lightgap cache clear`)."""
    from reference import cache

    folder = cache.location() / "speed"
    count = size = 0
    for p in (list(folder.glob("*.json")) + list(folder.glob(".*"))) if folder.is_dir() else []:
        try:
            size += p.stat().st_size
            p.unlink()
            count += p.suffix == ".json" and not p.name.startswith(".")
        except OSError:
            pass
    return count, size
