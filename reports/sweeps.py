"""The scene's `[[sweeps]]` as curves: each value re-rendered (the local model, the
reference or both, by the key) and measured, with a band over the reference's seeds."""

from __future__ import annotations

import math

import numpy as np

from .masks import masked, measure
from .metrics import ERROR
from .records import SweepCurve


def _pick(values: list, n: int) -> list:
    if len(values) <= n:
        return list(values)
    idx = np.unique(np.round(np.linspace(0, len(values) - 1, n)).astype(int))
    return [values[i] for i in idx]


# Sweeps plot the error relative to the reference's brightness, RMSE / RMS(reference):
# a sweep that changes how bright the scene is (a light's power, the fall-off) would
# otherwise show the brightness change, not the agreement.
def _relative(error: float, target, mask) -> float:
    rms = float(np.sqrt(np.mean(np.square(masked(target, mask)))))
    return error / rms if rms > 0 else math.nan


def sweep_curves(scene, plan, R, ref_rgb, exposures, notes=None, *, mask=None) -> list[SweepCurve]:
    """The plan's share of the scene's sweeps as curves (`R`: the analysis' renderers; `notes`:
    what is left out, said; `mask`: the pixels left out of every error)."""
    from scenes.loader import with_value

    curves = []
    for sw in scene.sweeps[:plan.max_sweeps]:
        given = list(sw.values)
        dropped = []
        if sw.key == "reference.spp":
            # A sample count above the plan's reference would be rendered at that cap
            # (and be measured against a reference no less noisy than itself): such
            # points are left off the curve, and the page says so.
            dropped = [v for v in given if int(v) > plan.ref_spp]
            given = [v for v in given if int(v) <= plan.ref_spp]
            if not given:
                if notes is not None:
                    notes.append(f"sweep {sw.key}: every value ({', '.join(map(str, dropped))}) is above the "
                                 f"{plan.ref_spp} spp of this run's reference{' (--quick)' if plan.quick else ''}; "
                                 "not plotted")
                continue
        values = _pick(given, plan.sweep_values)
        renders = ("reference" if sw.key.startswith("reference.") else
                   "local" if sw.key.startswith("render.") else "both")
        seeds = 1 if renders == "local" else min(sw.seeds, plan.sweep_seeds)
        mean, lo, hi = [], [], []
        for v in values:
            variant = with_value(scene, sw.key, v)
            errs = []
            local = R.local(variant) if renders != "reference" else None
            for k in range(seeds):
                if renders == "local":
                    target, test = ref_rgb, local.rgb
                elif renders == "reference":
                    spp = int(v) if sw.key == "reference.spp" else plan.sweep_spp
                    test = R.reference(variant, spp=spp, seed=2000 + k).rgb
                    target = ref_rgb
                else:
                    target = R.reference(variant, spp=plan.sweep_spp, seed=2000 + k).rgb.astype(np.float64)
                    test = local.rgb
                if target.shape != test.shape:
                    raise ValueError(f"sweep {sw.key} = {v!r} changes the image size; sweep another key")
                errs.append(_relative(measure(test, target, exposures, mask=mask)[ERROR], target, mask))
            mean.append(float(np.mean(errs)))
            lo.append(float(np.min(errs)))
            hi.append(float(np.max(errs)))
        note = {"local": "the local model against the converged reference (deterministic: no band)",
                "reference": "the path tracer against the converged reference; band: min–max over seeds",
                "both": f"the local model against each value's own reference at {plan.sweep_spp} spp; "
                        "band: min–max over the reference's seeds"}[renders]
        if dropped:
            note += (f"; {', '.join(map(str, dropped))} spp left out: above this run's reference of "
                     f"{plan.ref_spp} spp{' (--quick caps it)' if plan.quick else ''}, so not rendered at that count")
        if renders != "local" and seeds == 1 and sw.seeds > 1:
            note += f"; one seed of the sweep's {sw.seeds} under this plan: no band"
        if len(values) < len(given):
            note += f"; {len(values)} of {len(given)} values"
        curves.append(SweepCurve(sw.key, sw.title, renders, values, mean, lo, hi, seeds, note))
    if len(scene.sweeps) > plan.max_sweeps:
        more = f"{len(scene.sweeps) - plan.max_sweeps} more sweep(s) left out by the plan"
        if curves:
            curves[-1].note += f"; {more}"
        elif notes is not None:
            notes.append(more)
    return curves
