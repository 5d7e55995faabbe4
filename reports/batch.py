"""`lightgap report [SCENE|DIR ...] [-o DIR] [--quick] [--scheduler ADDRESS |
--scheduler-file PATH | --workers N]`: the batch report.

Default: the built-in suite into `out/report`. Each scene runs in its own fresh
worker process (one scene per process: Mitsuba traces the Python BSDFs of every
live scene into each kernel, and a crash in one scene cannot take the batch down),
one at a time. On a dask cluster (`--scheduler`, `--scheduler-file`, or `--workers N`
for a local one; `--jobs` is an alias of `--workers`) the renders are the cluster's
tasks and the pages are written here (`reports.cluster`). A scene that fails — a
bad file, an exception, a worker that dies — gets a page saying why and a row in
the index, and the batch goes on; the exit status is 1 if any failed. A scene
argument that names no file, folder with .toml files or built-in scene is a usage
error (exit status 2). Everything is
written into a temporary folder beside the output and moved into place at the end,
so an interrupted or crashed run never leaves a half-written report; only a previous
report (a folder holding `.lightgap-report`) or an empty folder is replaced, anything
else at -o is refused (exit status 2).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import sys
import textwrap
import time
import traceback
from pathlib import Path

from . import cluster
from .errors import UsageError
from .outdir import OutputRefused, check_output, staged
from .targets import load_scene, scene_paths, slug


def _targets(items: list[str]) -> list[tuple[str, str]]:
    """(slug, what to load) for every scene named (`targets.scene_paths`). Slugs are
    the file stems made safe and unique (`red`, `red-2`)."""
    out = [(p.stem, str(p)) for p in scene_paths(items)]
    seen: dict[str, int] = {}
    unique = []
    for stem, what in out:
        s = slug(stem)
        n = seen.get(s, 0)
        seen[s] = n + 1
        unique.append((s if n == 0 else f"{s}-{n + 1}", what))
    return unique


def _source_of(what: str) -> str:
    """The scene file's text, for a failure page, when it can be read."""
    try:
        return Path(what).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ""


def shorten(text: str, width: int = 120) -> str:
    """The first line of `text`, at most `width` characters: as it is when it fits, else
    cut after the last whole word that fits with "…" (`textwrap.shorten`: runs of spaces
    become one)."""
    line = (text.splitlines() or [""])[0]
    return line if len(line) <= width else textwrap.shorten(line, width, placeholder="…")


def scene_page(what: str, folder: str, quick: bool, analyse=None, machine_: dict | None = None,
               writing=contextlib.nullcontext) -> dict:
    """One scene's analysis and page, or a failure page; its summary for the index.
    `analyse(scene, plan)` → (Analysis, the machine that timed it, or None); default:
    `analysis.analyze` here. `machine_` adds to the footer's machine (a cluster's);
    the page is written inside `writing()` (a cluster's gate)."""
    from scenes import SceneError

    from . import html
    from .analysis import Plan, analyze

    t0 = time.perf_counter()
    folder_ = Path(folder)
    source, description, name = _source_of(what), "", Path(what).stem or what
    try:
        scene = load_scene(what)
        name, source, description = scene.name, scene.source, scene.description
        plan = Plan.make(scene, quick=quick, time_budget=_time_budget())
        a, timed_on = analyse(scene, plan) if analyse else (analyze(scene, plan), None)
        with writing():
            summary = html.write_scene(a, folder_, assets="../assets", index_href="../index.html", quick=quick,
                                       took_s=time.perf_counter() - t0,
                                       machine_=dict(timed_on or html.machine(), **(machine_ or {})))
        summary["stages"] = a.timings
        summary["time_s"] = time.perf_counter() - t0
    except SceneError as e:  # the page and the index give the same time
        summary = html.write_failed(folder_, name=name, message=e.message(), source=source,
                                    description=description, assets="../assets", index_href="../index.html",
                                    quick=quick, took_s=time.perf_counter() - t0)
    except Exception as e:
        summary = html.write_failed(folder_, name=name, message=f"{type(e).__name__}: {e}",
                                    detail=traceback.format_exc(), source=source, description=description,
                                    assets="../assets", index_href="../index.html", quick=quick,
                                    took_s=time.perf_counter() - t0)
    return summary


# `report --time-budget`, to the worker processes started here, which inherit it (the
# workers of a remote cluster read their own environment)
TIME_BUDGET_ENV = "LIGHTGAP_TIME_BUDGET"


def _time_budget() -> float | None:
    import os

    v = os.environ.get(TIME_BUDGET_ENV)
    return float(v) if v else None


def _work(what: str, folder: str, quick: bool, result: str) -> None:
    """One scene, in its own process: `scene_page`, its summary into `result`."""
    summary = scene_page(what, folder, quick)
    Path(result).write_text(json.dumps(summary, default=str), encoding="utf-8")


# Pure-Python libraries every worker needs, imported once by the fork server and
# inherited by each worker. Mitsuba and Dr.Jit are not among them: they start
# threads, so each worker imports them itself, after the fork.
PRELOAD = ["numpy", "scipy.ndimage", "matplotlib", "colour", "colour.plotting", "jinja2",
           "PIL.Image", "pyvista", "reports.metrics", "reports.charts", "reports.html", "tqdm"]


def _context():
    """A fork server with the libraries above preloaded (each scene still gets its own
    fresh process); spawn where there is no fork server (macOS, Windows: slower start)."""
    try:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(PRELOAD)
        return ctx
    except ValueError:
        return mp.get_context("spawn")


def _collect(slug: str, what: str, folder: Path, result: Path, proc, quick: bool, took_s: float) -> dict:
    from . import html

    if result.exists():
        summary = json.loads(result.read_text(encoding="utf-8"))
        result.unlink()
    else:  # the worker died before it could say anything
        code = proc.exitcode
        why = f"the worker process died (signal {-code})" if code and code < 0 else f"the worker exited with status {code}"
        summary = html.write_failed(folder, name=slug, message=f"{why} while rendering {what}",
                                    source=_source_of(what), assets="../assets", index_href="../index.html",
                                    quick=quick, took_s=took_s)
    return linked(slug, summary)


def linked(slug: str, summary: dict) -> dict:
    """A scene's summary with its links made relative to the index."""
    summary["href"] = f"{slug}/index.html"
    for k in ("thumb", "thumb_ref"):
        if summary.get(k):
            summary[k] = f"{slug}/{summary[k]}"
    return summary


def run_report(args) -> int:
    from tqdm import tqdm

    from . import html

    t0 = time.perf_counter()
    out = Path(args.output)
    try:
        targets = _targets(list(args.scenes or []))
        if not targets:
            raise UsageError("no scenes to report on (no built-in scenes found)")
        check_output(out)  # before any rendering
    except (UsageError, OutputRefused) as e:
        print(f"lightgap report: {e}", file=sys.stderr)
        return 2
    jobs = 1
    quick = bool(getattr(args, "quick", False))
    if getattr(args, "time_budget", None) is not None:
        import os

        os.environ[TIME_BUDGET_ENV] = repr(float(args.time_budget))
    session, footer = None, {}
    if cluster.wanted(args):  # before anything is written: an unreachable scheduler is exit 2
        try:
            session = cluster.connect(**cluster.options(args))
        except cluster.ClusterError as e:
            print(f"lightgap report: {e}", file=sys.stderr)
            return 2
        jobs, footer = len(session.workers()), {"cluster": session.describe()}
    ctx = _context()
    summaries: dict[str, dict] = {}
    running: list[tuple] = []
    try:
        with staged(out) as tmp:
            html.copy_assets(tmp)
            pending = [] if session else list(targets)
            if session:
                summaries = cluster.report_scenes(session, targets, tmp, quick, scene_page=scene_page,
                                                   linked=linked)
                footer = {"cluster": session.describe()}  # now with the workers that ran it
            bar = tqdm(total=len(pending), unit="scene", desc="report", file=sys.stderr, dynamic_ncols=True,
                       disable=not pending)
            while pending or running:
                while pending and len(running) < jobs:
                    slug, what = pending.pop(0)
                    folder = tmp / slug
                    folder.mkdir(parents=True, exist_ok=True)
                    result = tmp / f".{slug}.result.json"
                    p = ctx.Process(target=_work, args=(what, str(folder), quick, str(result)), daemon=True)
                    p.start()
                    running.append((slug, what, folder, result, p, time.perf_counter()))
                time.sleep(0.05)
                for item in list(running):
                    slug, what, folder, result, p, started = item
                    if p.is_alive():
                        continue
                    p.join()
                    running.remove(item)
                    s = _collect(slug, what, folder, result, p, quick, time.perf_counter() - started)
                    summaries[slug] = s
                    bar.set_postfix_str(f"{slug} {s['status']}")
                    bar.update(1)
            bar.close()
            ordered = [summaries[slug] for slug, _ in targets]
            total = time.perf_counter() - t0
            html.write_index(tmp, ordered, total_s=total, quick=quick, jobs=jobs,
                             machine_=dict(html.machine(), **footer))
    except OutputRefused as e:  # something appeared at `out` while we rendered
        print(f"lightgap report: {e}", file=sys.stderr)
        return 2
    except BaseException:
        for item in running:
            item[4].kill()
        raise
    finally:
        if session is not None:
            session.close()

    failed = [s for s in ordered if s["status"] == "failed"]
    width = max(len(s["name"]) for s in ordered)
    for s in ordered:
        status = {"ok": "ok    ", "warn": "WARN  "}.get(s["status"], "FAILED")
        extra = "" if s["status"] == "ok" else f"  {shorten(s['message'])}"
        print(f"  {status} {s['name']:<{width}}  {s.get('time_s') or 0:6.1f} s{extra}")
        for w in s.get("warnings") or []:
            print(f"         warning: {shorten(w)}")
    m = html.machine()
    warned = sum(s["status"] == "warn" for s in ordered)
    print(f"report: {len(ordered)} scenes, {len(failed)} failed, {warned} with a reference that did not converge, {time.perf_counter() - t0:.1f} s in all "
          f"({jobs} job{'s' if jobs != 1 else ''}; {m['cpu']}, {m['cores']} cores) → {out / 'index.html'}")
    if footer:
        print(footer["cluster"])
    return 1 if failed else 0
