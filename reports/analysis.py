"""Where the local model diverges from the reference, one cause at a time.

`analyze(scene, plan)` renders the chain of `lighting-model.md` §3 and measures it:

| step | from → to                                             | cause                                   |
|------|-------------------------------------------------------|-----------------------------------------|
| 1    | local flat / Gouraud → local per-pixel                | interpolation                           |
| (c)  | per-pixel → the same, unclamped (sum of term layers)  | clamping at 1                           |
| (f)  | OpenGL attenuation → inverse-square fall-off (local)  | light fall-off                          |
| (s)  | no shadows → shadow map (local)                       | visibility by shadow map                |
| 2    | local → reference direct light, gl BSDF               | visibility (and the shadow map's errors)|
| (a)  | point lights → their spherical area lights            | point vs area light                     |
| 3    | gl BSDF → physical BSDF (direct light)                | BRDF normalization and energy           |
| 4    | direct + the local ambient term → full GI             | indirect light against constant ambient |

Steps in parentheses exist only where the scene has that factor. So that every
step changes one thing, the local model's ambient term A (its `ambient` layer) is
added to the direct-only reference images: steps 2–3 compare direct light with
direct light, and step 4 replaces A by the indirect light it stands in for.

Each image of the chain is measured against the full reference (RMSE, linear):
the waterfall starts at the first local image's error, each step adds its signed
change, and the chain ends at the reference itself (0), with the reference's
noise floor marked. Each step's own difference image is `after − before`.

Also here: the best-fit ambient scale (closed-form least squares), the
speed–accuracy sweep of local configurations and of the path tracer's sample
counts with the Pareto front, and the scene's `[[sweeps]]` as curves with a
band over seeds. Renderers are passed in (`Renderers`), so the analysis can be
tested with stand-ins.
"""

from __future__ import annotations

import contextvars
import math
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from scenes import Frame, Scene
from scenes.model import replace

from . import metrics as M
from . import speed as _speed_axis
from .speed import Point, pareto  # noqa: F401  (the speed–accuracy record, re-exported)

# The error of the chain, the waterfall, speed–accuracy and sweeps.
ERROR = "rmse"
# What each chain image records against the reference. HDR-FLIP costs 0.2–1 s a call
# at 160×120 (one LDR-FLIP per stop of exposure), so only the final local image and
# the noise floor get it; the chain, speed–accuracy and sweeps record the error.
CHAIN_METRICS = (ERROR,)


# -- the plan: how many samples, how many configurations ------------------------


@dataclass(frozen=True)
class Plan:
    """Sample counts and sizes, chosen so the built-in suite's report fits its time
    budget on a 2-core machine. `--quick` trades samples for time."""

    quick: bool = False
    ref_spp: int = 128  # the converged reference: two halves of ref_spp / 2, seeds s and s + 1
    direct_spp: int = 16  # direct-only reference images of the chain
    ladder_max: int = 32  # the path tracer's speed–accuracy ladder: 1, 2, 4 … ≤ this
    ladder_twice: int = 8  # up to this count, two seeds per count (a band, and the second run is warm)
    tess_factors: tuple = (0.5, 1.0, 2.0)
    shadow_map_factors: tuple = (0.25, 1.0)
    sweep_values: int = 6  # at most this many values per sweep (evenly picked)
    sweep_seeds: int = 2
    sweep_spp: int = 16
    max_sweeps: int = 2

    @classmethod
    def make(cls, scene: Scene, *, quick: bool = False, spp: int | None = None) -> "Plan":
        want = spp or scene.reference.spp
        if quick:
            ref = min(want, 32) if spp is None else want
            return cls(quick=True, ref_spp=max(2, ref), direct_spp=min(8, ref), ladder_max=max(1, min(8, ref // 2)),
                       tess_factors=(1.0,), shadow_map_factors=(1.0,), sweep_values=3, sweep_seeds=1,
                       sweep_spp=4, max_sweeps=1)
        ref = min(want, 128) if spp is None else want
        return cls(ref_spp=max(2, ref), direct_spp=min(16, ref), ladder_max=max(1, min(32, ref // 4)))

    def describe(self) -> str:
        q = "quick: " if self.quick else ""
        return (f"{q}reference {self.ref_spp} spp (two halves of {self.ref_spp // 2}), direct-only "
                f"{self.direct_spp} spp, path-tracer ladder up to {self.ladder_max} spp, sweeps ≤ "
                f"{self.sweep_values} values × {self.sweep_seeds} seed(s) at {self.sweep_spp} spp")


@dataclass
class Renderers:
    local: Callable
    reference: Callable

    @classmethod
    def default(cls) -> "Renderers":
        import phong
        import reference

        return cls(phong.render, reference.render)


# -- results ------------------------------------------------------------------


@dataclass
class ChainImage:
    key: str
    label: str
    rgb: np.ndarray  # (H, W, 3) linear
    error: float = math.nan  # ERROR against the full reference
    side: dict = field(default_factory=dict)  # CHAIN_METRICS against the full reference


@dataclass
class Step:
    key: str
    cause: str
    detail: str
    before: str
    after: str
    diff: np.ndarray  # after − before, linear (H, W, 3)
    change: dict  # ERROR between before and after: the size of this step alone
    delta: float  # error(after) − error(before), against the full reference


@dataclass
class SweepCurve:
    key: str
    title: str
    renders: str  # what a value re-renders: "local", "reference" or "both"
    values: list
    error: list  # mean over seeds
    lo: list
    hi: list
    seeds: int
    note: str = ""


@dataclass
class Analysis:
    scene: Scene
    plan: Plan
    local: Frame  # the scene's own local configuration
    reference: Frame  # the converged reference (mean of the halves)
    metrics: dict  # name → value, local against reference
    floor: dict  # name → value between the two halves
    chain: list
    steps: list
    best_fit: dict
    factors: list  # (name, text): light fall-off, clamping, point vs area … named
    notes: list
    timings: dict  # stage → seconds
    maps: dict = field(default_factory=dict)  # name → (H, W) per-pixel map, local vs reference
    speed: list = field(default_factory=list)
    speed_summary: str = ""
    speed_load: dict = field(default_factory=dict)  # load average while timing (reports.speed)
    sweeps: list = field(default_factory=list)
    direct_layers: dict = field(default_factory=dict)

    def within_noise(self, name: str) -> bool:
        return M.within_noise(name, self.metrics.get(name), self.floor.get(name))

    @property
    def waterfall(self) -> dict:
        """Bars of the waterfall: start, one signed delta per step, end; and the floor."""
        return {"start": (self.chain[0].label, self.chain[0].error),
                "steps": [(s.cause, s.delta) for s in self.steps],
                "end": (self.chain[-1].label, self.chain[-1].error),
                "floor": self.floor.get(ERROR), "metric": M.METRICS[ERROR].label}


# -- helpers ------------------------------------------------------------------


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


def _unclamped(frame: Frame) -> np.ndarray:
    """The local colour before clamping: emission + ambient + diffuse + specular."""
    L = frame.layers
    if not all(k in L for k in ("emission", "ambient", "diffuse", "specular")):
        return frame.rgb.astype(np.float64)
    s = L["emission"] + L["ambient"] + L["diffuse"] + L["specular"]
    # background pixels carry the background colour in rgb, not in the layers
    bg = frame.alpha <= 0
    out = s.astype(np.float64)
    out[bg] = frame.rgb[bg]
    return out


def _ambient(frame: Frame) -> np.ndarray:
    a = frame.layers.get("ambient")
    return np.zeros(frame.rgb.shape) if a is None else a.astype(np.float64)


# Pixels left out of every error of one analysis: where the camera sees a light
# source brighter than 1 (a lamp drawn as an emissive surface). The local model can
# only clamp it to 1, and it would dominate every linear error (foley-room's lamp is
# 46 times brighter than white), while the comparison is about how the scene is lit.
_EXCLUDED: contextvars.ContextVar[np.ndarray | None] = contextvars.ContextVar("excluded", default=None)


def seen_bright_emitters(scene: Scene, local: Frame) -> np.ndarray | None:
    """(H, W) bool: pixels whose visible object emits more than 1 in some channel."""
    bright = [i for i, o in enumerate(scene.objects)
              if max(scene.material_of(o).emission) > 1.0 or max(scene.back_material_of(o).emission) > 1.0]
    obj = local.layers.get("object")
    if not bright or obj is None:
        return None
    mask = np.isin(np.rint(obj).astype(np.int64), bright)
    if not mask.any():
        return None
    # and the pixels around it: the reference's pixels are box-filtered areas, so its
    # edge pixels hold part of the light where the local model's centre sample missed it
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, iterations=1)


def _masked(img):
    """`img` with the excluded pixels set to 0 (when it has the analysis' size)."""
    mask = _EXCLUDED.get()
    img = np.asarray(img)
    if mask is None or img.shape[:2] != mask.shape:
        return img
    out = np.array(img, dtype=np.float64, copy=True)
    out[mask] = 0.0
    return out


def _measure(test, ref, exposures, names=(ERROR,)) -> dict:
    test, ref = _masked(test), _masked(ref)
    out = {}
    for name in names:
        kw = {"full": False}
        if name == "flip":
            kw["exposures"] = exposures
        out[name] = M.METRICS[name](test, ref, **kw).value
    return out


def mean_frame(a: Frame, b: Frame) -> Frame:
    """The reference from its two independent halves: the mean of each layer; the
    variance of the mean is a quarter of the sum of the halves' variances."""
    layers = {}
    for k in a.layers.keys() & b.layers.keys():
        layers[k] = (a.layers[k] + b.layers[k]) / (4.0 if k == "variance" else 2.0)
    meta = dict(a.metadata)
    for k in ("spp", "time_s"):
        if isinstance(a.metadata.get(k), (int, float)) and isinstance(b.metadata.get(k), (int, float)):
            meta[k] = a.metadata[k] + b.metadata[k]
    meta["halves"] = [a.metadata.get("seed"), b.metadata.get("seed")]
    return Frame((a.rgba + b.rgba) / 2.0, layers, meta)


def best_fit_ambient(direct: np.ndarray, ambient: np.ndarray, ref: np.ndarray) -> dict:
    """The constant scale k ≥ 0 of the ambient term minimizing ‖D + k·A − R‖², per
    image and per channel, and the RMSE it leaves. Closed form, clamped: the
    objective is a parabola in k, so its minimum over k ≥ 0 is
    max(0, ⟨A, R − D⟩ / ⟨A, A⟩). A negative scale would be a negative ambient, which
    no scene may have; where the unconstrained optimum is negative, k* = 0 (no
    ambient term helps: the local direct light alone is already too bright) and
    `clamped` says so, with the unconstrained value in `k_unconstrained`."""
    D, A, R = (np.asarray(x, np.float64) for x in (direct, ambient, ref))
    aa = float(np.sum(A * A))
    k_free = float(np.sum(A * (R - D)) / aa) if aa > 0 else math.nan
    kc_free = [float(np.sum(A[..., c] * (R[..., c] - D[..., c])) / np.sum(A[..., c] ** 2))
               if np.sum(A[..., c] ** 2) > 0 else math.nan for c in range(3)]
    k = max(0.0, k_free) if math.isfinite(k_free) else math.nan
    kc = [max(0.0, x) if math.isfinite(x) else math.nan for x in kc_free]

    def err(img):
        return float(np.sqrt(np.mean((img - R) ** 2)))

    out = {"k": k, "k_rgb": kc, "k_unconstrained": k_free, "k_rgb_unconstrained": kc_free,
           "clamped": math.isfinite(k_free) and k_free < 0,
           "clamped_rgb": [math.isfinite(x) and x < 0 for x in kc_free],
           "error_as_is": err(D + A), "error_none": err(D)}
    out["error_best"] = err(D + k * A) if math.isfinite(k) else math.nan
    out["error_best_rgb"] = (err(D + np.array([0 if math.isnan(x) else x for x in kc]) * A)
                             if any(math.isfinite(x) for x in kc) else math.nan)
    return out


def _with_lights(scene: Scene, **changes) -> Scene:
    return scene.replace(lights=tuple(replace(l, **changes) for l in scene.lights))


def _with_invsq(scene: Scene) -> Scene:
    return scene.replace(lights=tuple(l if l.directional else replace(l, attenuation=(0.0, 0.0, 1.0))
                                      for l in scene.lights))


def _pick(values: list, n: int) -> list:
    if len(values) <= n:
        return list(values)
    idx = np.unique(np.round(np.linspace(0, len(values) - 1, n)).astype(int))
    return [values[i] for i in idx]


# -- the analysis ---------------------------------------------------------------


def analyze(scene: Scene, plan: Plan | None = None, *, renderers: Renderers | None = None,
            sections=("chain", "speed", "sweeps"), progress: Callable[[str], None] | None = None) -> Analysis:
    plan = plan or Plan.make(scene)
    R = renderers or Renderers.default()
    clock = _Clock()
    notes: list[str] = []
    say = progress or (lambda s: None)
    seed = scene.reference.seed
    half = max(1, plan.ref_spp // 2)

    # The converged reference, from two independent halves (seeds s, s + 1).
    say("reference")
    with clock("reference"):
        ha = R.reference(scene, spp=half, seed=seed)
        hb = R.reference(scene, spp=half, seed=seed + 1)
    ref = mean_frame(ha, hb)
    ref_rgb = ref.rgb.astype(np.float64)
    exposures = M.flip_exposures(ref_rgb)

    say("local")
    with clock("local"):
        local = R.local(scene)
    excluded = seen_bright_emitters(scene, local)
    _EXCLUDED.set(excluded)
    if excluded is not None:
        names = ", ".join(sorted({scene.objects[i].name for i in np.unique(np.rint(local.layers["object"][excluded]).astype(int))}))
        notes.append(f"{excluded.mean():.1%} of the pixels see a light source brighter than 1 directly "
                     f"({names}): the local model can only clamp it to 1, so they are left out of every "
                     "error on this page")
    full = M.evaluate(_masked(local.rgb), _masked(ref_rgb), full=True, flip_exposure_from=ref_rgb)
    floor = M.noise_floor(_masked(ha.rgb), _masked(hb.rgb), flip_exposure_from=ref_rgb)
    metrics_ = {k: v.value for k, v in full.items()}
    maps = {k: v.map for k, v in full.items()}

    chain, steps, factors = [], [], []
    best = {}
    if "chain" in sections:
        say("chain")
        with clock("chain"):
            chain, steps, factors, best = _chain(scene, plan, R, ref, ref_rgb, exposures, local, notes)

    a = Analysis(scene=scene, plan=plan, local=local, reference=ref, metrics=metrics_, floor=floor,
                 chain=chain, steps=steps, best_fit=best, factors=factors, notes=notes,
                 timings=clock.times, maps=maps)

    if "speed" in sections:
        say("speed–accuracy")
        with clock("speed"):
            try:
                a.speed, a.speed_summary, a.speed_load = _speed_axis.sweep(
                    scene, plan, R, lambda rgb: _measure(rgb, ref_rgb, exposures)[ERROR],
                    flip=lambda rgb: _measure(rgb, ref_rgb, exposures, ("flip",))["flip"],
                    floor=floor.get(ERROR, 0.0), first_frame_s=clock.times.get("local"),
                    metric=M.METRICS[ERROR].label)
            except Exception as e:  # a section that fails is said on the page; the rest stands
                notes.append(f"speed–accuracy failed: {type(e).__name__}: {e}")
                notes.append(traceback.format_exc(limit=3))
    if "sweeps" in sections and scene.sweeps:
        say("sweeps")
        with clock("sweeps"):
            try:
                a.sweeps = _sweeps(scene, plan, R, ref_rgb, exposures, notes)
            except Exception as e:
                notes.append(f"sweeps failed: {type(e).__name__}: {e}")
    return a


def _chain(scene, plan, R, ref, ref_rgb, exposures, local_scene_cfg, notes):
    interp = scene.render.shading if scene.render.shading in ("flat", "smooth") else "smooth"
    original = scene
    images: list[ChainImage] = []
    steps: list[Step] = []
    factors: list[tuple[str, str]] = []

    def add(key, label, rgb, cause=None, detail=""):
        img = ChainImage(key, label, np.asarray(rgb, np.float64))
        img.side = _measure(img.rgb, ref_rgb, exposures, CHAIN_METRICS)
        img.error = img.side[ERROR]
        if images:
            prev = images[-1]
            steps.append(Step(key, cause, detail, prev.key, key, (img.rgb - prev.rgb).astype(np.float32),
                              _measure(img.rgb, prev.rgb, exposures), img.error - prev.error))
        images.append(img)

    # Start from the scene's own interpolation (objects may choose theirs); per-pixel
    # shading then applies to every object.
    per_object = any(o.shading for o in scene.objects)
    f0 = R.local(scene, shading=None if scene.render.shading != "phong" or per_object else interp, shadows="none")
    if scene.render.shading == "phong" and not per_object:
        f0 = R.local(scene, shading=interp, shadows="none")
    first = ("local, as the scene shades it" if per_object else
             f"local, {'flat' if interp == 'flat' else 'Gouraud'}")
    add("local_interpolated", first, f0.rgb)
    scene = scene.replace(objects=tuple(replace(o, shading=None) for o in scene.objects)) if per_object else scene
    f1 = R.local(scene, shading="phong", shadows="none")
    add("local_pixel", "local, per-pixel", f1.rgb, "interpolation",
        ("each object's own shading (flat / Gouraud) → lighting per pixel everywhere" if per_object else
         f"{'flat (one colour per triangle, its last vertex)' if interp == 'flat' else 'Gouraud (lighting per vertex)'}"
         " → lighting per pixel") + ": highlights between vertices, Mach bands")

    # The terms before clamping, where the term layers add up to the colour (they do
    # not where transparent objects are blended over others).
    adds_up = float(np.abs(np.clip(_unclamped(f1), 0, 1) - f1.rgb).max()) < 1e-3
    colour = _unclamped if adds_up else (lambda f: f.rgb.astype(np.float64))
    unclamped = colour(f1)
    clipped = float(np.mean(np.any(unclamped > 1.0 + 1e-6, axis=2)))
    last = f1
    if not adds_up:
        factors.append(("clamping", "not separated: the term layers do not add up to the colour here "
                                    "(blended transparency), so the local images stay clamped"))
    elif clipped > 0:
        add("local_unclamped", "local, per-pixel, unclamped", unclamped, "clamping at 1",
            f"{clipped:.1%} of pixels have a colour component above 1, which OpenGL clamps")
        factors.append(("clamping", f"{clipped:.1%} of the local image's pixels clamp at 1"))
    else:
        factors.append(("clamping", "no pixel of the local image reaches 1: clamping plays no part"))

    positional = [i for i, l in enumerate(scene.lights) if not l.directional]
    off = [i for i in positional if scene.lights[i].attenuation != (0.0, 0.0, 1.0)]
    cur_scene = scene
    if off:
        cur_scene = _with_invsq(scene)
        last = R.local(cur_scene, shading="phong", shadows="none")
        names = ", ".join(f"lights[{i}] {scene.lights[i].attenuation}" for i in off)
        add("local_invsq", "local, inverse-square fall-off", colour(last), "light fall-off",
            f"OpenGL attenuation 1/(kc + kl·d + kq·d²) of {names} → the physical 1/d²")
        factors.append(("light fall-off", f"{names}: not inverse-square, while the reference's point "
                        "lights fall off as 1/d²; the step above separates that"))
    elif positional:
        factors.append(("light fall-off", "every positional light has attenuation (0, 0, 1): the physical 1/d²"))
    else:
        factors.append(("light fall-off", "directional lights only: no fall-off in either model"))

    shadow_map = scene.render.shadows == "map"
    if shadow_map:
        last = R.local(cur_scene, shading="phong", shadows="map")
        add("local_shadowmap", "local, per-pixel, shadow map", colour(last), "visibility by shadow map",
            f"shadow map {scene.render.shadow_map_size}², bias {scene.render.shadow_bias:g}, slope "
            f"{scene.render.shadow_slope_bias:g}, PCF {scene.render.shadow_pcf}")
    A = _ambient(last)

    direct = dict(max_depth=2, spp=plan.direct_spp, seed=scene.reference.seed + 7)
    area = [i for i, l in enumerate(scene.lights) if l.radius > 0]
    vis_cause = "shadow map errors" if shadow_map else "visibility"
    vis_detail = ("ray-traced visibility against the shadow map's: acne, peter-panning, resolution"
                  if shadow_map else "shadows: the local model lights every surface facing a light")
    if area:
        g_point = R.reference(_with_lights(original, radius=0.0), bsdf="gl", **direct)
        add("ref_direct_gl_point", "reference direct, gl BSDF, point lights", g_point.rgb.astype(np.float64) + A,
            vis_cause, vis_detail)
        g = R.reference(original, bsdf="gl", **direct)
        add("ref_direct_gl", "reference direct, gl BSDF", g.rgb.astype(np.float64) + A, "point vs area light",
            ", ".join(f"lights[{i}] radius {scene.lights[i].radius:g}" for i in area) +
            ": soft shadows and a sphere's extent instead of a point")
        factors.append(("point vs area", f"{len(area)} light(s) are spheres in the reference (radius > 0)"))
    else:
        g = R.reference(original, bsdf="gl", **direct)
        add("ref_direct_gl", "reference direct, gl BSDF", g.rgb.astype(np.float64) + A, vis_cause, vis_detail)
        stand_ins = [i for i, l in enumerate(scene.lights) if l.local_only]
        if stand_ins:
            factors.append(("point vs area", ", ".join(f"lights[{i}]" for i in stand_ins) +
                            ": a point light in the local model only, standing in for the emissive "
                            "object that is the reference's (area) light; this step includes that change"))
        else:
            factors.append(("point vs area", "every light is a point or directional light in both models"))
    if any(l.specular != l.diffuse and not l.local_only for l in scene.lights):
        factors.append(("light specular", "a light's specular colour differs from its diffuse: no physical "
                        "meaning, the reference uses the diffuse colour"))
    if any(l.ambient != (0.0, 0.0, 0.0) for l in scene.lights):
        factors.append(("light ambient", "lights with an ambient colour: no counterpart in the reference"))

    p = R.reference(original, bsdf="physical", **direct)
    add("ref_direct_physical", "reference direct, physical BSDF", p.rgb.astype(np.float64) + A,
        "BRDF normalization", "the gl BSDF (not energy conserving) → the normalized physical BSDF")
    add("ref_full", "reference, full global illumination", ref_rgb, "indirect vs ambient",
        "the constant ambient term A → interreflection and colour bleeding")

    own = _unclamped(local_scene_cfg)
    best = best_fit_ambient(_masked(own - _ambient(local_scene_cfg)), _masked(_ambient(local_scene_cfg)), _masked(ref_rgb))
    best["scene_ambient"] = list(scene.light_model.ambient)
    best["implied_ambient"] = [best["k"] * c for c in scene.light_model.ambient]
    return images, steps, factors, best


def _sweeps(scene, plan, R, ref_rgb, exposures, notes=None):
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
                errs.append(_measure(test, target, exposures)[ERROR])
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
