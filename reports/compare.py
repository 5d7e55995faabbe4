"""`lightgap compare SCENE [-o DIR] [--spp N] [--quick]`: one scene, both renderers.

Prints the metrics (with the reference's noise floor) and the cause-by-cause chain,
and writes `DIR/index.html` (default `out/compare/<scene>`), the same page as the
batch report's, with its assets beside it. The folder is written to a temporary
sibling and moved into place, so an interrupted run leaves the old one intact.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from . import metrics as M


def _load(name: str):
    from .cli import _load as load

    return load(name)


def replace_dir(tmp: Path, out: Path) -> None:
    """Move the finished folder `tmp` to `out`, replacing what was there, with no
    moment where `out` is half-written (an old one is renamed aside first)."""
    out = Path(out)
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        if old.exists():
            shutil.rmtree(old)
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def temp_dir_for(out: Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.tmp-"))


def format_tables(a) -> str:
    """The terminal tables: metrics with floor and verdict, then the chain."""
    lines = [f"{a.scene.name}: local ({a.local.metadata.get('shading', a.scene.render.shading)}) against the "
             f"reference ({a.reference.metadata.get('spp', a.plan.ref_spp)} spp)", ""]
    w = max(len(m.label) for m in M.METRICS.values())
    lines.append(f"  {'metric':<{w}}  {'value':>10}  {'noise floor':>11}  verdict")
    for name, m in M.METRICS.items():
        v, f = a.metrics.get(name), a.floor.get(name)
        verdict = "within noise" if M.within_noise(name, v, f) else "diverges"
        lines.append(f"  {m.label:<{w}}  {m.format(v):>10}  {m.format(f):>11}  {verdict}")
    if a.chain:
        from .analysis import ERROR

        label = M.METRICS[ERROR].label
        lines += ["", f"  one cause at a time ({label} against the full reference):"]
        cw = max([len(s.cause) for s in a.steps] + [len(a.chain[0].label), 5])
        lines.append(f"  {'#':>2}  {'cause':<{cw}}  {'step ' + label:>9}  {'Δ error':>9}  {'error':>8}")
        lines.append(f"  {0:>2}  {a.chain[0].label:<{cw}}  {'':>9}  {'':>9}  {a.chain[0].error:>8.4f}")
        for i, (s, img) in enumerate(zip(a.steps, a.chain[1:]), start=1):
            lines.append(f"  {i:>2}  {s.cause:<{cw}}  {s.change[ERROR]:>9.4f}  {s.delta:>+9.4f}  {img.error:>8.4f}")
        b = a.best_fit
        if b and math.isfinite(b.get("k", math.nan)):
            lines += ["", f"  best-fit ambient: k* = {b['k']:.3f} (error {b['error_best']:.4f}; as is "
                          f"{b['error_as_is']:.4f}, without ambient {b['error_none']:.4f})"]
        for name, text in a.factors:
            lines.append(f"  {name}: {text}")
    if a.speed_summary:
        lines += ["", f"  speed–accuracy: {a.speed_summary}"]
    for n in a.notes:
        lines.append(f"  note: {n.splitlines()[0]}")
    return "\n".join(lines)


def run_compare(args) -> int:
    from .analysis import Plan, analyze
    from .html import copy_assets, machine, write_scene

    scene = _load(args.scene)
    out = Path(args.output) if args.output else Path("out/compare") / scene.name
    plan = Plan.make(scene, quick=args.quick, spp=args.spp)
    t0 = time.perf_counter()
    a = analyze(scene, plan, progress=lambda s: print(f"  {scene.name}: {s} …", file=sys.stderr))
    tmp = temp_dir_for(out)
    try:
        copy_assets(tmp)
        write_scene(a, tmp, assets="assets", quick=plan.quick, took_s=time.perf_counter() - t0, machine_=machine())
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(format_tables(a))
    if plan.quick:
        print(f"\n  --quick: {plan.describe()}")
    print(f"\n{scene.name}: {time.perf_counter() - t0:.1f} s → {out / 'index.html'}")
    return 0
