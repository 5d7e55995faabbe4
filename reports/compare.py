"""`lightgap compare SCENE [-o DIR] [--spp N] [--quick]`: one scene, both renderers.

Prints the metrics (with the reference's noise floor) and the cause-by-cause chain,
and writes `DIR/index.html` (default `out/compare/<scene>`), the same page as the
batch report's, with its assets beside it. The folder is written to a temporary
sibling and moved into place, so an interrupted run leaves the old one intact.
Only a folder lightgap wrote (it holds `.lightgap-report`) or an empty one is
replaced; any other folder or file at DIR is refused (exit status 2), never deleted.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from . import cluster
from . import metrics as M
from .terminal import table
# The output-folder safety (reports.outdir) and named scenes (reports.targets): their
# names stay importable from here.
from .outdir import OutputRefused, check_output, staged
from .targets import load_scene, scene_paths, slug  # noqa: F401


def with_seed(scene, seed: int | None):
    """The scene with its reference seed replaced (`--seed N`), or as it is."""
    from scenes.model import replace

    return scene if seed is None else scene.replace(reference=replace(scene.reference, seed=int(seed)))


def warn_lint(verb: str, scene) -> list[str]:
    """Print `scenes.lint` warnings for `scene` on stderr, one line each; return them."""
    from scenes.lint import lint

    found = lint(scene)
    for w in found:
        print(f"lightgap {verb}: warning: {scene.name}: {w}", file=sys.stderr)
    return found


def format_tables(a) -> str:
    """The terminal tables: metrics with floor and verdict, then the chain."""
    lines = [f"{a.scene.name}: local ({a.local.metadata.get('shading', a.scene.render.shading)}) against the "
             f"reference ({a.reference.metadata.get('spp', a.plan.ref_spp)} spp)"]
    if a.status != "ok":
        lines.append(f"  WARNING: the reference did not converge: {'; '.join(a.problems)}. "
                     "Nothing below is measured against a converged reference.")
    lines.append("")
    rows = [("metric", "value", "noise floor", "verdict")]
    for name, m in M.METRICS.items():
        v, f = a.metrics.get(name), a.floor.get(name)
        rows.append((m.label, m.format(v), m.format(f), "within noise" if M.within_noise(name, v, f) else "diverges"))
    lines.append(table(rows, justify="lrrl", indent=2))
    if a.chain:
        from .analysis import ERROR, format_noise

        label = M.METRICS[ERROR].label
        lines += ["", f"  one cause at a time ({label} against the full reference):"]
        rows = [("#", "cause", "step " + label, "Δ error", "± noise", "error", ""),
                ("0", a.chain[0].label, "", "", "", f"{a.chain[0].error:.4f}", "")]
        for i, (s, img) in enumerate(zip(a.steps, a.chain[1:]), start=1):
            rows.append((str(i), s.cause, f"{s.change[ERROR]:.4f}", f"{s.delta:+.4f}", format_noise(s.noise),
                         f"{img.error:.4f}", "" if s.resolved else s.verdict))
        lines.append(table(rows, justify="rlrrrrl", indent=2))
        if a.rounds:
            r = a.rounds[-1]
            lines.append(f"  reference budget: {len(a.rounds)} round(s), {r['reference_spp']} spp, stopped by "
                         f"{r.get('stopped_by', '?').replace('_', ' ')} after {r['render_s']:.1f} s of rendering")
        b = a.best_fit
        if b and math.isfinite(b.get("k", math.nan)):
            lines.append("")
            if b.get("clamped"):
                lines.append(f"  best-fit ambient: k* = 0: no ambient term helps here (the local direct light "
                             f"alone is already brighter than the reference; the unconstrained optimum "
                             f"{b['k_unconstrained']:.3f} would be a negative ambient); error at k = 0 "
                             f"{b['error_best']:.4f}, as is {b['error_as_is']:.4f}")
            else:
                lines.append(f"  best-fit ambient: k* = {b['k']:.3f} (error {b['error_best']:.4f}; as is "
                             f"{b['error_as_is']:.4f}, without ambient {b['error_none']:.4f})")
        for name, text in a.factors:
            lines.append(f"  {name}: {text}")
    if a.speed_summary:
        lines += ["", f"  speed–accuracy: {a.speed_summary}"]
    for n in a.notes:
        lines.append(f"  note: {n.splitlines()[0]}")
    for n in a.mapping:
        lines.append(f"  the reference: {n}")
    return "\n".join(lines)


def run_compare(args) -> int:
    from .analysis import Plan, analyze
    from .html import copy_assets, machine, write_scene

    scene = load_scene(args.scene)
    out = Path(args.output) if args.output else Path("out/compare") / slug(scene.name)
    try:
        check_output(out)  # before any rendering
    except OutputRefused as e:
        print(f"lightgap compare: {e}", file=sys.stderr)
        return 2
    scene = with_seed(scene, getattr(args, "seed", None))
    warn_lint("compare", scene)
    plan = Plan.make(scene, quick=args.quick, spp=args.spp, time_budget=getattr(args, "time_budget", None))
    t0 = time.perf_counter()
    with cluster.opened(args) as session:  # --scheduler, --workers: the renders on a dask cluster
        a, timed_on = (cluster.analyse_on(session)(scene, plan) if session else
                       (analyze(scene, plan, progress=lambda s: print(f"  {scene.name}: {s} …", file=sys.stderr)),
                        None))
        footer = {"cluster": session.describe()} if session else {}
    try:
        with staged(out) as tmp:
            copy_assets(tmp)
            write_scene(a, tmp, assets="assets", quick=plan.quick, took_s=time.perf_counter() - t0,
                        machine_=dict(timed_on or machine(), **footer))
    except OutputRefused as e:  # something appeared at `out` while we rendered
        print(f"lightgap compare: {e}", file=sys.stderr)
        return 2
    print(format_tables(a))
    from .program import format_line  # a GLSL program's grade, if any

    if format_line(a):
        print(format_line(a))
    if plan.quick:
        print(f"\n  --quick: {plan.describe()}")
    print(f"\n{scene.name}: {time.perf_counter() - t0:.1f} s → {out / 'index.html'}")
    return 0
