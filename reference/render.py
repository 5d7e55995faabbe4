"""The reference render: the translated scene, path traced, with its noise measured.

`render(scene, ...)` returns a `scenes.Frame`: linear RGBA (A = coverage), the layers
``direct`` and ``indirect`` (they add up to the colour) and ``variance`` (per pixel
and channel, the variance of the final estimate), and metadata.

Samples. A fixed budget is one pass of `spp` samples per pixel (rounded up to the
multijitter sampler's grid, ⌊√n⌋ × ⌈n/⌊√n⌋⌉; metadata["spp"] says what was
taken), split into passes only to move a progress bar. The ``variance`` layer comes
from the samples' second moments: Var[L̂] = (E[L²] − E[L]²)/(N − 1) per pixel and
channel, N − 1 degrees of freedom (so a per-pixel Z-test can trust it), and an
upper bound under the stratified sampler. The image's relative standard error

    ε = sqrt(mean_px Var[L̂]) / mean_px L̂     (over covered pixels and channels)

is in metadata["relative_error"]. With `target_error` the render runs in passes
(independent seeds seed·1024 + k) until ε ≤ target_error or `spp` is spent; each
pass is sized by ε ∝ 1/√N for what is still missing (80% of it while far off, at
most 8× the samples so far). With `time_budget` no pass starts that the last pass's speed says would
overrun it.

Convergence. metadata["converged"] is False, and metadata["convergence_notes"]
says why in plain sentences, when a pixel is not finite, when there is no error
estimate (one sample a pixel), when the target error was not reached, or when
fireflies hold more than 1% of the image's light (`fireflies`: pixels made by at
most 4 of their samples — the effective count (Σx)²/Σx² from the second moments —
and 4× brighter than their second-brightest neighbour; tested from 16 samples a
pixel). metadata["energy_scaled"] lists the materials the physical BSDF scales to
conserve energy: {material, reflects, scale} (`translate.energy_conserving`).

Loading. The loaded Mitsuba scene is kept while the scene's content does not
change (`loaded`; one at a time): repeated renders pay translation and loading once.

Integrator: ``lightgap_path`` (`reference.integrator`). Sample counts as multijitter
takes them: `reference.sampling`.
"""

from __future__ import annotations

import math
import time

import numpy as np

import scenes.runtime
from scenes import budget
from scenes.frame import Frame
from scenes.model import RANGES, Scene

from . import integrator as _integrator  # noqa: F401  (registers lightgap_path)
from .sampling import next_power_of_two, sampler_count, valid_floor

mi = scenes.runtime.mitsuba()
import drjit as dr  # noqa: E402

FIRST_PASS = 16  # samples per pixel of an adaptive render's first pass
GROWTH = 8  # an adaptive pass is at most this many times the samples so far
MAX_PASSES = 1024
PROGRESS_AFTER_S = 2.0  # a progress bar when a render is expected to take longer


# -----------------------------------------------------------------------------
# passes
# -----------------------------------------------------------------------------

def relative_error(mean: np.ndarray, var: np.ndarray, mask: np.ndarray | None = None) -> float:
    """ε = sqrt(mean Var) / mean L over the covered pixels' channels (the docstring's)."""
    if mask is None:
        mask = np.ones(mean.shape[:2], bool)
    if not mask.any():
        return 0.0
    m, v = mean[mask], var[mask]
    level = float(np.mean(m))
    if level <= 0.0:
        return 0.0 if float(np.mean(v)) == 0.0 else math.inf
    return math.sqrt(max(float(np.mean(v)), 0.0)) / level


FIREFLY_MIN_SPP = 16  # fewer samples a pixel cannot tell a firefly from plain noise
FIREFLY_SAMPLES = 4.0  # a pixel carried by at most this many samples (effective count)
FIREFLY_CONTRAST = 4.0  # … and this many times brighter than its second-brightest neighbour
FIREFLY_SHARE = 0.01  # fireflies holding more of the image's light than this: not converged


def fireflies(mean: np.ndarray, var: np.ndarray, n: int, mask: np.ndarray) -> dict:
    """Pixels whose value a few samples make: the module docstring's firefly test.

    Per pixel and channel, E[L²] = (N − 1)·Var + L̂² gives the effective sample count
    N_eff = N·L̂²/E[L²] = (Σ x)²/Σ x² (N when all samples agree, 1 when one carries
    the pixel). A firefly has N_eff ≤ FIREFLY_SAMPLES and is FIREFLY_CONTRAST times
    brighter than its second-brightest of 8 neighbours (one bright neighbour — another
    firefly, a thin highlight — does not hide it; a coverage edge, darker than the
    object beside it, is not one). Returns the count of such pixels, their excess
    over that neighbour as a share of the image's light, and their share of its
    variance."""
    # N_eff ≤ k ⇔ N·L̂² ≤ k·((N − 1)·Var + L̂²) ⇔ (N − k)·L̂² ≤ k·(N − 1)·Var (no division)
    few = (n - FIREFLY_SAMPLES) * np.square(mean) <= FIREFLY_SAMPLES * max(n - 1, 1) * var
    few &= mean > 0.0
    few &= mask[..., None]
    ys, xs, cs = np.nonzero(few)
    out = {"pixels": 0, "light_share": 0.0, "variance_share": 0.0}
    total = float(mean[mask].sum())
    if len(ys) == 0 or not total > 0.0:
        return out
    padded = np.pad(mean, ((1, 1), (1, 1), (0, 0)), constant_values=-np.inf)
    around = np.stack([padded[ys + 1 + dy, xs + 1 + dx, cs]
                       for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx])
    second = np.maximum(np.sort(around, axis=0)[-2], 0.0)
    value = mean[ys, xs, cs]
    fire = value > FIREFLY_CONTRAST * second + 1e-3 * total / mask.sum() / 3.0
    if not fire.any():
        return out
    out["pixels"] = len({(y, x) for y, x in zip(ys[fire], xs[fire])})
    out["light_share"] = float((value - second)[fire].sum() / total)
    var_total = float(var[mask].sum())
    out["variance_share"] = float(var[ys[fire], xs[fire], cs[fire]].sum() / var_total) if var_total > 0 else 0.0
    return out


def convergence(mean: np.ndarray, alpha: np.ndarray, var: np.ndarray, n: int, error: float | None,
                target_error: float | None, stopped_by: str = "") -> tuple[bool, list[str]]:
    """(converged, why not): metadata["converged"] and ["convergence_notes"].

    Not converged: a pixel is not finite; no error estimate (one sample a pixel);
    the target error was not reached; or fireflies (`fireflies`) hold more than
    FIREFLY_SHARE of the image's light. Each reason is one plain sentence."""
    notes: list[str] = []
    bad = 0
    if not (math.isfinite(float(mean.sum(dtype=np.float64))) and math.isfinite(float(var.sum(dtype=np.float64)))):
        bad = int((~np.isfinite(mean).all(axis=-1) | ~np.isfinite(var).all(axis=-1)).sum())
    if bad:
        notes.append(f"{bad} pixels are not finite (NaN or infinite)")
    if error is None:
        notes.append("one sample a pixel has no error estimate: nothing says this image is converged")
    elif not math.isfinite(error):
        notes.append("the relative error is infinite: the image has no light, or no finite estimate")
    elif target_error is not None and error > target_error:
        why = {"spp": "the sample budget", "time_budget": "the time budget"}.get(stopped_by, "the budget")
        notes.append(f"did not converge: relative error {error:.4g} is above the target {target_error:g} "
                     f"({why} ran out at {n} samples a pixel)")
    mask = alpha > 0
    if n >= FIREFLY_MIN_SPP and not bad and mask.any():
        f = fireflies(mean, var, n, mask)
        if f["light_share"] > FIREFLY_SHARE:
            notes.append(f"fireflies: {f['pixels']} pixels made by at most {FIREFLY_SAMPLES:g} of their {n} "
                         f"samples hold {f['light_share']:.1%} of the image's light and "
                         f"{f['variance_share']:.0%} of its variance")
    return not notes, notes


class _Accumulator:
    """The film's channels (R G B A, direct R G B, L² R G B), sample-weighted over
    passes. One pass is kept as it is; the background is composited at the end
    (it is linear in A, so compositing the mean is compositing every sample)."""

    def __init__(self, background):
        self.n, self.k, self.sizes = 0, 0, []
        self.bg = np.asarray(background, np.float32)
        self.total = None

    def add(self, n: int, channels: np.ndarray):
        self.sizes.append(int(n))
        if self.k == 0:
            self.total = channels
        elif self.k == 1:
            self.total = self.total.astype(np.float64) * self.n + channels * n
        else:
            self.total += channels * n
        self.n += n
        self.k += 1

    def channels(self) -> np.ndarray:
        return self.total if self.k == 1 else (self.total / self.n).astype(np.float32)

    def split(self):
        """rgb, alpha, direct, Var[mean], all composited over the background."""
        c = self.channels()
        # contiguous copies once (the frame keeps them as they are)
        rgb, alpha, direct, m2 = (np.ascontiguousarray(c[..., 0:3]), np.ascontiguousarray(c[..., 3]),
                                  np.ascontiguousarray(c[..., 4:7]), np.ascontiguousarray(c[..., 7:10]))
        if self.bg.any():
            miss = (1.0 - np.clip(alpha, 0.0, 1.0))[..., None]
            rgb, direct, m2 = rgb + miss * self.bg, direct + miss * self.bg, m2 + miss * self.bg ** 2
        # Var[x̄] = (E[L²] − E[L]²)/(N − 1): N − 1 degrees of freedom per pixel, and an
        # upper bound for a stratified sampler's.
        var = m2
        var -= rgb * rgb
        np.maximum(var, 0.0, out=var)
        var *= np.float32(1.0 / max(self.n - 1, 1))
        return rgb, alpha, direct, var

    def error(self) -> float:
        """The relative standard error; unknown (∞) from fewer than 2 samples a pixel,
        whose sample variance does not exist."""
        if self.n < 2:
            return math.inf
        rgb, alpha, _, var = self.split()
        return relative_error(rgb, var, alpha > 0)


def _settings(scene: Scene, spp, max_depth, bsdf, seed, target_error, time_budget):
    """The render's settings: the arguments given, else the scene's [reference] values;
    a target error or time budget given is checked against its range
    (`scenes.model.RANGES`, as the loader and CLI do). spp has no upper bound here (an
    analysis' later rounds may pass the scene file's): the budget bounds it."""
    ref = scene.reference
    spp = ref.spp if spp is None else int(spp)
    if spp < 1:
        raise ValueError(f"spp: {spp} is out of range; allowed: an integer ≥ 1")
    if target_error is not None:
        RANGES["target_error"].check("target_error", float(target_error))
    target_error = ref.target_error if target_error is None else float(target_error)
    if time_budget is not None:
        RANGES["time_budget"].check("time_budget", float(time_budget))
    time_budget = ref.time_budget if time_budget is None else float(time_budget)
    seed = ref.seed if seed is None else int(seed)
    return spp, max_depth, bsdf, seed, target_error, time_budget


def pass_seed(seed: int, k: int) -> int:
    """Mitsuba's seed for pass (or chunk) k of a render with `seed`: seed·1024 + k."""
    return (int(seed) * 1024 + int(k)) % 2 ** 32


# -- the loaded scene, kept -------------------------------------------------------

_LOADED: list = []  # [(Translation.digest(sampler=False), mi.Scene)]: at most LOADED_KEPT
LOADED_KEPT = 1  # every live scene's Python BSDFs are traced into each kernel: keep few


def loaded(tr) -> "mi.Scene":
    """The Mitsuba scene of translation `tr`, loaded once for as long as the scene's
    content does not change: repeated renders (halves, the ladder, sweeps, adaptive
    passes; any spp or seed, which `mi.render` sets per call) share it. A scene of
    other content replaces it; the old one is dropped before the new one loads."""
    key = tr.digest(sampler=False)
    for k, mi_scene in _LOADED:
        if k == key:
            return mi_scene
    del _LOADED[max(LOADED_KEPT - 1, 0):]
    mi_scene = mi.load_dict(tr.scene_dict)
    _LOADED.insert(0, (key, mi_scene))
    return mi_scene


def forget() -> None:
    """Drop the kept Mitsuba scene (its kernels and memory go with it)."""
    _LOADED.clear()


def kept() -> list:
    """The Mitsuba scenes kept loaded (`mi.Scene`), the newest first: at most LOADED_KEPT."""
    return [mi_scene for _, mi_scene in _LOADED]


def load(scene: Scene, *, spp: int, max_depth: int | None = None, bsdf: str | None = None,
         seed: int | None = None):
    """The Mitsuba scene a fixed-budget render of `spp` loads, and `_facts` of its
    translation: what `render_chunk` renders (`reference.chunks`)."""
    from .translate import translate

    seed = scene.reference.seed if seed is None else int(seed)
    budget.check_reference(scene, spp)  # before anything is allocated
    tr = translate(scene, bsdf=bsdf, max_depth=max_depth, spp=sampler_count(spp), seed=seed)
    return loaded(tr), _facts(tr)


def render_chunk(mi_scene, seed: int, k: int, n: int) -> np.ndarray:
    """Chunk k of a render with `seed`: n samples a pixel (a count the sampler takes
    as it is), the film's channels as `_Accumulator.add` takes them."""
    return np.asarray(mi.render(mi_scene, seed=pass_seed(seed, k), spp=n))


def _facts(tr) -> dict:
    """What a frame's metadata takes from a translation (plain values: they travel
    between processes)."""
    return {"integrator": tr.integrator["type"], "max_depth": int(tr.max_depth), "bsdf": tr.bsdf,
            "direct_reason": tr.direct_reason, "notes": list(tr.notes),
            "energy_scaled": [dict(e) for e in tr.energy_scaled]}


def _frame(scene: Scene, acc: _Accumulator, tr: dict, *, spp, seed, target_error, time_budget, stop,
           max_depth, times: dict) -> Frame:
    """The frame of the samples in `acc` (`tr`: `_facts` of the translation)."""
    mean, alpha, direct, var = acc.split()
    indirect = mean - direct
    # with one sample a pixel there is no sample variance: the error is unknown
    error = relative_error(mean, var, alpha > 0) if acc.n >= 2 else None
    mode = "direct" if tr["max_depth"] in (1, 2) else "full"
    converged, why = convergence(mean, alpha, var, acc.n, error, target_error, stop)
    return Frame(
        rgba=np.dstack([mean, alpha]),
        layers={"direct": direct, "indirect": indirect, "variance": var},
        metadata={
            "renderer": "reference",
            "scene": scene.name,
            "spp": int(acc.n),
            "spp_requested": int(spp),
            "passes": int(acc.k),
            "pass_spp": acc.sizes,
            "time_s": round(times["time_s"], 4),
            "render_s": round(times["render_s"], 4),
            "load_s": round(times["load_s"], 4),
            "variant": mi.variant(),
            "integrator": tr["integrator"],
            "integrator_mode": mode,
            "integrator_reason": (tr["direct_reason"] if mode == "direct"
                                  else f"full global illumination: {tr['direct_reason']}"),
            "max_depth": int(tr["max_depth"]),
            "max_depth_requested": int(scene.reference.max_depth if max_depth is None else max_depth),
            "bsdf": tr["bsdf"],
            "sampler": "multijitter",
            "seed": int(seed),
            "target_error": target_error,
            "time_budget": time_budget,
            "relative_error": None if error is None or not math.isfinite(error) else round(error, 6),
            "stopped_by": stop,
            "notes": list(tr["notes"]),
            "energy_scaled": list(tr.get("energy_scaled", [])),
            "converged": converged,
            "convergence_notes": why,
        },
    )


def render(scene: Scene, *, spp: int | None = None, max_depth: int | None = None, bsdf: str | None = None,
           seed: int | None = None, target_error: float | None = None, time_budget: float | None = None,
           progress: bool = False, spectral: bool | str | None = None) -> Frame:
    """Path trace `scene` (arguments override its [reference] table).

    spp : samples per pixel in all, rounded up to the sampler's grid (a cap when
        target_error or time_budget is set).
    max_depth : −1 unbounded, 2 direct light only; None: the scene's, lowered to 2
        where direct light is exact (`translate.direct_light_is_exact`).
    bsdf : "physical" | "gl".
    seed : pass k uses seed·1024 + k; the same seed gives the same image.
    target_error : stop when the relative standard error ε (module docstring) ≤ this.
    time_budget : seconds; stop before a pass would overrun it.
    progress : show a tqdm bar over the samples (on renders longer than ~2 s).
    spectral : True / "on", False / "off", "auto" (when the scene gives a spectrum); None:
        $LIGHTGAP_SPECTRAL, else the scene's [reference] spectral (`scenes.spectra`). A
        spectral render runs in the spectral worker process (`reference.spectral`).
    """
    from scenes.spectra import spectral_reference

    from .translate import translate

    if spectral_reference(scene, spectral) != bool(mi.is_spectral):
        if mi.is_spectral:
            raise RuntimeError("the spectral worker renders spectral references only")
        from . import spectral as _spectral

        return _spectral.render(scene, spp=spp, max_depth=max_depth, bsdf=bsdf, seed=seed,
                                target_error=target_error, time_budget=time_budget, progress=progress)

    spp, max_depth, bsdf, seed, target_error, time_budget = _settings(
        scene, spp, max_depth, bsdf, seed, target_error, time_budget)
    pass_cap = budget.check_reference(scene, spp)  # before anything is allocated; spp a pass may take
    t0 = time.perf_counter()
    tr = translate(scene, bsdf=bsdf, max_depth=max_depth, spp=sampler_count(spp), seed=seed,
                   spectral=bool(mi.is_spectral))
    mi_scene = loaded(tr)
    t_load = time.perf_counter() - t0

    adaptive = target_error is not None or time_budget is not None
    acc = _Accumulator(scene.camera.background)
    clock = {"per_sample_s": 0.0, "bar": None}
    t_start = time.perf_counter()

    def run(n_all: int) -> None:
        """n samples per pixel, added to the accumulator: one pass, or several where one
        would exceed the budget's (Mitsuba's 2³² samples a pass, the memory left)."""
        for n in budget.pass_sizes(n_all, pass_cap, valid_floor):
            tp = time.perf_counter()
            img = mi.render(mi_scene, seed=pass_seed(seed, acc.k), spp=n)
            acc.add(n, np.asarray(img))
            clock["per_sample_s"] = (time.perf_counter() - tp) / n  # the first pass also compiles: an overestimate
            if clock["bar"] is not None:
                clock["bar"].update(n)

    def maybe_progress(total: int) -> None:
        if progress and clock["bar"] is None and clock["per_sample_s"] * (total - acc.n) > PROGRESS_AFTER_S:
            from tqdm import tqdm

            clock["bar"] = tqdm(total=total, initial=acc.n, unit="spp", desc=f"reference {scene.name}",
                                leave=False)

    stop = "spp"
    try:
        if not adaptive:
            total = sampler_count(spp)  # the sampler's grid: spp rounded up to ⌊√n⌋ × ⌈n/⌊√n⌋⌉
            chunk = total
            if progress and total >= 16:  # a short pass first, to know whether a bar is worth it
                run(valid_floor(total // 16))
                maybe_progress(total)
                chunk = max(total // 8, 1) if clock["bar"] is not None else total
            while acc.n < total:
                run(valid_floor(min(chunk, total - acc.n)))
        else:
            n = valid_floor(min(spp, FIRST_PASS))
            while True:
                run(n)
                maybe_progress(spp)
                error = acc.error()
                if target_error is not None and error <= target_error:
                    stop = "target_error"
                    break
                if acc.n >= spp or acc.k >= MAX_PASSES:
                    stop = "spp"
                    break
                if target_error is not None and math.isfinite(error):
                    # ε ∝ 1/√N: N* = N·(ε/target)² in all; far from it, go 80% of the way and
                    # look again (a few samples' ε is itself noisy)
                    missing = acc.n * ((error / target_error) ** 2 - 1.0)
                    n = math.ceil(missing * (0.8 if missing > acc.n else 1.0))
                    # never past the next power of two in all: a fixed budget of 2^k that
                    # reaches the target is then never beaten by overshooting it
                    n = min(n, next_power_of_two(acc.n) - acc.n)
                else:
                    n = acc.n  # doubling
                n = min(max(n, 1), GROWTH * acc.n, spp - acc.n)
                if time_budget is not None:
                    left = time_budget - (time.perf_counter() - t_start)
                    n = min(n, int(left / clock["per_sample_s"]))
                    if n < 1:
                        stop = "time_budget"
                        break
                n = valid_floor(n)
    finally:
        if clock["bar"] is not None:
            clock["bar"].close()

    frame = _frame(scene, acc, _facts(tr), spp=spp, seed=seed, target_error=target_error,
                   time_budget=time_budget, stop=stop, max_depth=max_depth,
                   times={"time_s": time.perf_counter() - t0, "render_s": time.perf_counter() - t_start,
                          "load_s": t_load})
    del mi_scene
    return frame
