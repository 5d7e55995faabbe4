"""How an analysis is run: the plan (sample counts, image sizes, the reference's
time budget; `--quick`) and the renderers it calls (`Renderers`: the real ones by
default, stand-ins in tests)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from scenes import Scene


@dataclass(frozen=True)
class Plan:
    """Sample counts and sizes, chosen so the built-in suite's report fits its time
    budget on a 2-core machine. `--quick` trades samples for time."""

    quick: bool = False
    ref_spp: int = 128  # the converged reference: two halves of ref_spp / 2, seeds s and s + 1
    direct_spp: int = 16  # direct-only reference images of the chain
    ladder_max: int = 32  # the path tracer's speed–accuracy ladder: 1, 2, 4 … ≤ this
    ladder_twice: int = 8  # up to this count, two seeds per count (a band, and the second run is warm)
    tess_factors: tuple = (0.5, 1.0, 2.0)
    shadow_map_factors: tuple = (0.25, 1.0)
    sweep_values: int = 6  # at most this many values per sweep (evenly picked)
    sweep_seeds: int = 2
    sweep_spp: int = 16
    max_sweeps: int = 2
    # seconds for the reference rounds (the full reference and the chain's direct-only
    # images), the first round included; further rounds until every step is resolved
    time_budget: float = 20.0

    @classmethod
    def make(cls, scene: Scene, *, quick: bool = False, spp: int | None = None,
             time_budget: float | None = None) -> "Plan":
        want = spp or scene.reference.spp
        budget = {} if time_budget is None else {"time_budget": float(time_budget)}
        if quick:
            ref = min(want, 32) if spp is None else want
            budget.setdefault("time_budget", 0.0)  # --quick: one round, unless a budget is asked for
            return cls(quick=True, ref_spp=max(2, ref), direct_spp=min(8, ref), ladder_max=max(1, min(8, ref // 2)),
                       tess_factors=(1.0,), shadow_map_factors=(1.0,), sweep_values=3, sweep_seeds=1,
                       sweep_spp=4, max_sweeps=1, **budget)
        ref = min(want, 128) if spp is None else want
        return cls(ref_spp=max(2, ref), direct_spp=min(16, ref), ladder_max=max(1, min(32, ref // 4)), **budget)

    def describe(self) -> str:
        q = "quick: " if self.quick else ""
        return (f"{q}reference {self.ref_spp} spp (two halves of {self.ref_spp // 2}), direct-only "
                f"{self.direct_spp} spp, path-tracer ladder up to {self.ladder_max} spp, sweeps ≤ "
                f"{self.sweep_values} values × {self.sweep_seeds} seed(s) at {self.sweep_spp} spp; " +
                (f"more reference samples until every step is resolved, within {self.time_budget:g} s"
                 if self.time_budget > 0 else "one round of reference samples (no time budget for more)"))


@dataclass
class Renderers:
    local: Callable
    reference: Callable
    opengl: Callable | None = None  # real fixed-function OpenGL, shown beside the local image
    # the path tracer as the speed axis times it: rendered, never read from a cache (None: `reference`)
    timed_reference: Callable | None = None

    @classmethod
    def default(cls) -> "Renderers":
        import reference

        from .renderers import RENDERERS as R  # the reference through the reference cache (--no-cache: off)

        def opengl(scene):
            return R["opengl"].render(scene, shader=False)  # a user's program is graded on its own (reports.program)

        return cls(R["phong"].render, R["reference"].render, opengl, reference.render)  # speed: timed uncached

