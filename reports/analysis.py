"""Where the local model diverges from the reference, one cause at a time: the
orchestrator of one scene's analysis.

`analyze(scene, plan)` renders the reference (two independent halves), the local
image and, by `sections`, the chain of `docs/lighting-model.md` §3 with its steps and
their noise (`reports.chain`, the reference budgeted in rounds), the best-fit
ambient scale (`reports.bestfit`), the speed–accuracy sweep of local
configurations and of the path tracer's sample counts with the Pareto front
(`reports.speed`) and the scene's `[[sweeps]]` as curves (`reports.sweeps`).
How it runs: `reports.plan` (`Plan`, and `Renderers`, so the analysis can be
tested with stand-ins); what it returns: `reports.records` (`Analysis`). Every
error leaves out the pixels that see a light source brighter than 1
(`reports.masks`), passed to each measure as an explicit mask.
"""

from __future__ import annotations

import time
import traceback
from functools import partial
from typing import Callable

import numpy as np

from scenes import Scene

from . import chain as _chain
from . import metrics as M
from . import speed as _speed_axis
from .bestfit import best_fit_ambient, scene_best_fit  # noqa: F401  (best_fit_ambient re-exported)
from .chain import CHAIN_METRICS, energy_factor  # noqa: F401
from .estimate import CONVERGED_EPSILON, mean_frame, merge_frames, reference_problems  # noqa: F401
from .masks import masked, measure, seen_bright_emitters
from .metrics import ERROR  # noqa: F401  (the error of the chain, the waterfall, speed–accuracy and sweeps)
from .plan import Plan, Renderers
from .records import Analysis, ChainImage, Step, SweepCurve, format_noise  # noqa: F401
from .speed import Point, pareto  # noqa: F401  (the speed–accuracy record, re-exported)
from .sweeps import sweep_curves


class _Clock:
    def __init__(self):
        self.times: dict[str, float] = {}

    def __call__(self, stage: str):
        clock = self

        class _T:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                clock.times[stage] = clock.times.get(stage, 0.0) + time.perf_counter() - self.t0
        return _T()


def analyze(scene: Scene, plan: Plan | None = None, *, renderers: Renderers | None = None,
            sections=("chain", "speed", "sweeps"), progress: Callable[[str], None] | None = None) -> Analysis:
    """One scene's analysis (the module's docstring says what it holds). `sections`: which of
    "chain", "speed" and "sweeps" to run; `progress`: told the name of each stage as it starts."""
    from scenes.lint import lint, reference_mapping

    plan = plan or Plan.make(scene)
    R = renderers or Renderers.default()
    clock = _Clock()
    notes: list[str] = []
    say = progress or (lambda s: None)
    seed = scene.reference.seed
    half = max(1, plan.ref_spp // 2)

    # The reference, from two independent halves (seeds s, s + 1; later rounds s + 2r, s + 2r + 1).
    say("reference")
    with clock("reference"):
        halves = ([R.reference(scene, spp=half, seed=seed)], [R.reference(scene, spp=half, seed=seed + 1)])
    ref = mean_frame(halves[0][0], halves[1][0])

    say("local")
    with clock("local"):
        local = R.local(scene)
    excluded = seen_bright_emitters(scene, local)  # the pixels left out of every error
    if excluded is not None:
        names = ", ".join(sorted({scene.objects[i].name for i in np.unique(np.rint(local.layers["object"][excluded]).astype(int))}))
        notes.append(f"{excluded.mean():.1%} of the pixels see a light source brighter than 1 directly "
                     f"({names}): the local model can only clamp it to 1, so they are left out of every "
                     "error on this page")

    chain, steps, factors, rounds = [], [], [], []
    best = {}
    if "chain" in sections:
        chain, steps, factors, rounds, ref = _chain.run(scene, plan, R, local, halves, ref, mask=excluded,
                                                        notes=notes, clock=clock, say=say, seed=seed, half=half)

    ha, hb = merge_frames(halves[0]), merge_frames(halves[1])
    ref_rgb = ref.rgb.astype(np.float64)
    exposures = M.flip_exposures(ref_rgb)
    full = M.evaluate(masked(local.rgb, excluded), masked(ref_rgb, excluded), full=True, flip_exposure_from=ref_rgb)
    # The noise floor: each metric between one half and the full reference. Their
    # difference (a − b)/2 has exactly the full reference's variance, so the floor
    # is what an image equal to the truth would score against this reference (for
    # the MSE family exactly; for SSIM, FLIP and ΔE₀₀ a bound on the strict side).
    # Two halves against each other carry 4× that variance: a floor far too lenient.
    floor = M.noise_floor(masked(ha.rgb, excluded), masked(ref_rgb, excluded), flip_exposure_from=ref_rgb)
    metrics_ = {k: v.value for k, v in full.items()}
    maps = {k: v.map for k, v in full.items()}
    if chain:
        best = scene_best_fit(scene, local, ref_rgb, mask=excluded)

    a = Analysis(scene=scene, plan=plan, local=local, reference=ref, metrics=metrics_, floor=floor,
                 chain=chain, steps=steps, best_fit=best, factors=factors, notes=notes,
                 timings=clock.times, maps=maps, rounds=rounds, halves=(ha, hb))
    a.problems = reference_problems(ref, scene)
    a.status = "warn" if a.problems else "ok"
    a.warnings = lint(scene)
    a.mapping = reference_mapping(scene)
    energy = energy_factor(scene, ref)
    if energy:
        factors.append(("energy", energy))
    if R.opengl is not None:
        say("OpenGL")
        with clock("opengl"):
            try:
                a.opengl = R.opengl(scene)
                missing = a.opengl.metadata.get("unsupported") or []
                a.opengl_note = "; ".join(map(str, missing))
            except Exception as e:  # no GL on this machine: said on the page
                a.opengl_note = f"real OpenGL is unavailable here ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"

    if "speed" in sections:
        say("speed–accuracy")
        with clock("speed"):
            try:
                a.speed, a.speed_summary, a.speed_load = _speed_axis.sweep(
                    scene, plan, R, lambda rgb: measure(rgb, ref_rgb, exposures, mask=excluded)[ERROR],
                    flip=lambda rgb: measure(rgb, ref_rgb, exposures, ("flip",), mask=excluded)["flip"],
                    floor=floor.get(ERROR, 0.0), first_frame_s=clock.times.get("local"),
                    metric=M.METRICS[ERROR].label, reference=ref_rgb)  # stored timings (reports.speedcache)
            except Exception as e:  # a section that fails is said on the page; the rest stands
                notes.append(f"speed–accuracy failed: {type(e).__name__}: {e}")
                notes.append(traceback.format_exc(limit=3))
    from . import program as _program  # a GLSL program (--shader, [render] shader): one more configuration

    _program.analyse(a, R, ref_rgb, exposures, clock, say, masked=partial(masked, mask=excluded))
    if "sweeps" in sections and scene.sweeps:
        say("sweeps")
        with clock("sweeps"):
            try:
                a.sweeps = sweep_curves(scene, plan, R, ref_rgb, exposures, notes, mask=excluded)
            except Exception as e:
                notes.append(f"sweeps failed: {type(e).__name__}: {e}")
    return a

