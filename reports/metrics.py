"""Image metrics: one registry the report and the CLI loop over.

Every metric takes the image under test and the reference, both **linear** RGB
(H, W, 3) — an (H, W, 4) RGBA array is accepted and its alpha dropped — and
returns a `MetricResult`: the pooled value and a per-pixel map (H, W).

| metric     | computed on                 | pooled as            | better | identical images |
|------------|-----------------------------|----------------------|--------|------------------|
| rmse       | linear                      | √ mean (t − r)²      | lower  | 0                |
| relmse     | linear                      | mean (t − r)²/(r²+ε) | lower  | 0                |
| psnr       | display (sRGB, [0, 1])      | 10 log₁₀(1 / MSE)    | higher | ∞                |
| ssim       | display (sRGB, [0, 1])      | mean SSIM map        | higher | 1                |
| flip       | linear (HDR-FLIP)           | mean FLIP map        | lower  | 0                |
| ciede2000  | display → CIE Lab (D65)     | mean ΔE₀₀            | lower  | 0                |

The one display transform (`display`): clip the linear value to [0, 1], then the
sRGB transfer function of IEC 61966-2-1 — the same curve as
`scenes.frame.srgb_encode`, kept in floating point (no 8-bit rounding). Both
images always go through it identically.

Noise floor: a metric against a Monte Carlo reference is only meaningful above the
reference's own noise. `noise_floor(half_a, half_b)` is the same metric between two
independent half-sample renders of the reference. It is conservative: for MSE-type
metrics the difference of two halves carries 4× the variance of the full estimate
(each half has twice the variance, and their difference adds both), so a value
below the floor is *unresolvable* by this reference, not merely "small".

References: Wang, Bovik, Sheikh & Simoncelli, "Image quality assessment: from
error visibility to structural similarity", IEEE TIP 13(4), 2004; Andersson et al.,
"FLIP: A Difference Evaluator for Alternating Images", HPG 2020, and "Visualizing
Errors in Rendered High Dynamic Range Images", Eurographics 2021 (HDR-FLIP);
Sharma, Wu & Dalal, "The CIEDE2000 color-difference formula", 2005; Rousselle,
Knaus & Zwicker 2011 (relative MSE with ε = 0.01).
"""

from __future__ import annotations

import contextlib
import io
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from scenes.frame import srgb_curve

__all__ = ["MetricError", "MetricResult", "Metric", "METRICS", "display", "as_rgb", "evaluate",
           "noise_floor", "within_noise", "flip_exposures", "rmse", "relmse", "psnr", "ssim",
           "flip", "ciede2000"]


class MetricError(ValueError):
    """Images a metric cannot be computed on (wrong shape, NaN, inf …)."""


@dataclass(frozen=True)
class MetricResult:
    value: float
    map: np.ndarray | None = None  # (H, W) float32, per pixel; None when not asked for


@dataclass(frozen=True)
class Metric:
    name: str
    label: str
    fn: Callable[..., MetricResult]
    higher_is_better: bool
    domain: str  # what the images are compared as
    fmt: str = "{:.4g}"
    map_label: str = ""
    params: dict = field(default_factory=dict)

    def __call__(self, test, ref, **kw) -> MetricResult:
        return self.fn(test, ref, **kw)

    def format(self, v: float | None) -> str:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return self.fmt.format(v)

    def better(self, a: float, b: float) -> bool:
        """a is at least as good as b."""
        return a >= b if self.higher_is_better else a <= b


# -- input checks ------------------------------------------------------------


def as_rgb(img, what: str = "image") -> np.ndarray:
    """(H, W, 3) float64 linear RGB from (H, W, 3) or (H, W, 4); a `scenes.Frame` is
    accepted too. NaN or inf anywhere is an error, not something to average over."""
    rgba = getattr(img, "rgba", None)
    a = np.asarray(rgba if rgba is not None else img)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise MetricError(f"{what}: expected an (H, W, 3) RGB or (H, W, 4) RGBA array, got shape {a.shape}")
    if a.shape[0] < 1 or a.shape[1] < 1:
        raise MetricError(f"{what}: the image is empty ({a.shape[0]}×{a.shape[1]})")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise MetricError(f"{what}: expected real numbers, got dtype {a.dtype}")
    a = a[..., :3].astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        n_nan, n_inf = int(np.isnan(a).sum()), int(np.isinf(a).sum())
        y, x, _ = np.argwhere(bad)[0]
        raise MetricError(f"{what}: {n_nan} NaN and {n_inf} infinite values (first at row {y}, column {x}); "
                          "metrics need finite linear radiance — check the renderer's output")
    return a


def _pair(test, ref) -> tuple[np.ndarray, np.ndarray]:
    t, r = as_rgb(test, "test image"), as_rgb(ref, "reference image")
    if t.shape != r.shape:
        raise MetricError(f"the images differ in size: test {t.shape[1]}×{t.shape[0]}, "
                          f"reference {r.shape[1]}×{r.shape[0]}; render both at the scene's resolution")
    return t, r


def display(linear: np.ndarray) -> np.ndarray:
    """The shared display transform: clip to [0, 1], then the sRGB curve (float)."""
    return srgb_curve(linear)


# -- the metrics ---------------------------------------------------------------


def rmse(test, ref, *, full: bool = True) -> MetricResult:
    """Root mean squared error of linear values; the map is the per-pixel RMS over
    channels (so the map's RMS is the pooled value)."""
    t, r = _pair(test, ref)
    se = np.mean((t - r) ** 2, axis=2)
    return MetricResult(float(np.sqrt(se.mean())), np.sqrt(se).astype(np.float32) if full else None)


def relmse(test, ref, *, eps: float = 1e-2, full: bool = True) -> MetricResult:
    """Relative MSE, mean of (t − r)² / (r² + ε) over pixels and channels (linear)."""
    t, r = _pair(test, ref)
    m = np.mean((t - r) ** 2 / (r ** 2 + eps), axis=2)
    return MetricResult(float(m.mean()), m.astype(np.float32) if full else None)


def psnr(test, ref, *, full: bool = True) -> MetricResult:
    """Peak signal-to-noise ratio in dB of the display-encoded images, data range 1
    (scikit-image's `peak_signal_noise_ratio`). Identical images give +∞. The map
    is the per-pixel squared error (display)."""
    from skimage.metrics import peak_signal_noise_ratio

    t, r = _pair(test, ref)
    x, y = display(t), display(r)
    se = np.mean((x - y) ** 2, axis=2)
    with np.errstate(divide="ignore"):
        value = float(peak_signal_noise_ratio(y, x, data_range=1.0))
    return MetricResult(value, se.astype(np.float32) if full else None)


def ssim(test, ref, *, sigma: float = 1.5, full: bool = True) -> MetricResult:
    """Structural similarity (Wang et al. 2004) of the display-encoded images, with
    scikit-image's `structural_similarity`: data range 1, Gaussian window σ = 1.5
    truncated at 3.5σ (the paper's 11 × 11), K₁ = 0.01, K₂ = 0.03, sample
    covariances, per channel. Border convention (scikit-image's): the map is
    filtered with a reflective border, and the value is the mean of the map with
    a border of half a window (5 pixels) cropped, so that the reflected pixels do
    not count; images smaller than a window fall back to the whole map's mean."""
    from skimage.metrics import structural_similarity

    t, r = _pair(test, ref)
    x, y = display(t), display(r)
    win = 2 * int(3.5 * sigma + 0.5) + 1
    h, w = x.shape[:2]
    small = min(h, w) < win
    if small:  # smaller than a window: mirror it out to one, measure, keep the image's own part
        x, y = (np.pad(a, ((win, win), (win, win), (0, 0)), mode="symmetric") for a in (x, y))
    value, s = structural_similarity(y, x, gaussian_weights=True, sigma=sigma, use_sample_covariance=True,
                                     data_range=1.0, channel_axis=2, full=True)
    m = s.mean(axis=2)
    if small:
        m = m[win:win + h, win:win + w]
        value = m.mean()
    return MetricResult(float(value), m.astype(np.float32) if full else None)


# HDR-FLIP's ACES curve, with FLIP's pre-exposure folded into the constants
# (Andersson et al. 2021, §4; the coefficients FLIP's own code uses).
_ACES = (0.6 * 0.6 * 2.51, 0.6 * 0.03, 0.0, 0.6 * 0.6 * 2.43, 0.6 * 0.59, 0.14)
_FLIP_T = 0.85
_FLIP_MAX_EXPOSURES = 16  # stops; a scene darker than that in its median is mostly background


def _aces_inverse(t: float) -> float:
    k0, k1, k2, k3, k4, k5 = _ACES
    c0 = (k1 - k4 * t) / (k0 - k3 * t)
    c1 = (k2 - k5 * t) / (k0 - k3 * t)
    return -0.5 * c0 + math.sqrt((0.5 * c0) ** 2 - c1)


def flip_exposures(ref_linear: np.ndarray) -> dict:
    """HDR-FLIP's exposure range from the reference, computed here rather than by the
    package (which exits the process when the range is empty, e.g. an image that is
    more than half black background).

    start = log₂(x_max / Y_max), stop = log₂(x_max / Y_median), as the paper, except
    that the median is taken over the pixels that are not black, and the range is at
    most 16 stops. A black reference gives the range [0, 0].
    """
    r = as_rgb(ref_linear, "reference image")
    Y = np.clip(r @ np.array([0.2126, 0.7152, 0.0722]), 0.0, None)
    x_max = _aces_inverse(_FLIP_T)
    y_hi = float(Y.max())
    if y_hi <= 0.0:
        return {"startExposure": 0.0, "stopExposure": 0.0, "numExposures": 2}
    lit = Y[Y > 0.0]
    y_lo = max(float(np.median(lit)), y_hi * 2.0 ** -_FLIP_MAX_EXPOSURES)
    start, stop = math.log2(x_max / y_hi), math.log2(x_max / y_lo)
    return {"startExposure": float(start), "stopExposure": float(max(stop, start)),
            "numExposures": int(max(2, math.ceil(stop - start)))}


def flip(test, ref, *, exposures: dict | None = None, ppd: float | None = None,
         full: bool = True) -> MetricResult:
    """HDR-FLIP (the `flip-evaluator` package) of the linear images, ACES tone mapper,
    67 pixels per degree unless `ppd` is given. `exposures` (from `flip_exposures`)
    fixes the exposure range — pass the converged reference's range to compare several
    tests (and the noise floor) on the same exposures.

    The package reads only 3 channels and exits the interpreter on arguments it
    dislikes, so everything is checked here first; a `SystemExit` from it is turned
    into a `MetricError` all the same."""
    import flip_evaluator

    t, r = _pair(test, ref)
    params = dict(exposures if exposures is not None else flip_exposures(r))
    if not (math.isfinite(params["startExposure"]) and math.isfinite(params["stopExposure"])
            and params["startExposure"] <= params["stopExposure"] and params["numExposures"] >= 1):
        raise MetricError(f"FLIP: invalid exposure range {params}")
    if ppd is not None:
        if not (math.isfinite(ppd) and ppd > 0):
            raise MetricError(f"FLIP: pixels per degree must be a positive number, got {ppd!r}")
        params["ppd"] = float(ppd)
    params["tonemapper"] = "aces"
    # HDR-FLIP wants non-negative radiance: a renderer's tiny negative (filter ringing)
    # is clipped identically in both.
    tf = np.ascontiguousarray(np.clip(t, 0.0, None), dtype=np.float32)
    rf = np.ascontiguousarray(np.clip(r, 0.0, None), dtype=np.float32)
    try:
        with contextlib.redirect_stdout(io.StringIO()) as said:
            m, mean, _ = flip_evaluator.evaluate(rf, tf, "HDR", applyMagma=False, computeMeanError=True,
                                                 parameters=params)
    except SystemExit:
        raise MetricError(f"FLIP refused its input: {said.getvalue().strip() or 'no reason given'}") from None
    m = np.asarray(m, np.float32).reshape(t.shape[:2])
    return MetricResult(float(np.mean(m)), m if full else None)


def ciede2000(test, ref, *, full: bool = True) -> MetricResult:
    """Mean CIEDE2000 colour difference: display-encoded sRGB → XYZ → CIE Lab (D65,
    L in [0, 100]), ΔE₀₀ per pixel (colour-science's `delta_E_CIE2000`)."""
    import colour

    t, r = _pair(test, ref)
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]

    def lab(linear):
        xyz = colour.RGB_to_XYZ(display(linear), colour.RGB_COLOURSPACES["sRGB"], apply_cctf_decoding=True)
        return colour.XYZ_to_Lab(xyz, d65)

    with np.errstate(all="ignore"):
        de = colour.difference.delta_E_CIE2000(lab(t), lab(r))
    de = np.nan_to_num(np.asarray(de, np.float64), nan=0.0)
    return MetricResult(float(de.mean()), de.astype(np.float32) if full else None)


# -- the registry ----------------------------------------------------------------

METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("rmse", "RMSE", rmse, False, "linear", "{:.4f}", "per-pixel RMS error (linear)"),
    Metric("relmse", "relMSE", relmse, False, "linear", "{:.4f}", "(t − r)² / (r² + 0.01)"),
    Metric("psnr", "PSNR dB", psnr, True, "sRGB display", "{:.2f}", "squared error (display)"),
    Metric("ssim", "SSIM", ssim, True, "sRGB display", "{:.4f}", "SSIM map"),
    Metric("flip", "FLIP", flip, False, "linear (HDR-FLIP)", "{:.4f}", "HDR-FLIP map"),
    Metric("ciede2000", "ΔE₀₀", ciede2000, False, "sRGB display → CIE Lab", "{:.3f}", "CIEDE2000 per pixel"),
)}
# The error of the chain, the waterfall, speed–accuracy and sweeps (reports.analysis, reports.program).
ERROR = "rmse"


def evaluate(test, ref, *, names=None, full: bool = False, flip_exposure_from=None) -> dict[str, MetricResult]:
    """Every metric (or those named) of `test` against `ref`. FLIP's exposure range
    is the reference's, or `flip_exposure_from`'s (the converged reference) when given."""
    t, r = _pair(test, ref)
    out = {}
    for name in names or METRICS:
        if name not in METRICS:
            raise MetricError(f"unknown metric {name!r}; known: {', '.join(METRICS)}")
        kw = {"full": full}
        if name == "flip":
            kw["exposures"] = flip_exposures(r if flip_exposure_from is None else flip_exposure_from)
        out[name] = METRICS[name](t, r, **kw)
    return out


def noise_floor(half_a, half_b, *, names=None, flip_exposure_from=None) -> dict[str, float]:
    """The same metrics between two independent half-sample renders of the reference."""
    return {k: v.value for k, v in evaluate(half_a, half_b, names=names,
                                            flip_exposure_from=flip_exposure_from).items()}


def within_noise(name: str, value: float, floor: float | None) -> bool:
    """True when a metric against the reference is no worse than the reference's own
    noise: the difference is not resolved, not a divergence."""
    if floor is None or value is None or math.isnan(floor) or math.isnan(value):
        return False
    return METRICS[name].better(value, floor)
