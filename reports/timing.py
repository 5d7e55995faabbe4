"""The timing protocol of the speed axis, one place for the report and the benchmarks.

A configuration (one scene object, one set of renderer options) is timed thus:

| stage    | runs         | what it pays / gives                                              |
|----------|--------------|-------------------------------------------------------------------|
| warm-up  | `WARMUPS`+   | set-up, geometry, shadow maps, kernel compilation; not counted; more calls (≤ `MAX_WARMUPS`) while each is > `SETTLED` × faster than the one before |
| timed    | `WARM_RUNS`+ | the point: the median of the runs, its spread (min–max); more runs (≤ `MAX_RUNS`) while they add up to < `MIN_TOTAL_S`, and (≤ `UNSETTLED_RUNS`) while they spread more than `UNSETTLED` × |

A variant scene (other tessellation, other shadow-map size) is a new `Scene`
object, so a new configuration with its own warm-up: the local model keeps its
per-scene state by object. The first frame of the scene as it asks (the cold
time, set-up and compilation included) is measured by whoever renders it first
and carried beside the warm median, labelled cold.

Several configurations are timed in turns (`time_configs`: all warmed, then one
run of each, round and round), so a burst of other work on the machine lands on
all of them rather than on one; each timed run follows an untimed call of its own
configuration (the switch from another — its kernels, its arrays back in the
caches — paid there: a sub-millisecond frame timed straight after another
configuration's took 1.6× its steady time); the garbage collector is off while timing.

A point whose runs spread more than `SPREAD_FLAG` × (slowest / fastest) was timed
on a busy machine: it is flagged, and the page says the load average of the time.
`clock` is the module's clock; tests put a counting one here.
"""

from __future__ import annotations

import gc
import math
import os
import platform
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

WARMUPS = 2  # untimed calls before the timed ones, at least (two, to see whether the times still fall)
MAX_WARMUPS = 5  # … and more while each is much faster than the one before (still warming), up to this
SETTLED = 1.5  # a warm-up call no more than this × faster than the previous one: warm
WARM_RUNS = 3  # timed calls; the point is their median
SPREAD_FLAG = 2.0  # slowest / fastest run above this: flagged
MIN_TOTAL_S = 0.1  # more timed runs (up to MAX_RUNS) while they add up to less than this
MAX_RUNS = 21
# Runs that spread more than this × (slowest / fastest) are not yet a median to trust (a
# frame whose time jumps between two levels — NumPy work beside Dr.Jit's spinning worker
# threads on two cores, say — gives either level on three runs): more, up to UNSETTLED_RUNS
UNSETTLED = 1.5
UNSETTLED_RUNS = 9

clock: Callable[[], float] = time.perf_counter


@dataclass(frozen=True)
class Timing:
    """One configuration's times: the warm runs, and its first frame when it was cold."""

    runs_s: tuple  # the timed (warm) runs, in order
    cold_s: float | None = None  # the first frame of this configuration, set-up included
    warmups: int = WARMUPS

    @property
    def median_s(self) -> float:
        return float(statistics.median(self.runs_s))

    @property
    def spread(self) -> tuple:
        """(fastest, slowest) warm run."""
        return float(min(self.runs_s)), float(max(self.runs_s))

    @property
    def ratio(self) -> float:
        """Slowest over fastest warm run (1 when they are equal)."""
        lo, hi = self.spread
        if hi <= 0:
            return 1.0
        return hi / lo if lo > 0 else math.inf

    @property
    def flagged(self) -> bool:
        return self.ratio > SPREAD_FLAG


def _warm(call: Callable[[int], object], warmups: int) -> list:
    """The untimed calls: `warmups`, then more while each is more than `SETTLED` ×
    faster than the one before (up to `MAX_WARMUPS`). Returns their times."""
    warm: list[float] = []
    while len(warm) < warmups or (len(warm) < MAX_WARMUPS and warm[-1] * SETTLED < warm[-2]):
        t0 = clock()
        call(len(warm))
        warm.append(clock() - t0)
    return warm


def time_configs(calls: list, *, runs: int = WARM_RUNS, warmups: int = WARMUPS, cold: bool = False,
                 min_total_s: float = MIN_TOTAL_S, max_runs: int = MAX_RUNS, keep: str = "all") -> list:
    """Time several configurations: each `call(k)` for k = 0, 1 … (k lets the caller
    vary what does not make a new configuration, e.g. the path tracer's seed).

    Each is warmed first, on its own (`warmups` untimed calls, more while its times
    still fall, some state being built on the second call); then the timed runs go
    round the configurations in turn, so that a burst of other work on the machine
    lands on all of them rather than on one, each after an untimed call of its own
    (with more than one configuration): `runs` each, and more (up to
    `max_runs`) for one whose runs add up to less than `min_total_s`, so a
    millisecond frame is not judged on three samples of the scheduler's jitter, and
    (up to `UNSETTLED_RUNS`) for one whose runs spread more than `UNSETTLED` ×.
    Python's garbage collector is off during the timed calls (as `timeit` does).
    Returns one (`Timing`, outputs of its timed calls — or only its last one, with
    `keep="last"`, so many large frames are not held at once) per configuration. With
    `cold`, each first warm-up call's time is its cold time (say so only when it
    really is that configuration's first frame)."""
    if runs < 3:
        raise ValueError(f"runs={runs}: a point is the median of at least 3 warm runs")
    if keep not in ("all", "last"):
        raise ValueError(f"keep={keep!r}: allowed: all, last")
    if warmups < 2:
        raise ValueError(f"warmups={warmups}: every configuration is warmed before it is timed, by at least "
                         "2 calls (to see whether its times still fall)")
    warm = [_warm(call, warmups) for call in calls]
    times: list[list] = [[] for _ in calls]
    outs: list[list] = [[] for _ in calls]
    made = [len(w) for w in warm]  # calls made of each (its k)
    rewarm = len(calls) > 1  # a timed call follows an untimed one of its own, not another's

    def once(i):
        out = calls[i](made[i])
        made[i] += 1
        return out

    def due(i):
        t = times[i]
        return (len(t) < runs or (sum(t) < min_total_s and len(t) < max_runs)
                or (len(t) < UNSETTLED_RUNS and max(t) > UNSETTLED * min(t)))

    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        while any(due(i) for i in range(len(calls))):
            for i in range(len(calls)):
                if due(i):
                    if rewarm:
                        once(i)
                    t0 = clock()
                    out = once(i)
                    times[i].append(clock() - t0)
                    outs[i] = [*outs[i], out] if keep == "all" else [out]
    finally:
        if was:
            gc.enable()
    return [(Timing(tuple(t), w[0] if cold else None, len(w)), o) for t, w, o in zip(times, warm, outs)]


def time_config(call: Callable[[int], object], **kw) -> tuple:
    """One configuration by the protocol of `time_configs`: (`Timing`, outputs)."""
    return time_configs([call], **kw)[0]


def load_average() -> tuple | None:
    """The 1, 5 and 15-minute load averages, or None where the system cannot tell."""
    try:
        return tuple(float(x) for x in os.getloadavg())
    except (OSError, AttributeError):
        return None


def describe_load(load: tuple | None, cores: int | None = None) -> str:
    """The load average as the page says it, e.g. "load average 1.92 (1 min), 2.10
    (5 min) on 2 cores"."""
    if load is None:
        return "load average unknown on this system"
    cores = cores or os.cpu_count()
    busy = f": more than its {cores} cores, so other work ran beside the timing" if cores and load[0] > cores else ""
    return f"load average {load[0]:.2f} (1 min), {load[1]:.2f} (5 min) on {cores} cores{busy}"


def describe_protocol() -> str:
    """The protocol in one sentence, from this module's constants, for the page."""
    return (f"every configuration is warmed by {WARMUPS}–{MAX_WARMUPS} untimed calls, until a call is no more than "
            f"{SETTLED:g}× faster than the one before (set-up, geometry, shadow maps and kernel "
            f"compilation paid there, each variant scene on its own), then timed {WARM_RUNS} times or more (up to "
            f"{MAX_RUNS} while the runs add up to less than {MIN_TOTAL_S * 1e3:g} ms, up to {UNSETTLED_RUNS} while the "
            f"slowest is more than {UNSETTLED:g}× the fastest; the local configurations in "
            "turns, one run of each round and round, each after an untimed call of its own, with Python's garbage "
            "collector off); a time is the median of "
            f"those warm runs, its spread their min–max, flagged where the slowest is more than {SPREAD_FLAG:g}× "
            "the fastest; the local model is timed making its image alone (RGBA, no layers), its cold first "
            "frame as the report first renders the scene (with its layers)")


def cpu_model() -> str:
    """The CPU's model name as the kernel reports it (the machine a timing was measured on)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.split(":")[0].strip() in ("model name", "Hardware", "cpu model"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
