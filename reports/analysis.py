"""Where the local model diverges from the reference, one cause at a time.

`analyze(scene, plan)` renders the chain of `lighting-model.md` §3 and measures it:

| step | from → to                                                   | cause                                    |
|------|-------------------------------------------------------------|------------------------------------------|
| 0    | the scene's own local configuration (the metrics' image)    | —                                        |
| (1)  | its flat / Gouraud → per-pixel (shadow map kept)            | interpolation                            |
| (c)  | per-pixel → the same, unclamped (sum of term layers)        | clamping at 1                            |
| (f)  | OpenGL attenuation → inverse-square fall-off (local)        | light fall-off                           |
| (t)  | OpenGL's one-sided rule → lit on both sides (local)         | two-sided lighting                       |
| 2    | local → reference direct light, gl BSDF, stand-ins as points| visibility / shadow map errors           |
| (p)  | point stand-ins → the emissive objects they replace         | point stand-in vs the emitter it replaces|
| (a)  | point lights → their spherical area lights                  | point vs area light                      |
| 3    | gl BSDF → physical BSDF (direct light)                      | BRDF normalization (and energy)          |
| 4    | direct + the local ambient term → full GI                   | indirect light against constant ambient  |

Steps in parentheses exist only where the scene has that factor. So that every
step changes one thing, the local model's ambient term A (its `ambient` layer) is
added to the direct-only reference images: steps 2–3 compare direct light with
direct light, and step 4 replaces A by the indirect light it stands in for.

Each image of the chain is measured against the full reference (RMSE, linear):
the waterfall starts at the first local image's error, each step adds its signed
change, and the chain ends at the reference itself (0), with the reference's
noise floor marked. Each step's own difference image is `after − before`.

Every step carries its noise: the standard deviation of its Δ that the Monte Carlo
images' noise causes (the reference's, and the direct-only images' where the step
involves them), by first-order propagation of the per-pixel variances, which come
from independent halves (the reference) or the samples' second moments (the
direct-only images). A step within 3× its noise is *unresolved*. The reference is
budgeted by that: rounds of more samples (doubling, new seeds) are added until every
step's noise is at most a third of the step (or too small to matter: RESOLVED·noise
below NEGLIGIBLE of the starting error), or the plan's `time_budget` — seconds of
rendering as the renders record them, so that a run served by the reference cache
takes the same rounds — is spent.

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
from scenes.spectra import spectral_reference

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
    # seconds for the reference rounds (the full reference and the chain's direct-only
    # images), the first round included; further rounds until every step is resolved
    time_budget: float = 20.0

    @classmethod
    def make(cls, scene: Scene, *, quick: bool = False, spp: int | None = None,
             time_budget: float | None = None) -> "Plan":
        want = spp or scene.reference.spp
        budget = {} if time_budget is None else {"time_budget": float(time_budget)}
        if quick:
            ref = min(want, 32) if spp is None else want
            budget.setdefault("time_budget", 0.0)  # --quick: one round, unless a budget is asked for
            return cls(quick=True, ref_spp=max(2, ref), direct_spp=min(8, ref), ladder_max=max(1, min(8, ref // 2)),
                       tess_factors=(1.0,), shadow_map_factors=(1.0,), sweep_values=3, sweep_seeds=1,
                       sweep_spp=4, max_sweeps=1, **budget)
        ref = min(want, 128) if spp is None else want
        return cls(ref_spp=max(2, ref), direct_spp=min(16, ref), ladder_max=max(1, min(32, ref // 4)), **budget)

    def describe(self) -> str:
        q = "quick: " if self.quick else ""
        return (f"{q}reference {self.ref_spp} spp (two halves of {self.ref_spp // 2}), direct-only "
                f"{self.direct_spp} spp, path-tracer ladder up to {self.ladder_max} spp, sweeps ≤ "
                f"{self.sweep_values} values × {self.sweep_seeds} seed(s) at {self.sweep_spp} spp; " +
                (f"more reference samples until every step is resolved, within {self.time_budget:g} s"
                 if self.time_budget > 0 else "one round of reference samples (no time budget for more)"))


@dataclass
class Renderers:
    local: Callable
    reference: Callable
    opengl: Callable | None = None  # real fixed-function OpenGL, shown beside the local image
    # the path tracer as the speed axis times it: rendered, never read from a cache (None: `reference`)
    timed_reference: Callable | None = None

    @classmethod
    def default(cls) -> "Renderers":
        import phong
        from reference import cache  # reference.render through the reference cache (--no-cache: off)

        def opengl(scene):
            from phong import opengl as gl

            return gl.render(scene, shader=False)  # a user's program is graded on its own (reports.program)
        import reference

        return cls(phong.render, cache.render, opengl, reference.render)  # the speed axis times it uncached


# -- results ------------------------------------------------------------------


@dataclass
class ChainImage:
    key: str
    label: str
    rgb: np.ndarray  # (H, W, 3) linear
    error: float = math.nan  # ERROR against the full reference
    side: dict = field(default_factory=dict)  # CHAIN_METRICS against the full reference
    var: np.ndarray | None = None  # per-pixel variance of a Monte Carlo image; None: deterministic
    spp: int | None = None  # samples of a Monte Carlo image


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
    noise: float = math.nan  # standard deviation of `delta` from the Monte Carlo images' noise
    resolved: bool = True  # |delta| > RESOLVED · noise

    @property
    def verdict(self) -> str:
        if self.resolved:
            return ""
        if self.delta == 0.0 and self.noise == 0.0:
            return "no change: the step changes no pixel that is measured"
        return f"not resolved by this reference (±{format_noise(self.noise)})"


def format_noise(v: float) -> str:
    """A step's noise: four decimals like the errors, or two significant digits below them."""
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.4f}" if v == 0.0 or v >= 5e-5 else f"{v:.1e}"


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
    status: str = "ok"  # "ok" | "warn": the reference did not converge (`problems` say how)
    problems: list = field(default_factory=list)  # why the reference is not to be trusted, in words
    warnings: list = field(default_factory=list)  # scenes.lint: input the renderers do not use
    mapping: list = field(default_factory=list)  # scenes.lint.reference_mapping: what the reference ignores
    opengl: Frame | None = None  # the real-OpenGL image of the scene, when GL is available
    opengl_note: str = ""  # why there is none, or what it could not draw
    program: object = None  # reports.program.ProgramResult: a user's GLSL program, graded
    rounds: list = field(default_factory=list)  # the reference budget: one dict per round of samples
    halves: tuple = ()  # the reference's two independent halves (Frames)

    def within_noise(self, name: str) -> bool:
        return M.within_noise(name, self.metrics.get(name), self.floor.get(name))

    @property
    def waterfall(self) -> dict:
        """Bars of the waterfall: start, one signed delta per step, end; and the floor."""
        return {"start": (self.chain[0].label, self.chain[0].error),
                "steps": [(s.cause, s.delta) for s in self.steps],
                "noise": [s.noise for s in self.steps], "resolved": [s.resolved for s in self.steps],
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


def merge_frames(frames: list) -> Frame:
    """One estimate from independent renders of the same image, weighted by their
    samples: the weighted mean of each layer, the variances as Σ wᵢ² Varᵢ."""
    if len(frames) == 1:
        return frames[0]
    n = np.array([float(f.metadata.get("spp") or 1) for f in frames])
    w = n / n.sum()
    layers = {}
    for k in set.intersection(*(set(f.layers) for f in frames)):
        p = 2 if k == "variance" else 1
        layers[k] = sum(wi ** p * f.layers[k].astype(np.float64) for wi, f in zip(w, frames))
    meta = dict(frames[0].metadata)
    meta["spp"] = int(n.sum())
    meta["time_s"] = round(sum(float(f.metadata.get("time_s") or 0.0) for f in frames), 4)
    meta["seeds"] = [f.metadata.get("seed") for f in frames]
    if any("cached" in f.metadata for f in frames):
        meta["cached"] = all(bool(f.metadata.get("cached")) for f in frames)
    if any("converged" in f.metadata for f in frames):
        meta["converged"] = all(f.metadata.get("converged", True) for f in frames)
    notes = [x for f in frames for x in (f.metadata.get("convergence_notes") or [])]
    if notes:
        meta["convergence_notes"] = list(dict.fromkeys(notes))
    out = Frame(sum(wi * f.rgba.astype(np.float64) for wi, f in zip(w, frames)), layers, meta)
    out.metadata["relative_error"] = _relative_error(out)
    return out


def mean_frame(a: Frame, b: Frame) -> Frame:
    """The reference from its two independent halves: the mean of each layer; the
    variance of the mean is a quarter of the sum of the halves' variances."""
    out = merge_frames([a, b])
    out.metadata["halves"] = [a.metadata.get("seed"), b.metadata.get("seed")]
    return out


def _relative_error(frame: Frame) -> float | None:
    """ε = sqrt(mean Var[L̂]) / mean L̂ over covered pixels and channels (as reference.render)."""
    var = frame.layers.get("variance")
    covered = frame.alpha > 0
    if var is None or not covered.any():
        return frame.metadata.get("relative_error")
    mean = float(np.mean(frame.rgb[covered]))
    return round(float(np.sqrt(np.mean(var[covered])) / mean), 6) if mean > 0 else None


# Where a reference counts as converged when the scene sets no target error: its
# relative standard error ε (reference.render's) at most this — a quarter of the
# signal; beyond it the noise is part of every number on the page.
CONVERGED_EPSILON = 0.25


def reference_problems(ref: Frame, scene: Scene) -> list[str]:
    """Why this reference is not to be trusted, in words; empty when it converged.
    Reads reference.render's metadata defensively (`converged`, `convergence_notes`,
    `relative_error`) and checks the pixels themselves."""
    md = ref.metadata
    out = []
    finite = np.isfinite(ref.rgba)
    if not finite.all():
        out.append(f"the reference has {int((~finite).sum())} non-finite values (NaN or ∞)")
    target = scene.reference.target_error or CONVERGED_EPSILON
    eps = md.get("relative_error")
    if isinstance(eps, (int, float)) and (not math.isfinite(eps) or eps > target):
        out.append(f"its relative error {eps:.4g} is above the target {target:g}")
    elif eps is None:
        out.append("its relative error is unknown (too few samples to estimate it)")
    if md.get("converged") is False:
        # a half's own target error is judged above on the whole reference (both halves,
        # every round); the renderer's other reasons (fireflies, no estimate) stand
        why = [str(n) for n in (md.get("convergence_notes") or []) if "relative error" not in str(n)]
        if why or not md.get("convergence_notes"):
            out.append("the renderer says it did not converge" + (": " + "; ".join(why) if why else ""))
    return out


# The direct-only images' seeds start here (the reference's halves take seed + 0, 1, 2 …),
# so no two renders of one analysis share a sample sequence.
DIRECT_SEEDS = 1 << 16
# A step is resolved when |Δ| exceeds this many times its noise.
RESOLVED = 3.0
# A step whose RESOLVED·noise is below this fraction of the chain's starting error
# is not worth more samples: it stays unresolved, and negligible.
NEGLIGIBLE = 0.02


def _step_noise(before: ChainImage, after: ChainImage, ref: ChainImage) -> float:
    """How much of Δ = e(after, R) − e(before, R) (e = RMSE) the Monte Carlo images'
    noise can account for, from their per-pixel variances.

    Spread, by first-order propagation: Var Δ ≈ Σ (g_a − g_b)² Var R + Σ g_a² Var after
    + Σ g_b² Var before, g_x = (x − R) / (N e(x, R)); the reference against itself has
    e ≡ 0 (g = 0). Bias: noise inflates e² by the mean variances of both images,
    e(x)² = e_true² + v_x, which does not cancel between two images of different
    noise (a direct-only render against a local image); the step's share of it,
    b = (e_a − √(e_a² − v_a)) − (e_b − √(e_b² − v_b)), is added in quadrature.
    The result shrinks as samples are added."""
    R = _masked(ref.rgb)
    var_R = None if ref.var is None else _masked(ref.var)

    def grad(img):
        if img is ref or not img.error > 0:
            return np.zeros_like(R)
        return (_masked(img.rgb) - R) / (R.size * img.error)

    def bias(img):
        if img is ref:
            return 0.0
        v = sum(float(np.mean(x)) for x in (var_R, None if img.var is None else _masked(img.var)) if x is not None)
        return img.error - math.sqrt(max(img.error ** 2 - v, 0.0))

    g_a, g_b = grad(after), grad(before)
    var = 0.0
    for g, v in ((g_a - g_b, var_R), (g_a, None if after is ref or after.var is None else _masked(after.var)),
                 (g_b, None if before.var is None else _masked(before.var))):
        if v is not None:
            var += float(np.sum(g * g * v))
    return math.sqrt(var + (bias(after) - bias(before)) ** 2)


@dataclass
class _Source:
    """One image of the chain before it is measured: a local image (`rgb`), or a
    Monte Carlo one (`render(spp, seed)` → Frame, accumulated over rounds, plus `add`)."""

    key: str
    label: str
    cause: str | None
    detail: str
    rgb: np.ndarray | None = None
    render: Callable | None = None
    add: object = 0.0
    frames: list = field(default_factory=list)
    reference: bool = False


def _measure_chain(sources: list, ref: Frame, exposures) -> tuple[list, list]:
    """The chain's images and steps, with each step's noise, against `ref`."""
    images: list[ChainImage] = []
    for src in sources:
        if src.reference:
            img = ChainImage(src.key, src.label, ref.rgb.astype(np.float64), var=ref.layers.get("variance"),
                             spp=ref.metadata.get("spp"))
        elif src.render is not None:
            f = merge_frames(src.frames)
            img = ChainImage(src.key, src.label, f.rgb.astype(np.float64) + src.add,
                             var=f.layers.get("variance"), spp=f.metadata.get("spp"))
        else:
            img = ChainImage(src.key, src.label, np.asarray(src.rgb, np.float64))
        img.side = _measure(img.rgb, ref.rgb, exposures, CHAIN_METRICS)
        img.error = img.side[ERROR]
        images.append(img)
    steps = []
    for src, prev, img in zip(sources[1:], images, images[1:]):
        noise = _step_noise(prev, img, images[-1])
        delta = img.error - prev.error
        steps.append(Step(src.key, src.cause, src.detail, prev.key, img.key, (img.rgb - prev.rgb).astype(np.float32),
                          _measure(img.rgb, prev.rgb, exposures), delta, noise,
                          bool(abs(delta) > RESOLVED * noise)))
    return images, steps


def _render_s(frames: list) -> float:
    """The render time the frames record (reference.render's metadata time_s)."""
    return sum(float(f.metadata.get("time_s") or 0.0) for f in frames)


def _settled(images: list, steps: list) -> bool:
    """Every step resolved, or too small to matter (module docstring)."""
    start = images[0].error if images else 0.0
    return all(s.resolved or RESOLVED * s.noise <= NEGLIGIBLE * start for s in steps)


def analyze(scene: Scene, plan: Plan | None = None, *, renderers: Renderers | None = None,
            sections=("chain", "speed", "sweeps"), progress: Callable[[str], None] | None = None) -> Analysis:
    from scenes.lint import lint, reference_mapping

    plan = plan or Plan.make(scene)
    R = renderers or Renderers.default()
    clock = _Clock()
    notes: list[str] = []
    say = progress or (lambda s: None)
    seed = scene.reference.seed
    half = max(1, plan.ref_spp // 2)

    # The reference, from two independent halves (seeds s, s + 1; later rounds s + 2r, s + 2r + 1).
    say("reference")
    with clock("reference"):
        halves = ([R.reference(scene, spp=half, seed=seed)], [R.reference(scene, spp=half, seed=seed + 1)])
    ref = mean_frame(halves[0][0], halves[1][0])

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

    chain, steps, factors, rounds = [], [], [], []
    best = {}
    if "chain" in sections:
        say("chain")
        with clock("chain"):
            sources, factors = _chain(scene, plan, R, local, notes)
            direct_spp, r = plan.direct_spp, 0
            for src in sources:
                if src.render is not None:
                    src.frames.append(src.render(direct_spp, seed + DIRECT_SEEDS))
        # The budget counts render time as the renders record it (metadata time_s, which
        # the reference cache keeps), not wall time: a second run that reads every
        # render from the cache takes the same rounds, and so hits the cache again.
        t_round = _render_s(halves[0] + halves[1] + [f for src in sources for f in src.frames])
        spent = t_round
        while True:
            chain, steps = _measure_chain(sources, ref, M.flip_exposures(ref.rgb))
            rounds.append({"round": r, "reference_spp": int(ref.metadata.get("spp") or plan.ref_spp),
                           "direct_spp": sum(int(f.metadata.get("spp") or 0) for f in sources[-2].frames),
                           "unresolved": sum(not s.resolved for s in steps),
                           "render_s": round(spent, 2)})
            if _settled(chain, steps):
                rounds[-1]["stopped_by"] = "resolved"
                break
            # the next round doubles the samples so far: about twice the last round's time
            if spent + 2.0 * t_round > plan.time_budget:
                rounds[-1]["stopped_by"] = "time_budget"
                break
            r += 1
            say(f"reference round {r}")
            with clock("reference"):
                spp_half = sum(int(f.metadata.get("spp") or half) for f in halves[0])
                for k in (0, 1):
                    halves[k].append(R.reference(scene, spp=spp_half, seed=seed + 2 * r + k))
                ref = mean_frame(merge_frames(halves[0]), merge_frames(halves[1]))
                for src in sources:
                    if src.render is not None:
                        n = sum(int(f.metadata.get("spp") or direct_spp) for f in src.frames)
                        src.frames.append(src.render(n, seed + DIRECT_SEEDS + r))
            t_round = _render_s([h[-1] for h in halves] + [src.frames[-1] for src in sources if src.frames])
            spent += t_round
        unresolved = [s.cause for s in steps if not s.resolved]
        if unresolved and rounds[-1].get("stopped_by") == "time_budget":
            notes.append(f"{len(unresolved)} step(s) not resolved within the time budget of "
                         f"{plan.time_budget:g} s ({', '.join(unresolved)}): shown grey with their noise")

    ha, hb = merge_frames(halves[0]), merge_frames(halves[1])
    ref_rgb = ref.rgb.astype(np.float64)
    exposures = M.flip_exposures(ref_rgb)
    full = M.evaluate(_masked(local.rgb), _masked(ref_rgb), full=True, flip_exposure_from=ref_rgb)
    # The noise floor: each metric between one half and the full reference. Their
    # difference (a − b)/2 has exactly the full reference's variance, so the floor
    # is what an image equal to the truth would score against this reference (for
    # the MSE family exactly; for SSIM, FLIP and ΔE₀₀ a bound on the strict side).
    # Two halves against each other carry 4× that variance: a floor far too lenient.
    floor = M.noise_floor(_masked(ha.rgb), _masked(ref_rgb), flip_exposure_from=ref_rgb)
    metrics_ = {k: v.value for k, v in full.items()}
    maps = {k: v.map for k, v in full.items()}
    if chain:
        best = _best_fit(scene, local, ref_rgb)

    a = Analysis(scene=scene, plan=plan, local=local, reference=ref, metrics=metrics_, floor=floor,
                 chain=chain, steps=steps, best_fit=best, factors=factors, notes=notes,
                 timings=clock.times, maps=maps, rounds=rounds, halves=(ha, hb))
    a.problems = reference_problems(ref, scene)
    a.status = "warn" if a.problems else "ok"
    a.warnings = lint(scene)
    a.mapping = reference_mapping(scene)
    energy = _energy_factor(scene, ref)
    if energy:
        factors.append(("energy", energy))
    if R.opengl is not None:
        say("OpenGL")
        with clock("opengl"):
            try:
                a.opengl = R.opengl(scene)
                missing = a.opengl.metadata.get("unsupported") or []
                a.opengl_note = "; ".join(map(str, missing))
            except Exception as e:  # no GL on this machine: said on the page
                a.opengl_note = f"real OpenGL is unavailable here ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"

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
    from . import program as _program  # a GLSL program (--shader, [render] shader): one more configuration

    _program.analyse(a, R, ref_rgb, exposures, clock, say)
    if "sweeps" in sections and scene.sweeps:
        say("sweeps")
        with clock("sweeps"):
            try:
                a.sweeps = _sweeps(scene, plan, R, ref_rgb, exposures, notes)
            except Exception as e:
                notes.append(f"sweeps failed: {type(e).__name__}: {e}")
    return a


def _energy_factor(scene: Scene, ref: Frame) -> str:
    """The named factor of materials that reflect more than they receive (d_m + s_m > 1
    in some channel), in words; "" when there are none."""
    gain = {}
    for o in scene.objects:
        for m in (scene.material_of(o), scene.back_material_of(o)):
            total = max(d + s for d, s in zip(m.diffuse, m.specular))
            if total > 1.0 + 1e-9:
                gain[m.name] = total
    scaled = ref.metadata.get("energy_scaled")
    if not gain and not scaled:
        return ""
    what = "; ".join(f"{name} reflects {t:.0%} of what it receives" for name, t in gain.items()) or str(scaled)
    if scaled:
        return (f"{what}; the reference scales it to 100% (diffuse and specular divided by their sum in each "
                "channel above 1), part of the BRDF step")
    return f"{what}; this reference does not scale it, so its physical BSDF creates energy at every bounce"


def _best_fit(scene: Scene, local: Frame, ref_rgb: np.ndarray) -> dict:
    own = _unclamped(local)
    best = best_fit_ambient(_masked(own - _ambient(local)), _masked(_ambient(local)), _masked(ref_rgb))
    best["scene_ambient"] = list(scene.light_model.ambient)
    best["implied_ambient"] = [best["k"] * c for c in scene.light_model.ambient]
    return best


def _two_sided(scene: Scene) -> Scene:
    """The scene lit on both sides, each with the front material: what the physical
    BSDF does when OpenGL's two-sided lighting is off (it uses −n on back faces)."""
    mats = {k: replace(m, back=None) for k, m in scene.materials.items()}
    return scene.replace(light_model=replace(scene.light_model, two_side=True), materials=mats)


def _stand_ins_as_points(scene: Scene) -> Scene:
    """The local model's `local_only` stand-ins as the reference's lights, and the
    emissive objects they replace dark (their emission added back as the camera sees it)."""
    mats = {k: replace(m, emission=(0.0, 0.0, 0.0)) if m.emissive else m for k, m in scene.materials.items()}
    lights = tuple(replace(l, local_only=False) for l in scene.lights)
    return scene.replace(lights=lights, materials=mats)


def _chain(scene, plan, R, local_scene_cfg, notes):
    """The chain's images in order (`_Source`s: the Monte Carlo ones not yet rendered)
    and the named factors."""
    original = scene
    sources: list[_Source] = []
    factors: list[tuple[str, str]] = []

    def add(key, label, rgb=None, cause=None, detail="", render=None, plus=0.0):
        sources.append(_Source(key, label, cause, detail, None if rgb is None else np.asarray(rgb, np.float64),
                               render, plus))

    # 0: the scene's own local configuration, the very image the metrics measure.
    per_object = any(o.shading for o in scene.objects)
    shading = scene.render.shading
    shadow_map = scene.render.shadows == "map"
    own = (f"local, {'each object its own shading' if per_object else {'flat': 'flat', 'smooth': 'Gouraud', 'phong': 'per-pixel'}[shading]}"
           f"{', shadow map' if shadow_map else ''}")
    add("local_own", own, local_scene_cfg.rgb)
    scene = scene.replace(objects=tuple(replace(o, shading=None) for o in scene.objects)) if per_object else scene
    if per_object or shading != "phong":
        f1 = R.local(scene, shading="phong")
        add("local_pixel", f"local, per-pixel{', shadow map' if shadow_map else ''}", f1.rgb, "interpolation",
            ("each object's own shading (flat / Gouraud) → lighting per pixel everywhere" if per_object else
             f"{'flat (one colour per triangle, its last vertex)' if shading == 'flat' else 'Gouraud (lighting per vertex)'}"
             " → lighting per pixel") + ": highlights between vertices, Mach bands")
    else:
        f1 = local_scene_cfg
        factors.append(("interpolation", "the scene is lit per pixel already: no interpolation error"))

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

    positional = [i for i, l in enumerate(scene.lights) if not l.directional and not l.local_only]
    off = [i for i in positional if scene.lights[i].attenuation != (0.0, 0.0, 1.0)]
    if off:
        scene = _with_invsq(scene)
        last = R.local(scene, shading="phong")
        names = ", ".join(f"lights[{i}] {original.lights[i].attenuation}" for i in off)
        add("local_invsq", "local, inverse-square fall-off", colour(last), "light fall-off",
            f"OpenGL attenuation 1/(kc + kl·d + kq·d²) of {names} → the physical 1/d²")
        factors.append(("light fall-off", f"{names}: not inverse-square, while the reference's point "
                        "lights fall off as 1/d²; the step above separates that"))
    elif positional:
        factors.append(("light fall-off", "every positional light has attenuation (0, 0, 1): the physical 1/d²"))
    else:
        factors.append(("light fall-off", "no positional light the reference renders: no fall-off to compare"))

    # Two-sided lighting: OpenGL's one-sided rule lights a back face with the front
    # face's normal (the inside of a tube as if it faced out); the physical BSDF
    # reflects on both sides. The reference's gl BSDF follows the same switch.
    ref_scene = original
    if not scene.light_model.two_side:
        both = _two_sided(scene)
        f2 = R.local(both, shading="phong")
        if float(np.abs(colour(f2) - colour(last)).max()) > 1e-6:
            last, scene, ref_scene = f2, both, _two_sided(original)
            add("local_two_sided", "local, lit on both sides", colour(last), "two-sided lighting",
                "OpenGL's one-sided lighting (back faces lit with the front face's normal) → reflection on "
                "both sides, as the physical BSDF does")
            factors.append(("two-sided lighting", "two_side is off: OpenGL lights the back faces seen here with "
                            "the front's normal; the step above lights them as the reference does"))
        else:
            factors.append(("two-sided lighting", "two_side is off, but no back face is seen lit: no difference"))
    else:
        factors.append(("two-sided lighting", "two_side is on: both models light back faces with −n and the "
                        "back material"))
    A = _ambient(last)

    # A scene with spectra: every reference step below renders RGB, as the local model
    # multiplies RGB; the last step, "RGB vs spectral", is the spectral truth (scenes.spectra).
    rgb_only = {"spectral": False} if spectral_reference(original) else {}

    def direct(s, bsdf, plus=A):
        return dict(render=lambda spp, seed: R.reference(s, bsdf=bsdf, max_depth=2, spp=spp, seed=seed, **rgb_only),
                    plus=plus)

    area = [i for i, l in enumerate(scene.lights) if l.radius > 0]
    stand_ins = [i for i, l in enumerate(scene.lights) if l.local_only]
    emitters = [o for o in original.objects if original.material_of(o).emissive]
    vis_cause = "shadow map errors" if shadow_map else "visibility"
    vis_detail = ("ray-traced visibility against the shadow map's: acne, peter-panning, resolution"
                  if shadow_map else "shadows: the local model lights every surface facing a light")
    gl_scene = ref_scene
    if area:
        gl_scene = _with_lights(gl_scene, radius=0.0)
    if stand_ins and emitters:
        # the stand-ins as points in the reference; the lamps' own emission, as the
        # camera sees it, from the local image (the reference's lamp is dark here)
        E = last.layers.get("emission", np.zeros(A.shape)).astype(np.float64)
        add("ref_direct_gl_stand_in", "reference direct, gl BSDF, point stand-ins", None, vis_cause, vis_detail,
            **direct(_stand_ins_as_points(gl_scene), "gl", A + E))
        names = ", ".join(f"lights[{i}]" for i in stand_ins)
        lamps = ", ".join(o.name for o in emitters)
        add("ref_direct_gl_emitters", "reference direct, gl BSDF, emitters", None,
            "point stand-in vs the emitter it replaces",
            f"{names} (a point light in the local model only) → the emissive object it stands in for ({lamps})",
            **direct(gl_scene, "gl"))
        factors.append(("point stand-in", f"{names}: the local model's point stand-in for {lamps}, the "
                        "reference's light; the step above separates that change"))
    else:
        add("ref_direct_gl" + ("_point" if area else ""),
            "reference direct, gl BSDF" + (", point lights" if area else ""), None, vis_cause, vis_detail,
            **direct(gl_scene, "gl"))
        if stand_ins:
            factors.append(("point stand-in", "local_only lights but nothing emissive: the reference has no "
                            "light in their place (see the warnings)"))
    if area:
        add("ref_direct_gl", "reference direct, gl BSDF", None, "point vs area light",
            ", ".join(f"lights[{i}] radius {scene.lights[i].radius:g}" for i in area) +
            ": soft shadows and a sphere's extent instead of a point", **direct(ref_scene, "gl"))
        factors.append(("point vs area", f"{len(area)} light(s) are spheres in the reference (radius > 0)"))
    else:
        factors.append(("point vs area", "no light has a radius: points (or directions) in both models"))
    if any(l.specular != l.diffuse and not l.local_only for l in scene.lights):
        factors.append(("light specular", "a light's specular colour differs from its diffuse: no physical "
                        "meaning, the reference uses the diffuse colour"))
    if any(l.ambient != (0.0, 0.0, 0.0) for l in scene.lights):
        factors.append(("light ambient", "lights with an ambient colour: no counterpart in the reference"))

    energy = _energy_factor(original, Frame(np.zeros((1, 1, 4))))
    add("ref_direct_physical", "reference direct, physical BSDF", None,
        "BRDF normalization and energy" if energy else "BRDF normalization",
        "the gl BSDF (not energy conserving) → the normalized physical BSDF" +
        ("; materials reflecting more than they receive are scaled to conserve energy" if energy else ""),
        **direct(original, "physical"))
    if rgb_only:
        add("ref_full_rgb", "reference, full global illumination, RGB", None, "indirect vs ambient",
            "the constant ambient term A → interreflection and colour bleeding",
            render=lambda spp, seed: R.reference(original, spp=spp, seed=seed, spectral=False))
        sources.append(_Source("ref_full", "reference, spectral", "RGB vs spectral", SPECTRAL_STEP, reference=True))
        factors.append(("spectra", "the scene gives spectra: the reference renders spectrally, the truth every "
                        "step is measured against; the RGB reference before it multiplies RGB triples as the "
                        "local model does"))
        return sources, factors
    sources.append(_Source("ref_full", "reference, full global illumination", "indirect vs ambient",
                           "the constant ambient term A → interreflection and colour bleeding", reference=True))
    return sources, factors


# The chain's step where a scene gives spectra, said for a student.
SPECTRAL_STEP = ("light is a spectrum, not three numbers: multiplying the RGB of a lamp by the RGB of a "
                 "surface (what OpenGL and an RGB path tracer do) is not the colour of the product of their "
                 "spectra, so the RGB reference → the spectral one (wavelength by wavelength, CIE 1931 observer)")


# Sweeps plot the error relative to the reference's brightness, RMSE / RMS(reference):
# a sweep that changes how bright the scene is (a light's power, the fall-off) would
# otherwise show the brightness change, not the agreement.
def _relative(error: float, target) -> float:
    rms = float(np.sqrt(np.mean(np.square(_masked(target)))))
    return error / rms if rms > 0 else math.nan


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
                errs.append(_relative(_measure(test, target, exposures)[ERROR], target))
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
