"""The report's reference stage in this process against a local dask cluster.

    .venv/bin/python benchmarks/bench_cluster.py [--workers 2] [--scenes N] [--width W]

The reference stage is each scene's converged reference, two halves of
Plan.ref_spp / 2 samples (seeds s, s + 1): the part of a report the chunk plan
spreads over a cluster. Side by side in one run, with the reference cache off:

- in-process: `reference.render` of each half, one after the other (what a report
  without a cluster does, one scene at a time);
- in-process, chunked: the same halves as their chunk plan (`reference.chunks`),
  chunk after chunk: what chunking itself costs;
- cluster: `--workers N` worker processes of a LocalCluster (each renders on its
  share of the cores); every scene's halves submitted at once as chunk tasks
  (`reports.cluster.Session.reference`), merged on the client.

Every scene is rendered once first, untimed (Dr.Jit's kernel cache on disk is then
warm for every pass). Then per worker: chunks run, their render seconds, and the
throughput in samples (pixels × spp) per second while rendering. Mitsuba loads each
scene once per worker (the first chunk of a scene on a worker pays it); that load
is counted apart.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _scenes(n: int | None, width: int | None):
    import scenes
    from reports.check import resized

    out = [scenes.load(p) for p in scenes.builtin_scenes()][:n]
    return [resized(s, width) if width else s for s in out]


def _halves(scene):
    from reports.analysis import Plan

    half = max(1, Plan.make(scene).ref_spp // 2)
    return [(half, scene.reference.seed), (half, scene.reference.seed + 1)]


def _every_half(render, todo) -> float:
    """Seconds to render both halves of every scene with `render(scene, spp=, seed=)`."""
    t0 = time.perf_counter()
    for s in todo:
        for spp, seed in _halves(s):
            render(s, spp=spp, seed=seed)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenes", type=int, default=None, help="the first N scenes of the suite (default: all)")
    ap.add_argument("--width", type=int, default=None, help="render each scene at this width (default: its own)")
    args = ap.parse_args()
    os.environ["LIGHTGAP_NO_CACHE"] = "1"  # every render is rendered

    import reference
    from reference import chunks
    from reports import cluster
    from reports.html import machine

    todo = _scenes(args.scenes, args.width)
    pixels = sum(s.camera.resolution[0] * s.camera.resolution[1] for s in todo)
    m = machine()
    print(f"{len(todo)} scenes ({pixels} pixels in all), reference stage: two halves each; "
          f"{m['cpu']}, {m['cores']} cores; load average {os.getloadavg()[0]:.1f} at the start")

    for s in todo:  # untimed: Dr.Jit's kernel cache on disk is warm for every pass below
        reference.render(s, spp=1)
    t_in = _every_half(reference.render, todo)
    print(f"  in-process (reference.render):       {t_in:7.1f} s")

    t_chunked = _every_half(chunks.render, todo)
    print(f"  in-process, chunk plan:               {t_chunked:7.1f} s  ({t_chunked / t_in:.2f}× the in-process time)")

    t0 = time.perf_counter()
    session = cluster.connect(workers=args.workers)
    t_start = time.perf_counter() - t0
    per_worker: dict[str, list] = defaultdict(lambda: [0, 0.0, 0.0, 0])  # chunks, render s, load s, samples
    try:
        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=2 * len(todo)) as pool:
            frames = list(pool.map(lambda job: session.reference(job[0], spp=job[1], seed=job[2]),
                                   [(s, spp, seed) for s in todo for spp, seed in _halves(s)]))
        t_cluster = time.perf_counter() - t0
        # the per-chunk figures: one more pass of every half, chunk by chunk
        for s in todo:
            payload = session._send(s)
            for spp, seed in _halves(s):
                opts = dict(spp=spp, seed=seed, max_depth=None, bsdf=None)
                futs = [session._submit(cluster.chunk_task, payload, opts, c.k, c.spp, cluster.version(), counted=False)
                        for c in chunks.plan(spp)]
                for c, (_, _, load_s, render_s, worker) in zip(chunks.plan(spp), session._wait(futs)):
                    w = per_worker[worker]
                    w[0] += 1
                    w[1] += render_s
                    w[2] += load_s
                    w[3] += s.camera.resolution[0] * s.camera.resolution[1] * c.spp
    finally:
        session.close()
    assert len(frames) == 2 * len(todo)
    print(f"  local cluster, {args.workers} workers:           {t_cluster:7.1f} s  "
          f"({t_cluster / t_in:.2f}× the in-process time; cluster start-up {t_start:.1f} s more)")
    print("  chunk throughput per worker (a second pass of every half, chunk by chunk):")
    for worker, (n, render_s, load_s, samples) in sorted(per_worker.items()):
        print(f"    {worker}: {n:3d} chunks, {render_s:6.1f} s rendering ({samples / render_s / 1e6:5.2f} M samples/s), "
              f"{load_s:5.1f} s loading scenes")
    samples = sum(s.camera.resolution[0] * s.camera.resolution[1] * 2 * h for s in todo for h, _ in _halves(s)[:1])
    print(f"  in-process renderer: {samples / t_in / 1e6:.2f} M samples/s on all {m['cores']} cores")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
