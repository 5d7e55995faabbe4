"""The report's speed axis against a separate warm timing of the same configurations
(issue 10: "every report timing against a separate warm timing of the same
configuration, side by side, ratios within 0.5–2×").

    python benchmarks/bench_report_timing.py [--scenes NAME ...] [--quick] [--json OUT]

For each scene, two fresh processes:

- **report**: `reports.analysis.analyze(scene, sections=("speed",))`, the report's
  own path (the converged reference, the first local frame, then every
  configuration timed by `reports.timing`'s protocol): each point's median and
  spread, and the scene's cold first frame (timed afresh: `LIGHTGAP_RETIME=1`, so
  never the stored timings of `reports.speedcache`);
- **fresh**: the scene loaded again, every configuration rebuilt
  (`reports.speed.local_configurations`, the ladder's sample counts) and timed by
  a plain loop that does not use `reports.timing`: 3 untimed calls, then the
  median of ≥ 5 calls (more, up to 25, until they add up to 0.1 s), in the
  opposite order (the ladder first), so neither side inherits the other's warm
  state or order.

Printed per configuration: report median (spread), fresh median, their ratio, and
"!" outside 0.5–2×; per scene the cold first frame against the report's warm
median, and the load average. The machine's load is printed with each scene; on
a shared machine compare the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LO, HI = 0.5, 2.0  # the ratios the issue expects


# -- workers (one per process) ---------------------------------------------------


def _scene(job):
    sys.path.insert(0, str(ROOT))
    import scenes

    return scenes.load(job["path"])


def _plan(scene, job):
    from reports.analysis import Plan

    return Plan.make(scene, quick=job["quick"])


def report_worker(job: dict) -> dict:
    scene = _scene(job)
    from reports import analysis

    os.environ["LIGHTGAP_RETIME"] = "1"  # timed in this run, never this machine's stored timings
    a = analysis.analyze(scene, _plan(scene, job), sections=("speed",))
    failed = [n for n in a.notes if "failed" in n]
    return {"points": [p.to_json() for p in a.speed], "failed": failed, "load": a.speed_load.get("load_text", ""),
            "first_frame_s": a.timings.get("local")}


def _plain_warm_time(call) -> float:
    for _ in range(3):
        call()
    times = []
    while len(times) < 5 or (sum(times) < 0.1 and len(times) < 25):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def fresh_worker(job: dict) -> dict:
    scene = _scene(job)
    import phong
    import reference
    from reports import program, speed

    plan = _plan(scene, job)
    out = {}
    for spp in job["ladder"]:
        seeds = iter(range(5000 + 100 * spp, 5000 + 100 * spp + 100))
        out[f"path tracer {spp} spp"] = _plain_warm_time(lambda: reference.render(scene, spp=spp, seed=next(seeds)))
    for label, variant, shading, _ in reversed(speed.local_configurations(scene, plan)):
        out[label] = _plain_warm_time(lambda: phong.render(variant, shading=shading, layers=()))
    shader = program.shader_for(scene)
    if shader is not None:  # the scene's GLSL program, drawn by OpenGL as the report draws it
        from phong import opengl

        label = program.ProgramResult(str(shader[0]), str(shader[1]), "").label
        out[label] = _plain_warm_time(lambda: opengl.render(scene, shader=shader))
    return {"times": out, "load": os.getloadavg()[0]}


def _run(kind: str, job: dict) -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", kind, json.dumps(job)], capture_output=True,
                         text=True, cwd=ROOT)
    if out.returncode != 0:
        raise RuntimeError(f"{kind} worker for {job['path']} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- the table -------------------------------------------------------------------


def _ms(t):
    return "—" if t is None else f"{t * 1e3:9.2f}"


def bench_scene(path: Path, quick: bool) -> list:
    job = {"path": str(path), "quick": quick}
    rep = _run("report", job)
    if rep["failed"]:
        print(f"\n{path.stem}: the report's speed section failed: {rep['failed']}")
        return []
    job["ladder"] = [p["params"]["spp"] for p in rep["points"] if p["kind"] == "reference"]
    fresh = _run("fresh", job)
    print(f"\n{path.stem}  (report: {rep['load']}; fresh run: load average {fresh['load']:.2f})")
    print(f"  {'configuration':32s} {'report ms':>9s} {'spread ms':>19s} {'fresh ms':>9s} {'ratio':>6s}")
    rows = []
    for p in rep["points"]:
        f = fresh["times"].get(p["label"])
        ratio = p["time_s"] / f if f else float("nan")
        bad = not (LO <= ratio <= HI)
        lo, hi = p["time_spread"]
        flag = " ⚠" if p["flagged"] else ""
        print(f"  {p['label']:32s} {_ms(p['time_s'])} {_ms(lo)} – {_ms(hi)} {_ms(f)} {ratio:6.2f}{' !' if bad else ''}{flag}")
        rows.append({"scene": path.stem, "label": p["label"], "report_s": p["time_s"], "fresh_s": f, "ratio": ratio,
                     "flagged": p["flagged"]})
        if p["cold_s"] is not None:
            print(f"  {'  its first frame, cold':32s} {_ms(p['cold_s'])}   "
                  f"({p['cold_s'] / p['time_s']:.0f}× the warm median: set-up and compilation)")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="*", help="suite scene names (default: the whole suite's TOML scenes)")
    ap.add_argument("--quick", action="store_true", help="the report's --quick plan (fewer configurations)")
    ap.add_argument("--json", type=Path, help="write the rows here too")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        kind, job = args.worker
        print(json.dumps({"report": report_worker, "fresh": fresh_worker}[kind](json.loads(job))))
        return 0
    suite = ROOT / "scenes" / "suite"
    paths = [suite / f"{n}.toml" for n in args.scenes] if args.scenes else sorted(suite.glob("*.toml"))
    missing = [p for p in paths if not p.is_file()]
    if missing:
        print(f"no such suite scene: {', '.join(p.stem for p in missing)}", file=sys.stderr)
        return 2
    print(f"report timings against a fresh warm timing of the same configuration "
          f"({'quick' if args.quick else 'full'} plan, {os.cpu_count()} cores; ratio = report / fresh, "
          f"expected {LO}–{HI}×)")
    t0 = time.perf_counter()
    rows = []
    for p in paths:
        rows += bench_scene(p, args.quick)
    ratios = [r["ratio"] for r in rows if r["fresh_s"]]
    out = [r for r in rows if not (LO <= r["ratio"] <= HI)]
    print(f"\n{len(rows)} timings in {len(paths)} scenes ({time.perf_counter() - t0:.0f} s): ratio median "
          f"{statistics.median(ratios):.2f}, range {min(ratios):.2f}–{max(ratios):.2f}; "
          f"{len(rows) - len(out)} within {LO}–{HI}×, {len(out)} outside"
          + (": " + ", ".join(f"{r['scene']}/{r['label']} {r['ratio']:.2f}{' ⚠' if r['flagged'] else ''}" for r in out)
             + f" ({sum(r['flagged'] for r in out)} of them flagged on the page: runs > 2× apart)" if out else ""))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
