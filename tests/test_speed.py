"""The speed axis (reports/speed.py, reports/timing.py, the speed chart): the
headline's wording rules, the timing protocol (every configuration warmed before it
is timed, the median of ≥ 3 warm runs, spread, flag, cold first frame) and the
chart's ticks and legend. The analysis runs real renders through counting
wrappers passed in by the `Renderers` hook, on a clock that the wrappers move."""

import itertools
import json
import math
import os

import pytest

from reports import speed, timing
from reports.speed import Point, headline


# -- the headline ---------------------------------------------------------------


def _local(label, t, err, flip=math.nan, **kw):
    return Point("local", label, t, err, flip=flip, params={"shading": "phong", "tessellation": 1.0}, **kw)


def _ladder(rows):
    """rows: (spp, time_s, error, flip)."""
    return [Point("reference", f"path tracer {n} spp", t, e, flip=f, params={"spp": n}) for n, t, e, f in rows]


BEST = _local("per-pixel", 0.0019, 0.1026, flip=0.080)
WORSE = _local("flat", 0.0012, 0.2100)


def test_reaches_says_where_and_the_time_ratio():
    ladder = _ladder([(1, 0.020, 0.30, 0.30), (2, 0.031, 0.16, 0.15), (4, 0.057, 0.10, 0.075), (8, 0.1, 0.07, 0.05)])
    text = headline([WORSE, BEST] + ladder, ladder_max=8)
    assert text.startswith("the path tracer reaches the best local error (per-pixel, RMSE 0.1026 in 1.9 ms) "
                           "at 4 spp in 57 ms — 30× the time")
    assert "judged on RMSE and FLIP" in text
    assert "dominates" not in text and "already" not in text


def test_reaching_the_error_before_the_flip_is_said():
    """A noisy image of the right RMSE does not count: reaching waits for FLIP too,
    and the sentence says where the RMSE alone got there."""
    ladder = _ladder([(1, 0.02, 0.095, 0.30), (2, 0.03, 0.08, 0.12), (4, 0.05, 0.06, 0.07)])
    text = headline([BEST] + ladder, ladder_max=4)
    assert "reaches the best local error (per-pixel, RMSE 0.1026 in 1.9 ms) at 4 spp in 50 ms" in text
    assert "on RMSE alone already at 1 spp, where its FLIP is 0.300" in text


def test_never_equal_on_flip():
    ladder = _ladder([(1, 0.02, 0.09, 0.30), (2, 0.03, 0.08, 0.20), (4, 0.05, 0.07, 0.10)])
    text = headline([BEST] + ladder, ladder_max=4)
    assert "reaches the best local error" not in text
    assert text.startswith("the path tracer's RMSE reaches the best local configuration's (per-pixel, RMSE 0.1026 "
                           "in 1.9 ms) at 1 spp in 20 ms, but within 4 spp its image is never as close on FLIP "
                           "(at best 0.100 at 4 spp, against 0.080): noisier, not equal")


def test_does_not_reach_within_the_ladder_and_the_local_model_dominates():
    ladder = _ladder([(1, 0.02, 0.50, 0.3), (2, 0.03, 0.35, 0.2), (4, 0.05, 0.25, 0.1)])
    text = headline([BEST] + ladder, ladder_max=4)
    assert text.startswith("within 4 spp the path tracer does not reach the best local error (per-pixel, RMSE "
                           "0.1026 in 1.9 ms): at 4 spp, RMSE 0.2500 in 50 ms — 26× the time")
    assert "the best local configuration dominates every path-tracer point" in text
    # slower than one path-tracer point: better on one axis only, no "dominates"
    slow = _local("per-pixel", 0.030, 0.1026, flip=0.08)
    assert "dominates" not in headline([slow] + ladder, ladder_max=4)


def test_dominates_only_when_better_on_both_axes():
    fast = _ladder([(1, 0.0010, 0.09, 0.07)])
    assert headline([BEST] + fast, ladder_max=1).startswith(
        "the path tracer at 1 spp dominates the best local configuration (per-pixel, RMSE 0.1026 in 1.9 ms): "
        "a lower RMSE (0.0900, FLIP 0.070 against 0.080) in less time (1.0 ms)")
    slower = _ladder([(1, 0.0030, 0.09, 0.07)])
    text = headline([BEST] + slower, ladder_max=1)
    assert "dominates" not in text and "reaches the best local error" in text and "1.6× the time" in text
    # faster and lower RMSE, but a worse FLIP: not reached, let alone dominated
    noisy = _ladder([(1, 0.0010, 0.09, 0.30)])
    text = headline([BEST] + noisy, ladder_max=1)
    assert "dominates" not in text and "never as close on FLIP" in text


def test_without_flip_it_says_it_judged_on_the_error_only():
    ladder = _ladder([(1, 0.02, 0.09, math.nan)])
    text = headline([_local("per-pixel", 0.0019, 0.1026)] + ladder, ladder_max=1)
    assert "reaches the best local error" in text and "judged on RMSE only (no FLIP)" in text


def test_a_ladder_stopped_by_the_noise_floor_and_busy_timings_are_said():
    ladder = _ladder([(1, 0.02, 0.30, 0.3), (2, 0.03, 0.12, 0.2)])
    ladder[1].flagged = True
    text = headline([BEST] + ladder, ladder_max=32, floor=0.12)
    assert "within 2 spp (the ladder stopped at the reference's noise floor)" in text
    assert "below the reference's noise floor (0.1200): unresolved" in text
    assert "spread more than 2× (a busy machine)" in text
    assert headline([], ladder_max=4) == ""


# -- the timing protocol ----------------------------------------------------------------


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock(monkeypatch):
    c = FakeClock()
    monkeypatch.setattr(timing, "clock", c)
    return c


def test_a_configuration_is_warmed_until_its_times_stop_falling(clock):
    costs = iter([1.0, 0.3, 0.04, 0.04, 0.05, 0.04, 0.04])  # set-up, a second-call build, then warm
    calls = []

    def call(k):
        calls.append(k)
        clock.now += next(costs)
        return k

    t, outs = timing.time_config(call, cold=True)
    # 1.0 → 0.3 → 0.04 still falls; the fourth (0.04) is no faster: warm, and timed from the fifth
    assert t.warmups == 4 and t.cold_s == 1.0
    assert t.runs_s == pytest.approx((0.05, 0.04, 0.04)) and outs == [4, 5, 6] and calls == list(range(7))
    assert t.median_s == pytest.approx(0.04) and t.spread == pytest.approx((0.04, 0.05)) and not t.flagged


def test_runs_that_spread_widely_get_more_before_their_median_is_taken(clock):
    """A frame whose time jumps between two levels (40 and 80 ms: three runs give
    either as the median) is timed UNSETTLED_RUNS times; a steady one three times."""
    for costs, runs in (([0.04, 0.08, 0.04, 0.08], timing.UNSETTLED_RUNS), ([0.05, 0.045, 0.05], timing.WARM_RUNS)):
        cycle = itertools.cycle(costs)

        def call(k):
            clock.now += 0.3 if k < 2 else next(cycle)  # (two warm-up calls: the first pays a set-up)

        t, _ = timing.time_config(call)
        assert len(t.runs_s) == runs, costs
    assert timing.WARM_RUNS < timing.UNSETTLED_RUNS <= timing.MAX_RUNS


def test_fast_configurations_get_more_runs_and_a_wide_spread_is_flagged(clock):
    costs = itertools.cycle([0.004, 0.009])

    def call(k):
        clock.now += next(costs)

    t, _ = timing.time_config(call)
    assert 3 < len(t.runs_s) <= timing.MAX_RUNS and sum(t.runs_s) >= timing.MIN_TOTAL_S
    assert t.ratio == pytest.approx(0.009 / 0.004) and t.flagged
    with pytest.raises(ValueError, match="at least 3 warm runs"):
        timing.time_config(call, runs=2)
    with pytest.raises(ValueError, match="warmed before it is timed"):
        timing.time_config(call, warmups=0)


def test_several_configurations_are_each_warmed_then_timed_in_turns(clock):
    """All warmed first, each on its own; then the timed runs alternate, so a burst of
    other work lands on every configuration, each timed run after an untimed call of its
    own (the switch from the other paid there); the garbage collector is off while timing."""
    import gc

    log = []

    def make(name, first):
        def call(k):
            log.append((name, k, gc.isenabled()))
            clock.now += first if k == 0 else 0.04
            return name
        return call

    (ta, oa), (tb, ob) = timing.time_configs([make("a", 1.0), make("b", 0.02)], keep="last")
    turns = [("a", 3), ("a", 4), ("b", 2), ("b", 3), ("a", 5), ("a", 6), ("b", 4), ("b", 5), ("a", 7), ("a", 8),
             ("b", 6), ("b", 7)]  # (each pair: an untimed call, then the timed one)
    assert [(n, k) for n, k, _ in log] == [("a", 0), ("a", 1), ("a", 2), ("b", 0), ("b", 1)] + turns
    assert all(on for _, k, on in log[:5]) and not any(on for _, _, on in log[5:]) and gc.isenabled()
    assert ta.warmups == 3 and tb.warmups == 2 and oa == ["a"] and ob == ["b"]
    assert ta.runs_s == pytest.approx((0.04,) * 3) and tb.runs_s == pytest.approx((0.04,) * 3)


def test_the_load_average_is_said():
    assert timing.describe_load((2.5, 1.0, 0.5), cores=2) == (
        "load average 2.50 (1 min), 1.00 (5 min) on 2 cores: more than its 2 cores, so other work ran beside the timing")
    assert "unknown" in timing.describe_load(None)
    assert timing.load_average() is None or len(timing.load_average()) == 3


# -- the analysis: every configuration warmed before it is timed ----------------------


# a suite scene with built-in shapes and a shadow map, made small: tessellation and
# shadow-map variants both
SCENE = "stress-shadow-acne"

SETUP_S, WARM_S = 1.0, 0.04  # what the wrappers charge a configuration's first call, and every later one


@pytest.fixture(scope="module")
def counted():
    """The speed section of a real analysis (real phong and Mitsuba renders), through
    wrappers that charge SETUP_S to a configuration's first call (its set-up) and
    WARM_S to every later one, on the protocol's clock; and the calls they saw."""
    import phong
    import reference
    import scenes
    from reports import analysis

    from scenes.model import replace

    scene = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == SCENE))
    scene = scene.replace(camera=replace(scene.camera, resolution=(48, 32)))
    fake = FakeClock()
    seen: dict = {}
    keep = []  # the scenes seen, so that no id is reused while the test runs
    log = []

    def charge(key):
        keep.append(key[0])
        fake.now += WARM_S if key in seen else SETUP_S
        seen[key] = seen.get(key, 0) + 1
        log.append(key)

    def local(s, **kw):
        charge((id(s), "local", kw.get("shading"), kw.get("shadows")))
        what = ("layers", kw.get("layers", "all"))  # (not a configuration: no charge)
        seen[what] = seen.get(what, 0) + 1
        return phong.render(s, **kw)

    def ref(s, **kw):
        charge((id(s), "reference", kw.get("spp"), kw.get("bsdf"), kw.get("max_depth")))
        return reference.render(s, **kw)

    saved, no_cache = timing.clock, os.environ.get("LIGHTGAP_NO_CACHE")
    timing.clock = fake
    os.environ["LIGHTGAP_NO_CACHE"] = "1"  # timed here, on the fake clock: never stored (reports.speedcache)
    try:
        a = analysis.analyze(scene, analysis.Plan.make(scene, spp=16), sections=("speed",),
                             renderers=analysis.Renderers(local, ref))
    finally:
        timing.clock = saved
        os.environ.pop("LIGHTGAP_NO_CACHE")
        if no_cache is not None:
            os.environ["LIGHTGAP_NO_CACHE"] = no_cache
    return scene, a, seen, log


def test_every_configuration_is_warmed_before_it_is_timed(counted):
    scene, a, seen, log = counted
    assert not [n for n in a.notes if "failed" in n], a.notes
    local = [p for p in a.speed if p.kind == "local"]
    ladder = [p for p in a.speed if p.kind == "reference"]
    # 3 tessellations × (3 shadings at the scene's map size + per-pixel at ¼ of it); spp 1, 2, 4
    assert len(local) == 12 and [p.params["spp"] for p in ladder] == [1, 2, 4]
    assert {p.params["shadow_map"] for p in local} == {scene.render.shadow_map_size // 4, scene.render.shadow_map_size}
    for p in a.speed:  # no timed run paid a set-up: each was preceded by its configuration's warm-up
        assert p.time_s == pytest.approx(WARM_S) and p.time_spread == pytest.approx((WARM_S, WARM_S)), p.label
        assert not p.flagged
    # each variant scene is its own configuration, warmed on its own (the tessellation and
    # shadow-map variants are new scene objects: id(s) differs). Each configuration: a first
    # call (SETUP_S), a second 50× faster, so a third warm-up (no faster: warm), then 3 runs,
    # the local ones (timed in turns) each after an untimed call of its own
    calls, local_calls = 3 + timing.WARM_RUNS, 3 + 2 * timing.WARM_RUNS
    variants = {k for k in seen if k[1] == "local" and k[0] != id(scene)}
    assert len(variants) == 12 - 3  # 12 local configurations, 3 of them on the scene itself
    assert all(seen[k] == local_calls for k in variants)
    assert all(seen[(id(scene), "local", sh, None)] == local_calls for sh in ("flat", "smooth", "phong"))
    # the ladder: the same loaded scene, one configuration per sample count
    assert all(seen[(id(scene), "reference", n, None, None)] == calls for n in (1, 2, 4))
    # a local point times the image alone, as a real-time renderer makes it: every call of
    # the 12 configurations asks for no layers (the report's own renders ask for them all)
    assert seen[("layers", ())] == 12 * local_calls and seen[("layers", "all")] >= 1


def test_the_scene_own_configuration_carries_its_cold_first_frame(counted):
    scene, a, _, _ = counted
    own = [p for p in a.speed if p.cold_s is not None]
    assert [(p.params["shading"], p.params["tessellation"], p.params["shadow_map"]) for p in own] == \
        [(scene.render.shading, 1.0, scene.render.shadow_map_size)]
    assert own[0].cold_s == a.timings["local"] > 0  # the analysis' first local frame, on the real clock
    assert a.speed_load["load_text"].startswith("load average") and "warmed by" in a.speed_load["protocol"]
    assert "judged on RMSE and FLIP" in a.speed_summary
    assert sum(math.isfinite(p.flip) for p in a.speed if p.kind == "local") == 1
    assert all(math.isfinite(p.flip) for p in a.speed if p.kind == "reference")


def test_the_ladder_is_rendered_never_read_from_the_reference_cache(tmp_path, monkeypatch):
    """Through the reference cache a second report would time disk reads: the ladder
    uses `Renderers.timed_reference` (the default's is reference.render), and a cached
    frame among its timed ones is refused, not timed."""
    import numpy as np

    import phong
    import reference
    import scenes
    from reference import cache
    from reports import analysis
    from scenes.model import replace

    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LIGHTGAP_NO_CACHE", raising=False)
    scene = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == SCENE))
    scene = scene.replace(camera=replace(scene.camera, resolution=(24, 16)))
    plan = analysis.Plan.make(scene, quick=True, spp=4)
    assert plan.ladder_max == 2

    def sweep(R):
        return speed.sweep(scene, plan, R, lambda rgb: float(np.mean(rgb)), floor=0.0)

    through_cache = analysis.Renderers(phong.render, cache.render)
    sweep(through_cache)  # the first time every seed is a miss: rendered, and stored
    with pytest.raises(ValueError, match="came from the reference cache"):
        sweep(through_cache)
    points, _, _ = sweep(analysis.Renderers(phong.render, cache.render, timed_reference=reference.render))
    assert [p.params["spp"] for p in points if p.kind == "reference"] == [1, 2]
    assert analysis.Renderers.default().timed_reference is reference.render


def test_a_scene_whose_objects_choose_their_shading_has_that_configuration_too():
    """So its first frame (cold) has a point: shading None, the scene object itself."""
    import scenes
    from reports.analysis import Plan

    scene = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == "shading-modes"))
    assert any(o.shading for o in scene.objects)
    configs = speed.local_configurations(scene, Plan.make(scene))
    label, variant, shading, params = configs[0]
    assert (label, shading, params["tessellation"]) == ("as the scene shades it", None, 1.0) and variant is scene
    assert [c[2] for c in configs[1:]].count(None) == 0 and len(configs) == 1 + 3 * 3
    assert len({id(c[1]) for c in configs}) == 3  # one scene object per tessellation factor, shared by its shadings


def test_a_point_is_flagged_from_its_spread_however_it_was_made():
    assert _local("a", 0.01, 0.1, time_spread=(0.004, 0.0081)).flagged
    assert not _local("a", 0.01, 0.1, time_spread=(0.004, 0.008)).flagged
    assert not _local("a", 0.01, 0.1).flagged  # no spread given: the median alone


def test_points_write_the_results_fields(counted):
    _, a, _, _ = counted
    rows = json.loads(json.dumps([p.to_json() for p in a.speed], allow_nan=False))
    assert set(rows[0]) == {"label", "kind", "time_s", "time_spread", "error", "pareto", "params", "cold_s", "flagged"}
    assert all(set(r["params"]) == {"shading", "tessellation", "shadow_map", "spp"} for r in rows)
    assert {r["kind"] for r in rows} == {"local", "reference"} and any(r["pareto"] for r in rows)
    assert all(r["time_spread"][0] <= r["time_s"] <= r["time_spread"][1] for r in rows)


# -- the chart ------------------------------------------------------------------


def _overlaps(boxes):
    return [(a, b) for a, b in itertools.combinations(boxes, 2) if a.overlaps(b)]


@pytest.mark.parametrize("t_scale, errors", [(1.0, (0.045, 0.040, 0.035, 0.048)),  # 3×10⁻²4×10⁻² before
                                             (1.0, (0.2, 0.1, 0.1026, 0.5)), (300.0, (0.0331, 0.0334, 0.0333, 0.034))])
def test_chart_ticks_are_readable_and_the_legend_is_clear_of_the_data(tmp_path, t_scale, errors, monkeypatch):
    import matplotlib.pyplot as plt

    from reports import charts

    pts = [_local(sh, t * t_scale, e, time_spread=(t * t_scale * 0.9, t * t_scale * 1.3), flagged=i == 1)
           for i, (sh, t, e) in enumerate(zip(("a", "b", "c"), (0.0012, 0.0015, 0.0019), errors))]
    pts[0].params["shading"], pts[1].params["shading"] = "flat", "smooth"
    pts[2].cold_s = 0.4 * t_scale
    pts += _ladder([(n, 0.02 * t_scale * (1 + n / 4), errors[3] / math.sqrt(n), 0.1) for n in (1, 2, 4, 8, 16, 32)])
    speed.pareto(pts)
    figs = []
    monkeypatch.setattr(charts, "_save", lambda fig, path: figs.append(fig) or path)
    charts.speed_accuracy(pts, tmp_path / "speed.png", floor=0.008)
    fig = figs[0]
    ax = fig.axes[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for axis in (ax.xaxis, ax.yaxis):
        labels = [t for t in axis.get_majorticklabels() if t.get_text() and t.get_visible()]
        lo, hi = sorted(axis.get_view_interval())
        shown = [t for t in labels if lo <= t.get_position()[axis is ax.yaxis] <= hi]
        assert len(shown) >= 2, [t.get_text() for t in labels]
        assert not _overlaps([t.get_window_extent(r) for t in shown]), [t.get_text() for t in shown]
        assert not any("10^" in t.get_text() or "times" in t.get_text() for t in shown)
        assert not any(t.get_text() for t in axis.get_minorticklabels())
    legend = ax.get_legend()
    assert not legend.get_window_extent(r).overlaps(ax.get_window_extent(r))
    labels = [t.get_text() for t in legend.get_texts()]
    assert "first frame, cold (set-up included)" in labels and "runs spread > 2× (busy)" in labels
    plt.close(fig)


# -- the ladder's stop and this machine's stored timings (reports.speedcache) ----------


def _small(resolution=(24, 16)):
    import scenes
    from scenes.model import replace

    scene = scenes.load(next(p for p in scenes.builtin_scenes() if p.stem == SCENE))
    return scene.replace(camera=replace(scene.camera, resolution=resolution))


def test_the_ladder_stops_at_the_first_count_from_4_spp_that_reaches_the_best_local_one():
    """stress-shadow-acne's local images carry acne: the path tracer beats them on RMSE
    and FLIP from 1 spp, so the ladder goes on to 4 spp (the chart shows the error
    falling) and stops there, short of the plan's 8."""
    import numpy as np

    import phong
    import reference
    from reports import analysis
    from reports import metrics as M
    from reports.masks import measure

    scene = _small((48, 32))
    plan = analysis.Plan.make(scene, quick=True, spp=64)
    assert plan.ladder_max == 8
    ref = reference.render(scene, spp=64, seed=7).rgb.astype(np.float64)
    ex = M.flip_exposures(ref)
    points, summary, context = speed.sweep(
        scene, plan, analysis.Renderers(phong.render, reference.render),
        lambda rgb: measure(rgb, ref, ex)["rmse"], flip=lambda rgb: measure(rgb, ref, ex, ("flip",))["flip"])
    best = min((p for p in points if p.kind == "local"), key=lambda p: p.error)
    ladder = [p for p in points if p.kind == "reference"]
    assert ladder[0].error < best.error and ladder[0].flip < best.flip  # reached at 1 spp already …
    assert [p.params["spp"] for p in ladder] == [1, 2, 4] and context["ladder_stop"] == "reached"  # … on to 4
    assert "at 1 spp" in summary and "judged on RMSE and FLIP" in summary


class _Counting:
    """phong.render and reference.render, counted (real renders)."""

    def __init__(self):
        self.calls = 0

    def renderers(self):
        import phong
        import reference
        from reports import analysis

        def local(s, **kw):
            self.calls += 1
            return phong.render(s, **kw)

        def ref(s, **kw):
            self.calls += 1
            return reference.render(s, **kw)

        return analysis.Renderers(local, ref)


@pytest.fixture()
def cached_sweep(tmp_path, monkeypatch):
    """speed.sweep of a small scene with `reference=` given (so through the speed
    cache, in a fresh cache folder): call(scene=…, ref=…) → (points, summary, context,
    render calls)."""
    import numpy as np

    from reports import analysis

    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    for var in ("LIGHTGAP_NO_CACHE", "LIGHTGAP_RETIME"):
        monkeypatch.delenv(var, raising=False)
    base = _small()
    plan = analysis.Plan.make(base, quick=True, spp=4)
    ref0 = np.full((16, 24, 3), 0.25)

    def call(scene=None, ref=None):
        c = _Counting()
        ref = ref0 if ref is None else ref
        pts, summary, context = speed.sweep(scene or base, plan, c.renderers(),
                                            lambda rgb: float(np.sqrt(np.mean((rgb - ref) ** 2))), floor=0.0,
                                            reference=ref)
        return pts, summary, context, c.calls

    call.base, call.ref = base, ref0
    return call


def test_a_second_sweep_reuses_the_stored_timings_and_says_so(cached_sweep):
    from reports import speedcache

    p1, s1, c1, n1 = cached_sweep()
    assert n1 > 0 and "reused" not in c1 and "cache" not in s1
    p2, s2, c2, n2 = cached_sweep()
    assert n2 == 0  # nothing rendered, nothing timed
    assert [(p.label, p.time_s, p.time_spread, p.error, p.cold_s, p.flagged) for p in p2] == \
        [(p.label, p.time_s, p.time_spread, p.error, p.cold_s, p.flagged) for p in p1]
    assert s2.startswith(s1) and s2.endswith(
        f"timed on {c2['reused']['timed_on']} on this machine; reused from the cache — run with --retime to measure again")
    assert c2["load_text"] == c1["load_text"] and c2["protocol"] == c1["protocol"]
    assert speedcache.reused_note(c1) == ""
    # the description, the name and the path are not part of the key
    _, _, c3, n3 = cached_sweep(scene=cached_sweep.base.replace(description="another", name="other"))
    assert n3 == 0 and c3["reused"]


@pytest.mark.parametrize("change", ["code", "machine", "reference", "scene", "retime"])
def test_stored_timings_are_timed_again_when_what_made_them_changed(cached_sweep, monkeypatch, change):
    import numpy as np

    from reports import speedcache
    from scenes.model import replace

    p1, _, _, _ = cached_sweep()
    kw = {}
    if change == "code":
        monkeypatch.setattr(speedcache, "code_version", lambda v=speedcache.code_version(): v + "+1")
    elif change == "machine":
        monkeypatch.setattr(speedcache, "machine", lambda m=speedcache.machine(): dict(m, cpu="another CPU"))
    elif change == "reference":
        kw["ref"] = np.full((16, 24, 3), 0.5)
    elif change == "scene":
        s = cached_sweep.base
        kw["scene"] = s.replace(render=replace(s.render, shadow_map_size=s.render.shadow_map_size * 2))
    else:
        monkeypatch.setenv("LIGHTGAP_RETIME", "1")
    p2, s2, c2, n2 = cached_sweep(**kw)
    assert n2 > 0 and "reused" not in c2 and "reused from the cache" not in s2
    if change == "retime":  # timed again, and the new timings replace the stored ones
        monkeypatch.delenv("LIGHTGAP_RETIME")
        p3, _, c3, n3 = cached_sweep()
        assert n3 == 0 and c3["reused"] and [p.time_s for p in p3] == [p.time_s for p in p2]


def test_no_cache_neither_reads_nor_writes_stored_timings_and_a_bad_entry_is_timed_again(cached_sweep, monkeypatch,
                                                                                         tmp_path):
    monkeypatch.setenv("LIGHTGAP_NO_CACHE", "1")
    cached_sweep()
    assert not (tmp_path / "cache" / "speed").exists()
    monkeypatch.delenv("LIGHTGAP_NO_CACHE")
    cached_sweep()
    (entry,) = (tmp_path / "cache" / "speed").glob("*.json")
    entry.write_text(entry.read_text(encoding="utf-8").replace('"time_s": ', '"time_s": 1', 1), encoding="utf-8")
    with pytest.warns(UserWarning, match=r"speed cache: entry .* cannot be used .*checksum.*timing again"):
        _, _, c, n = cached_sweep()
    assert n > 0 and "reused" not in c
    _, _, c, n = cached_sweep()
    assert n == 0 and c["reused"]  # replaced by a good one


def test_the_page_says_reused_timings_were_reused(tmp_path, monkeypatch):
    """Two analyses of one scene: the second page says when its times were measured,
    that they came from the cache, and how to measure again."""
    from reports import analysis, html

    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    for var in ("LIGHTGAP_NO_CACHE", "LIGHTGAP_RETIME"):
        monkeypatch.delenv(var, raising=False)
    scene = _small()
    plan = analysis.Plan.make(scene, quick=True, spp=4)
    pages = []
    for k in (0, 1):
        a = analysis.analyze(scene, plan, sections=("speed",))
        html.write_scene(a, tmp_path / f"page{k}")
        pages.append(" ".join((tmp_path / f"page{k}" / "index.html").read_text(encoding="utf-8").split()))
    assert "reused from the cache" not in pages[0]
    assert a.speed_load["reused"]
    when = a.speed_load["reused"]["timed_on"]
    assert f"These times were measured on {when} on this machine and reused from the cache</b>" in pages[1]
    assert "<code>--retime</code> to measure again" in pages[1]
    assert f"timed on {when} on this machine; reused from the cache" in pages[1]  # in the headline too


def test_lightgap_cache_lists_and_clears_the_stored_timings(cached_sweep, capsys, tmp_path):
    from reports import cli, speedcache

    cached_sweep()
    assert len(speedcache.entries()) == 1
    assert cli.main(["cache"]) == 0
    assert "stored speed timings (this machine's; --retime measures again): 1 entry" in capsys.readouterr().out
    assert cli.main(["cache", "clear"]) == 0
    assert "stored speed timings: removed 1 entry" in capsys.readouterr().out
    assert speedcache.entries() == [] and not list((tmp_path / "cache" / "speed").iterdir())
    _, _, c, n = cached_sweep()
    assert n > 0 and "reused" not in c


def test_compare_reuses_the_timings_and_retime_measures_again(tiny, tmp_path, cli_run, monkeypatch):
    """The command line: a second compare says its timings were reused; --retime times again."""
    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    for var in ("LIGHTGAP_NO_CACHE", "LIGHTGAP_RETIME"):
        monkeypatch.delenv(var, raising=False)
    said = [cli_run("compare", tiny, "--quick", "-o", tmp_path / "out", *extra) for extra in ([], [], ["--retime"])]
    assert [r.code for r in said] == [0, 0, 0], [r.err for r in said]
    lines = [next(x for x in r.out.splitlines() if x.strip().startswith("speed–accuracy:")) for r in said]
    assert "reused from the cache" not in lines[0] and "reused from the cache" not in lines[2]
    assert lines[1].endswith("on this machine; reused from the cache — run with --retime to measure again")
    assert "LIGHTGAP_RETIME" not in os.environ  # the option lasts as long as its command
