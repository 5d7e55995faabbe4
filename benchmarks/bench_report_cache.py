"""`lightgap report` twice: the first run with an empty reference cache, the second
hitting it (issue 9's goal: a fresh clone's report ≤ 10 minutes on a 2-core
machine, a second run ≤ 2).

    python benchmarks/bench_report_cache.py [SCENE ...] [--jobs N] [--quick] [--time-budget S]

Both runs are the real command line in fresh processes, side by side in one run,
into the same output folder under out/ and with one cache folder of their own
(`LIGHTGAP_CACHE` set to a new temporary folder, so the first run is cold however
warm the user's cache is). Printed: each run's wall time, the ratio, the number
of scenes, how many of the second run's references came from the cache (read
from the scenes' results.json), and each run's analysis stages summed over the
scenes (from the pages' "Stages:" lines: reference, chain, speed, sweeps …). Without SCENE arguments: the built-in suite, as
`make report` renders it. The set-up of a fresh clone (`make setup`: the virtual
environment, libLLVM) is not timed here.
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
GOAL_FIRST_S, GOAL_SECOND_S = 600.0, 120.0


def _run(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    took = time.perf_counter() - t0
    if done.returncode not in (0, 1):  # 1: some scene failed, which the report records
        sys.exit(f"{' '.join(cmd)} exited with {done.returncode}:\n{done.stderr[-2000:]}")
    if done.stdout.strip():
        print(done.stdout.strip().splitlines()[-1])
    else:
        print(f"(no report line; exit status {done.returncode}; stderr ends:)\n{done.stderr[-1500:]}")
    return took


def _cached(out: Path) -> tuple[int, int]:
    hits = total = 0
    for f in sorted(out.glob("*/results.json")):
        rec = json.loads(f.read_text(encoding="utf-8"))
        if rec.get("reference"):
            total += 1
            hits += bool(rec["reference"].get("cached"))
    return hits, total


def _stages(out: Path) -> dict:
    """Seconds per analysis stage, summed over the scenes' pages ("Stages: reference 7.27 s,
    local 67.6 ms, …"), largest first."""
    import re

    total: dict[str, float] = {}
    for page in sorted(out.glob("*/index.html")):
        m = re.search(r"Stages: ([^<]*)\.", page.read_text(encoding="utf-8"))
        for name, value, unit in re.findall(r"([\w–-]+) ([\d.]+) (ms|s)\b", m.group(1) if m else ""):
            total[name] = total.get(name, 0.0) + float(value) * (1e-3 if unit == "ms" else 1.0)
    return dict(sorted(total.items(), key=lambda kv: -kv[1]))


def _say_stages(which: str, stages: dict) -> None:
    print(f"{which}: stages summed over the scenes: " + ", ".join(f"{k} {v:.1f} s" for k, v in stages.items()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--time-budget", type=float, default=None)
    ap.add_argument("-o", "--output", default=str(ROOT / "out" / "bench-report-cache"))
    args = ap.parse_args()

    cmd = [str(Path(sys.executable).with_name("lightgap")), "report", *args.scenes, "-o", args.output]
    if args.jobs:
        cmd += ["--jobs", str(args.jobs)]
    if args.quick:
        cmd.append("--quick")
    if args.time_budget is not None:
        cmd += ["--time-budget", str(args.time_budget)]
    with tempfile.TemporaryDirectory(prefix="lightgap-bench-cache-") as cache:
        env = dict(os.environ, LIGHTGAP_CACHE=cache)
        env.pop("LIGHTGAP_NO_CACHE", None)
        first = _run(cmd, env)
        stages_first = _stages(Path(args.output))
        second = _run(cmd, env)
        stages_second = _stages(Path(args.output))
    hits, total = _cached(Path(args.output))
    print(f"first run (empty cache)  {first:8.1f} s   goal ≤ {GOAL_FIRST_S:.0f} s   "
          f"{'met' if first <= GOAL_FIRST_S else 'NOT met'}")
    print(f"second run (cache warm)  {second:8.1f} s   goal ≤ {GOAL_SECOND_S:.0f} s   "
          f"{'met' if second <= GOAL_SECOND_S else 'NOT met'}")
    print(f"second / first           {second / first:8.2f}×   references from the cache in the second run: "
          f"{hits} of {total} scenes")
    _say_stages("first run", stages_first)
    _say_stages("second run", stages_second)
    load = os.getloadavg()
    print(f"load average while it ran: {load[0]:.2f} (1 min), {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
