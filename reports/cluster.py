"""Reports on a dask.distributed cluster: connecting, the tasks, and the renderers
that route an analysis' renders through the cluster.

`connect(...)` opens a `Session`: a client of an existing scheduler (`--scheduler
tcp://host:8786`, `--scheduler-file PATH`) or of a `LocalCluster` of N
single-threaded worker processes started here (`--workers N`). A scheduler that
does not answer within CONNECT_TIMEOUT_S, or a worker whose lightgap version is
not the client's, is a `ClusterError` (exit status 2, one line).

Tasks carry what they need, never a client path: the scene record (its TOML text
and settings, with any variant's changes) and the bytes of its mesh files, written
on the worker into a folder of its own; a worker needs only lightgap installed.
Each task checks the worker's lightgap version against the client's.

`Session.renderers()` is an `analysis.Renderers`: a fixed-budget reference renders
as its chunk plan (`reference.chunks`), one task a chunk, merged on the client in
plan order, so the image does not depend on how many workers there are; a render
with a target error or a time budget (sequential by nature) and each local render
are one task each. Every task has RETRIES retries, and a worker that dies is
Dask's to replace (its tasks are rescheduled). The speed–accuracy timings run as
one task on one worker while nothing else runs on the cluster and no page is
written here (`Gate`), and the page says which worker and machine measured them.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from scenes import atomic

CONNECT_TIMEOUT_S = 5
RETRIES = 2  # a task that raises is run up to 1 + RETRIES times


class ClusterError(Exception):
    """The cluster cannot be used as asked (unreachable, mismatched versions): one line, exit status 2."""


def wanted(args) -> bool:
    """Whether the command line asks for a cluster (`--scheduler`, `--scheduler-file`, `--workers`)."""
    return any(getattr(args, k, None) for k in ("scheduler", "scheduler_file", "workers"))


def options(args) -> dict:
    """`connect`'s arguments from a command line's."""
    return {k: getattr(args, k, None) for k in ("scheduler", "scheduler_file", "workers")}


def version() -> str:
    """This installation's lightgap version."""
    from importlib.metadata import PackageNotFoundError, version as v

    try:
        return v("lightgap")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _check_version(expected: str) -> None:
    mine = version()
    if mine != expected:
        import socket

        raise ClusterError(f"worker on {socket.gethostname()} runs lightgap {mine}, the client {expected}: "
                           "install the same lightgap on every worker")


# -- what a task carries ----------------------------------------------------------


def _files_of(scene) -> list[Path]:
    """The files a scene reads: its mesh files, and the material libraries an OBJ names."""
    out = []
    for o in scene.objects:
        if o.file is None:
            continue
        p = Path(o.file)
        out.append(p)
        if p.suffix.lower() == ".obj":
            for line in p.read_text(encoding="utf-8", errors="replace").splitlines():
                if line.startswith("mtllib"):
                    lib = (p.parent / line.split(None, 1)[1].strip()).resolve()
                    if lib.is_file():
                        out.append(lib)
    return out


def pack(scene) -> dict:
    """The scene as a task carries it: the record (TOML text, settings) and its
    files' bytes, keyed by their place relative to the first mesh file's folder."""
    import pickle

    files = _files_of(scene)
    root = Path(os.path.commonpath([str(p.parent) for p in files])) if files else None
    blobs = {str(p.relative_to(root)): p.read_bytes() for p in files}
    digest = hashlib.sha256(pickle.dumps(scene))
    for name in sorted(blobs):
        digest.update(name.encode() + blobs[name])
    return {"scene": scene, "root": str(root) if root else None, "files": blobs, "key": digest.hexdigest()[:20]}


def unpack(payload: dict):
    """The scene on the worker, its mesh files written into a folder of this worker's."""
    from scenes.model import replace

    scene = payload["scene"]
    if not payload["files"]:
        return scene
    folder = Path(tempfile.gettempdir()) / "lightgap-worker-files" / payload["key"]
    for name, data in payload["files"].items():
        target = folder / name
        if not target.is_file():
            atomic.write_bytes(target, data)
    root = Path(payload["root"])
    return scene.replace(objects=tuple(
        o if o.file is None else replace(o, file=folder / Path(o.file).relative_to(root)) for o in scene.objects))


# -- the tasks (they run on the workers) --------------------------------------------


def _payload(packed: dict) -> dict:
    return packed


def _here() -> str:
    """This worker's address."""
    from distributed import get_worker

    return get_worker().address

_LOADED: dict = {}  # this worker's last loaded Mitsuba scene: key → (mi_scene, facts)


def _loaded(payload: dict, opts: dict):
    """The Mitsuba scene for these options, kept while the worker renders its chunks
    (of any spp and seed: `mi.render` sets them per call). Only the last one is kept:
    Mitsuba traces every live scene's Python BSDFs into each kernel."""
    from reference.render import load

    key = (payload["key"], opts.get("max_depth"), opts.get("bsdf"))
    if key not in _LOADED:
        _LOADED.clear()
        _LOADED[key] = load(unpack(payload), **opts)
    return _LOADED[key]


def chunk_task(payload: dict, opts: dict, k: int, n: int, expected_version: str):
    """Chunk k (n samples a pixel) of a render: the film's channels, the
    translation's facts, and the seconds it took (loading, rendering)."""
    from reference.render import render_chunk

    _check_version(expected_version)
    t0 = time.perf_counter()
    mi_scene, facts = _loaded(payload, opts)
    t1 = time.perf_counter()
    channels = render_chunk(mi_scene, opts["seed"], k, n)
    return channels, facts, t1 - t0, time.perf_counter() - t1, _here()


def render_task(payload: dict, renderer: str, kwargs: dict, expected_version: str):
    """One whole render on a worker: the local model's, real OpenGL's, or a reference
    with a target error or a time budget; and the worker's address."""
    _check_version(expected_version)
    scene = unpack(payload)
    if renderer == "local":
        import phong

        return phong.render(scene, **kwargs), _here()
    if renderer == "opengl":
        from phong import opengl

        return opengl.render(scene, **kwargs), _here()
    import reference

    _LOADED.clear()
    return reference.render(scene, **kwargs), _here()


def speed_task(payload: dict, plan, ref_rgb, floor: dict, excluded, expected_version: str):
    """The speed–accuracy section (`reports.speed.sweep`), timed on this worker with
    its own renderers: (points, headline, context, where it was measured)."""
    import socket

    from . import masks, metrics, plan as _plan, speed
    from .html import machine

    _check_version(expected_version)
    _LOADED.clear()
    scene = unpack(payload)
    exposures, error = metrics.flip_exposures(ref_rgb), metrics.ERROR

    def measure(rgb, names=(error,)):  # `excluded`: the analysis' mask (reports.masks)
        return masks.measure(rgb, ref_rgb, exposures, names, mask=excluded)

    points, headline, context = speed.sweep(
        scene, plan, _plan.Renderers.default(), lambda rgb: measure(rgb)[error],
        flip=lambda rgb: measure(rgb, ("flip",))["flip"], floor=floor.get(error, 0.0),
        metric=metrics.METRICS[error].label)
    return points, headline, context, dict(machine(), host=socket.gethostname(), worker=_here())


# -- the client's side ------------------------------------------------------------------


class Gate:
    """Shared while a scene renders and is measured; exclusive while speed is timed,
    which then runs alone on the cluster. A waiting exclusive holder goes first: no
    new shared holder enters while one waits. `close()` lets every waiter out (with
    `Cancelled`)."""

    class Cancelled(Exception):
        pass

    def __init__(self):
        self._c = threading.Condition()
        self._shared, self._exclusive, self._waiting, self._closed = 0, False, 0, False

    def close(self):
        with self._c:
            self._closed = True
            self._c.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed

    def _enter(self, ok):
        self._c.wait_for(lambda: self._closed or ok())
        if self._closed:
            raise Gate.Cancelled()

    @contextlib.contextmanager
    def shared(self):
        with self._c:
            self._enter(lambda: not self._exclusive and self._waiting == 0)
            self._shared += 1
        try:
            yield
        finally:
            with self._c:
                self._shared -= 1
                self._c.notify_all()

    @contextlib.contextmanager
    def exclusive(self):
        with self._c:
            self._waiting += 1
            try:
                self._enter(lambda: not self._exclusive and self._shared == 0)
            finally:
                self._waiting -= 1
            self._exclusive = True
        try:
            yield
        finally:
            with self._c:
                self._exclusive = False
                self._c.notify_all()


@dataclass
class Session:
    client: object
    scheduler: str  # the address, as the user gave it or as the local cluster has it
    local_cluster: object = None
    bar: object = None
    gate: Gate = field(default_factory=Gate)
    futures: set = field(default_factory=set)
    ran: set = field(default_factory=set)  # the workers that ran something
    _order: object = field(default_factory=itertools.count)  # renders in the order asked
    _lock: threading.Lock = field(default_factory=threading.Lock)

    # -- where ----------------------------------------------------------------------

    def workers(self) -> list[str]:
        return sorted(self.client.scheduler_info(n_workers=-1)["workers"])

    def describe(self) -> str:
        """The scheduler, and the workers that ran this session's tasks (or, before
        any ran, the workers it has)."""
        w, ran = (sorted(self.ran), "ran by") if self.ran else (self.workers(), "with")
        kind = "a local cluster" if self.local_cluster is not None else "the dask scheduler"
        return f"Rendered on {kind} at {self.scheduler}, {ran} {len(w)} worker{'s' if len(w) != 1 else ''}: {', '.join(w)}."

    # -- tasks ------------------------------------------------------------------------

    def _send(self, scene):
        """The scene's payload (`pack`) on the cluster, once for all its tasks: as a
        task's result, not scattered data, so that when the worker holding it dies
        the scheduler can make it again (it keeps the task, payload and all)."""
        return self.client.submit(_payload, pack(scene), retries=RETRIES, pure=False)

    def _submit(self, fn, *args, counted=True, priority=0):
        if self.gate.closed:  # cancelled: a scene between two renders asks for no more
            raise Gate.Cancelled()
        fut = self.client.submit(fn, *args, retries=RETRIES, pure=False, priority=priority)
        with self._lock:
            self.futures.add(fut)
        if counted and self.bar is not None:
            self.bar.total += 1
            self.bar.refresh()
            fut.add_done_callback(lambda f: self.bar.update(1))
        return fut

    def _wait(self, futs: list):
        try:
            return self.client.gather(futs)
        finally:
            with self._lock:
                self.futures.difference_update(futs)

    def cancel(self) -> None:
        """Cancel everything this session submitted, and let every waiting scene out."""
        self.gate.close()
        with self._lock:
            futs = list(self.futures)
        if futs:
            self.client.cancel(futs, force=True)

    def reference(self, scene, *, spp=None, seed=None, max_depth=None, bsdf=None, target_error=None,
                  time_budget=None, progress=False, spectral=None):
        """`reference.render` on the cluster, through the client's reference cache: a
        fixed budget as its chunk plan, a target error or a time budget as one task.
        A spectral render (`scenes.spectra`) is rendered here, in the spectral worker
        process (`reference.spectral`): the cluster's workers render RGB."""
        from scenes.spectra import spectral_reference

        from reference import cache, chunks

        ref = scene.reference
        params = dict(spp=spp, seed=seed, max_depth=max_depth, bsdf=bsdf, target_error=target_error,
                      time_budget=time_budget)
        if spectral_reference(scene, spectral):
            return cache.render(scene, spectral=spectral, **params)
        if spectral is not None:
            params["spectral"] = spectral
        if (target_error if target_error is not None else ref.target_error) is not None or \
                (time_budget if time_budget is not None else ref.time_budget) is not None:
            how, fn = None, lambda sc, **kw: self._one("reference", sc, kw, counted=True)
        else:
            spp = ref.spp if spp is None else int(spp)
            how = f"chunk plan: chunks of {chunks.chunk_size(spp)} spp, seeds seed·1024 + k"
            fn = lambda sc, **kw: self._chunked(sc, spp=spp, seed=ref.seed if seed is None else int(seed),
                                                max_depth=max_depth, bsdf=bsdf)
        return cache.render(scene, compute=(how, fn), **params)

    def _chunked(self, scene, *, spp, seed, max_depth, bsdf):
        from reference import chunks

        t0 = time.perf_counter()
        payload = self._send(scene)
        opts = dict(spp=spp, seed=seed, max_depth=max_depth, bsdf=bsdf)
        plan = chunks.plan(spp)
        # the renders asked for first go first: a worker then renders one scene's chunks
        # one after another and loads each scene once, not once a chunk
        first = -next(self._order)
        futs = [self._submit(chunk_task, payload, opts, c.k, c.spp, version(), priority=first) for c in plan]
        out = self._wait(futs)
        self.ran.update(o[4] for o in out)
        load_s = sum(o[2] for o in out)
        render_s = sum(o[3] for o in out)
        frame = chunks.merge(scene, [(c, o[0]) for c, o in zip(plan, out)], out[0][1], spp=spp, seed=seed,
                             max_depth=max_depth,
                             times={"time_s": load_s + render_s, "render_s": render_s, "load_s": load_s})
        frame.metadata["wall_s"] = round(time.perf_counter() - t0, 4)
        return frame

    def _one(self, renderer: str, scene, kwargs: dict, counted=False):
        """One render as one task."""
        frame, worker = self._wait([self._submit(render_task, self._send(scene), renderer, kwargs, version(),
                                                 counted=counted)])[0]
        self.ran.add(worker)
        return frame

    def local(self, scene, **kwargs):
        return self._one("local", scene, kwargs)

    def opengl(self, scene, **kwargs):
        return self._one("opengl", scene, kwargs)

    def speed(self, scene, plan, ref_rgb, floor, excluded):
        """The speed–accuracy section timed on one worker, alone on the cluster."""
        payload = self._send(scene)
        out = self._wait([self._submit(speed_task, payload, plan, ref_rgb, floor, excluded, version(),
                                       counted=False)])[0]
        self.ran.add(out[-1]["worker"])
        return out

    def progress(self) -> None:
        """One bar over the reference chunks done of those submitted so far, with the number of workers."""
        from tqdm import tqdm

        n = len(self.workers())
        self.bar = tqdm(total=0, unit="chunk", desc=f"reference chunks, {n} worker{'s' if n != 1 else ''}",
                        file=sys.stderr, dynamic_ncols=True)

    def renderers(self):
        import dataclasses

        from .plan import Renderers

        routed = {"local": self.local, "reference": self.reference, "opengl": self.opengl}
        return Renderers(**{f.name: routed[f.name] for f in dataclasses.fields(Renderers) if f.name in routed})

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.client.close()
        if self.local_cluster is not None:
            self.local_cluster.close()


def connect(*, scheduler: str | None = None, scheduler_file: str | None = None, workers: int | None = None,
            timeout: float = CONNECT_TIMEOUT_S) -> Session:
    """A session on the cluster the options name (see the module docstring)."""
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)  # its own retries and shutdown chatter
    if scheduler or scheduler_file:
        where = scheduler or f"the scheduler in {scheduler_file}"
        if scheduler_file and not Path(scheduler_file).is_file():
            raise ClusterError(f"--scheduler-file {scheduler_file}: no such file (a scheduler writes it when "
                               "started with `dask scheduler --scheduler-file PATH`)")
        try:
            client = (Client(scheduler, timeout=timeout) if scheduler else
                      Client(scheduler_file=scheduler_file, timeout=timeout))
        except (OSError, TimeoutError, ValueError) as e:
            raise ClusterError(f"cannot reach the dask scheduler at {where} within {timeout:g} s "
                               f"({type(e).__name__}: {e})") from None
        session = Session(client, scheduler or client.scheduler.address)
    else:
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL)
        session = Session(Client(cluster), cluster.scheduler_address, local_cluster=cluster)
        # N processes on one machine: each renders on its share of the cores, not on all of them
        session.client.register_plugin(_share_cores(max(1, (os.cpu_count() or 1) // int(workers))))
    try:
        check_versions(session.client, version())
    except BaseException:
        session.close()
        raise
    return session


@contextlib.contextmanager
def opened(args):
    """A session on the cluster the command line names, with the chunks' progress
    bar, closed at the end; None when it names none (the work runs in this process).
    Ctrl-C or an error inside cancels the cluster's work."""
    if not wanted(args):
        yield None
        return
    session = connect(**options(args))
    try:
        session.progress()
        yield session
    except BaseException:
        session.cancel()
        raise
    finally:
        session.close()


def _share_cores(threads: int):
    """A worker plugin: Dr.Jit renders on `threads` threads in each worker, the ones
    the nanny starts again included (the workers of a local cluster share one
    machine's cores). Defined here so that importing this module needs no dask."""
    from distributed import WorkerPlugin

    class ShareCores(WorkerPlugin):
        name = "lightgap-share-cores"

        def setup(self, worker):
            import reference  # noqa: F401  (sets up Mitsuba and Dr.Jit)
            import drjit as dr

            dr.set_thread_count(threads)

    return ShareCores()


def check_versions(client, expected: str) -> None:
    """Every worker's lightgap version is `expected`, or a ClusterError naming them."""
    found = client.run(version)
    wrong = {w: v for w, v in found.items() if v != expected}
    if wrong:
        names = ", ".join(f"{w} runs {v}" for w, v in sorted(wrong.items()))
        raise ClusterError(f"lightgap version mismatch: the client runs {expected}; {names}. "
                           "Install the same lightgap on every worker")
    if not found:
        raise ClusterError("the dask scheduler has no workers (start some with `dask worker ADDRESS`)")


# -- a report on the cluster ---------------------------------------------------------------


def analyse_on(session: Session):
    """The batch report's analysis of one scene on the cluster: the renders as tasks
    (under the gate's shared side), then the speed section alone on one worker."""
    def analyse(scene, plan):
        from .analysis import analyze
        from .masks import seen_bright_emitters  # the analysis' mask, passed to the speed task

        with session.gate.shared():
            a = analyze(scene, plan, renderers=session.renderers(), sections=("chain", "sweeps"))
        with session.gate.exclusive():
            t0 = time.perf_counter()
            try:
                excluded = seen_bright_emitters(scene, a.local)
                a.speed, a.speed_summary, a.speed_load, where = session.speed(
                    scene, plan, a.reference.rgb.astype("float64"), a.floor, excluded)
                a.notes.append(f"speed–accuracy timed on worker {where['worker']} ({where['host']}: "
                               f"{where['cpu']}, {where['cores']} cores), alone on the cluster")
            except Gate.Cancelled:
                raise
            except Exception as e:  # as in-process: a section that fails is said on the page
                where = None
                a.notes.append(f"speed–accuracy failed: {type(e).__name__}: {e}")
            a.timings["speed"] = time.perf_counter() - t0
        return a, where
    return analyse


def report_scenes(session: Session, targets: list[tuple[str, str]], tmp: Path, quick: bool, *,
                  scene_page, linked) -> dict:
    """Every scene of a batch report on the cluster, analysed and written on this
    client, several at a time; slug → summary (`scene_page` and `linked`: the batch's,
    passed in by `reports.batch`, which this module does not import). One bar over the
    reference chunks done of those submitted so far. Ctrl-C (or any error here)
    cancels the cluster's work and waits for the scenes to let go before raising."""
    from concurrent.futures import ThreadPoolExecutor

    n = len(session.workers())
    session.progress()
    footer = {"cluster": session.describe()}
    analyse = analyse_on(session)
    pool = ThreadPoolExecutor(max_workers=max(2, min(len(targets), 2 * n)), thread_name_prefix="lightgap-scene")
    futures = {}
    try:
        for slug, what in targets:
            folder = tmp / slug
            folder.mkdir(parents=True, exist_ok=True)
            futures[slug] = pool.submit(scene_page, what, str(folder), quick, analyse, footer,
                                        session.gate.shared)  # no page is written while speed is timed
        out = {slug: linked(slug, f.result()) for slug, f in futures.items()}
    except BaseException:
        session.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown()
    return out
