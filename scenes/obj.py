"""Wavefront OBJ + MTL, taken as they are written in the wild: the reader, the MTL →
OpenGL material table and one object per usemtl group (the scene a bare `.obj`
becomes, its camera and lights, is `scenes.objscene`).

Reading (`read_obj`) is vectorised: the file is read in blocks of whole lines, each
line is classified by its first token with NumPy, and the numeric lines (`v`, `vn`,
`f`) of a block are parsed at once by `np.fromstring`; a block whose lines do not
fit the fast path (inline comments, `v` with colours, mixed face formats, a bad
token) is parsed line by line, which is also where the errors come from. Every
other statement (`g`, `o`, `usemtl`, `s`, `mtllib`, …) is rare and read line by
line, in file order, so that it applies to the faces after it.

| OBJ                     | here                                                                  |
|-------------------------|-----------------------------------------------------------------------|
| `v x y z [w]`           | a position (w, and the r g b of `v x y z r g b`, are ignored: noted)  |
| `vn x y z`              | a vertex normal, used as given (made unit length by the geometry)     |
| `vt u [v [w]]`          | counted for indices; not used (the model has no textures)             |
| `f v v v …`             | `v`, `v/vt`, `v//vn`, `v/vt/vn`; negative = relative; 0 is an error    |
| quads, n-gons           | convex: a fan from the first corner; non-convex: ear-clipped          |
| `usemtl NAME`           | the material of the faces after it (a `materials = "file"` group)     |
| `mtllib a.mtl b.mtl`    | material libraries, relative to the OBJ's folder; several allowed     |
| `s off` / `s 0`, `s N`  | faceted / smooth within group N, for faces without `vn`; a file that  |
|                         | never says `s` and has no `vn` gets the format's smooth normals       |
| `g`, `o`                | accepted (names only)                                                 |
| `#`, `\\`, tabs, CRLF    | comments, continued lines, tabs, trailing spaces, CRLF, a BOM         |
| anything else           | `l`, `p`, curves and surfaces, `usemap` …: listed once in a note      |

`MTL_TABLE` says how each MTL statement becomes the OpenGL material
(`docs/scene-format.md` has the same table).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SceneError

CONVEXITY_CHUNK = 1 << 15  # polygons whose convexity is tested at once
MAX_INDEX = 2**31 - 2  # a face index: the vertex arrays are indexed in int32
BLOCK_BYTES = 1 << 20  # lines are read and parsed in blocks of about this many bytes (peak memory)

MTL_TABLE = (
    ("Ka r g b", "ambient", ""),
    ("Kd r g b", "diffuse", ""),
    ("Ks r g b", "specular", ""),
    ("Ns s", "shininess", "clamped to OpenGL's 128, with a note, when above"),
    ("Ke r g b", "emission", "> 0: an area light in the reference, a local_only stand-in for the local model"),
    ("d a", "alpha", "in [0, 1]"),
    ("Tr t", "alpha = 1 − t", "when `d` is not given"),
    ("illum 0", "colour only: emission = Kd; ambient, diffuse, specular = 0", "the reference takes that emission as a light"),
    ("illum 1", "no specular: specular = 0", ""),
    ("illum 2", "the full model", ""),
    ("illum 3–10", "as illum 2, with a note", "reflection, refraction and glass are not part of the model"),
    ("Ni, Tf", "nothing, with a note", "not part of the model"),
    ("map_*, bump, disp, decal, refl, P*", "nothing, with a note", "textures and PBR extensions are not read"),
)

V, VN, VT, F, OTHER = 1, 2, 3, 4, 0  # a line's kind, by its first token
_FACE_FORMATS = {(0, 0): ("v", 1), (1, 0): ("v/vt", 2), (2, 0): ("v/vt/vn", 3), (2, 1): ("v//vn", 2)}
_IGNORED = {"g", "o"}  # group and object names: accepted, not needed (usemtl makes the groups)
_UNSUPPORTED = {
    "l": "line elements", "p": "point elements", "vp": "parameter-space vertices",
    "cstype": "curves and surfaces", "deg": "curves and surfaces", "bmat": "curves and surfaces",
    "step": "curves and surfaces", "curv": "curves and surfaces", "curv2": "curves and surfaces",
    "surf": "curves and surfaces", "parm": "curves and surfaces", "trim": "curves and surfaces",
    "hole": "curves and surfaces", "scrv": "curves and surfaces", "sp": "curves and surfaces",
    "end": "curves and surfaces", "con": "curves and surfaces", "mg": "merging groups",
    "usemap": "texture maps", "maplib": "texture maps", "lod": "display attributes",
    "bevel": "display attributes", "c_interp": "display attributes", "d_interp": "display attributes",
    "shadow_obj": "display attributes", "trace_obj": "display attributes", "ctech": "display attributes",
    "stech": "display attributes",
}


# -- the result ------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ObjMesh:
    """One OBJ file's triangles, one vertex per distinct (position, normal)."""

    path: Path
    positions: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (M, 3) int32, counter-clockwise as written
    normals: np.ndarray | None  # (N, 3) float64, or None: the file gives none and no smoothing groups
    face_group: np.ndarray  # (M,) int32 index into `groups`
    groups: tuple[str, ...]  # usemtl names in order of first use; "" = faces before any usemtl
    mtllibs: tuple[tuple[Path, int], ...]  # (library, line of its mtllib)
    usemtl_lines: dict = field(default_factory=dict)  # name → first line that uses it
    notes: tuple[str, ...] = ()  # what the file says that is not read: warnings (scene_notes)
    said: tuple[str, ...] = ()  # choices made for it (triangulation): in the scene's comments
    header: str = ""  # the comment lines the file opens with, joined: the scene's description

    @property
    def arrays_nbytes(self) -> int:
        return sum(a.nbytes for a in (self.positions, self.faces, self.face_group)) + (
            0 if self.normals is None else self.normals.nbytes)


@dataclass(frozen=True)
class MtlMaterial:
    """One `newmtl` as the scene model's material keys (only those the file sets)."""

    name: str
    values: dict  # Material field → value
    file: Path
    line: int
    said: tuple[str, ...] = ()  # how the statements were mapped: the scene's comments
    notes: tuple[str, ...] = ()  # what the model cannot follow (clamped, approximated): warnings


# -- small helpers ---------------------------------------------------------------


def _error(file, line, problem, allowed=""):
    return SceneError(problem, file=file, line=line, allowed=allowed)


def _floats(tokens, file, line, what, allowed):
    try:
        xs = [float(t) for t in tokens]
    except ValueError:
        raise _error(file, line, f"{what}: expected numbers, got {' '.join(tokens)!r}", allowed) from None
    for x in xs:
        if not math.isfinite(x):
            raise _error(file, line, f"{what}: {x} is not a finite number", allowed)
    return xs


def _three_per_line(text: bytes) -> bool:
    """Every line of `text` holds exactly three tokens (the total alone could hide a
    line of four beside a line of two)."""
    b = np.frombuffer(text, np.uint8)
    sep = b <= 32
    start = ~sep
    start[1:] &= sep[:-1]
    line_start = np.flatnonzero(np.r_[True, b[:-1] == 10])
    return bool((np.add.reduceat(start, line_start, dtype=np.int32) == 3).all())


class _Reader:
    """The state of one pass over an OBJ file."""

    def __init__(self, path: Path):
        self.path = path
        self.v: list[np.ndarray] = []
        self.vn: list[np.ndarray] = []
        self.nv = self.nvn = self.nvt = 0
        self.corner_v: list[np.ndarray] = []  # int32, 0-based, resolved
        self.corner_vn: list[np.ndarray | int] = []  # int32, -1: none; an int: that many corners, none
        self.vt_max: tuple[int, int] = (-1, 0)  # the largest texture index used, its line
        self.face_k: list[np.ndarray] = []  # corners per face line
        self.face_line: list[np.ndarray] = []  # physical line of each face line
        self.events: list[tuple[int, int, int]] = [(0, 0, 0)]  # (line, group, smoothing)
        self.groups: list[str] = [""]
        self.group_of: dict[str, int] = {"": 0}
        self.group = 0
        self.smoothing = 0
        self.said_s = False
        self.mtllibs: list[tuple[Path, int]] = []
        self.usemtl_lines: dict[str, int] = {}
        self.unsupported: dict[str, list[int]] = {}
        self.vertex_extras: dict[str, int] = {}

    # -- the per-line statements, in file order ------------------------------------

    def statement(self, text: str, line: int) -> None:
        tokens = text.split()
        if not tokens:
            return
        word, rest = tokens[0], tokens[1:]
        if word == "usemtl":
            if not rest:
                raise _error(self.path, line, "usemtl without a material name", "usemtl NAME")
            name = text.split(None, 1)[1].strip()
            if name not in self.group_of:
                self.group_of[name] = len(self.groups)
                self.groups.append(name)
                self.usemtl_lines[name] = line
            self.group = self.group_of[name]
            self.events.append((line, self.group, self.smoothing))
        elif word == "s":
            self.said_s = True
            if len(rest) != 1:
                raise _error(self.path, line, f"s takes one value, got {' '.join(rest)!r}", "s off, s 0 or s N (N ≥ 1)")
            value = rest[0].lower()
            if value in ("off", "0"):
                self.smoothing = 0
            elif value == "on":
                self.smoothing = 1
            else:
                try:
                    self.smoothing = int(value)
                except ValueError:
                    raise _error(self.path, line, f"smoothing group {rest[0]!r} is not a number",
                                 "s off, s 0 or s N (N ≥ 1)") from None
                if self.smoothing < 0:
                    raise _error(self.path, line, f"smoothing group {self.smoothing} is negative",
                                 "s off, s 0 or s N (N ≥ 1)")
            self.events.append((line, self.group, self.smoothing))
        elif word == "mtllib":
            if not rest:
                raise _error(self.path, line, "mtllib without a file name", "mtllib FILE.mtl [FILE.mtl …]")
            whole = text.split(None, 1)[1].strip()
            names = [whole] if (self.path.parent / whole).is_file() else rest
            for name in names:
                lib = (self.path.parent / name)
                if not lib.is_file():
                    raise _error(self.path, line, f'mtllib file "{name}" not found (looked for {lib})',
                                 "an existing .mtl file, relative to the OBJ file's folder")
                self.mtllibs.append((lib, line))
        elif word in _IGNORED:
            pass
        elif word in ("v", "vn", "vt", "f"):  # an odd numeric line (the block's slow path handles it)
            raise AssertionError(word)
        else:
            self.unsupported.setdefault(word, []).append(line)

    # -- the slow path for numeric lines -------------------------------------------------

    def slow_vertex(self, tokens: list[str], line: int) -> tuple[float, float, float]:
        allowed = "v x y z [w], or v x y z r g b: finite numbers"
        xs = _floats(tokens, self.path, line, "vertex", allowed)
        if len(xs) == 4 and xs[3] != 1.0:
            self.vertex_extras["w"] = self.vertex_extras.get("w", 0) + 1
        elif len(xs) in (6, 7):
            self.vertex_extras["rgb"] = self.vertex_extras.get("rgb", 0) + 1
        elif len(xs) != 3 and len(xs) != 4:
            raise _error(self.path, line, f"a vertex has {len(xs)} numbers", allowed)
        return xs[0], xs[1], xs[2]

    def slow_face(self, tokens: list[str], line: int, nv: int, nvt: int, nvn: int):
        allowed_form = "f v v v …, f v/vt …, f v//vn …, f v/vt/vn … with ≥ 3 corners"
        if len(tokens) < 3:
            raise _error(self.path, line, f"a face with {len(tokens)} corners", allowed_form)
        out = []
        form = None
        for tok in tokens:
            parts = tok.split("/")
            shape = tuple(bool(p) for p in parts)
            if len(parts) > 3 or not parts[0] or (form is not None and shape != form):
                raise _error(self.path, line, f"face corner {tok!r} does not match the corners before it"
                             if form is not None and len(parts) <= 3 and parts[0] else
                             f"face corner {tok!r} is not v, v/vt, v//vn or v/vt/vn", allowed_form)
            form = shape
            idx = []
            for p, n, what in zip(parts + [""] * (3 - len(parts)), (nv, nvt, nvn), ("vertex", "texture", "normal")):
                if not p:
                    idx.append(-1)
                    continue
                try:
                    i = int(p)
                except ValueError:
                    raise _error(self.path, line, f"face corner {tok!r}: {p!r} is not an index", allowed_form) from None
                idx.append(self._resolve_one(i, n, line, what, tok))
            out.append(idx)
        return out

    def _resolve_one(self, i: int, n: int, line: int, what: str, tok: str) -> int:
        if i == 0:
            raise _error(self.path, line, f"face corner {tok!r}: {what} index 0 (OBJ counts from 1)",
                         f"1 .. N, or -1 .. -N relative to the {what}s defined before the face")
        if abs(i) > MAX_INDEX:
            raise _error(self.path, line, f"face corner {tok!r}: {what} index {i} is too large",
                         f"indices of at most {MAX_INDEX:,} in size")
        r = i - 1 if i > 0 else n + i
        if r < 0:
            raise _error(self.path, line, f"face corner {tok!r}: {what} index {i} reaches before the first "
                         f"{what} ({n} defined before this face)", f"-1 .. -{n}" if n else f"a {what} defined before it")
        return r

    # -- one block of whole lines ------------------------------------------------------------

    def block(self, data: bytes, first_line: int) -> None:
        # Same-length replacements keep every byte offset, so line numbers stay exact.
        nl_orig = None
        if b"\\\n" in data or b"\\\r\n" in data:
            nl_orig = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
            data = data.replace(b"\\\r\n", b"   ").replace(b"\\\n", b"  ")
        if b"\r" in data:
            data = data.replace(b"\r", b" ")
        if b"\t" in data:
            data = data.replace(b"\t", b" ")
        a = np.frombuffer(data, np.uint8)
        ends = np.flatnonzero(a == 10)
        starts = np.r_[0, ends[:-1] + 1]
        if nl_orig is None:
            line_no = first_line + np.arange(len(starts))
        else:
            line_no = first_line + np.searchsorted(nl_orig, starts)
        last = len(a) - 1
        c0 = a[starts]
        c1 = a[np.minimum(starts + 1, last)]
        c2 = a[np.minimum(starts + 2, last)]
        sp1, sp2 = c1 == 32, c2 == 32
        kind = np.zeros(len(starts), np.int8)
        kind[(c0 == ord("v")) & sp1] = V
        kind[(c0 == ord("v")) & (c1 == ord("n")) & sp2] = VN
        kind[(c0 == ord("v")) & (c1 == ord("t")) & sp2] = VT
        kind[(c0 == ord("f")) & sp1] = F
        skip = (c0 == 10) | (c0 == ord("#"))
        other = np.flatnonzero((kind == OTHER) & ~skip)
        # Lines that are neither numeric nor blank/comment: in order, line by line. A line
        # that starts with spaces may still be numeric: classify it again, stripped.
        nv0, nvn0, nvt0 = self.nv, self.nvn, self.nvt
        slow_numeric: dict[int, tuple[str, list[str]]] = {}
        for i in other:
            text = data[starts[i]:ends[i]].decode("utf-8", "replace")
            text = text.split("#", 1)[0] if "#" in text else text
            tokens = text.split()
            if tokens and tokens[0] in ("v", "vn", "vt", "f"):
                kind[i] = {"v": V, "vn": VN, "vt": VT, "f": F}[tokens[0]]
                slow_numeric[int(i)] = (tokens[0], tokens[1:])
            else:
                self.statement(text, int(line_no[i]))
        # Counts before each line, for relative indices.
        before_v = nv0 + np.cumsum(kind == V) - (kind == V)
        before_vt = nvt0 + np.cumsum(kind == VT) - (kind == VT)
        before_vn = nvn0 + np.cumsum(kind == VN) - (kind == VN)
        self.nvt += int(np.count_nonzero(kind == VT))
        for k, store in ((V, self.v), (VN, self.vn)):
            rows = np.flatnonzero(kind == k)
            if len(rows):
                store.append(self._vectors(data, starts, ends, rows, line_no, k, slow_numeric))
        self.nv = nv0 + int(np.count_nonzero(kind == V))
        self.nvn = nvn0 + int(np.count_nonzero(kind == VN))
        rows = np.flatnonzero(kind == F)
        if len(rows):
            self._faces(data, starts, ends, rows, line_no, slow_numeric,
                        before_v[rows], before_vt[rows], before_vn[rows])

    def _text_of(self, data, starts, ends, rows) -> bytes:
        """The bytes of the given lines (each ending in a newline), joined; consecutive
        lines are one slice."""
        brk = np.flatnonzero(np.diff(rows) != 1)
        first = np.r_[rows[0], rows[brk + 1]]
        last = np.r_[rows[brk], rows[-1]]
        return b"".join(data[starts[i]:ends[j] + 1] for i, j in zip(first, last))

    def _vectors(self, data, starts, ends, rows, line_no, k, slow) -> np.ndarray:
        what = "vertex" if k == V else "normal"
        fast = not (slow and any(int(r) in slow for r in rows))
        out = None
        if fast:
            text = self._text_of(data, starts, ends, rows)
            text = text.replace(b"v", b" ") if k == V else text.replace(b"vn", b"  ")
            try:
                vals = np.fromstring(text, sep=" ")
            except ValueError:
                vals = None
            if vals is not None and len(vals) == 3 * len(rows) and _three_per_line(text):
                out = vals.reshape(-1, 3)
        if out is None:  # line by line: extra components, comments, bad tokens
            out = np.empty((len(rows), 3))
            allowed = "vn x y z: finite numbers"
            for n, r in enumerate(rows):
                r = int(r)
                tokens = slow[r][1] if r in slow else data[starts[r]:ends[r]].decode("utf-8", "replace").split("#", 1)[0].split()[1:]
                if k == V:
                    out[n] = self.slow_vertex(tokens, int(line_no[r]))
                else:
                    xs = _floats(tokens, self.path, int(line_no[r]), "normal", allowed)
                    if len(xs) != 3:
                        raise _error(self.path, int(line_no[r]), f"a normal has {len(xs)} numbers", allowed)
                    out[n] = xs
        bad = ~np.isfinite(out).all(axis=1)
        if bad.any():
            r = int(rows[np.argmax(bad)])
            raise _error(self.path, int(line_no[r]), f"{what} {out[np.argmax(bad)].tolist()}: not finite",
                         "finite numbers (no nan, no inf)")
        return out

    def _faces(self, data, starts, ends, rows, line_no, slow, bv, bvt, bvn) -> None:
        parsed = None if slow and any(int(r) in slow for r in rows) else self._faces_fast(data, starts, ends, rows)
        if parsed is None:
            cv, cvt, cvn, k = [], [], [], []
            for n, r in enumerate(rows):
                r = int(r)
                tokens = slow[r][1] if r in slow else data[starts[r]:ends[r]].decode("utf-8", "replace").split("#", 1)[0].split()[1:]
                corners = self.slow_face(tokens, int(line_no[r]), int(bv[n]), int(bvt[n]), int(bvn[n]))
                k.append(len(corners))
                for a_, b_, c_ in corners:
                    cv.append(a_)
                    cvt.append(b_)
                    cvn.append(c_)
            self.corner_v.append(np.asarray(cv, np.int32))
            self._texture_max(np.asarray(cvt, np.int64), np.repeat(line_no[rows], k))
            cvn = np.asarray(cvn, np.int32)
            self.corner_vn.append(cvn if (cvn >= 0).any() else len(cvn))
            self.face_k.append(np.asarray(k, np.int32))
        else:
            idx, k, form = parsed
            per_corner_line = np.repeat(np.arange(len(rows)), k)
            cols = []
            for c, (present, before, what) in enumerate(zip(
                    (True, form in ("v/vt", "v/vt/vn"), form in ("v//vn", "v/vt/vn")),
                    (bv, bvt, bvn), ("vertex", "texture", "normal"))):
                if not present:
                    cols.append(len(per_corner_line))
                    continue
                col = idx[:, {"v": [0], "v/vt": [0, 1], "v//vn": [0, -1, 1], "v/vt/vn": [0, 1, 2]}[form][c]]
                r = np.where(col > 0, col - 1, before[per_corner_line] + col)
                bad = (col == 0) | (r < 0) | (np.abs(col) > MAX_INDEX)
                if bad.any():
                    j = int(np.argmax(bad))
                    ln = int(line_no[rows[per_corner_line[j]]])
                    self._resolve_one(int(col[j]), int(before[per_corner_line[j]]), ln, what, str(int(col[j])))
                cols.append(r.astype(np.int32))
            self.corner_v.append(cols[0])
            if not isinstance(cols[1], int):
                self._texture_max(cols[1], line_no[rows][per_corner_line])
            self.corner_vn.append(cols[2])
            self.face_k.append(k.astype(np.int32))
        self.face_line.append(line_no[rows].astype(np.int32))

    def _texture_max(self, vt: np.ndarray, lines: np.ndarray) -> None:
        """Texture indices are not kept: only the largest, checked against the count at the end."""
        if len(vt) and vt.max() > self.vt_max[0]:
            j = int(np.argmax(vt))
            self.vt_max = (int(vt[j]), int(lines[j]))

    def _faces_fast(self, data, starts, ends, rows):
        """(indices (C, n), corners per line, format) of a block's face lines in one
        format, or None (the caller goes line by line)."""
        text = self._text_of(data, starts, ends, rows)
        b = np.frombuffer(text, np.uint8)
        sep = b <= 32
        start = ~sep
        start[1:] &= sep[:-1]
        tok = np.flatnonzero(start)
        del sep, start
        first_in_line = np.empty(len(tok), bool)
        first_in_line[0] = True
        first_in_line[1:] = b[tok[1:] - 1] == 10
        heads = np.flatnonzero(first_in_line)
        if len(heads) != len(rows) or not (b[tok[heads]] == ord("f")).all():
            return None
        k = np.diff(np.append(heads, len(tok))) - 1
        if k.min() < 3:
            return None
        corner = tok[~first_in_line]
        slash = b == 47
        s = np.add.reduceat(slash, corner, dtype=np.int32)  # slashes of each corner token
        s0 = int(s[0])
        d0 = 0
        if s0 == 2:
            d0 = int(text[corner[0]:corner[0] + 64].split(None, 1)[0].count(b"//"))
        key = (s0, d0)
        if key not in _FACE_FORMATS or (s != s0).any():
            return None
        if s0 == 2:  # v//vn and v/vt/vn both have two slashes: each corner must be the first's kind
            dbl = np.zeros(len(b), bool)
            dbl[:-1] = slash[:-1] & slash[1:]
            if (np.add.reduceat(dbl, corner, dtype=np.int32) != d0).any():
                return None
        del slash
        form, width = _FACE_FORMATS[key]
        t = text.replace(b"f", b" ")
        if key[1]:
            t = t.replace(b"//", b" ")
        if key[0]:
            t = t.replace(b"/", b" ")
        try:
            vals = np.fromstring(t, dtype=np.int64, sep=" ")
        except ValueError:
            return None
        if len(vals) != width * int(k.sum()):
            return None
        return vals.reshape(-1, width), k, form

    # -- the end --------------------------------------------------------------------------

    def finish(self) -> ObjMesh:
        path = self.path
        positions = np.concatenate(self.v) if self.v else np.zeros((0, 3))
        self.v = []
        vn = np.concatenate(self.vn) if self.vn else np.zeros((0, 3))
        self.vn = []
        if not self.face_k:
            raise _error(path, None, "has no triangles (no f lines)", "an OBJ mesh with at least one face")
        cv = np.concatenate(self.corner_v)
        self.corner_v = []
        cvn = None
        if any(not isinstance(c, int) for c in self.corner_vn):
            cvn = np.concatenate([np.full(c, -1, np.int32) if isinstance(c, int) else c for c in self.corner_vn])
        self.corner_vn = []
        k = np.concatenate(self.face_k)
        lines = np.concatenate(self.face_line)
        offsets = np.zeros(len(k) + 1, np.int64)
        np.cumsum(k, out=offsets[1:])

        def check(col, n, what, line=None):
            if col is None or not len(col) or col.max() < n:
                return
            if line is None:
                j = int(np.argmax(col >= n))
                line = int(lines[np.searchsorted(offsets, j, "right") - 1])
                col = int(col[j])
            if not isinstance(col, int):
                col = int(col[0])
            plural = {"vertex": "vertices", "texture": "texture coordinates", "normal": "normals"}[what]
            raise _error(path, line, f"face {what} index {col + 1} is outside the {n} {plural} of the file",
                         f"{what} indices 1 .. {n}, or -1 .. -N relative to the face" if n
                         else f"no {what} index: the file defines no {what}s")

        check(cv, len(positions), "vertex")
        check(np.array([self.vt_max[0]]), self.nvt, "texture", self.vt_max[1])
        check(cvn, len(vn), "normal")
        # State (usemtl, s) of each face line: the last statement before it.
        ev = np.asarray(self.events, np.int64)
        state = np.searchsorted(ev[:, 0], lines, "right") - 1
        del lines
        face_group_line = ev[state, 1].astype(np.int32)
        face_smooth_line = ev[state, 2].astype(np.int32)
        del state
        tri, tri_line, said = _triangulate(positions, cv, k, offsets)
        face_group = face_group_line if tri_line is None else face_group_line[tri_line]
        if cvn is None and not self.said_s:
            faces, normals, p = _corners(cv, tri), None, positions
        elif cvn is not None and len(vn) == len(positions) and (cvn == cv).all():
            faces, normals, p = _corners(cv, tri), vn, positions
        else:
            smooth = face_smooth_line if tri_line is None else face_smooth_line[tri_line]
            p, normals, faces = _split_vertices(positions, vn, cv, cvn, tri, smooth)
        return ObjMesh(path=path, positions=p, faces=faces, normals=normals, face_group=face_group,
                       groups=tuple(self.groups), mtllibs=tuple(self.mtllibs),
                       usemtl_lines=dict(self.usemtl_lines), notes=tuple(self._notes()), said=tuple(said))

    def _notes(self) -> list[str]:
        out = []
        name = self.path.name
        for word, lines in self.unsupported.items():
            what = _UNSUPPORTED.get(word, "an unknown statement")
            out.append(f"{name}: `{word}` ({what}) is not read: {len(lines)} line(s), first at line {lines[0]}")
        if self.vertex_extras.get("w"):
            out.append(f"{name}: {self.vertex_extras['w']} vertices give a weight w ≠ 1; it is ignored (v x y z is used)")
        if self.vertex_extras.get("rgb"):
            out.append(f"{name}: {self.vertex_extras['rgb']} vertices carry colours (v x y z r g b); they are ignored")
        if self.nvt:
            out.append(f"{name}: {self.nvt} texture coordinates (vt) are not used: the model has no textures")
        return out


def _triangulate(p: np.ndarray, cv: np.ndarray, k: np.ndarray, offsets: np.ndarray):
    """Corner indices (T, 3) into the corner arrays, the face line of each triangle, and
    a note. Convex polygons are fanned from their first corner; non-convex ones are
    ear-clipped in their plane."""
    if (k == 3).all():  # corners already in triangles, in file order
        return None, None, []
    tris, owner = [], []
    fanned = clipped = 0
    sizes = np.unique(k)
    for n in sizes:
        lines = np.flatnonzero(k == n)
        if n == 3:
            tris.append((offsets[lines][:, None] + np.arange(3)).astype(np.int32))
            owner.append(lines.astype(np.int32))
            continue
        fan = np.stack([np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)], 1)  # (n-2, 3)
        for s in range(0, len(lines), CONVEXITY_CHUNK):  # in chunks: a few (G, n, 3) arrays each
            part = lines[s:s + CONVEXITY_CHUNK]
            corners = offsets[part][:, None] + np.arange(n)  # (G, n)
            P = p[cv[corners]]  # (G, n, 3)
            convex, normal = _convex(P)
            tris.append(corners[convex][:, fan].reshape(-1, 3).astype(np.int32))
            owner.append(np.repeat(part[convex], n - 2).astype(np.int32))
            fanned += int(convex.sum())
            for g in np.flatnonzero(~convex):
                order = _ear_clip(P[g], normal[g])
                tris.append(corners[g][order].astype(np.int32))
                owner.append(np.full(len(order), part[g], np.int32))
                clipped += 1
    notes = []
    if fanned or clipped:
        notes.append(f"polygons with more than 3 corners: {fanned} convex ones fanned from their first corner"
                     + (f", {clipped} non-convex ones ear-clipped" if clipped else ""))
    tri, tri_owner = np.concatenate(tris), np.concatenate(owner)
    del tris, owner
    if len(sizes) > 1 or clipped:  # back into file order
        order_ = np.argsort(tri_owner, kind="stable")
        tri, tri_owner = tri[order_], tri_owner[order_]
    return tri, tri_owner, notes


def _convex(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(G,) whether each polygon (G, n, 3) turns the same way at every corner, about
    its Newell normal Σ pᵢ × pᵢ₊₁ (G, 3), and that normal. Written out per component:
    np.cross on these shapes costs more than the rest of the reader."""
    n = P.shape[1]
    nxt = np.r_[1:n, 0]
    e = P[:, nxt] - P  # eᵢ = pᵢ₊₁ − pᵢ, (G, n, 3)
    px, py, pz = P[..., 0], P[..., 1], P[..., 2]
    ex, ey, ez = e[..., 0], e[..., 1], e[..., 2]
    normal = np.stack([(py * ez - pz * ey).sum(1), (pz * ex - px * ez).sum(1), (px * ey - py * ex).sum(1)], 1)
    prv = np.r_[n - 1, 0:n - 1]
    ax, ay, az = ex[:, prv], ey[:, prv], ez[:, prv]  # eᵢ₋₁
    nx, ny, nz = normal[:, 0:1], normal[:, 1:2], normal[:, 2:3]
    turn = (ay * ez - az * ey) * nx + (az * ex - ax * ez) * ny + (ax * ey - ay * ex) * nz  # (eᵢ₋₁ × eᵢ)·N
    scale = np.sqrt((normal * normal).sum(1))[:, None] * np.sqrt(ex * ex + ey * ey + ez * ez) * 1e-9
    return (turn >= -scale).all(axis=1), normal


def _ear_clip(P: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Triangles (n − 2, 3) of local corner indices of one simple polygon, counter-
    clockwise about `normal`, by ear clipping (an ear: a convex corner whose triangle
    holds no other corner). A polygon that has no ear left (self-intersecting) is fanned."""
    nrm = normal / (np.linalg.norm(normal) or 1.0)
    u = np.cross(nrm, [1.0, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    w = np.cross(nrm, u)
    q = np.stack([P @ u, P @ w], 1)
    idx = list(range(len(P)))
    out = []

    def cross(a, b, c):
        return (q[b, 0] - q[a, 0]) * (q[c, 1] - q[a, 1]) - (q[b, 1] - q[a, 1]) * (q[c, 0] - q[a, 0])

    while len(idx) > 3:
        for j in range(len(idx)):
            a, b, c = idx[j - 1], idx[j], idx[(j + 1) % len(idx)]
            if cross(a, b, c) <= 0:
                continue
            if any(cross(a, b, x) >= 0 and cross(b, c, x) >= 0 and cross(c, a, x) >= 0
                   for x in idx if x not in (a, b, c)):
                continue
            out.append((a, b, c))
            idx.pop(j)
            break
        else:
            out.extend((idx[0], idx[m], idx[m + 1]) for m in range(1, len(idx) - 1))
            idx = idx[:3] if len(idx) == 3 else []
            break
    if len(idx) == 3:
        out.append(tuple(idx))
    return np.asarray(out, np.int64)


def _corners(cv: np.ndarray, tri: np.ndarray | None) -> np.ndarray:
    """(T, 3) int32 vertex indices of the triangles (None: the corners are triangles)."""
    return cv.reshape(-1, 3) if tri is None else cv[tri].astype(np.int32)


def _split_vertices(p, vn, cv, cvn, tri, tri_smooth):
    """One vertex per distinct (position, normal): a corner with `vn` keeps it; one
    without is smooth within its smoothing group, or faceted (its own vertex) when the
    group is off. Normals without `vn` are the angle-weighted averages of the faces
    that share the vertex."""
    from .meshmath import _unique_rows, _unit, corner_angles, face_normals

    corners = np.arange(len(cv)) if tri is None else tri.ravel()
    smooth = np.repeat(tri_smooth, 3)
    n_vn = np.full(len(corners), -1) if cvn is None else cvn[corners]
    key1 = np.where(n_vn >= 0, n_vn, np.where(smooth > 0, -1 - smooth, -(1 << 50) - np.arange(len(corners))))
    first, inverse = _unique_rows(np.stack([cv[corners], key1], 1))
    faces = inverse.reshape(-1, 3)
    positions = p[cv[corners[first]]]
    fu = _unit(face_normals(positions, faces))
    w = corner_angles(positions, faces)
    normals = np.stack([np.bincount(faces.ravel(), weights=(w * fu[:, c:c + 1]).ravel(), minlength=len(positions))
                        for c in range(3)], 1)
    given = n_vn[first] >= 0
    normals[given] = vn[n_vn[first][given]]
    cancelled = np.linalg.norm(normals, axis=1) < 1e-12
    if cancelled.any():  # faces around the vertex cancel: one face's own normal
        any_face = np.zeros_like(positions)
        any_face[faces.ravel()] = np.repeat(fu, 3, axis=0)
        normals[cancelled] = any_face[cancelled]
    return positions, _unit(normals), faces.astype(np.int32)


def _lines_of(f, size: int):
    """Blocks of whole lines (a line continued with `\\` stays in one block), each with
    the number of its first line."""
    line = 1
    rest = f.read(3)
    if rest == b"\xef\xbb\xbf":  # a UTF-8 byte-order mark: spaces, so that offsets stay
        rest = b"   "
    while True:
        chunk = f.read(size)
        data = rest + chunk
        if not chunk:
            if data:
                yield data if data.endswith(b"\n") else data + b"\n", line
            return
        cut = data.rfind(b"\n")
        while cut > 0 and (data[cut - 1:cut] == b"\\" or data[cut - 2:cut] == b"\\\r"):
            cut = data.rfind(b"\n", 0, cut)
        if cut < 0:
            rest = data
            continue
        block, rest = data[:cut + 1], data[cut + 1:]
        yield block, line
        line += block.count(b"\n")


def read_obj(path: Path) -> ObjMesh:
    """The OBJ file's triangles; SceneError with the file and line on bad input. Read
    once per file version (cached)."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as e:
        raise _error(path, None, f"cannot be read: {e.strerror}", "a readable .obj file") from None
    mesh = _read_cached(str(path), st.st_mtime_ns, st.st_size)
    return mesh


@functools.lru_cache(maxsize=8)
def _read_cached(path: str, mtime_ns: int, size: int) -> ObjMesh:
    r = _Reader(Path(path))
    try:
        with open(path, "rb") as f:
            for data, line in _lines_of(f, BLOCK_BYTES):
                r.block(data, line)
    except OSError as e:
        raise _error(path, None, f"cannot be read: {e.strerror}", "a readable .obj file") from None
    return dataclasses.replace(r.finish(), header=_header(Path(path)))


def _header(path: Path, most: int = 4096) -> str:
    """The comment lines at the top of the file (its first `most` bytes), as one paragraph."""
    with open(path, "rb") as f:
        head = f.read(most).decode("utf-8", "replace").lstrip("\ufeff")
    lines = []
    for line in head.splitlines()[:-1] if len(head) == most else head.splitlines():
        line = line.strip()
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(" ".join(lines).split())


# -- MTL -----------------------------------------------------------------------------------


def read_mtl(path: Path) -> tuple[dict[str, MtlMaterial], list[str]]:
    """The materials of one MTL file, mapped by `MTL_TABLE`, and the notes on it."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8", "replace")
    except OSError as e:
        raise _error(path, None, f"cannot be read: {e.strerror}", "a readable .mtl file") from None
    text = text.replace("\\\r\n", " ").replace("\\\n", " ") if "\\\n" in text or "\\\r\n" in text else text
    materials: dict[str, MtlMaterial] = {}
    notes: list[str] = []
    unsupported: dict[str, int] = {}
    current: dict | None = None

    def close():
        if current is not None:
            m = _to_material(current, path)
            if m.name in materials:
                notes.append(f"{path.name}:{m.line}: material {m.name!r} is defined again; the later one is used")
            materials[m.name] = m

    for line, raw in enumerate(text.splitlines(), 1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        tokens = body.split()
        word, rest = tokens[0], tokens[1:]
        if word == "newmtl":
            close()
            if not rest:
                raise _error(path, line, "newmtl without a name", "newmtl NAME")
            current = {"name": body.split(None, 1)[1].strip(), "line": line, "set": {}}
            continue
        if current is None:
            raise _error(path, line, f"`{word}` before any newmtl", "newmtl NAME, then its statements")
        if word in ("Ka", "Kd", "Ks", "Ke", "Tf"):
            if rest and rest[0] in ("spectral", "xyz"):
                unsupported.setdefault(f"{word} {rest[0]}", line)
                continue
            xs = _floats(rest, path, line, word, f"{word} r [g b]: 1 or 3 finite numbers ≥ 0")
            if len(xs) not in (1, 3):
                raise _error(path, line, f"{word} has {len(xs)} numbers", f"{word} r [g b]: 1 or 3 numbers ≥ 0")
            if min(xs) < 0:
                raise _error(path, line, f"{word} {min(xs):g} is negative", f"{word} r [g b]: numbers ≥ 0")
            current["set"][word] = (tuple(xs * 3) if len(xs) == 1 else tuple(xs), line)
        elif word in ("Ns", "Ni", "d", "Tr", "illum", "sharpness"):
            allowed = {"Ns": "a number ≥ 0", "d": "a number in [0, 1]", "Tr": "a number in [0, 1]",
                       "illum": "an integer 0 … 10", "Ni": "a number", "sharpness": "a number"}[word]
            if word == "d" and rest and rest[0] == "-halo":
                rest = rest[1:]
                unsupported.setdefault("d -halo", line)
            xs = _floats(rest, path, line, word, allowed)
            if len(xs) != 1:
                raise _error(path, line, f"{word} takes one number, got {len(xs)}", allowed)
            x = xs[0]
            if (word == "Ns" and x < 0) or (word in ("d", "Tr") and not 0 <= x <= 1) or (
                    word == "illum" and (x != int(x) or not 0 <= x <= 10)):
                raise _error(path, line, f"{word} {x:g} is out of range", allowed)
            current["set"][word] = (x, line)
        elif word.startswith("map_") or word in ("bump", "disp", "decal", "refl", "norm") or word in (
                "Pr", "Pm", "Ps", "Pc", "Pcr", "aniso", "anisor"):
            unsupported.setdefault(word, line)
        else:
            unsupported.setdefault(word, line)
    close()
    for word, line in unsupported.items():
        notes.append(f"{path.name}:{line}: `{word}` is not read (textures, PBR extensions and spectral "
                     "colours are not part of the model)")
    return materials, notes


def _to_material(m: dict, path: Path) -> MtlMaterial:
    """MTL statements → the model's material keys, by `MTL_TABLE`."""
    s = m["set"]
    values: dict = {}
    said: list[str] = []
    notes: list[str] = []
    for mtl, key in (("Ka", "ambient"), ("Kd", "diffuse"), ("Ks", "specular"), ("Ke", "emission")):
        if mtl in s:
            values[key] = s[mtl][0]
    if "Ns" in s:
        ns = s["Ns"][0]
        if ns > 128.0:
            notes.append(f"Ns {ns:g} clamped to OpenGL's 128")
        values["shininess"] = min(ns, 128.0)
    if "d" in s:
        values["alpha"] = s["d"][0]
        if "Tr" in s:
            notes.append("Tr is ignored: d is given")
    elif "Tr" in s:
        values["alpha"] = 1.0 - s["Tr"][0]
        said.append(f"alpha = 1 − Tr = {values['alpha']:g}")
    illum = int(s["illum"][0]) if "illum" in s else None
    if illum == 0:
        from .model import DEFAULT_MATERIAL

        values["emission"] = values.get("diffuse", DEFAULT_MATERIAL.diffuse)
        values["ambient"] = values["diffuse"] = values["specular"] = (0.0, 0.0, 0.0)
        said.append("illum 0: colour only (emission = Kd, no ambient, diffuse or specular; the reference "
                    "takes the emission as a light source)")
    elif illum == 1:
        values["specular"] = (0.0, 0.0, 0.0)
        said.append("illum 1: no specular")
    elif illum is not None and illum > 2:
        notes.append(f"illum {illum} approximated as illum 2 (reflection, refraction and glass are not part of the model)")
    for word in ("Ni", "Tf", "sharpness"):
        if word in s:
            notes.append(f"{word} is not part of the model")
    return MtlMaterial(name=m["name"], values=values, file=path, line=m["line"], said=tuple(said + notes),
                       notes=tuple(notes))


def file_materials(mesh: ObjMesh) -> tuple[dict[str, MtlMaterial], list[str]]:
    """Every material the OBJ's libraries define (a later library's name wins), and
    the notes; SceneError at the usemtl line of a material none of them defines."""
    materials: dict[str, MtlMaterial] = {}
    notes: list[str] = []
    for lib, _ in mesh.mtllibs:
        ms, ns = read_mtl(lib)
        materials.update(ms)
        notes += ns
    for name, line in mesh.usemtl_lines.items():
        if name not in materials:
            from .errors import did_you_mean

            libs = ", ".join(p.name for p, _ in mesh.mtllibs) or "no mtllib"
            raise _error(mesh.path, line, f'usemtl "{name}": no such material in {libs}{did_you_mean(name, materials)}',
                         ", ".join(f'"{k}"' for k in materials) or "a material defined by a mtllib file")
    for m in materials.values():
        if m.notes and m.name in mesh.usemtl_lines:
            notes.append(f"{m.file.name}:{m.line}: material {m.name!r}: " + "; ".join(m.notes))
    return materials, notes


# -- materials = "file": one object per usemtl group ------------------------------------------


def with_file_materials(objects: tuple, materials: dict) -> tuple[tuple, dict]:
    """Objects with `materials = "file"` become one object per usemtl group of their OBJ
    file (`group` = the usemtl name; faces before any usemtl keep the object's
    `material`, or the default one), and the MTL's materials join the scene's. A
    material the scene defines under the same name overrides the MTL's."""
    from .model import Material, replace

    out, mats = [], dict(materials)
    for obj in objects:
        if obj.materials != "file":
            out.append(obj)
            continue
        mesh = read_obj(obj.file)
        from_file, _ = file_materials(mesh)  # its notes: scene_notes
        present = set(np.unique(mesh.face_group).tolist())
        for g, name in enumerate(mesh.groups):
            if g not in present:
                continue
            if name and name not in mats:
                mats[name] = Material(name=name, **from_file[name].values)
            out.append(replace(obj, group=name, material=name or obj.material,
                               name=f"{obj.name}/{name or 'no usemtl'}"))
    return tuple(out), mats


def companion_files(path: Path) -> tuple[Path, ...]:
    """The files a mesh file needs beside it: an OBJ's MTL libraries (none for others)."""
    if Path(path).suffix.lower() != ".obj":
        return ()
    return tuple(lib for lib, _ in read_obj(path).mtllibs)


def scene_notes(scene) -> list[str]:
    """What the scene's OBJ and MTL files say that the model does not read (statements,
    clamps, approximations), and usemtl groups a single `material` overrides: the
    warnings `scenes.lint` gives on the terminal and the page."""
    out: list[str] = []
    seen: dict[Path, set] = {}
    for obj in scene.objects:
        if obj.file is None or Path(obj.file).suffix.lower() != ".obj":
            continue
        mesh = read_obj(obj.file)
        modes = seen.setdefault(Path(obj.file), set())
        if not modes:
            out += mesh.notes
        if obj.materials == "file" and "file" not in modes:
            out += file_materials(mesh)[1]
        elif obj.materials != "file" and len(set(mesh.groups) - {""}) and "one" not in modes:
            out.append(f"{obj.name}: {Path(obj.file).name} has {len(set(mesh.groups) - {''})} usemtl group(s), all "
                       f"drawn with one material here (materials = \"file\" takes the file's own)")
            modes.add("one")
        modes.add("file" if obj.materials == "file" else "any")
    return out


def group_faces(mesh: ObjMesh, group: str | None) -> np.ndarray:
    """The faces of one usemtl group (all faces for None)."""
    if group is None:
        return mesh.faces
    return mesh.faces[mesh.face_group == mesh.groups.index(group)]


__all__ = ["read_obj", "read_mtl", "companion_files", "scene_notes", "file_materials", "with_file_materials", "group_faces",
           "ObjMesh", "MtlMaterial", "MTL_TABLE"]
