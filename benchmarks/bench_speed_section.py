"""The report's speed–accuracy section, per scene, as it is now against the full
ladder it replaced, side by side in one process, and the section served from this
machine's stored timings.

    python benchmarks/bench_speed_section.py [SCENE ...] [--quick]

For each scene (default: foley-room, teapot-shadow, stress-shadow-acne) the
reference is rendered once, then the section is timed by wall clock three ways,
in turns (ladder stopped, full ladder, ladder stopped again) so that a burst of
other work lands on both:

- **stopped**: `reports.speed.sweep` as the report runs it, the ladder stopping at
  the first count from `LADDER_MIN_SPP` that reaches the best local configuration;
- **full**: the same with that stop off (the ladder up to the plan's `ladder_max`
  or the noise floor, as before);
- **stored**: the section read back from the speed cache (a second report).

Printed per scene: seconds each way, the ratio, the ladder's sample counts, and
whether both headlines name the same sample count as reaching the best local
configuration. The speed cache lives in a temporary folder (`LIGHTGAP_CACHE`).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=["foley-room", "teapot-shadow", "stress-shadow-acne"])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    os.environ["LIGHTGAP_CACHE"] = tempfile.mkdtemp(prefix="lightgap-bench-speed-")
    os.environ.pop("LIGHTGAP_NO_CACHE", None)
    os.environ.pop("LIGHTGAP_RETIME", None)

    import numpy as np

    import scenes
    from reports import analysis, speed
    from reports import metrics as M
    from reports.masks import measure

    print(f"load average at the start: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    print(f"{'scene':28} {'stopped s':>9} {'full s':>8} {'ratio':>6} {'stored s':>8}  ladder stopped / full; same reach")
    for name in args.scenes:
        scene = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == name))
        plan = analysis.Plan.make(scene, quick=args.quick)
        R = analysis.Renderers.default()
        ha = R.reference(scene, spp=plan.ref_spp // 2, seed=0)
        hb = R.reference(scene, spp=plan.ref_spp // 2, seed=1)
        ref = 0.5 * (ha.rgb.astype(np.float64) + hb.rgb.astype(np.float64))
        ex = M.flip_exposures(ref)
        floor = float(measure(ha.rgb, ref, ex)[analysis.ERROR])

        def run(stop: bool, stored: bool = False):
            saved, saved_env = speed.LADDER_MIN_SPP, os.environ.get("LIGHTGAP_RETIME")
            speed.LADDER_MIN_SPP = speed.LADDER_MIN_SPP if stop else 1 << 30
            if not stored:
                os.environ["LIGHTGAP_RETIME"] = "1"  # timed, never read back
            try:
                t0 = time.perf_counter()
                pts, summary, ctx = speed.sweep(scene, plan, R, lambda rgb: measure(rgb, ref, ex)[analysis.ERROR],
                                                flip=lambda rgb: measure(rgb, ref, ex, ("flip",))["flip"],
                                                floor=floor, reference=ref if stop else None)
                return time.perf_counter() - t0, pts, summary
            finally:
                speed.LADDER_MIN_SPP = saved
                os.environ.pop("LIGHTGAP_RETIME", None)
                if saved_env is not None:
                    os.environ["LIGHTGAP_RETIME"] = saved_env

        t_a, p_a, s_a = run(True)
        t_full, p_full, s_full = run(False)
        t_b, _, _ = run(True)
        t_stored, _, s_stored = run(True, stored=True)
        assert "reused from the cache" in s_stored, s_stored
        t_stop = min(t_a, t_b)

        def ladder(pts):
            return ",".join(str(p.params["spp"]) for p in pts if p.kind == "reference")

        def reach(s):  # the sample count the headline names first (where it reaches, or the last one)
            m = re.search(r"(\d+) spp", s)
            return m.group(1) if m else "?"

        same = "yes" if reach(s_a) == reach(s_full) else f"NO ({reach(s_a)} / {reach(s_full)})"
        print(f"{name:28} {t_stop:9.1f} {t_full:8.1f} {t_stop / t_full:5.2f}× {t_stored:8.3f}  "
              f"{ladder(p_a)} / {ladder(p_full)}; {same}")
        sys.stdout.flush()
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (1 min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
