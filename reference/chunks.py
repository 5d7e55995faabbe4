"""The chunk plan: one fixed-budget reference render as independent chunks of
samples, and their exact merge.

A render of `spp` samples per pixel with seed s takes sampler_count(spp) samples
(the multijitter grid, as `render.render` rounds them). The plan cuts them into
chunks k = 0, 1, 2, … of CHUNK_SPP samples each (more per chunk where that would
make more than MAX_CHUNKS chunks), the last ones smaller so the counts add up, each
a count the sampler takes as it is. Chunk k is rendered with Mitsuba's seed
s·1024 + k, the seed of `render`'s pass k, so chunks are independent of each other
and of every other render (seed s + 1 starts at (s + 1)·1024, past the last chunk).

The plan is a function of (spp, s) alone: how many workers render it, and which
worker renders which chunk, changes nothing. The merge adds the chunks' film
channels (mean colour and alpha, the direct layer, the second moments L²) weighted
by their sample counts, in plan order, with the accumulator the adaptive stop uses:
the same command gives the same image, to the bit, on 1 or 50 workers. Against an
in-process render (`render.render`, one pass of sampler_count(spp)) the chunked
image is another estimate of the same mean, with the same variance estimate
(Var[L̂] = (E[L²] − E[L]²)/(N − 1) over all N samples).

A render with a target error or a time budget is sequential (each pass is sized by
the last): it is not chunked.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from scenes.frame import Frame
from scenes.model import Scene

from .render import _Accumulator, _frame, load, render_chunk, sampler_count, valid_floor

CHUNK_SPP = 16  # samples per pixel a chunk
MAX_CHUNKS = 1000  # below render's 1024 passes a seed: chunk seeds never meet seed + 1's


@dataclass(frozen=True)
class Chunk:
    k: int  # its place in the plan: Mitsuba's seed is seed·1024 + k
    spp: int  # samples per pixel


def chunk_size(spp: int) -> int:
    """Samples a full chunk takes for a render of `spp`: CHUNK_SPP, or the smallest
    sampler count that keeps the plan within MAX_CHUNKS."""
    size = max(CHUNK_SPP, math.ceil(sampler_count(spp) / MAX_CHUNKS))
    while sampler_count(size) != size:
        size += 1
    return size


def plan(spp: int) -> list[Chunk]:
    """The chunks of a render of `spp` samples per pixel (see the module docstring)."""
    total, size = sampler_count(spp), chunk_size(spp)
    chunks, done = [], 0
    while done < total:
        n = valid_floor(min(size, total - done))
        chunks.append(Chunk(len(chunks), n))
        done += n
    assert len(chunks) < 1024, "chunk seeds would meet the next seed's"
    return chunks


def merge(scene: Scene, results: list[tuple[Chunk, np.ndarray]], facts: dict, *, spp: int, seed: int,
          max_depth: int | None = None, times: dict | None = None) -> Frame:
    """The frame of a render from its chunks' film channels, in plan order whatever
    order they came in. `facts`: the translation's (`render.load`)."""
    acc = _Accumulator(scene.camera.background)
    for chunk, channels in sorted(results, key=lambda r: r[0].k):
        acc.add(chunk.spp, channels)
    frame = _frame(scene, acc, facts, spp=spp, seed=seed, target_error=None, time_budget=None,
                           stop="spp", max_depth=max_depth,
                           times=times or {"time_s": 0.0, "render_s": 0.0, "load_s": 0.0})
    frame.metadata["chunks"] = len(results)
    frame.metadata["chunk_spp"] = chunk_size(spp)
    return frame


def render(scene: Scene, *, spp: int | None = None, seed: int | None = None, max_depth: int | None = None,
           bsdf: str | None = None) -> Frame:
    """The chunk plan rendered in this process, chunk after chunk: the image a
    cluster gives for the same arguments."""
    spp = scene.reference.spp if spp is None else int(spp)
    seed = scene.reference.seed if seed is None else int(seed)
    t0 = time.perf_counter()
    mi_scene, facts = load(scene, spp=spp, max_depth=max_depth, bsdf=bsdf, seed=seed)
    t_load = time.perf_counter() - t0
    results = [(c, render_chunk(mi_scene, seed, c.k, c.spp)) for c in plan(spp)]
    t = time.perf_counter() - t0
    return merge(scene, results, facts, spp=spp, seed=seed, max_depth=max_depth,
                 times={"time_s": t, "render_s": t - t_load, "load_s": t_load})
