"""Speed of the reference: `reference.render` against plain `mi.render` on the
exported scene, the physical BSDF against Mitsuba's built-in diffuse, and the
adaptive stop against fixed budgets (issue 4's goals).

    python benchmarks/bench_reference.py [--scenes NAME ...] [--spp 64] [--repeat 3]

Every timing runs in a fresh process (Mitsuba traces each live scene's Python
BSDFs into every kernel, and a warm kernel cache would favour whoever runs
second), warms up once with the same call, then takes the best of `--repeat`.
`reference.render` keeps the loaded Mitsuba scene while the scene is unchanged
(`reference.render.loaded`), so its repeated calls pay translation and loading
once, as a ladder, the halves or adaptive passes do. It is set side by side, in
the same run, against two plain baselines on the exported XML: `mi.load_file` +
`mi.render` on every call (the old per-call cost of reference.render), and
`mi.render` alone on a scene loaded once (the strict one: the goal's ratio); and,
in the reference's own process, `mi.render` of the very scene it keeps ("in-process":
reference.render's own overhead, with no difference of process or load between
the two sides). All include the image in NumPy.

Goals: overhead ≤ 1.05×; physical ≤ 1.2× diffuse; adaptive spp ≤ the first fixed
budget that reaches the same target error.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "scenes" / "suite"
DEFAULT_SCENES = ("two-directional-lights", "shininess-sweep", "foley-room", "transparency")
DIFFUSE_SCENE = "foley-room"


# -- workers (one per process) ---------------------------------------------------

def _best(fn, repeat):
    fn()  # warm-up: compiles the kernels this call needs
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def worker(job: dict) -> dict:
    sys.path.insert(0, str(ROOT))
    # RGB throughout: the export is RGB, and a spectral render runs in a worker process
    # of its own (benchmarks/bench_spectral.py compares the two)
    os.environ["LIGHTGAP_SPECTRAL"] = "off"
    import numpy as np

    import scenes
    import scenes.runtime

    mi = scenes.runtime.mitsuba()
    import reference
    from reference.export import export_mitsuba

    scene = scenes.load(SUITE / f"{job['scene']}.toml")
    spp, repeat = job["spp"], job["repeat"]
    pixels = scene.camera.width * scene.camera.height
    kind = job["kind"]
    if kind == "reference":
        box = {}

        def run():
            box["f"] = reference.render(scene, spp=spp, seed=1)
        t = _best(run, repeat)
        f = box["f"]
        # the same process, the very scene reference.render keeps: its own overhead alone
        import importlib

        kept = importlib.import_module("reference.render").kept()[0]
        t_kept = _best(lambda: np.asarray(mi.render(kept, spp=f.metadata["spp"], seed=1024)), repeat)
        return {"s": t, "kept_s": t_kept, "spp": f.metadata["spp"], "mode": f.metadata["integrator_mode"],
                "variant": f.metadata["variant"], "passes": f.metadata["passes"], "mean": float(f.rgb.mean())}
    if kind in ("plain", "plain-loaded"):
        tmp = Path(tempfile.mkdtemp()) / "scene.xml"
        export_mitsuba(scene, tmp)
        box = {"scene": mi.load_file(str(tmp))}

        def run():
            s = mi.load_file(str(tmp)) if kind == "plain" else box["scene"]
            box["img"] = np.asarray(mi.render(s, spp=spp, seed=1))
        t = _best(run, repeat)
        return {"s": t, "spp": spp, "mean": float(box["img"][..., :3].mean())}
    if kind in ("bsdf-physical", "bsdf-diffuse"):
        from reference.translate import make_mesh, translate

        tr = translate(scene)
        d = dict(tr.scene_dict)
        d["integrator"] = {"type": "path", "max_depth": int(tr.max_depth)}  # the same integrator for both
        if kind == "bsdf-diffuse":
            for md in tr.meshes:
                front, _ = tr.materials[md.bsdf_key]
                d[md.id] = make_mesh(md, mi.load_dict({"type": "diffuse", "reflectance": {
                    "type": "rgb", "value": list(front.diffuse)}}))
        s = mi.load_dict(d)
        box = {}

        def run():
            box["img"] = np.asarray(mi.render(s, spp=spp, seed=1))
        t = _best(run, repeat)
        return {"s": t, "spp": spp, "mean": float(box["img"][..., :3].mean())}
    if kind == "adaptive":
        target, cap = job["target"], job["cap"]
        fixed = []
        n = 4
        while n <= cap:
            f = reference.render(scene, spp=n, seed=2)
            fixed.append((n, f.metadata["relative_error"]))
            if f.metadata["relative_error"] <= target:
                break
            n *= 2
        a = reference.render(scene, spp=cap, target_error=target, seed=2)
        return {"fixed": fixed, "adaptive_spp": a.metadata["spp"], "adaptive_error": a.metadata["relative_error"],
                "adaptive_passes": a.metadata["passes"], "stopped_by": a.metadata["stopped_by"]}
    raise ValueError(kind)


def spawn(job: dict) -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", json.dumps(job)], capture_output=True,
                         text=True, cwd=ROOT)
    if out.returncode != 0:
        raise RuntimeError(f"{job}: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- the report ------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=list(DEFAULT_SCENES))
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--target", type=float, default=0.03, help="relative error for the adaptive check")
    ap.add_argument("--cap", type=int, default=2048)
    ap.add_argument("--adaptive-scenes", nargs="*", default=list(DEFAULT_SCENES[:2]))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0

    import scenes

    print(f"reference benchmark: spp {args.spp}, best of {args.repeat}, one process per timing")
    print("reference: repeated reference.render (the loaded scene kept); plain: mi.load_file + mi.render a call; "
          "loaded: mi.render of a scene loaded once")
    print(f"{'scene':28s} {'mode':6s} {'px':>6s} {'reference s':>12s} {'plain s':>9s} {'loaded s':>9s} "
          f"{'ref Msamples/s':>15s} {'ref/plain':>10s} {'ref/loaded':>11s} {'in-process':>11s}")
    ratios, ratios_plain, ratios_kept = [], [], []
    kinds = ("reference", "plain", "plain-loaded")
    for name in args.scenes:
        sc = scenes.load(SUITE / f"{name}.toml")
        px = sc.camera.width * sc.camera.height
        job = {"scene": name, "spp": args.spp, "repeat": args.repeat}
        # interleaved, best of two processes each: the machine's load drifts
        runs = [(kind, spawn({**job, "kind": kind})) for _ in range(2) for kind in kinds]
        best = {k: min((r for kk, r in runs if kk == k), key=lambda r: r["s"]) for k in kinds}
        ref, plain, loaded = best["reference"], best["plain"], best["plain-loaded"]
        ratios.append(ref["s"] / loaded["s"])
        ratios_plain.append(ref["s"] / plain["s"])
        ratios_kept.append(min(r["s"] / r["kept_s"] for kk, r in runs if kk == "reference"))
        print(f"{name:28s} {ref['mode']:6s} {px:6d} {ref['s']:12.3f} {plain['s']:9.3f} {loaded['s']:9.3f} "
              f"{px * ref['spp'] / ref['s'] / 1e6:15.2f} {ratios_plain[-1]:10.3f} {ratios[-1]:11.3f} "
              f"{ratios_kept[-1]:11.3f}")
    if ratios:
        print(f"variant {ref['variant']}; overhead of a repeated reference.render: max {max(ratios):.3f}× a plain "
              f"mi.render of the exported scene loaded once (goal ≤ 1.05×), max {max(ratios_plain):.3f}× load + "
              f"render; in-process (mi.render of the scene reference.render keeps, same process) max "
              f"{max(ratios_kept):.3f}×")

    job = {"scene": DIFFUSE_SCENE, "spp": args.spp, "repeat": args.repeat}
    phys = spawn({**job, "kind": "bsdf-physical"})
    diff = spawn({**job, "kind": "bsdf-diffuse"})
    print(f"\nBSDF on {DIFFUSE_SCENE} (all diffuse, Mitsuba's path integrator for both): "
          f"physical {phys['s']:.3f} s, built-in diffuse {diff['s']:.3f} s, "
          f"ratio {phys['s'] / diff['s']:.3f}× (goal ≤ 1.2×); means {phys['mean']:.5f} / {diff['mean']:.5f}")

    print(f"\nadaptive stop at relative error {args.target} (cap {args.cap} spp):")
    for name in args.adaptive_scenes:
        a = spawn({"scene": name, "spp": args.spp, "repeat": 1, "kind": "adaptive",
                   "target": args.target, "cap": args.cap})
        reached = [n for n, e in a["fixed"] if e <= args.target]
        first = reached[0] if reached else None
        trail = ", ".join(f"{n}:{e:.4f}" for n, e in a["fixed"])
        verdict = "—" if first is None else ("ok" if a["adaptive_spp"] <= first else "MORE")
        print(f"  {name:28s} adaptive {a['adaptive_spp']:5d} spp (ε {a['adaptive_error']}, {a['adaptive_passes']} "
              f"passes, {a['stopped_by']}); first fixed budget reaching it: {first} [{trail}] {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
