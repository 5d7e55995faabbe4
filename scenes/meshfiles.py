"""PLY and STL mesh files, read with NumPy and never trusting a header.

Every count a header claims is checked against the bytes the file really has, and
against the triangle budget (`scenes.files.MAX_TRIANGLES`), before anything is allocated; the
file is mapped, not copied. A truncated, malformed or oversized file is a
`SceneError` naming the file — not a segfault in a C reader, not a hang.

`read_ply(path)` and `read_stl(path)` → (positions (N, 3) float64, faces (M, 3)
int64 triangles, normals (N, 3) or None); polygons are split into fans. STL points
shared by facets are merged exactly, as VTK's reader does.
"""

from __future__ import annotations

import mmap
import os
import re
from pathlib import Path

import numpy as np

from .errors import SceneError
from .files import MAX_MESH_BYTES, MAX_TRIANGLES, open_regular

PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
             "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
             "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
MAX_HEADER = 1 << 16
MAX_COUNT = 1 << 31  # what a header may claim at all; the budget and the file's size say more


class MeshFileError(Exception):
    """A problem of the file itself; the caller turns it into a SceneError naming it."""


def _mapped(path: Path) -> mmap.mmap | bytes:
    fd, size = open_regular(path, limit=MAX_MESH_BYTES, what=f'mesh file "{path.name}"')
    try:
        return mmap.mmap(fd, 0, access=mmap.ACCESS_READ) if size else b""
    finally:
        os.close(fd)


def _check_triangles(n: int, what: str) -> None:
    if n > MAX_TRIANGLES:
        raise MeshFileError(f"{what}: {n:,} triangles, more than the budget of {MAX_TRIANGLES:,}")


# -- PLY -------------------------------------------------------------------------


class _Element:
    def __init__(self, name: str, count: int):
        self.name, self.count = name, count
        self.props: list[tuple[str, str, str | None]] = []  # (name, type, list count type or None)

    @property
    def fixed(self) -> bool:
        return all(c is None for _, _, c in self.props)

    def dtype(self, order: str) -> np.dtype:
        return np.dtype([(n, order + PLY_TYPES[t]) for n, t, _ in self.props])

    def min_tokens(self) -> int:
        """Numbers one record has at least (an ASCII line); a face list at least 1 + 3."""
        return sum(1 if c is None else (4 if self.name == "face" else 1) for _, _, c in self.props)

    def min_bytes(self) -> int:
        """Bytes one binary record has at least."""
        total = 0
        for _, t, c in self.props:
            if c is None:
                total += int(PLY_TYPES[t][1])
            else:
                total += int(PLY_TYPES[c][1]) + (3 * int(PLY_TYPES[t][1]) if self.name == "face" else 0)
        return total


def _ply_header(buf) -> tuple[str, list[_Element], int]:
    end = buf.find(b"end_header", 0, MAX_HEADER)
    if not bytes(buf[:4]).startswith(b"ply") or end < 0:
        raise MeshFileError("not a PLY file (no 'ply' … 'end_header' header in its first 64 KiB)")
    start = end + len(b"end_header")
    if bytes(buf[start:start + 2]) == b"\r\n":
        start += 2
    elif bytes(buf[start:start + 1]) in (b"\n", b"\r"):
        start += 1
    try:
        lines = bytes(buf[:end]).decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise MeshFileError("its PLY header is not ASCII text") from None
    fmt, elements = None, []
    for i, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        bad = MeshFileError(f"header line {i}: {line.strip()[:60]!r} is not PLY")
        if words[0] == "format":
            if len(words) != 3 or words[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise bad
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise bad
            count = int(words[2])
            if count > MAX_COUNT:
                raise MeshFileError(f"header line {i}: {count:,} {words[1]} elements claimed")
            elements.append(_Element(words[1], count))
        elif words[0] == "property":
            if not elements:
                raise bad
            if len(words) == 5 and words[1] == "list" and words[2] in PLY_TYPES and words[3] in PLY_TYPES:
                elements[-1].props.append((words[4], words[3], words[2]))
            elif len(words) == 3 and words[1] in PLY_TYPES:
                elements[-1].props.append((words[2], words[1], None))
            else:
                raise bad
        else:
            raise bad
    if fmt is None:
        raise MeshFileError("its PLY header has no format line")
    return fmt, elements, start


def _face_lists(records: list[np.ndarray], what: str) -> np.ndarray:
    """Triangle fans of polygons given as index arrays."""
    tris = [np.stack([r[0].repeat(len(r) - 2), r[1:-1], r[2:]], 1) for r in records if len(r) >= 3]
    if len(tris) < len(records):
        raise MeshFileError(f"{what}: a face with fewer than 3 vertices")
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


def _fan(faces: np.ndarray) -> np.ndarray:
    """(M, k) polygons → (M·(k−2), 3) triangles."""
    k = faces.shape[1]
    return np.stack([np.repeat(faces[:, :1], k - 2, 1), faces[:, 1:-1], faces[:, 2:]], 2).reshape(-1, 3)


def _index_prop(el: _Element) -> str:
    lists = [n for n, _, c in el.props if c is not None and n in ("vertex_indices", "vertex_index")]
    if not lists:
        raise MeshFileError("its face element has no vertex_indices list")
    return lists[0]


def _binary_element(buf, off: int, el: _Element, order: str):
    """(structured records or, for a face element, triangles), the next offset."""
    size = len(buf)
    if el.fixed:
        dt = el.dtype(order)
        if off + el.count * dt.itemsize > size:
            raise MeshFileError(f"truncated: {el.count:,} {el.name} records need {el.count * dt.itemsize:,} "
                                f"bytes, {size - off:,} are left")
        return np.frombuffer(buf, dt, el.count, off), off + el.count * dt.itemsize
    if el.count * el.min_bytes() > size - off:
        raise MeshFileError(f"truncated: {el.count:,} {el.name} records need at least "
                            f"{el.count * el.min_bytes():,} bytes, {size - off:,} are left")
    if el.count == 0:
        return (np.zeros((0, 3), np.int64) if el.name == "face" else None), off
    if el.name != "face":  # another element with lists: walked over
        for _ in range(el.count):
            off = _skip_record(buf, off, el, order)
        return None, off
    index = _index_prop(el)
    others_fixed = all(c is None or n == index for n, _, c in el.props)
    if others_fixed:  # most files write one polygon size throughout: one structured view, checked
        at = sum(int(PLY_TYPES[t][1]) for n, t, c in el.props[:[p[0] for p in el.props].index(index)])
        (_, t, c), = [p for p in el.props if p[0] == index]
        k = int(np.frombuffer(buf, order + PLY_TYPES[c], 1, off + at)[0])
        fields = [(n, order + PLY_TYPES[t_]) if c_ is None else None for n, t_, c_ in el.props]
        i = fields.index(None)
        fields[i:i + 1] = [(index + "#", order + PLY_TYPES[c]), (index, order + PLY_TYPES[t], (max(k, 1),))]
        dt = np.dtype(fields)
        if k >= 3 and off + el.count * dt.itemsize <= size:
            rec = np.frombuffer(buf, dt, el.count, off)
            if np.all(rec[index + "#"] == k):
                return _fan(rec[index].astype(np.int64)), off + el.count * dt.itemsize
    polys = []
    for _ in range(el.count):
        off, poly = _read_record(buf, off, el, order, index)
        polys.append(poly)
    return _face_lists(polys, "faces"), off


def _read_record(buf, off, el, order, index):
    poly = None
    for n, t, c in el.props:
        if c is None:
            off += int(PLY_TYPES[t][1])
            continue
        cs, ts = int(PLY_TYPES[c][1]), int(PLY_TYPES[t][1])
        if off + cs > len(buf):
            raise MeshFileError(f"truncated in the {el.name} records")
        k = int(np.frombuffer(buf, order + PLY_TYPES[c], 1, off)[0])
        off += cs
        if k < 0 or off + k * ts > len(buf):
            raise MeshFileError(f"truncated in the {el.name} records (a list of {k} claimed)")
        if n == index:
            poly = np.frombuffer(buf, order + PLY_TYPES[t], k, off).astype(np.int64)
        off += k * ts
    if off > len(buf):
        raise MeshFileError(f"truncated in the {el.name} records")
    return off, poly


def _skip_record(buf, off, el, order):
    return _read_record(buf, off, el, order, index=None)[0]


def _ascii_numbers(buf, start: int) -> np.ndarray:
    """Every number after the header; a token that is none is an error naming its line."""
    import warnings

    text = bytes(buf[start:])
    if not text.strip():
        return np.zeros(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # NumPy < 2.3 warns where newer ones raise
            return np.fromstring(text, dtype=np.float64, sep=" ")
    except (ValueError, DeprecationWarning):
        header_lines = bytes(buf[:start]).count(b"\n")
        for i, line in enumerate(text.splitlines(), start=header_lines + 1):
            for token in line.split():
                try:
                    float(token)
                except ValueError:
                    raise MeshFileError(f"line {i}: {token[:20].decode('ascii', 'replace')!r} is not a number") from None
        raise MeshFileError("its data after the header is not numbers") from None


def _ascii_elements(buf, start: int, elements: list[_Element]):
    size = len(buf) - start
    need_tokens = sum(e.count * e.min_tokens() for e in elements)
    if 2 * need_tokens - 1 > size:
        raise MeshFileError(f"truncated: its header claims " + ", ".join(f"{e.count:,} {e.name}" for e in elements)
                            + f" (at least {need_tokens:,} numbers), but {size:,} bytes follow it")
    values = _ascii_numbers(buf, start)
    out, pos = {}, 0

    def take(n):
        nonlocal pos
        if pos + n > len(values):
            raise MeshFileError(f"truncated or not numbers: {len(values):,} numbers could be read after "
                                f"the header, more are needed")
        pos += n
        return values[pos - n:pos]

    for el in elements:
        if el.fixed:
            out[el.name] = take(el.count * len(el.props)).reshape(el.count, len(el.props))
            continue
        index = _index_prop(el) if el.name == "face" else None
        if el.name == "face" and len(el.props) == 1 and el.count and pos < len(values):
            k = values[pos]  # one polygon size throughout: one reshape, checked
            if k >= 3 and k == int(k) and pos + el.count * (int(k) + 1) <= len(values):
                block = values[pos:pos + el.count * (int(k) + 1)].reshape(el.count, int(k) + 1)
                if np.all(block[:, 0] == k):
                    if not np.all(block == np.round(block)):
                        raise MeshFileError("a face index that is not an integer")
                    pos += block.size
                    out["face"] = _fan(block[:, 1:].astype(np.int64))
                    continue
        polys = []
        for _ in range(el.count):
            for n, t, c in el.props:
                if c is None:
                    take(1)
                    continue
                k = take(1)[0]
                if k != int(k) or k < 0:
                    raise MeshFileError(f"a {el.name} list of {k:g} entries")
                v = take(int(k))
                if n == index:
                    polys.append(v)
        if el.name == "face":
            if any(not np.all(p == np.round(p)) for p in polys):
                raise MeshFileError("a face index that is not an integer")
            out["face"] = _face_lists([p.astype(np.int64) for p in polys], "faces")
    return out


def read_ply(path: Path):
    buf = _mapped(path)
    fmt, elements, start = _ply_header(buf)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise MeshFileError("a PLY file needs a vertex element")
    if "face" not in names:  # points only: no triangles (said by the caller)
        elements.append(_Element("face", 0))
        elements[-1].props.append(("vertex_indices", "int", "uchar"))
        names.append("face")
    vertex = elements[names.index("vertex")]
    face = elements[names.index("face")]
    props = [n for n, _, _ in vertex.props]
    if not {"x", "y", "z"} <= set(props) or not vertex.fixed:
        raise MeshFileError("its vertex element needs properties x, y, z (and no lists)")
    _check_triangles(face.count, f"{face.count:,} faces")
    if vertex.count > 3 * MAX_TRIANGLES:
        raise MeshFileError(f"{vertex.count:,} vertices, more than 3 per triangle of the budget")
    if fmt == "ascii":
        data = _ascii_elements(buf, start, elements)
        v = data["vertex"]
        col = {n: v[:, i] for i, n in enumerate(props)}
        faces = data["face"]
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        off, got = start, {}
        for el in elements:
            got[el.name], off = _binary_element(buf, off, el, order)
        col = {n: got["vertex"][n].astype(np.float64) for n in props}
        faces = got["face"]
    p = np.stack([col["x"], col["y"], col["z"]], 1).astype(np.float64)
    n = np.stack([col["nx"], col["ny"], col["nz"]], 1).astype(np.float64) if {"nx", "ny", "nz"} <= set(col) else None
    _check_triangles(len(faces), "after splitting polygons")
    return p, faces, n


# -- STL -------------------------------------------------------------------------


_STL_BINARY = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)")


def read_stl(path: Path):
    buf = _mapped(path)
    size = len(buf)
    count = int(np.frombuffer(buf, "<u4", 1, 80)[0]) if size >= 84 else -1
    binary = count >= 0 and size == 84 + 50 * count
    if not binary and bytes(buf[:5]).lower() != b"solid":
        if count < 0:
            raise MeshFileError(f"not an STL file ({size} bytes: less than a binary STL's 84-byte header)")
        raise MeshFileError(f"truncated or not an STL file: its header claims {count:,} triangles "
                            f"(84 + 50·{count:,} = {84 + 50 * count:,} bytes), the file has {size:,}")
    if binary:
        _check_triangles(count, f"{count:,} triangles")
        p = np.frombuffer(buf, _STL_BINARY, count, 84)["v"].reshape(-1, 3).astype(np.float64)
    else:
        text = bytes(buf)
        facets = text.count(b"endfacet")
        _check_triangles(facets, f"{facets:,} facets")
        try:
            p = np.array(_VERTEX.findall(text), dtype=np.float64).reshape(-1, 3)
        except ValueError:
            raise MeshFileError("an ASCII STL vertex that is not three numbers") from None
        if len(p) != 3 * facets:
            raise MeshFileError(f"{facets:,} facets but {len(p):,} vertices (3 a facet are needed)")
    if len(p) == 0:
        return p, np.zeros((0, 3), np.int64), None
    key = (p + 0.0).view(np.int64)  # exact merging of shared points (−0 and +0 alike)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    new = np.r_[True, np.any(ks[1:] != ks[:-1], axis=1)]
    inverse = np.empty(len(p), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return p[order[new]], inverse.reshape(-1, 3), None


READERS = {".ply": read_ply, ".stl": read_stl}


def read(path: Path, *, key: str = "", scene_file: Path | None = None):
    """(positions, faces, normals or None) of a PLY or STL file; SceneError naming the
    file for anything wrong with it."""
    path = Path(path)
    try:
        p, f, n = READERS[path.suffix.lower()](path)
    except MeshFileError as e:
        raise SceneError(f'"{path.name}" could not be read as a mesh: {e}', file=scene_file or path, key=key,
                         allowed=f"a well-formed {path.suffix[1:].upper()} mesh file within the budget "
                                 f"({MAX_TRIANGLES:,} triangles)") from None
    except SceneError as e:  # from open_regular: said for the mesh file; re-said for the scene
        if scene_file is None:
            raise
        raise SceneError(e.problem, file=scene_file, key=key, allowed=e.allowed) from None
    return p, f, n
