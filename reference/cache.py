"""The reference cache: a reference render stored under a key of its content, so
convergence is paid once.

`render(scene, *, use_cache=None, **render_kwargs)` returns what
`reference.render(scene, **render_kwargs)` returns — the whole `Frame`, every layer
(direct, indirect, variance) and its metadata — from the cache when an entry for
the same content exists, and renders and stores it otherwise.
`frame.metadata["cached"]` says which (`"cache_key"` names the entry).

The key (`key`) is a SHA-256 of everything that determines the pixels:

| part                      | what is hashed                                                   |
|---------------------------|------------------------------------------------------------------|
| the scene                 | its translation (`Translation.digest`): camera and film, every material as its BSDF's parameters, every light as its emitter, every mesh's vertex, normal and face arrays (a mesh file counts by its content, never its path), the background |
| the render's settings     | spp, target error, time budget, seed, max depth, BSDF (the scene's [reference] table with the arguments applied) |
| the code                  | the source of every `reference/*.py`, Mitsuba's and Dr.Jit's versions, the variant |

A scene's name, description and file path are not in it. What the metadata says
about the scene (its name, the translation's notes and energy factors) is taken
from the scene asked for, not from the one that was rendered.

Location: `$LIGHTGAP_CACHE`, else `$XDG_CACHE_HOME/lightgap`, else
`~/.cache/lightgap`; entries are `reference/<key>.lgc`. `LIGHTGAP_NO_CACHE=1` (the
command line's `--no-cache`) turns the cache off where `use_cache` is None.

An entry is one file: a first line ``lightgap-cache 1``, a line of JSON (key,
SHA-256 and length of the payload, the frame's metadata), then the payload (NumPy
``.npz``: rgba and the layers). It is written to a temporary file beside it and
renamed into place (atomic), so a reader never sees half an entry. An entry that
is truncated or does not match its checksum is said in one warning, rendered
again and replaced: never trusted, never a traceback.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenes.atomic import write_bytes
from scenes.frame import Frame
from scenes.model import Scene

MAGIC = b"lightgap-cache 1\n"
SUFFIX = ".lgc"
REFERENCE_DIR = Path(__file__).resolve().parent


# -- where ---------------------------------------------------------------------


def location() -> Path:
    """The cache folder: $LIGHTGAP_CACHE, else $XDG_CACHE_HOME/lightgap, else ~/.cache/lightgap."""
    if os.environ.get("LIGHTGAP_CACHE"):
        return Path(os.environ["LIGHTGAP_CACHE"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "lightgap"
    return Path.home() / ".cache" / "lightgap"


def _entries_dir() -> Path:
    return location() / "reference"


def enabled() -> bool:
    """False when LIGHTGAP_NO_CACHE is set to anything but "" or "0"."""
    return os.environ.get("LIGHTGAP_NO_CACHE", "") in ("", "0")


# -- the key -------------------------------------------------------------------


def code_version() -> str:
    """SHA-256 of the reference's source (every reference/*.py), Mitsuba, Dr.Jit, the variant."""
    import drjit as dr

    import scenes.runtime

    mi = scenes.runtime.mitsuba()
    h = hashlib.sha256()
    for p in sorted(REFERENCE_DIR.glob("*.py")):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(f"mitsuba {mi.__version__}; drjit {dr.__version__}; {mi.variant()}".encode())
    return h.hexdigest()


def settings(scene: Scene, *, spp=None, max_depth=None, bsdf=None, seed=None, target_error=None,
             time_budget=None, progress=False, spectral=None) -> dict:
    """The render's settings as `reference.render` resolves them (scene's table + arguments);
    "spectral": True only for a spectral render (an RGB one's key is as before spectra)."""
    from scenes.spectra import spectral_reference

    from .render import _settings

    spp, max_depth, bsdf, seed, target_error, time_budget = _settings(
        scene, spp, max_depth, bsdf, seed, target_error, time_budget)
    out = {"spp": spp, "max_depth": max_depth, "bsdf": bsdf, "seed": seed, "target_error": target_error,
           "time_budget": time_budget}
    if spectral_reference(scene, spectral):
        out["spectral"] = True
    return out


def _translation(scene: Scene, s: dict):
    from .sampling import sampler_count
    from .translate import translate

    return translate(scene, bsdf=s["bsdf"], max_depth=s["max_depth"], spp=sampler_count(s["spp"]),
                     seed=s["seed"], spectral=s.get("spectral", False))


def key(scene: Scene, **render_kwargs) -> str:
    """The cache key of `reference.render(scene, **render_kwargs)` (module docstring)."""
    s = settings(scene, **render_kwargs)
    return _key(_translation(scene, s), s)


def _key(tr, s: dict) -> str:
    h = hashlib.sha256()
    h.update(tr.digest().encode())
    h.update(json.dumps(s, sort_keys=True).encode())
    h.update(code_version().encode())
    return h.hexdigest()


# -- entries -------------------------------------------------------------------


class _Corrupt(Exception):
    """An entry that cannot be trusted (the message says why, in a few words)."""


def _encode(frame: Frame, key_: str) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, rgba=frame.rgba, **{f"layer_{k}": v for k, v in frame.layers.items()})
    payload = buf.getvalue()
    header = {"key": key_, "sha256": hashlib.sha256(payload).hexdigest(), "bytes": len(payload),
              "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "metadata": frame.metadata}
    return MAGIC + json.dumps(header, default=_plain).encode() + b"\n" + payload


def _plain(value):
    """A metadata value JSON does not take: a NumPy scalar or array as its Python value, else its text."""
    return value.tolist() if hasattr(value, "tolist") else str(value)


def _decode(data: bytes, key_: str) -> Frame:
    if not data.startswith(MAGIC):
        raise _Corrupt("not a cache entry (bad first line)")
    end = data.find(b"\n", len(MAGIC))
    if end < 0:
        raise _Corrupt("truncated (no header)")
    try:
        header = json.loads(data[len(MAGIC):end])
    except ValueError:
        raise _Corrupt("corrupted (its header is not JSON)") from None
    if not isinstance(header, dict) or header.get("key") != key_:
        raise _Corrupt("corrupted (its header names another key)")
    payload = data[end + 1:]
    if len(payload) != header.get("bytes"):
        raise _Corrupt(f"truncated ({len(payload)} of {header.get('bytes')} bytes)")
    if hashlib.sha256(payload).hexdigest() != header.get("sha256"):
        raise _Corrupt("corrupted (checksum mismatch)")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            layers = {k[len("layer_"):]: z[k] for k in z.files if k.startswith("layer_")}
            return Frame(rgba=z["rgba"], layers=layers, metadata=dict(header["metadata"]))
    except (ValueError, KeyError, OSError) as e:
        raise _Corrupt(f"corrupted ({type(e).__name__})") from None


def _path(key_: str) -> Path:
    return _entries_dir() / f"{key_}{SUFFIX}"


def read(key_: str) -> Frame | None:
    """The cached frame for `key_`, or None; a bad entry is warned about and removed."""
    p = _path(key_)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        warnings.warn(f"reference cache: cannot read {p} ({e.strerror}): rendering it again")
        return None
    try:
        return _decode(data, key_)
    except _Corrupt as e:
        warnings.warn(f"reference cache: entry {p.name} is {e}: rendering it again and replacing it")
        p.unlink(missing_ok=True)
        return None


def write(key_: str, frame: Frame) -> Path | None:
    """Store `frame` under `key_` atomically; a cache that cannot be written is warned
    about (the render is still returned), never an error."""
    folder = _entries_dir()
    try:  # a temporary .tmp file renamed into place (`cache clear` removes strays)
        return write_bytes(_path(key_), _encode(frame, key_), sync=True, suffix=".tmp")
    except OSError as e:
        warnings.warn(f"reference cache: cannot write to {folder} ({e.strerror}): the render is not kept")
        return None


# -- the render ----------------------------------------------------------------


def render(scene: Scene, *, use_cache: bool | None = None, compute=None, **render_kwargs) -> Frame:
    """`reference.render(scene, **render_kwargs)`, from the cache when it holds it.

    use_cache : None follows LIGHTGAP_NO_CACHE (on unless it is set); False renders
        and neither reads nor writes the cache.
    compute : (how, fn): render a miss with fn(scene, **render_kwargs) instead (on a
        cluster, `reports.cluster`); `how`, what else decides its pixels (the chunk
        plan), is part of the key; None: the same pixels as reference.render.
    """
    from .render import render as render_reference

    how = None
    if compute is not None:
        how, render_reference = compute

    if use_cache is None:
        use_cache = enabled()
    s = settings(scene, **render_kwargs)
    tr = _translation(scene, s)
    if not use_cache:
        frame = render_reference(scene, **render_kwargs)
        frame.metadata["cached"] = False
        return frame
    k = _key(tr, dict(s, compute=how) if how else s)
    t0 = time.perf_counter()
    frame = read(k)
    if frame is not None:
        # what the metadata says about the scene is the asked-for scene's
        frame.metadata.update(scene=scene.name, notes=list(tr.notes),
                              energy_scaled=[dict(e) for e in tr.energy_scaled], cached=True, cache_key=k,
                              cache_read_s=round(time.perf_counter() - t0, 4))
        return frame
    frame = render_reference(scene, **render_kwargs)
    frame.metadata.update(cached=False, cache_key=k)
    write(k, frame)
    return frame


# -- what is there -------------------------------------------------------------


@dataclass(frozen=True)
class Entry:
    path: Path
    bytes: int
    scene: str  # the scene it was rendered for (entries are shared by content)
    spp: int | None
    created: str


def entries() -> list[Entry]:
    """The entries in the cache, newest first (a bad one is listed as "unreadable")."""
    folder = _entries_dir()
    if not folder.is_dir():
        return []
    out = []
    for p in folder.glob(f"*{SUFFIX}"):
        scene, spp, created = "unreadable", None, ""
        try:
            with open(p, "rb") as fh:
                if fh.readline() == MAGIC:
                    header = json.loads(fh.readline())
                    meta = header.get("metadata", {})
                    scene, spp, created = str(meta.get("scene", "?")), meta.get("spp"), header.get("created", "")
        except (OSError, ValueError, AttributeError):
            pass
        out.append(Entry(p, p.stat().st_size, scene, spp, created))
    return sorted(out, key=lambda e: e.created, reverse=True)


def clear() -> tuple[int, int]:
    """Remove every entry (and stale temporary files); returns (entries, bytes) removed."""
    folder = _entries_dir()
    if not folder.is_dir():
        return 0, 0
    count = size = 0
    for p in list(folder.glob(f"*{SUFFIX}")) + list(folder.glob(".*.tmp")):
        try:
            size += p.stat().st_size
            p.unlink()
            count += p.suffix == SUFFIX
        except OSError:
            pass
    return count, size
