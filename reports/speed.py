"""The speed–accuracy axis of the analysis: local configurations and the path
tracer's sample-count ladder, timed by the protocol of `reports.timing`, their
Pareto front, and the headline that says what the chart shows.

| points    | configurations                                                              |
|-----------|-----------------------------------------------------------------------------|
| local     | flat / Gouraud / per-pixel × tessellation factors (built-in shapes) × shadow-map sizes (per-pixel only for the other sizes) |
| reference | the path tracer at 1, 2, 4 … spp, up to the plan's `ladder_max`, the reference's noise floor, or the first count ≥ `LADDER_MIN_SPP` that reaches the best local configuration (on the error and FLIP, as the headline judges) |

Every configuration is warmed before it is timed, each variant scene on its own
(it is a new scene object); a point is the median of the warm runs with their
spread. A local point times the image alone (`layers=()`: the RGBA frame its error
is of, as a real-time renderer makes it), not the layers the report's other
sections read; the scene's cold first frame is the report's first render of it,
layers and all. The local configurations are timed in turns (one run of each, round and
round), so a burst of other work lands on all of them; the ladder's sample counts
one after the other, since where it stops depends on each count's error, and
always rendered (`Renderers.timed_reference`), never read from the reference
cache. A ladder point's error is the mean over its timed runs' seeds (band:
min–max); its FLIP is that of the first timed run's image. The best local
configuration gets a FLIP too, so the headline judges "reaches" on the error and
on FLIP: a noisy image of the right RMSE is not called a match.

Timings are this machine's: given the reference's pixels, `sweep` reuses a stored
section of the same scene, plan, reference, code and machine (`reports.speedcache`),
and its headline says so, with when it was timed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from scenes import Scene
from scenes.model import replace

from . import timing

SHADING_LABEL = {"flat": "flat", "smooth": "Gouraud", "phong": "per-pixel"}
# the ladder goes on to at least this count (so the chart shows the error falling),
# then stops at the first count that reaches the best local configuration
LADDER_MIN_SPP = 4


@dataclass
class Point:
    """One configuration of the speed–accuracy chart. `time_s` is the median of the
    warm runs, `time_spread` their (min, max); `cold_s` the scene's first frame (its
    own configuration only); `flagged` when the runs spread more than
    `timing.SPREAD_FLAG` ×."""

    kind: str  # "local" | "reference"
    label: str
    time_s: float
    error: float
    error_lo: float = math.nan
    error_hi: float = math.nan
    flip: float = math.nan
    params: dict = field(default_factory=dict)  # shading, tessellation, shadow_map, spp (None where not set)
    pareto: bool = False
    time_spread: tuple = (math.nan, math.nan)
    cold_s: float | None = None
    flagged: bool = False

    def __post_init__(self):
        self.params = {k: self.params.get(k) for k in ("shading", "tessellation", "shadow_map", "spp")}
        if not all(map(math.isfinite, self.time_spread)):
            self.time_spread = (self.time_s, self.time_s)
        lo, hi = self.time_spread
        self.flagged = bool(self.flagged or (lo > 0 and hi / lo > timing.SPREAD_FLAG))  # as `Timing.flagged`

    @classmethod
    def timed(cls, kind: str, label: str, t: timing.Timing, error: float, **kw) -> "Point":
        return cls(kind, label, t.median_s, error, time_spread=t.spread, cold_s=t.cold_s, flagged=t.flagged, **kw)

    def to_json(self) -> dict:
        num = lambda v: None if v is None or not math.isfinite(v) else float(v)  # noqa: E731
        return {"label": self.label, "kind": self.kind, "time_s": num(self.time_s),
                "time_spread": [num(v) for v in self.time_spread], "error": num(self.error),
                "pareto": bool(self.pareto), "params": dict(self.params), "cold_s": num(self.cold_s),
                "flagged": bool(self.flagged)}


def pareto(points: list) -> None:
    """Mark the points no other point beats in both time and error."""
    best = math.inf
    for p in sorted(points, key=lambda p: (p.time_s, p.error)):
        p.pareto = p.error < best
        best = min(best, p.error)


def with_tessellation(scene: Scene, factor: float) -> Scene:
    objs = tuple(o if o.shape == "mesh" else replace(o, tessellation=int(min(2048, max(3, round(o.tessellation * factor)))))
                 for o in scene.objects)
    return scene.replace(objects=objs)


def local_configurations(scene: Scene, plan) -> list:
    """(label, scene variant, shading, params) of every local point, in order. Each
    variant scene is made once, so its configurations share its warm state. A scene
    whose objects choose their own shading gets that configuration too (shading
    None: "as the scene shades it"), so its first frame has a point to belong to."""
    has_builtin = any(o.shape != "mesh" for o in scene.objects)
    factors = plan.tess_factors if has_builtin else (1.0,)
    shadow_map = scene.render.shadows == "map"
    sizes = sorted({int(min(16384, max(64, scene.render.shadow_map_size * f))) for f in plan.shadow_map_factors}) \
        if shadow_map else [None]
    out = []
    if any(o.shading for o in scene.objects):
        own_size = scene.render.shadow_map_size if shadow_map else None
        out.append(("as the scene shades it", scene, None, {"shading": None, "tessellation": 1.0, "shadow_map": own_size}))
    for f in factors:
        s_t = with_tessellation(scene, f) if f != 1.0 else scene
        for size in sizes:
            s_ts = s_t if size is None or size == scene.render.shadow_map_size else \
                s_t.replace(render=replace(s_t.render, shadow_map_size=size))
            for shading in ("flat", "smooth", "phong"):
                if size is not None and size != scene.render.shadow_map_size and shading != "phong":
                    continue  # other shadow map sizes: per-pixel only (each map costs a render from the light)
                label = SHADING_LABEL[shading]
                if len(factors) > 1:
                    label += f" ×{f:g} tess"
                if size is not None:
                    label += f" SM {size}"
                out.append((label, s_ts, shading, {"shading": shading, "tessellation": f, "shadow_map": size}))
    return out


def sweep(scene: Scene, plan, R, measure: Callable, *, flip: Callable | None = None, floor: float = 0.0,
          first_frame_s: float | None = None, metric: str = "RMSE", reference=None) -> tuple:
    """Time and measure every configuration. `measure(rgb)` is the error against the
    converged reference, `flip(rgb)` its FLIP (None: not judged on FLIP); `floor` the
    reference's noise floor in that error, where the ladder stops; `first_frame_s`
    the scene's first frame as it asks (cold), put on the point of its own
    configuration. Returns (points, headline, context), context holding the load
    average before and after the timing.

    `reference`: the converged reference's pixels that `measure` and `flip` compare
    with. Given, the section is looked up in this machine's stored timings
    (`reports.speedcache`) and, when found, reused — `context["reused"]` says when it
    was timed and the headline says it was reused — else timed and stored."""
    from . import speedcache

    key = None
    if reference is not None and speedcache.enabled():
        key = speedcache.key(scene, plan, reference, floor)
        hit = None if speedcache.retime() else speedcache.read(key, Point)
        if hit is not None:
            points, summary, context = hit
            return points, f"{summary}; {speedcache.reused_note(context)}", context
    points, summary, context = _sweep(scene, plan, R, measure, flip=flip, floor=floor,
                                      first_frame_s=first_frame_s, metric=metric)
    if key is not None:
        speedcache.write(key, points, summary, context)
    return points, summary, context


def _reaches(p: Point, best: Point | None) -> bool:
    """`p` (a ladder point) reaches `best` as the headline judges it: on the error, and
    on FLIP where both have one."""
    if best is None or p.error > best.error:
        return False
    return not (math.isfinite(best.flip) and math.isfinite(p.flip)) or p.flip <= best.flip


def _sweep(scene: Scene, plan, R, measure: Callable, *, flip: Callable | None, floor: float,
           first_frame_s: float | None, metric: str) -> tuple:
    context = {"load_before": timing.load_average()}
    points: list[Point] = []
    own = None if any(o.shading for o in scene.objects) else scene.render.shading  # its first frame's
    best_rgb = None  # the best local configuration's image, for its FLIP
    configs = local_configurations(scene, plan)
    timed = timing.time_configs([lambda k, s=variant, sh=shading: R.local(s, shading=sh, layers=()).rgb
                                 for _, variant, shading, _ in configs], keep="last")
    for (label, variant, shading, params), (t, frames) in zip(configs, timed):
        p = Point.timed("local", label, t, measure(frames[-1]), params=params)
        if variant is scene and shading == own:
            p.cold_s = first_frame_s
        if best_rgb is None or (p.error, p.time_s) < (best_rgb[0].error, best_rgb[0].time_s):
            best_rgb = (p, frames[-1])
        points.append(p)
    if flip is not None and best_rgb is not None:
        best_rgb[0].flip = flip(best_rgb[1])
    render = getattr(R, "timed_reference", None) or R.reference  # rendered, never read from a cache
    spp = 1
    while spp <= plan.ladder_max:
        t, frames = timing.time_config(lambda k, n=spp: render(scene, spp=n, seed=1000 + 32 * n + k))
        if any(f.metadata.get("cached") for f in frames):
            raise ValueError("the path tracer's timed renders came from the reference cache, not from rendering: "
                             "give Renderers.timed_reference an uncached renderer (reference.render)")
        frames = [f.rgb for f in frames]
        errs = [measure(rgb) for rgb in frames]
        p = Point.timed("reference", f"path tracer {spp} spp", t, float(np.mean(errs)), error_lo=float(min(errs)),
                        error_hi=float(max(errs)), params={"spp": spp})
        if flip is not None:
            p.flip = flip(frames[0])
        points.append(p)
        if p.error <= floor:
            context["ladder_stop"] = "floor"
            break
        if spp >= LADDER_MIN_SPP and _reaches(p, best_rgb[0] if best_rgb else None):
            context["ladder_stop"] = "reached"
            break
        spp *= 2
    context.setdefault("ladder_stop", "ladder_max")
    pareto(points)
    context["load_after"] = timing.load_average()
    context["flagged"] = sum(p.flagged for p in points)
    loads = [x for x in (context["load_before"], context["load_after"]) if x is not None]
    context["load_text"] = timing.describe_load(max(loads) if loads else None)
    context["protocol"] = timing.describe_protocol()
    return points, headline(points, metric=metric, ladder_max=plan.ladder_max, floor=floor), context


# -- the headline ---------------------------------------------------------------


def fmt_time(t: float) -> str:
    if not math.isfinite(t):
        return "—"
    if t < 0.01:
        return f"{t * 1e3:.1f} ms"
    if t < 1.0:
        return f"{t * 1e3:.0f} ms"
    return f"{t:.2f} s"


def fmt_ratio(t: float, t_base: float) -> str:
    """t / t_base as "30×" (≥ 10) or "2.5×"."""
    if not t_base > 0:
        return "∞×"
    r = t / t_base
    return f"{r:.0f}×" if r >= 9.95 else f"{r:.1f}×"


def headline(points: list, *, metric: str = "RMSE", ladder_max: int | None = None, floor: float = 0.0) -> str:
    """One sentence on what the chart shows, about the best local configuration (the
    lowest error) and the path tracer's ladder.

    - "reaches": the first sample count whose error is ≤ the best local one's and,
      where both have a FLIP, whose FLIP is ≤ too; said with the time ratio.
    - "dominates": better on both axes — a lower error (and FLIP) in less time.
    - when the error is reached but the FLIP never is, the sentence says so: the
      image is as far off in RMSE but visibly noisier, not equal.
    - otherwise "does not reach … within N spp", with the last point's figures.
    """
    local = [p for p in points if p.kind == "local"]
    ladder = sorted((p for p in points if p.kind == "reference"), key=lambda p: p.params.get("spp") or 0)
    if not local:
        return ""
    b = min(local, key=lambda p: (p.error, p.time_s))
    best = f"{b.label}, {metric} {b.error:.4f} in {fmt_time(b.time_s)}"
    if not ladder:
        return f"the best local configuration is {best}; no path-tracer point was timed"
    on_flip = math.isfinite(b.flip) and all(math.isfinite(p.flip) for p in ladder)
    judged = f"judged on {metric} and FLIP" if on_flip else f"judged on {metric} only (no FLIP)"
    reach_err = [p for p in ladder if p.error <= b.error]
    reached = [p for p in reach_err if not on_flip or p.flip <= b.flip]
    busy = any(p.flagged for p in [b] + ladder)
    tail = "; some of these timings spread more than 2× (a busy machine)" if busy else ""
    unresolved = (f"; the best local error is below the reference's noise floor ({floor:.4f}): unresolved"
                  if floor and math.isfinite(floor) and b.error < floor else "")

    def spp(p):
        return f"{p.params['spp']} spp"

    if reached:
        p = reached[0]
        flips = f", FLIP {p.flip:.3f} against {b.flip:.3f}" if on_flip else ""
        if p.time_s < b.time_s and p.error < b.error and (not on_flip or p.flip < b.flip):
            return (f"the path tracer at {spp(p)} dominates the best local configuration ({best}): a lower "
                    f"{metric} ({p.error:.4f}{flips}) in less time ({fmt_time(p.time_s)}); {judged}{unresolved}{tail}")
        early = (f"; on {metric} alone already at {spp(reach_err[0])}, where its FLIP is {reach_err[0].flip:.3f}"
                 if reach_err[0] is not p else "")
        return (f"the path tracer reaches the best local error ({best}) at {spp(p)} in {fmt_time(p.time_s)} — "
                f"{fmt_ratio(p.time_s, b.time_s)} the time ({metric} {p.error:.4f}{flips}); {judged}{early}"
                f"{unresolved}{tail}")
    top = max(ladder, key=lambda p: p.params.get("spp") or 0)
    stopped = ladder_max is not None and 2 * top.params["spp"] <= ladder_max  # by the noise floor, not the plan
    within = f"within {spp(top)}" + (" (the ladder stopped at the reference's noise floor)" if stopped else "")
    if reach_err:  # the error is reached, the FLIP never is: noise, not a match
        p = reach_err[0]
        f_best = min(ladder, key=lambda q: q.flip)
        return (f"the path tracer's {metric} reaches the best local configuration's ({best}) at {spp(p)} in "
                f"{fmt_time(p.time_s)}, but {within} its image is never as close on FLIP (at best "
                f"{f_best.flip:.3f} at {spp(f_best)}, against {b.flip:.3f}): noisier, not equal; "
                f"{judged}{unresolved}{tail}")
    dom = ("; the best local configuration dominates every path-tracer point: lower error in less time"
           if all(b.time_s < p.time_s for p in ladder) else "")
    return (f"{within} the path tracer does not reach the best local error ({best}): at {spp(top)}, "
            f"{metric} {top.error:.4f} in {fmt_time(top.time_s)} — {fmt_ratio(top.time_s, b.time_s)} the time"
            f"{dom}; {judged}{unresolved}{tail}")
