"""Visibility by scan conversion in Dr.Jit: the nearest opaque surface at every sample.

What `phong.raster` answers with one ray per sample through a BVH, this answers as a
rasterizer does, per frame, in three stages (each a Dr.Jit kernel):

1. *triangles*: each triangle's three edge vectors in eye space, e_k = p_(k+1) × p_(k+2)
   (a sample's ray d is inside the triangle when every d·e_k > 0, once the vectors
   are turned to the side where the triangle lies in front of the eye; d·e_k = 0 on
   a top or left edge counts too, `top_left`), and the rows of samples its
   projection spans. The vectors are worked out in double from the single-precision
   vertices and rounded once, so the two triangles sharing an edge get exactly
   opposite vectors: a sample on the edge belongs to exactly one of them — no cracks,
   no sample drawn twice.
2. *rows*: per (triangle, row) the span of samples inside all three edges and
   between the near and far planes. Along a row, d·e_k is one number at column 0 and
   a step a sample (`Scanline.edge_line`): every coverage test, here and in stage 3,
   is that line at the sample's column, one fused multiply-add (`edge_value`) — the
   same arithmetic every other triangle on the edge uses, exactly negated for its
   opposite vector, and monotonic along the row. Each end comes from the edge's line
   and is then settled by the test at the samples beside it; where one step does not
   settle it (an edge nearly parallel to the rows), the row keeps its bounding range
   and stage 3 tests its samples against every edge. Rows at most `NARROW` samples
   wide test each of their samples instead.
3. *samples*: per (triangle, sample) of the spans, 1/depth; each sample keeps the
   largest (1/depth, −draw order) on 64 bits — the depth test GL_LESS, which keeps the
   first-drawn of equal depths: a plain scatter, then an atomic maximum for the
   fragments it left out. Each lane of these loops runs along up to `RUN["depth"]`
   samples of one span, its row's numbers in registers: nothing is stored per fragment.
   Where no object covers a sample twice (`Scanline._painter`, found on the first
   frame), the plain scatters alone are the depth test: objects that lie apart in
   depth (a background behind what stands before it) into one buffer, the farthest
   object's first; objects whose depths overlap (a wall through a sphere) each into a
   buffer of its own (up to `BUFFERS_MAX`), the test their per-sample maximum.
   Elsewhere the last object written, where it covers no sample twice, is written
   after the others and not checked (nothing overwrites it: `Scanline._unchecked`).

Then, per sample, the winner's barycentrics along the sample's ray (b_k = d·e_k / Σ
d·e_k, the perspective-correct ones) and its depth (det / Σ d·e_k), as
`Fragments` for the shading stages — for the RGBA image alone, where spans are long,
along the runs too (`runs`): every fragment of a run reads the same triangle, whose
numbers are then read once a run (a gather of 16 lanes costs a dozen
multiplications) — and, where the objects lie in a painter's order in one buffer and
overdraw little (for flat shading, their spans long too), as each object is written, far
to near, with no depth test at all (`runs_in_turn`: the last colour written at a sample
is its nearest's; a colour written a fragment is cheaper there than a key a fragment and
a shading of every sample after); in two buffers, one buffer's objects shaded first,
their 1/depth kept as it is written, and the other's fragments tested against it. Where no sample has two fragments (a closed convex mesh, say:
`Scanline.disjoint`, found on the scene's first frame) there is no depth test to
make, and the frames make none. The rays are those of `phong.shading`'s camera
(sample centres nudged by `raster.EDGE_NUDGE`), in eye space.

A closed mesh (every edge shared by exactly two of its triangles, in opposite
directions) that lies wholly beyond the near plane shows only its front faces:
the first surface a ray from outside meets is one where it enters. Its back faces
are left out of the rasterizer's triangles (what `glEnable(GL_CULL_FACE)` would do),
which changes no sample.

Per-scene work (made once, like the vertex buffers): the triangle list and how many
rows and samples the stages will have (the stages' array sizes; the contents are
worked out every frame). A triangle that has no fragment in the first frame (smaller
than a sample and between samples, or out of the frame) has none in any: where more
than `1 − TRIM_BELOW` of them are such, the triangle list is the others alone (at 1M
triangles and 512², three in five). So with rows: where many have no sample (a third
at 1M triangles and 1024²), stage 2 runs over a list of the others, made once. And a
triangle that is no sample's nearest in the first frame (hidden wherever it has
fragments: the back faces of a mesh that is not closed, a teapot's; what stands behind
a wall) is none's in any: where more than `1 − HIDDEN_BELOW` are such, the list is the
others alone — every sample keeps its nearest fragment, its depth and draw order (the
suite's teapots: 10186 → 4212 triangles, frames 1.6× faster). The vertex stage then
lights only the vertices these triangles read (`Scanline.vertices_read`).
"""

from __future__ import annotations

import numpy as np

from .lighting import jit_ops
from .raster import EDGE_NUDGE

NONE = 0xFFFFFFFF
# The samples of a span one lane of a loop runs along (a power of 2): the depth test's
# (a packet of lanes loops as long as its longest run; the longer, the fewer lanes) and
# the shading's (per-pixel lighting, costlier per step, wants packets more alike)
RUN = {"depth": 16, "shade": 8}
RUN_MIN = 4.0  # fragments a run, on average, from which the RGBA image alone is shaded along the runs
ROW_SLACK = 1e-3  # rows whose centre lies this close (in pixels) outside a triangle's extent are scanned too
OVERDRAW_MAX = 1.25  # fragments per covered sample up to which the covered samples' work runs on the fragments
DENSE_MIN = 0.8  # the covered share of the samples from which their work runs on every sample, unscanned
NARROW = 6  # bounding ranges up to this many samples wide: a row's samples tested one by one (`_rows`)
HIDDEN_BELOW = 0.95  # the share of triangles some sample's nearest below which the others are left out
TRIM_BELOW = 0.95  # the share of triangles with fragments (rows with samples) below which the others are left out
PAINTER_MAX = 8  # objects up to which the first frame looks for a painter's order (`Scanline._painter`)
# The RGBA image alone shaded as the painter's order writes its objects (`Scanline.in_turn`,
# one depth buffer or two), where there are up to TURN_MAX fragments a covered sample —
# for flat shading only where there are TURN_RUNS a depth-test run too (`turn_long`)
TURN_MAX = 2.0
TURN_RUNS = 8.0
TURN_TWO = True  # in turn with two depth buffers too (one buffer's fragments tested against the other's 1/depth)
VERTICES_READ = True  # the vertex stage lights only the vertices the triangles read (`Scanline.vertices_read`)
BUFFERS_MAX = 3  # depth buffers, at most, a painter's order may take (objects whose depths overlap in separate ones)


def closed_objects(geom, objects) -> np.ndarray:
    """Per object: its mesh is closed and consistently oriented (every directed edge
    once, and its reverse once), vertices welded by position."""
    out = np.zeros(len(objects), bool)
    for m in geom.meshes:
        if not len(m.faces):
            continue
        pos = np.ascontiguousarray(m.positions, np.float32)
        _, weld = np.unique(pos.view(np.dtype((np.void, 12))).ravel(), return_inverse=True)
        f = weld.ravel()[m.faces].astype(np.int64)
        if (f[:, 0] == f[:, 1]).any() or (f[:, 1] == f[:, 2]).any() or (f[:, 2] == f[:, 0]).any():
            continue  # a degenerate triangle: leave the mesh as it is
        n = int(f.max()) + 1
        a, b = f.ravel(), np.roll(f, -1, axis=1).ravel()
        fwd, rev = np.sort(a * n + b), np.sort(b * n + a)
        out[m.index] = bool((fwd[1:] != fwd[:-1]).all() and np.array_equal(fwd, rev))
    return out


class Scanline:
    """The rasterizer of one scene's opaque triangles `face_ids` (global indices, in
    draw order) for an (width·n) × (height·n) sample grid."""

    def __init__(self, st, face_ids: np.ndarray, n: int, trimmed: bool = False):
        xp = jit_ops()
        cam = st.scene.camera
        self.st, self.n = st, n
        self.W, self.H = cam.width * n, cam.height * n
        self.near, self.far = float(cam.near), float(cam.far)
        tan_half = np.tan(np.radians(cam.fov) / 2.0)
        self.sx, self.sy = np.float32(tan_half * cam.aspect), np.float32(tan_half)
        self.dx = np.float32(2.0 / self.W) * self.sx  # how much a ray's x grows a sample along a row
        self.face_ids = np.asarray(face_ids, np.uint32)
        self.faces_jit = xp.UInt32(self.face_ids)
        # the triangles' corners, as a static index buffer is: read in order, not looked up
        corners = st.geom.faces[self.face_ids] if len(self.face_ids) else np.zeros((0, 3), np.uint32)
        self.corners = [xp.UInt32(np.ascontiguousarray(corners[:, k], np.uint32)) for k in range(3)]
        self.M = len(self.face_ids)
        # The stages' sizes, from one run of the first two (the scene does not change).
        self.T1 = self.T2 = self.covered = 0
        self.T3 = dict.fromkeys(RUN, 0)  # how many runs of each kind
        self.disjoint = self.reverse = self.in_runs = self.in_turn = False
        self.painted = None  # per buffer of the painter's order, its objects (indices in draw order)
        self.layers = None  # the depth test as plain writes, far to near, into one buffer or a few (`_painter`)
        self.first_full = False  # the first of those is written at every sample (no zeros needed first)
        self.unchecked = 0  # depth-test runs at the end of the write order that need no check (`_unchecked`)
        self.row_list = None  # the rows that have samples, (triangle, row of it), where many have none
        self.row_tris = None  # then how many of them each triangle has (NumPy)
        self._read = {}  # two_side → the vertex-stage entries the triangles read (`vertices_read`)
        if self.M:
            tri = self._triangles()
            self.T1 = total(tri["rows"])
        if self.T1:
            count = self._rows(tri)["count"]
            self.T2 = total(count)
            if self.T2 and not trimmed:
                # Triangles that have no fragment (smaller than a sample, between the
                # samples, or outside the frame) have none in any frame of this scene:
                # where they are many, the rasterizer is made again of the others alone,
                # and every per-triangle kernel (set-up, rows, planes, faces) skips them.
                keep = self._with_fragments(tri, count)
                if keep.sum() < TRIM_BELOW * self.M:
                    self.__init__(st, self.face_ids[keep], n)
                    return
            if self.T2:
                count = self._rows_with_samples(tri, count)
            self.T3 = {kind: total(runs_of(count, L)) for kind, L in RUN.items()}
        if self.T2:
            buf, _, frag = self.nearest(census=True)
            if not trimmed:
                # Likewise a triangle that is no sample's nearest (behind others wherever
                # it has fragments: the part of a sphere behind a wall through it) is
                # none's in any frame: where such are many, the rasterizer is made of the
                # others alone — every sample keeps its nearest (the largest of its keys,
                # the rest left out), the triangles their order.
                keep = self._nearest_somewhere(buf)
                if keep.sum() < HIDDEN_BELOW * self.M:
                    self.__init__(st, self.face_ids[keep], n, trimmed=True)
                    return
            self.covered = total(xp.UInt32(buf != 0))
            # No sample has two fragments (one convex closed mesh, say): then there is no
            # depth test to make — every fragment is its sample's nearest — and a frame
            # of this scene, the same work on the same numbers, has none either.
            self.disjoint = total(xp.UInt32(frag["inside"])) == self.covered
            objects = self._objects(tri, count, frag) if not self.disjoint else None
            self.layers = self._painter(objects)
            if not self.disjoint and self.layers is None:
                # The plain scatter keeps roughly the last-written fragment of a sample; where
                # the scene draws far surfaces after near ones (a floor listed last), most
                # fragments are lost to it and the atomic pass redoes them. Written the
                # other way round they are not: the order that loses fewer, the same in
                # every frame (the same work on the same numbers, but for the threads'
                # races, which are few).
                self.reverse = True
                self.reverse = self.nearest(census=True)[2]["lost"] < frag["lost"]
                self.unchecked = self._unchecked(objects)
        # Per-sample work on the covered samples only: on the fragments themselves where
        # few samples have more than one (no scan of the coverage), else on the covered
        # samples gathered by a scan.
        self.on_fragments = self.disjoint or 0 < self.T2 <= OVERDRAW_MAX * self.covered
        # Where nearly every sample is covered a scan would gather nearly all of them:
        # the per-sample work runs on every sample, in order.
        self.dense = self.covered >= DENSE_MIN * self.W * self.H
        # Fragments on long spans (large triangles) are cheaper shaded along their runs
        # (`runs`: what a fragment reads of its triangle read once a run, not a gather
        # each — a gather of 16 lanes costs as much as a dozen multiplications) than
        # one a lane, where the RGBA image alone is made on the fragments.
        self.in_runs = self.on_fragments and self.T2 >= RUN_MIN * self.T3["shade"]
        # Objects in a painter's order with little overdraw: the RGBA image alone is
        # cheaper shaded as each object is written, far to near (`runs_in_turn`: a colour
        # written a fragment), than its keys written and every sample shaded after — for
        # Gouraud's colours (a packed row of 16 numbers read once a run, not once a sample:
        # 100k triangles before a wall at 1024², 13.3 → 11.2 ms; 1M, 30.5 → 27.0) however
        # long its spans; GL_FLAT's only where they are long (`turn_long`: at 1M with
        # short spans, 20.7 → 23.5 ms were it shaded in turn). With two depth buffers too
        # (a wall through a sphere), where their objects' draw orders lie apart (`ties`):
        # one's objects keep their 1/depth as they are written, 32 bits a sample, and the
        # other's fragments are tested against it — the cut at 1024², 100k 14.7 → 13.8 ms,
        # 1M 31.6 → 27.6, 1k 10.3 → 9.3. (With 64-bit keys, as the buffers keep
        # them, no faster than the keys and every sample shaded after.)
        self.ties = None if self.layers is None or len(self.layers) != 2 else self._ties()
        self.in_turn = (not self.disjoint and self.layers is not None and self.T2 <= TURN_MAX * self.covered
                        and (len(self.layers) == 1 or (self.ties is not None and TURN_TWO)))
        self.turn_long = self.T2 >= TURN_RUNS * self.T3["depth"]

    def _objects(self, tri: dict, count, frag: dict) -> dict | None:
        """The first frame's census of the objects (the same numbers in every frame), in
        draw order: per object its fragments (n), their smallest and largest keys (lo,
        hi), whether it covers no sample twice (alone) and its range of depth-test runs
        in draw order (runs); None for objects out of draw order or more than
        PAINTER_MAX of them."""
        xp = jit_ops()
        dr, UInt32, UInt64 = xp.dr, xp.UInt32, xp.UInt64
        objects = self.st.geom.face_object[self.face_ids]
        if np.any(np.diff(objects) < 0):
            return None
        starts = np.concatenate([[0], np.flatnonzero(np.diff(objects)) + 1, [self.M]])
        L = len(starts) - 1
        if L > PAINTER_MAX:
            return None
        owner = dr.gather(UInt32, UInt32(np.repeat(np.arange(L), np.diff(starts)).astype(np.uint32)), frag["tri"])
        # the counts and key ranges in one pass (no array of the fragments' size kept),
        # then the samples each object covers
        inside, key = frag["inside"], frag["key"]
        n, lo, hi = dr.zeros(UInt32, L), dr.full(UInt64, 0xFFFFFFFFFFFFFFFF, L), dr.zeros(UInt64, L)
        dr.scatter_reduce(dr.ReduceOp.Add, n, UInt32(1), owner, inside)
        dr.scatter_reduce(dr.ReduceOp.Min, lo, key, owner, inside)
        dr.scatter_reduce(dr.ReduceOp.Max, hi, key, owner, inside)
        dr.eval(n, lo, hi)
        n, lo, hi = (np.array(a) for a in (n, lo, hi))
        alone = np.ones(L, bool)
        for i in np.flatnonzero(n):
            cover = dr.zeros(xp.Bool, self.W * self.H)
            dr.scatter(cover, True, frag["at"], inside & (owner == int(i)))
            alone[i] = int(dr.count(cover)[0]) == n[i]
        # each object's runs: its triangles' rows, their runs (the rows in draw order)
        per = np.array(tri["rows"], np.int64) if self.row_tris is None else self.row_tris
        rows = np.concatenate([[0], np.cumsum(per)])
        runs = np.concatenate([[0], np.cumsum(np.array(runs_of(count, RUN["depth"]), np.int64))])
        return dict(n=n, lo=lo, hi=hi, alone=alone,
                    runs=[(int(runs[rows[starts[i]]]), int(runs[rows[starts[i + 1]]])) for i in range(L)])

    def _painter(self, objects: dict | None) -> list | None:
        """A painter's order for the depth test: where no object covers a sample twice,
        writing objects whose keys (1/depth, −draw order) lie in ranges that do not
        overlap — a background behind the objects before it, say — with plain
        scatters, the farthest object's first, each in a kernel of its own, leaves every
        sample the largest key: the nearest fragment is written last, and no two
        fragments of one write meet. Objects whose ranges do overlap (a wall through a
        sphere) go to depth buffers of their own, each such a painter's order; the
        depth test is then the per-sample maximum of those buffers — no check, no
        atomic rewrite, no fragment written twice. Per buffer (at most BUFFERS_MAX; the
        one with the object covering the most samples first), its objects' ranges of
        depth-test runs (`_run_list`), far to near — where no two fragments of the
        scene meet (`disjoint`), one buffer, one range, every run; None where there is
        no such order (an object covering a sample twice, more buffers, no census
        `objects`)."""
        if self.disjoint:  # no two fragments meet: one plain pass, in any order
            return [[(0, self.T3["depth"])]]
        if objects is None or not objects["alone"].all():
            return None
        buffers = []  # per buffer [the largest key written, its objects far to near]
        for lo, hi, i in sorted((int(objects["lo"][i]), int(objects["hi"][i]), i)
                                for i in np.flatnonzero(objects["n"])):
            into = next((b for b in buffers if b[0] < lo), None)  # the first that lies wholly behind it
            if into is None:
                buffers.append([hi, [i]])
            else:
                into[0] = hi
                into[1].append(i)
        if not buffers or len(buffers) > BUFFERS_MAX:
            return None
        most = lambda b: max(int(objects["n"][i]) for i in b[1])  # noqa: E731 (samples its largest covers)
        buffers.sort(key=most, reverse=True)
        self.first_full = most(buffers[0]) == self.W * self.H
        self.painted = [b[1] for b in buffers]
        return [[objects["runs"][i] for i in b[1]] for b in buffers]

    def _ties(self) -> bool | None:
        """With two depth buffers: whether the second buffer's fragment beats the first's
        at one depth (True: its objects are all drawn before the first's — GL_LESS keeps
        the first drawn; False: all after), so that 1/depth alone decides between them
        (`runs_in_turn`); None where their draw orders interleave."""
        first, second = self.painted
        if max(second) < min(first):
            return True
        return False if min(second) > max(first) else None

    def _unchecked(self, objects: dict | None) -> int:
        """How many depth-test runs at the end of the write order need no check: the
        last object written, where it covers no sample twice, in a plain pass of its
        own after the others' — nothing written after it, its fragments keep their
        samples but where a nearer one's atomic rewrite raises them (the first drawn
        object with `reverse`, else the last)."""
        if objects is None or not len(objects["runs"]):
            return 0
        last = 0 if self.reverse else len(objects["runs"]) - 1
        if not objects["alone"][last]:
            return 0
        a, b = objects["runs"][last]
        return b - a

    def vertices_read(self, two_side: bool):
        """The vertex-stage entries this rasterizer's triangles read (UInt32, sorted, each
        once; with `two_side` the side each face shows, V … 2V − 1 for back faces): the
        only vertices a frame of it needs lit. Where that is every entry, None."""
        if two_side not in self._read:
            st = self.st
            corners = st.geom.faces[self.face_ids].astype(np.int64)
            nv = len(st.p_eye)
            if two_side:
                corners += np.where(st.facing_back[self.face_ids], nv, 0)[:, None]
            read = np.unique(corners)
            whole = len(read) == (2 if two_side else 1) * nv
            self._read[two_side] = None if whole or not VERTICES_READ else jit_ops().UInt32(read.astype(np.uint32))
        return self._read[two_side]

    def _nearest_somewhere(self, buf) -> np.ndarray:
        """Per triangle (NumPy Bool): whether it is the nearest at some sample of the
        depth buffer `buf`."""
        xp = jit_ops()
        dr = xp.dr
        won = dr.zeros(xp.Bool, self.M)
        dr.scatter(won, True, NONE - xp.UInt32(buf & 0xFFFFFFFF), buf != 0)
        return np.array(won)

    def _with_fragments(self, tri: dict, count) -> np.ndarray:
        """Per triangle (NumPy Bool): whether any of its rows (stage 2's `count`, the
        rows laid out triangle after triangle) has a sample — no array of the rows'
        size made but theirs."""
        rows = np.array(tri["rows"])
        spanned = rows > 0
        keep = np.zeros(self.M, bool)
        keep[spanned] = np.add.reduceat(np.array(count), (np.cumsum(rows, dtype=np.int64) - rows)[spanned]) > 0
        return keep

    def _rows_with_samples(self, tri: dict, count):
        """Where more than `1 − TRIM_BELOW` of the rows have no sample (a row's span can
        fall between samples, or outside the frame), the same in every frame: stage 2
        runs over the others alone, listed once (`row_list`, in order) — the frames'
        rows, spans and fragments are those it had, less the empty rows. The rows'
        sample counts, as they are then."""
        xp = jit_ops()
        dr = xp.dr
        kept = total(xp.UInt32(count > 0))
        if kept >= TRIM_BELOW * self.T1:
            return count
        at = dr.compress(count > 0)  # the rows with samples, in order (in Dr.Jit: no NumPy copies)
        t, r = expand(tri["rows"], self.T1)
        self.row_list = (dr.gather(xp.UInt32, t, at), dr.gather(xp.UInt32, r, at))
        dr.eval(*self.row_list)
        self.row_tris = np.bincount(np.array(self.row_list[0]), minlength=self.M)
        self.T1 = kept
        return self._rows(tri)["count"]

    def inputs(self) -> dict:
        """What the frozen frame reads that exists before it (see `SceneState.replayed`)."""
        read = self.vertices_read(self.st.scene.light_model.two_side)  # (what `shade` lights with)
        return dict(faces=self.faces_jit, corners=self.corners, **({} if read is None else {"read": read}),
                    **({} if self.row_list is None else {"rows": self.row_list}))

    # -- the sample rays ------------------------------------------------------------

    def direction(self, col, row):
        """The eye-space ray direction of sample (col, row) (`eye_direction`)."""
        return eye_direction(self.st.scene.camera, self.n, col, row)

    # -- stage 1: triangles -------------------------------------------------------------

    def _triangles(self, normals: bool = False, pixel_rows: bool = False) -> dict:
        """Stage 1, per triangle: how many rows it spans ("rows"); its packed row
        ("edges", `EDGE_ROW`: edge planes e0–e2, det, s = Σe, first row and clip, bounding
        columns); with `normals` its normal planes nx–nz — with `pixel_rows` instead s,
        det and those in a packed row of 16 ("pixel") for the fragments one a lane."""
        xp = jit_ops()
        dr, F64, V64 = xp.dr, xp.Float64, xp.Array3f64
        j = self.st.jit()
        i = dr.arange(xp.UInt32, self.M)
        vi = [dr.gather(xp.UInt32, c, i) for c in self.corners]
        p = [vector_of(j["p_eye_rows"], v) for v in vi]
        q = [V64(v) for v in p]
        cross = lambda a, b: V64(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x)  # noqa: E731
        e = [cross(q[1], q[2]), cross(q[2], q[0]), cross(q[0], q[1])]
        det = q[0].x * e[0].x + q[0].y * e[0].y + q[0].z * e[0].z
        sgn = dr.select(det < 0, F64(-1.0), F64(1.0))
        e = [v * sgn for v in e]
        ev = [xp.Vector3f(v) for v in e]
        det = xp.Float(det * sgn)
        # the plane's normal Σ e_k: 1/depth = d·Σe / det along ray d
        s = xp.Vector3f(e[0] + e[1] + e[2])
        out = {}
        if normals:  # Σ_k (d·e_k)·n_k = N·d, rows N_i = Σ_k n_k,i·e_k: the normal along d, unnormalized
            n = [V64(vector_of(j["n_eye_rows"], v)) for v in vi]
            for i, c in enumerate("xyz"):
                out[f"n{c}"] = xp.Vector3f(getattr(n[0], c) * e[0] + getattr(n[1], c) * e[1] + getattr(n[2], c) * e[2])
            if pixel_rows:  # what a lit fragment reads of its triangle, one row (`packed`), not 13 gathers
                flat, _ = packed([*s, det, *out["nx"], *out["ny"], *out["nz"]], self.M)
                out["pixel"] = flat
                del out["nx"], out["ny"], out["nz"]
        near, far = self.near, self.far
        z = [-v.z for v in p]
        inside = (z[0] > near) & (z[1] > near) & (z[2] > near) & (z[0] < far) & (z[1] < far) & (z[2] < far)
        W, H = self.W, self.H
        # window coordinates of the vertices (in samples, y down), for the rows spanned
        xs = [(v.x / z_ / xp.scalar(self.sx) + 1.0) * (0.5 * W) for v, z_ in zip(p, z)]
        ys = [(1.0 - v.y / z_ / xp.scalar(self.sy)) * (0.5 * H) for v, z_ in zip(p, z)]
        lo = lambda a: xp.minimum(xp.minimum(a[0], a[1]), a[2])  # noqa: E731
        hi = lambda a: xp.maximum(xp.maximum(a[0], a[1]), a[2])  # noqa: E731
        y0 = dr.ceil(lo(ys) - (ROW_SLACK + 0.5 + EDGE_NUDGE[1]))
        y1 = dr.floor(hi(ys) + (ROW_SLACK - 0.5 - EDGE_NUDGE[1]))
        x0 = dr.ceil(lo(xs) - (1.5 + EDGE_NUDGE[0]))  # a sample's slack: the edges decide the span
        x1 = dr.floor(hi(xs) + (0.5 - EDGE_NUDGE[0]))
        y0 = dr.select(inside, xp.maximum(y0, 0.0), 0.0)
        y1 = dr.select(inside, xp.minimum(y1, H - 1.0), H - 1.0)
        x0 = dr.select(inside, xp.maximum(x0, 0.0), 0.0)
        x1 = dr.select(inside, xp.minimum(x1, W - 1.0), W - 1.0)
        some_near = (z[0] > near) | (z[1] > near) | (z[2] > near)
        some_far = (z[0] < far) | (z[1] < far) | (z[2] < far)
        keep = (det != 0) & some_near & some_far & (y1 >= y0) & (x1 >= x0)
        out["rows"] = dr.select(keep, xp.UInt32(y1 - y0 + 1.0), 0)
        # what the rows (stage 2), an edge-tested sample and a fragment read of their
        # triangle, one row (`packed`): the edge planes, det, s, the first row (−1 − it
        # where the near or far plane bounds the triangle's spans: clip) and the bounding
        # columns — stored once, nothing beside it
        first = xp.Int32(xp.maximum(y0, 0.0))
        bits = lambda v: dr.reinterpret_array(xp.Float, xp.Int32(v))  # noqa: E731
        out["edges"] = packed([*ev[0], *ev[1], *ev[2], det, *s, bits(dr.select(inside, first, -1 - first)),
                               bits(x0), bits(x1)], self.M)[0]
        dr.eval(*out.values())
        return out

    # where `_triangles`' rows keep each number: e0–e2, det, s, the first row, the columns
    EDGE_ROW = dict(e=(0, 3, 6), det=9, s=10, y0=13, x0=14, x1=15)

    def _edges(self, tri: dict, t, active=True) -> dict:
        """Triangle t's row of `tri["edges"]` (stage 1), unpacked: e (its three edge
        planes), det, s, y0, x0, x1 (Int32), clip (Bool)."""
        xp = jit_ops()
        dr = xp.dr
        r, at = row_of((tri["edges"], 16), t, active), self.EDGE_ROW
        i = lambda v: dr.reinterpret_array(xp.Int32, v)  # noqa: E731
        v3 = lambda k: xp.Vector3f(*r[k:k + 3])  # noqa: E731
        y0 = i(r[at["y0"]])
        clip = y0 < 0
        return dict(e=[v3(k) for k in at["e"]], det=r[at["det"]], s=v3(at["s"]), y0=dr.select(clip, -1 - y0, y0),
                    x0=i(r[at["x0"]]), x1=i(r[at["x1"]]), clip=clip)

    def edge_line(self, e, py) -> tuple:
        """Edge e's test along sample row py: d·e at column 0 (c0) and its step a sample
        (a = e_x·dx), so that a sample px is inside where fma(px, a, c0) > 0 (`covers`,
        `edge_value`). Every coverage decision of the scan conversion uses this one form:
        it is exactly negated for the exactly opposite vector of the neighbour across a
        shared edge (no crack, no double cover), and monotonic along the row."""
        xp = jit_ops()
        return xp.dr.dot(self.direction(xp.Int32(0), py), e), e.x * xp.scalar(self.dx)

    # -- stage 2: rows ----------------------------------------------------------------

    def _rows(self, tri: dict) -> dict:
        xp = jit_ops()
        dr, Int32, Float = xp.dr, xp.Int32, xp.Float
        t, r = expand(tri["rows"], self.T1) if self.row_list is None else self.row_list
        edges = self._edges(tri, t)
        py = edges["y0"] + Int32(r)
        bx0, bx1 = edges["x0"], edges["x1"]
        es = edges["e"]
        lines = [x for e in es for x in (*self.edge_line(e, py), top_left(e))]  # c0, a, top-left an edge

        def narrow(bx0, bx1, *lines):  # every sample of the bounding range against every edge
            lo, hi = bx0, bx0 - 1
            for c in range(NARROW):
                px = bx0 + c
                ok = px <= bx1
                for k in range(0, 9, 3):
                    ok = ok & covers(edge_value(px, *lines[k:k + 2]), lines[k + 2])
                lo = dr.select(ok & (hi < lo), px, lo)  # the first covered
                hi = dr.select(ok, px, hi)  # the last
            return lo, hi, xp.Bool(False)

        def walk(bx0, bx1, *lines):  # the ends from each edge's line, settled by a step
            lo, hi = bx0, bx1
            test = xp.Bool(False)
            within = lambda px: (px >= bx0) & (px <= bx1)  # noqa: E731
            for k in range(0, 9, 3):
                c0, a, tl = lines[k:k + 3]  # d·e at column 0, and its growth a sample along the row
                ins = lambda px: within(px) & covers(edge_value(px, c0, a), tl)  # noqa: E731,B023
                bound = -c0 * dr.rcp(dr.select(a == 0, 1.0, a))  # an estimate: the step below settles it
                # q: the first sample the edge covers where d·e grows along the row (a > 0), the
                # last where it falls (a < 0); s: the way out of the edge from q
                rising = a > 0
                q = Int32(dr.select(rising, xp.clip(dr.ceil(bound), Float(bx0), Float(bx1 + 1)),
                                    xp.clip(dr.floor(bound), Float(bx0 - 1), Float(bx1))))
                s = dr.select(rising, Int32(-1), Int32(1))
                # one step from the line's estimate: outwards where the sample beyond q is
                # covered, inwards where q is not
                out, back = ins(q + s), within(q) & ~ins(q)
                r = dr.select(out, q + 2 * s, q - s)  # the one sample the step has not looked at
                q = dr.select(out, q + s, dr.select(back, q - s, q))
                # settled when the sample beyond q is outside and q inside (or beyond the range);
                # a step that moved knows one of the two, r is the other
                ok = dr.select(out, ~ins(r), dr.select(back, ~within(r) | ins(r), True))
                # An edge nearly parallel to the rows puts its line's estimate more than a
                # sample off: that end is not settled; the row keeps the bounding range on that
                # side and its samples are tested against every edge (stage 3).
                lo = dr.select(rising & ok, dr.maximum(lo, q), lo)
                hi = dr.select((a < 0) & ok, dr.minimum(hi, q), hi)
                test = test | ((rising | (a < 0)) & ~ok)
                hi = dr.select((a == 0) & ~covers(c0, tl), lo - 1, hi)
            return lo, hi, test

        # A row of a triangle at most NARROW samples wide (small triangles, the common case
        # with many): each of its samples tested against the edges' lines, a fused
        # multiply-add an edge (the covered ones are contiguous: d·e_k is monotonic along a row);
        # wider rows walk from each edge's line. The same covered samples either way.
        lo, hi, test = dr.if_stmt((bx0, bx1, *lines), bx1 - bx0 < NARROW, narrow, walk, label="row ends")
        # 1/depth = Σ d·e_k / det, affine along the row: i0 + px·i1
        det = edges["det"]
        esum = es[0] + es[1] + es[2]
        s0 = dr.dot(self.direction(Int32(0), py), esum)
        i0, i1 = s0 / det, esum.x * xp.scalar(self.dx) / det
        # a triangle the near or far plane cuts: its samples between them (1/far < 1/depth < 1/near)
        clip = edges["clip"]

        def cut(lo, hi, i0, i1):  # in a symbolic conditional: packets of rows no plane cuts skip it
            safe = dr.select(i1 == 0, 1.0, i1)
            b_near, b_far = (1.0 / self.near - i0) / safe, (1.0 / self.far - i0) / safe
            up, down = i1 > 0, i1 < 0  # 1/depth grows, or falls, along the row
            bound = lambda b, f: Int32(xp.clip(f(b), -1.0, self.W + 1.0))  # noqa: E731
            lo = dr.select(up, dr.maximum(lo, bound(b_far, dr.ceil)), lo)
            hi = dr.select(up, dr.minimum(hi, bound(b_near, dr.floor)), hi)
            lo = dr.select(down, dr.maximum(lo, bound(b_near, dr.ceil)), lo)
            hi = dr.select(down, dr.minimum(hi, bound(b_far, dr.floor)), hi)
            flat = (i1 == 0) & ~((i0 > 1.0 / self.far) & (i0 < 1.0 / self.near))
            return lo, dr.select(flat, lo - 1, hi)

        lo, hi = dr.if_stmt((lo, hi, i0, i1), clip, cut, lambda lo, hi, i0, i1: (lo, hi), label="near and far")
        count = xp.UInt32(dr.maximum(hi - lo + 1, 0))
        # what a run or a fragment reads of its row, one row (`packed`) of 8
        bits = lambda v: dr.reinterpret_array(Float, v)  # noqa: E731
        out = dict(count=count, row=packed([bits(t), bits(py), bits(lo), bits(count), i0, i1,
                                            dr.select(test, 1.0, 0.0)], self.T1)[0])
        dr.eval(*out.values())
        return out

    def _row(self, rows: dict, k) -> dict:
        """Row k of stage 2 (`rows["row"]`), unpacked: its triangle (tri), row (py), first
        sample (lo), sample count, 1/depth = i0 + px·i1, and whether its samples are tested
        against every edge (test)."""
        xp = jit_ops()
        r = row_of((rows["row"], 8), k, True)
        i = lambda v, T=xp.Int32: xp.dr.reinterpret_array(T, v)  # noqa: E731
        return dict(tri=i(r[0], xp.UInt32), py=i(r[1]), lo=i(r[2]), count=i(r[3], xp.UInt32), i0=r[4], i1=r[5],
                    test=r[6] != 0)

    # -- stage 3: samples, and the frame's fragments --------------------------------------

    def nearest(self, normals: bool = False, depth_test: bool = True, fragments: bool = True,
                census: bool = False, pixel_rows: bool = False):
        """Per sample (row-major) the packed winner: (1/depth bits, −draw order), 0 for
        none (UInt64, evaluated — or, from several depth buffers (`_painter`), their
        maximum, which a kernel reading it evaluates; None without `depth_test`, which
        only fragments that are `disjoint` may leave out); stage 1's arrays (with
        `normals`, the triangles' normal planes too); and (with `fragments`) per fragment its key, sample (and its
        row and column), triangle and whether it is one — not evaluated: the kernel that
        reads them works them out from its rows — or None. With `census` (and the depth
        test) the fragments say too how many of them the plain scatter lost ("lost", a
        number)."""
        buf, tri, rows, lost = self._visible(normals, depth_test, census, pixel_rows)
        if not fragments or rows is None:
            return buf, tri, None
        frag = self._fragments(tri, rows)
        if lost is not None:
            frag["lost"] = lost
        return buf, tri, frag

    def _visible(self, normals: bool, depth_test: bool, census: bool = False, pixel_rows: bool = False) -> tuple:
        """Stages 1 and 2, and the depth test (`nearest`): the depth buffer (None without
        `depth_test`), the triangles' and the rows' arrays (None without fragments), and
        with `census` how many fragments the plain scatter lost."""
        xp = jit_ops()
        dr, UInt64, UInt32 = xp.dr, xp.UInt64, xp.UInt32
        tri = self._triangles(normals, pixel_rows)
        # Where every sample has a fragment (the first frame's census, the same in every
        # frame) the plain pass writes every element: no zeros to write first.
        S = self.W * self.H
        full = self.covered == S if self.layers is None or len(self.layers) == 1 else self.first_full
        buf = None if not depth_test else dr.empty(UInt64, S) if full else dr.zeros(UInt64, S)
        if not self.T2:
            return buf, tri, None, None
        rows = self._rows(tri)
        lost = None
        if depth_test:
            # The depth test in two passes, each a symbolic loop over runs of up to 16
            # samples of a row's span (a run's numbers loaded once, not a gather a
            # fragment; nothing stored per fragment). First a plain vector scatter of the
            # keys: a sample several fragments hit (overlapping triangles, a shared edge)
            # keeps one of theirs, whichever wrote last, not necessarily the largest.
            # Then the fragments whose key beats what their sample holds — only those —
            # are written again by atomic maximum, and every sample holds the largest.
            # (Dr.Jit's conflict-safe scatter-reduction resolves every lane of a packet
            # in a loop: about four times the whole stage.)
            def plain(c, key, at, inside):
                dr.scatter(buf, key, at, inside)
                return ()

            def check(c, key, at, inside, bits):  # which of a run's fragments the plain scatter lost
                lost = inside & (key > dr.gather(UInt64, buf, at, inside))
                return (bits | dr.select(lost, UInt32(1) << c, 0),)

            def rewrite(c, key, at, inside, bits):  # those by atomic maximum (packets with none skip it)
                def atomic(key, at):
                    dr.scatter_reduce(dr.ReduceOp.Max, buf, key, at, mode=dr.ReduceMode.Direct)
                    return ()

                dr.if_stmt((key, at), ((bits >> c) & 1) != 0, atomic, lambda key, at: (), label="lost fragments")
                return (bits,)

            if self.layers is not None:  # a painter's order: plain writes, far to near (`_painter`)
                merged = None
                listed = iter(self._run_list(rows, "depth", [r for ranges in self.layers for r in ranges]))
                for k, ranges in enumerate(self.layers):
                    into = buf if k == 0 else cleared(UInt64, S)  # (a buffer of its own: its objects')

                    def plain_into(c, key, at, inside, into=into):
                        dr.scatter(into, key, at, inside)
                        return ()

                    for _ in ranges:
                        self._runs(tri, next(listed), plain_into)
                        dr.eval(into)
                    # the nearest of the buffers' (not evaluated: a kernel reading every
                    # sample in order reads them all; a gather evaluates it first)
                    merged = into if merged is None else dr.maximum(merged, into)
                return merged, tri, rows, 0 if census else None
            T3, u = self.T3["depth"], self.unchecked
            if u:  # the last object written in a pass of its own, its runs not checked (`_unchecked`)
                runs, last = self._run_list(rows, "depth", [(0, T3 - u), (T3 - u, T3)])
                self._runs(tri, runs, plain)
                dr.eval(buf)
                self._runs(tri, last, plain)
            else:
                runs = self._run_list(rows, "depth")
                self._runs(tri, runs, plain)
            dr.eval(buf)
            bits = self._runs(tri, runs, check, (dr.zeros(UInt32, T3 - u),))[0]
            dr.eval(bits)  # (a kernel of its own: the same kernel may not read buf and write it)
            if census:
                lost = total(dr.popcnt(bits))
            self._runs(tri, runs, rewrite, (bits,), bits != 0)
            dr.eval(buf)
        return buf, tri, rows, lost

    def _sample(self, tri: dict, px, py, inv, t, test) -> tuple:
        """A fragment's key, sample and whether it is one (sample (px, py) of triangle t's
        row, 1/depth `inv`; `test`: its row has an unsettled end, each sample is tested
        against every edge)."""
        xp = jit_ops()
        dr, UInt64, UInt32 = xp.dr, xp.UInt64, xp.UInt32
        key = (UInt64(dr.reinterpret_array(UInt32, inv)) << 32) | UInt64(NONE - t)

        def edges(px, py, t, inside):  # in a symbolic conditional: packets with no such row skip it
            for ek in self._edges(tri, t)["e"]:
                inside = inside & covers(edge_value(px, *self.edge_line(ek, py)), top_left(ek))
            return inside

        inside = dr.if_stmt((px, py, t, inv > 0), test, edges, lambda px, py, t, inside: inside,
                            label="edge test")
        return key, UInt32(py) * self.W + UInt32(px), inside

    def _order(self, counts):
        """Per element of `counts` (one per row), the row it stands for: the rows in draw
        order, or backwards (`reverse`: the fragments last drawn written first, see
        `__init__`); and the counts in that order."""
        dr, UInt32 = jit_ops().dr, jit_ops().UInt32
        if not self.reverse:
            return None, counts
        last = UInt32(self.T1 - 1)
        order = last - dr.arange(UInt32, self.T1)
        return order, dr.gather(UInt32, counts, order)

    def _fragments(self, tri: dict, rows: dict) -> dict:
        """Per fragment (the rows' spans laid end to end, in write order) its key, sample,
        triangle and whether it is one, as expressions (not evaluated)."""
        xp = jit_ops()
        UInt32 = xp.UInt32
        order, counts = self._order(rows["count"])
        k, c = expand(counts, self.T2)
        if order is not None:
            k = UInt32(self.T1 - 1) - k
        row = self._row(rows, k)
        px = row["lo"] + xp.Int32(c)
        t = row["tri"]
        inv = row["i0"] + xp.Float(px) * row["i1"]
        py = row["py"]
        key, at, inside = self._sample(tri, px, py, inv, t, row["test"])
        return dict(key=key, at=at, inside=inside, tri=t, col=UInt32(px), row=UInt32(py))

    def _run_list(self, rows: dict, kind: str, ranges: list | None = None):
        """Per run of up to RUN[kind] samples of a span (in write order), its row's numbers
        (gathered once a run; Dr.Jit builds those used): its first sample, how many it
        has (count), the row (py), triangle (t), whether its samples are tested against
        every edge (test) and its 1/depth = i0 + px·i1. With `ranges` ((first, end)
        pairs of run numbers), a list of such dicts, one a range, of one expansion."""
        xp = jit_ops()
        dr, UInt32, Int32 = xp.dr, xp.UInt32, xp.Int32
        L = RUN[kind]
        order, counts = self._order(rows["count"])
        owner, off = expand(runs_of(counts, L), self.T3[kind], ranks=False)

        def listed(lanes):
            k = dr.gather(UInt32, owner, lanes)
            r = lanes - dr.gather(UInt32, off, k)
            k = k if order is None else UInt32(self.T1 - 1) - k
            row = self._row(rows, k)
            return dict(first=row["lo"] + Int32(r * L), count=dr.minimum(row["count"] - r * L, L), py=row["py"],
                        t=row["tri"], test=row["test"], i0=row["i0"], i1=row["i1"])

        if ranges is None:
            return listed(dr.arange(UInt32, self.T3[kind]))
        return [listed(dr.arange(UInt32, a, b)) for a, b in ranges]

    def _fragment_of_run(self, tri: dict, run: dict, c) -> tuple:
        """Sample c of each run (`_run_list`): its column, key, sample, and whether it is a
        fragment (`_sample`)."""
        px = run["first"] + jit_ops().Int32(c)
        return (px, *self._sample(tri, px, run["py"], run["i0"] + jit_ops().Float(px) * run["i1"], run["t"],
                                  run["test"]))

    def _runs(self, tri: dict, runs: dict, body, state: tuple = (), active=None) -> tuple:
        """`state = body(c, key, at, inside, *state)` for every fragment (its key, sample,
        whether it is one; c its place in its run), in a symbolic loop over the `runs`
        (`_run_list`; a packet of runs loops as long as its longest, and runs of one span
        are alike); runs not `active` (Bool per run) skip it. The final state."""
        dr, UInt32 = jit_ops().dr, jit_ops().UInt32
        n = runs["count"] if active is None else dr.select(active, runs["count"], 0)

        def step(c, *state):
            return (c + 1, *body(c, *self._fragment_of_run(tri, runs, c)[1:], *state))

        return dr.while_loop((dr.zeros(UInt32, dr.width(n)), *state), lambda c, *_: c < n, step, label="runs")[1:]

    def fragments(self, compact: bool, normals: bool = False, rgba_only: bool = False) -> dict:
        """The frame's fragments, a dict: face (UInt32, global), b1, b2 (barycentrics along
        the ray), hit (Bool), t (depth − near), p (the eye-space point: the ray at its
        depth), n (with `normals`: the interpolated normal, unnormalized), planes (a
        function: per-vertex values through the triangles' planes), shown (the faces
        this rasterizer's triangles are, `faces_jit`), provoking (their last corners)
        and faces (a function: values over those, `of_faces`), slot and at.

        With `compact`, only the covered samples: for the RGBA image alone (`rgba_only`)
        the fragments themselves, the losers of the depth test masked out
        (`on_fragments`; then `at`, per fragment its sample, and slot None: the values are
        scattered to their samples, written twice, the background first), else the
        covered samples found by a scan (then `slot`, per sample its place among them or
        NONE, and at None) — unless nearly all are covered (`dense`); otherwise every
        sample in order, slot and at None. Fragments that are `disjoint` need no depth
        test for the RGBA image alone, compact or not (with layers each sample is
        cheaper written once, after the test). Dr.Jit builds only what the frame uses of
        them: per-pixel lighting reads p and n (a triangle's planes: 13 numbers, one
        packed row, `_triangles`' "pixel") and not the barycentrics (the corners'
        attributes, 21)."""
        xp = jit_ops()
        dr, UInt32 = xp.dr, xp.UInt32
        unsorted = self.disjoint and rgba_only  # no depth test: the fragments as they come
        by_fragment = unsorted or (compact and self.on_fragments and rgba_only)
        buf, tri, frag = self.nearest(normals, depth_test=not unsorted, fragments=by_fragment, pixel_rows=normals)
        S = self.W * self.H
        slot = None
        if unsorted:  # every fragment is its sample's nearest
            hit, t, idx = frag["inside"], frag["tri"], frag["at"]
        elif by_fragment:  # the fragments: each sample's nearest is one of them
            key, idx = frag["key"], frag["at"]
            key = dr.select(frag["inside"] & (dr.gather(xp.UInt64, buf, idx, frag["inside"]) == key), key, 0)
        elif compact and not self.dense:  # the covered samples in order: a scan of the coverage (the count is known)
            covered = buf != 0
            place = dr.prefix_sum(UInt32(covered))
            slot = dr.select(covered, place, NONE)
            idx = dr.zeros(UInt32, self.covered)
            dr.scatter(idx, dr.arange(UInt32, S), place, covered)
            key = dr.gather(xp.UInt64, buf, idx)
        else:
            idx = dr.arange(UInt32, S)
            key = buf
        if not unsorted:
            hit = key != 0
            t = NONE - UInt32(key & 0xFFFFFFFF)
        row, col = (frag["row"], frag["col"]) if by_fragment else xp.row_col(idx, self.W)
        d = self.direction(col, row)
        edges = self._edges(tri, t, hit)  # (Dr.Jit builds it where a frame reads it)
        if normals:  # the triangle's row: s, det and the normal planes
            r = row_of((tri["pixel"], 16), t, hit)
            s, det = xp.Vector3f(*r[0:3]), r[3]
            n = [xp.Vector3f(*r[k:k + 3]) for k in (4, 7, 10)]
        else:
            s, det = edges["s"], edges["det"]
        rs = xp.safe_rcp(dr.dot(d, s))
        depth = det * rs
        out = dict(face=dr.gather(UInt32, self.faces_jit, t, hit), b1=dr.dot(d, edges["e"][1]) * rs,
                   b2=dr.dot(d, edges["e"][2]) * rs, hit=hit, t=depth - self.near, p=d * depth, slot=slot,
                   at=idx if by_fragment else None)
        if normals:
            out["n"] = xp.Vector3f(*(dr.dot(d, N) for N in n))
        out["planes"] = lambda values, two_side: self.through_planes(tri, values, two_side, t, col, row, hit)
        out["shown"], out["provoking"] = self.faces_jit, self.corners[2]
        out["faces"] = lambda values: self.of_faces(values, t, hit)
        return out

    def of_faces(self, values: list, t, hit) -> list:
        """Values over this rasterizer's triangles (Float or Vector3f, one per element of
        `faces_jit`, in its order; None for a value not asked for) at fragments of
        triangles t (masked by `hit`): per triangle its values packed side by side in rows
        of up to 16 numbers (`packed`, made in one small kernel with whatever computes
        them), a fragment reading its triangle's with a packet gather a row where each
        number would be a gather of its own."""
        xp = jit_ops()
        dr = xp.dr
        width = lambda v: 3 if dr.size_v(v) == 3 else 1  # noqa: E731 (numbers a value has)
        asked = [v for v in values if v is not None]
        groups = [[]]  # each value whole in one row of at most 16 numbers
        for v in asked:
            if sum(map(width, groups[-1])) + width(v) > 16:
                groups.append([])
            groups[-1].append(v)
        numbers = lambda v: [v[c] for c in range(3)] if width(v) == 3 else [v]  # noqa: E731
        rows = [packed([x for v in group for x in numbers(v)], self.M) for group in groups if group]
        dr.eval(*(flat for flat, _ in rows))
        read = []
        for r, group in zip(rows, groups):
            row = iter(row_of(r, t, hit))
            for v in group:
                got = [next(row) for _ in range(width(v))]
                read.append(xp.Vector3f(*got) if width(v) == 3 else got[0])
        read = iter(read)
        return [None if v is None else next(read) for v in values]

    def runs(self, normals: bool, depth_test: bool):
        """The frame's fragments as runs of up to RUN["shade"] samples of a span, for shading
        them one sample of every run at a time in a loop (the lanes: runs; their row's
        numbers gathered once, outside the loop): per run how many samples it has
        (UInt32), and `at(c, gather, make)`, the fragments of sample c of every run as
        `fragments` gives them (`at` their samples, slot None), whose triangle's own
        numbers come through `gather(T, array, index)` and its evaluated inputs through
        `make(key, make)` (see `shading.Fragments`). With `depth_test` a fragment is one
        where it is its sample's nearest; without, every fragment must be (`disjoint`)."""
        xp = jit_ops()
        buf, tri, rows, _ = self._visible(normals, depth_test)
        run = self._run_list(rows, "shade")

        def nearest(key, sample, inside):  # a fragment where its key is what its sample holds
            return inside if buf is None else inside & (xp.dr.gather(xp.UInt64, buf, sample, inside) == key)

        return run["count"], self._run_fragments(tri, run, normals, nearest)

    def runs_in_turn(self, normals: bool):
        """The frame's fragments as the depth test's runs, object after object far to near
        as the painter's order writes them (`_painter`), for shading each as it is
        written: per object (count, at, into) as `runs` gives them (`into` below). In one
        depth buffer every fragment is one — the last written at a sample is its
        nearest. In two (their draw orders apart: `ties`), the second buffer's objects
        are shaded first and write their 1/depth as they are (into `into`, 32 bits a
        sample; None elsewhere), and a fragment of the first's is one where it is nearer
        than that (at one depth, where its objects are drawn first) — what the 64-bit
        keys' maximum decides. Each object's shading (and depths) must be evaluated
        before the next object's."""
        xp = jit_ops()
        dr, UInt32 = xp.dr, xp.UInt32
        _, tri, rows, _ = self._visible(normals, depth_test=False)
        # (with two, the buffer of the object covering the most samples last, its long
        # spans read and written in order, and the other's scattered writes first: the cut
        # at 1024² 2–7% faster, measured, the same images; why this order is the faster
        # is not settled — the stores are not bound by memory, README)
        layers = self.layers[::-1]
        listed = iter(self._run_list(rows, "depth", [r for ranges in layers for r in ranges]))
        into = None if len(layers) == 1 else cleared(UInt32, self.W * self.H)

        def every(inv_bits, sample, inside):
            return inside

        def nearer(inv_bits, sample, inside):  # than the first-shaded buffer's fragment at the sample
            there = dr.gather(UInt32, into, sample, inside)
            return inside & ((inv_bits > there) if self.ties else (inv_bits >= there))

        for k, ranges in enumerate(layers):
            for _ in ranges:
                run = next(listed)
                yield run["count"], self._run_fragments(tri, run, normals, nearer if k else every, True), \
                    into if k == 0 else None

    def _run_fragments(self, tri: dict, run: dict, normals: bool, hits, by_depth: bool = False):
        """`at(c, gather, make)` for the runs `run` (`_run_list`): sample c of every run as
        `fragments` gives it (and its 1/depth's bits, inv_bits), `hits(key, sample,
        inside)` saying which are fragments to shade (see `runs`; with `by_depth`,
        hits(inv_bits, sample, inside))."""
        xp = jit_ops()
        dr, UInt32, Float = xp.dr, xp.UInt32, xp.Float
        t = run["t"]

        def at(c, gather, make):
            px, key, sample, inside = self._fragment_of_run(tri, run, c)
            inv_bits = dr.reinterpret_array(UInt32, run["i0"] + Float(px) * run["i1"])  # (the key's high half)
            hit = hits(inv_bits if by_depth else key, sample, inside)
            d = self.direction(px, run["py"])
            G = lambda name, T=xp.Vector3f: gather(T, tri[name], t)  # noqa: E731
            E = lambda k: gather(Float, tri["edges"], 16 * t + k)  # noqa: E731 (a number of t's row)
            V = lambda k: xp.Vector3f(E(k), E(k + 1), E(k + 2))  # noqa: E731
            rows = self.EDGE_ROW
            rs = xp.safe_rcp(dr.dot(d, V(rows["s"])))
            depth = E(rows["det"]) * rs
            out = dict(face=gather(UInt32, self.faces_jit, t), b1=dr.dot(d, V(rows["e"][1])) * rs,
                       b2=dr.dot(d, V(rows["e"][2])) * rs, hit=hit, t=depth - self.near, p=d * depth, slot=None,
                       at=sample, inv_bits=inv_bits, inside=inside)
            if normals:
                out["n"] = xp.Vector3f(dr.dot(d, G("nx")), dr.dot(d, G("ny")), dr.dot(d, G("nz")))
            out["planes"] = lambda values, two_side: self.through_planes(tri, values, two_side, t, px, run["py"],
                                                                         hit, gather, make)
            return out

        return at

    def through_planes(self, tri: dict, values: list, two_side: bool, t, px, py, hit, gather=None,
                       make=None) -> list:
        """Per-vertex arrays (Float or Vector3f, over the vertices, and with `two_side`
        their back sides after them) interpolated at fragments (triangle t, sample (px, py),
        masked by `hit`): v_0 + b_1·(v_1 − v_0) + b_2·(v_2 − v_0) with b_k = (d·e_k)·rs and
        rs = 1/(d·Σe) is v_0 + (d·P)·rs with the plane P = e_1·(v_1 − v_0) + e_2·(v_2 − v_0)
        of each channel, made per triangle in one small kernel: a fragment reads four
        numbers a channel, not the corners' indices, their three values and the
        barycentrics'. (Relative to v_0, so that d·P's rounding scales with the differences
        across the triangle, as the barycentrics' does: a constant is interpolated
        exactly.) The ray d = (x_0 + px·dx, y, −1) makes d·P affine along a row and in y,
        d·P = px·(P_x·dx) + (y·P_y + (x_0·P_x − P_z)): a plane is kept as those three
        numbers, and d·P is two fused multiply-adds (the edges' form, `edge_line`), the
        ray itself never made. A value's planes and Σe lie in one packed row per triangle
        (`packed`; 16 numbers for a vector, 8 for a scalar), read with one packet gather —
        masked by `hit`, or through `gather` and `make` as `runs` has them (once a run: a
        gather of its own a number costs 10–16% more of a Gouraud frame shaded along
        runs). Every path (fragments, runs) works a fragment's numbers out alike: the same
        numbers."""
        xp = jit_ops()
        dr, UInt32 = xp.dr, xp.UInt32
        j = self.st.jit()
        x0, dx = self.direction(xp.Int32(0), xp.Int32(0)).x, xp.scalar(self.dx)

        def affine(P):  # P as (the growth a sample along a row, the growth with y, the rest)
            return [P.x * dx, P.y, x0 * P.x - P.z]

        def per_triangle():
            i = dr.arange(UInt32, self.M)
            face = dr.gather(UInt32, self.faces_jit, i)
            corner = [dr.gather(UInt32, c, i) for c in self.corners]
            if two_side:
                off = dr.select(dr.gather(xp.Bool, j["facing_back"], face), UInt32(len(self.st.p_eye)), UInt32(0))
                corner = [c + off for c in corner]
            edges = self._edges(tri, dr.arange(UInt32, self.M))
            e1, e2, s = edges["e"][1], edges["e"][2], edges["s"]
            planes = []
            for v in values:
                if v is None:  # a value not asked for
                    planes.append(None)
                    continue
                a = [dr.gather(type(v), v, c) for c in corner]
                channels = [(a[0][c], a[1][c], a[2][c]) for c in range(3)] if dr.size_v(v) == 3 else [tuple(a)]
                value = [(v0, affine(e1 * (v1 - v0) + e2 * (v2 - v0))) for v0, v1, v2 in channels]
                # a value's planes and Σe side by side in a row of its own (`packed`)
                planes.append(packed([x for v0, P in value for x in (v0, *P)] + affine(s), self.M))
            dr.eval(*(v[0] for v in planes if v is not None))
            return planes

        key = ("planes", two_side, tuple(id(v) for v in values))
        planes = per_triangle() if make is None else make(key, per_triangle)
        fx, y = xp.Float(px), self.direction(xp.Int32(0), py).y
        dot = lambda P: dr.fma(fx, P[0], dr.fma(y, P[1], P[2]))  # noqa: E731 (d·P)
        out = []
        for v, value in zip(values, planes):
            if v is None:
                out.append(None)
                continue
            r = row_of(value, t, hit, gather)
            k = 4 * (3 if dr.size_v(v) == 3 else 1)
            rs = xp.safe_rcp(dot(r[k:k + 3]))
            at = [dr.fma(dot(r[c + 1:c + 4]), rs, r[c]) for c in range(0, k, 4)]
            out.append(xp.Vector3f(*at) if len(at) == 3 else at[0])
        return out


def top_left(e):
    """The edge with eye-space vector e (inside where d·e > 0) is a left edge (inside to
    its right: d·e grows along a row) or a top edge (along the rows, inside below it).
    Of the two triangles on a shared edge, whose vectors are exactly opposite, exactly
    one has it so: a sample exactly on the edge (d·e = 0) is the triangle's where it
    is (OpenGL's rule: one triangle, never both, never neither)."""
    return (e.x > 0) | ((e.x == 0) & (e.y < 0))


def edge_value(px, c0, a):
    """An edge's d·e at sample column px (Int32) of the row whose line is (c0, a)
    (`Scanline.edge_line`): one fused multiply-add, the same numbers wherever it is asked."""
    xp = jit_ops()
    return xp.dr.fma(xp.Float(px), a, c0)


def covers(E, tl):
    """The edge covers the sample with d·e = E: inside, or on a top or left edge."""
    return (E > 0) | ((E == 0) & tl)


def eye_direction(cam, n: int, col, row):
    """The eye-space direction (x, y, −1) of the ray through sample (col, row) (Int32 or
    UInt32) of n × n supersampling: its centre, nudged by `raster.EDGE_NUDGE`, on the
    image plane at distance 1 (`raster.camera_rays`' numbers, in Dr.Jit). The camera's
    numbers are opaque, so one compiled kernel serves every camera."""
    xp = jit_ops()
    F64 = xp.Float64
    W, H = cam.width * n, cam.height * n
    c = lambda v: xp.constant(F64, float(v))  # noqa: E731
    x = xp.Float((F64(col) + c(0.5 + EDGE_NUDGE[0])) * c(2.0 / W) - 1.0)
    y = xp.Float(1.0 - (F64(row) + c(0.5 + EDGE_NUDGE[1])) * c(2.0 / H))
    tan_half = np.tan(np.radians(cam.fov) / 2.0)
    return xp.Vector3f(x * xp.scalar(np.float32(tan_half * cam.aspect)), y * xp.scalar(np.float32(tan_half)), -1.0)


def expand(counts, total: int, ranks: bool = True):
    """For each of `total` lanes, which element of `counts` it belongs to and its rank
    there: element i owns lanes offset_i … offset_i + counts_i − 1 (offsets the exclusive
    prefix sum). Each element that owns any writes its index at its first lane, and a
    running maximum over the lanes (a prefix scan, as fast as a copy) fills in the rest:
    one store an element, not one a lane. Without `ranks`, the owners and the offsets
    (for lanes read a few at a time)."""
    xp = jit_ops()
    dr, UInt32 = xp.dr, xp.UInt32
    off = dr.prefix_sum(counts)
    first = dr.zeros(UInt32, total)
    dr.scatter(first, dr.arange(UInt32, dr.width(counts)), off, counts > 0)
    owner = dr.prefix_reduce(dr.ReduceOp.Max, first, exclusive=False)
    if not ranks:
        return owner, off
    return owner, dr.arange(UInt32, total) - dr.gather(UInt32, off, owner)


def runs_of(counts, L: int):
    """How many runs of up to L (a power of 2) samples a span of each count has."""
    return (counts + (L - 1)) >> (L.bit_length() - 1)


def total(counts) -> int:
    """Σ counts, read back (the stages' sizes, once per scene)."""
    return int(jit_ops().dr.sum(counts)[0])


def cleared(T, n: int):
    """n zeros of type T, written by a kernel (its threads: 0.4 ms for 8 MB on the
    2-core machine) where Dr.Jit's zeros would be its memset when first written into
    (0.75 ms)."""
    xp = jit_ops()
    return xp.dr.zeros(T, n) | xp.constant(T, 0)


def packed(columns: list, n: int):
    """The Float arrays `columns` (n values each, at most 16 of them) as one flat array of
    n rows, a row each element's values side by side, padded to a power of two (4, 8 or
    16): written by the kernel that makes the columns, read by `row_of` with one packet
    gather where each column would be a gather of its own. (A gather of a packet's lanes
    from one array costs about 10 cycles on AVX2 — Zen 2 — against some 3 a column for a
    row of 16 loaded whole; on AVX-512 the two are nearer, and a row is one cache line
    where 16 arrays are 16.) The array and its row width."""
    xp = jit_ops()
    dr = xp.dr
    if len(columns) > 16:
        raise ValueError(f"packed rows: {len(columns)} columns, at most 16 a row")
    width = next(w for w in (4, 8, 16) if w >= len(columns))
    flat = dr.empty(xp.Float, width * n)  # every entry written: the padding with zeros
    dr.scatter(flat, xp.ArrayXf(*columns, *([0.0] * (width - len(columns)))), dr.arange(xp.UInt32, n))
    return flat, width


def vector_of(flat, index):
    """The Vector3f at entries `index` of rows of 4 (x, y, z, 0: the scene's `p_eye_rows`,
    `n_eye_rows`), one packet load a lane where a Vector3f's three arrays are three
    gathers."""
    return jit_ops().Vector3f(*row_of((flat, 4), index, True)[:3])


def row_of(rows: tuple, index, active, gather=None) -> list:
    """Row `index` of `packed` rows (flat, width) for each lane (masked by `active`; or
    through `gather(T, array, index, shape=…)`, unmasked): its values, a Float each."""
    xp = jit_ops()
    flat, width = rows
    shape = (width, xp.dr.width(index))
    row = xp.dr.gather(xp.ArrayXf, flat, index, active, shape=shape) if gather is None else \
        gather(xp.ArrayXf, flat, index, shape=shape)
    return [row[k] for k in range(width)]
