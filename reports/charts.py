"""The report's charts (matplotlib, Agg): waterfall of the error by cause, log–log
speed against accuracy with the Pareto front, sweep curves with their seed bands,
and a CIE 1931 chromaticity diagram of both images with the sRGB gamut.

Each function writes one PNG and returns its path. Style: small, dense, one
accent colour per renderer (local = orange, reference = blue), as in the page.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LOCAL = "#d9730d"
REFERENCE = "#2f6fb3"
GOOD = "#3c8d40"
BAD = "#c0392b"
GREY = "#8a8f98"
DPI = 110

plt.rcParams.update({
    "font.size": 8.5, "axes.titlesize": 9.5, "axes.labelsize": 8.5, "axes.spines.top": False,
    "axes.spines.right": False, "axes.grid": True, "grid.color": "#e3e5e8", "grid.linewidth": 0.6,
    "legend.fontsize": 7.5, "legend.frameon": False, "figure.dpi": DPI, "savefig.dpi": DPI,
    "font.family": "DejaVu Sans",
})


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight", facecolor="white")
    plt.close(fig)
    return path


def waterfall(data: dict, path: Path) -> Path:
    """start bar, one floating bar per step (green: the error falls, red: it rises),
    end bar; the reference's noise floor as a dashed line."""
    labels = [data["start"][0]] + [c for c, _ in data["steps"]] + [data["end"][0]]
    fig, ax = plt.subplots(figsize=(max(5.0, 0.95 * len(labels) + 0.8), 2.9))
    level = data["start"][1]
    ax.bar(0, level, color=LOCAL, width=0.62)
    ax.text(0, level, f"{level:.4f}", ha="center", va="bottom", fontsize=7)
    resolved = data.get("resolved") or [True] * len(data["steps"])
    noise = data.get("noise") or [math.nan] * len(data["steps"])
    for i, ((_, d), ok, sd) in enumerate(zip(data["steps"], resolved, noise), start=1):
        lo, hi = sorted((level, level + d))
        # a step the reference does not resolve (|Δ| ≤ 3σ) is grey, with its ±σ
        ax.bar(i, max(hi - lo, 1e-12), bottom=lo, color=(GOOD if d <= 0 else BAD) if ok else GREY,
               alpha=1.0 if ok else 0.45, width=0.62)
        if math.isfinite(sd) and sd > 0:
            ax.errorbar(i, level + d, yerr=sd, color="black", lw=0.7, capsize=2)
        ax.text(i, hi, f"{d:+.4f}" if ok else f"{d:+.4f}\n(±{sd:.2g})", ha="center", va="bottom", fontsize=7,
                color="black" if ok else GREY)
        if i < len(labels) - 1:
            ax.plot([i - 0.31, i + 1.31], [level + d] * 2, color=GREY, lw=0.6, ls=":")
        level += d
    n = len(labels) - 1
    end = data["end"][1]
    ax.bar(n, max(end, 1e-12), color=REFERENCE, width=0.62)
    if data.get("floor") is not None and math.isfinite(data["floor"]):
        ax.axhline(data["floor"], color=GREY, ls="--", lw=0.9)
        ax.text(n + 0.35, data["floor"], "noise floor", va="bottom", ha="right", fontsize=7, color=GREY)
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels([textwrap.fill(l, 11, break_long_words=False, break_on_hyphens=False) for l in labels],
                       fontsize=7)
    ax.set_ylabel(f"{data.get('metric', 'error')} against the full reference")
    ax.set_ylim(bottom=0)
    ax.grid(axis="x", visible=False)
    return _save(fig, path)




def _log_axis(axis, lo: float, hi: float, fmt) -> None:
    """Log ticks that stay readable at any range: labelled at 1–9 × 10ⁿ within half a
    decade, at 1, 2, 5 × 10ⁿ up to 2.6 decades, 1, 3 × 10ⁿ up to 4, 10ⁿ beyond
    (thinned to ≤ 7); minor ticks unlabelled; plain numbers rather than 3×10⁻² (`fmt`)."""
    from matplotlib import ticker

    decades = math.log10(hi / lo) if lo > 0 and hi > lo else 0.0
    subs = ((1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0) if decades < 0.45 else
            (1.0, 2.0, 5.0) if decades < 2.6 else (1.0, 3.0) if decades < 4.0 else (1.0,))
    axis.set_major_locator(ticker.LogLocator(base=10, subs=subs, numticks=7 if len(subs) == 1 else 12))
    axis.set_minor_locator(ticker.LogLocator(base=10, subs="auto", numticks=12))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: fmt(v)))
    axis.set_minor_formatter(ticker.NullFormatter())


def _fmt_seconds(v: float) -> str:
    if v >= 1:
        return f"{v:g} s"
    if v >= 1e-3:
        return f"{v * 1e3:g} ms"
    return f"{v * 1e6:g} µs"


def _fmt_plain(v: float) -> str:
    return f"{v:.10g}" if v >= 1e-3 else f"{v:.0e}"


def speed_accuracy(points: list, path: Path, *, floor: float | None = None, metric: str = "RMSE") -> Path:
    """Error against the converged reference versus warm time (the median of the warm
    runs; error bars: their min–max), log–log; the Pareto front is the step line
    through the undominated points. A cold first frame is a hollow diamond joined to
    its warm point; a point whose runs spread > 2× is ringed in red. The legend sits
    outside the axes, clear of the data."""
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    loc = [p for p in points if p.kind == "local"]
    ref = sorted((p for p in points if p.kind == "reference"), key=lambda p: p.params.get("spp") or 0)
    marker = {"flat": "s", "smooth": "^", "phong": "o", "program": "*",  # program: a user's GLSL (reports.program)
              None: "P"}  # None: as the scene shades it (objects with a shading of their own)

    def xerr(ps):
        return np.array([[max(0.0, p.time_s - p.time_spread[0]) for p in ps],
                         [max(0.0, p.time_spread[1] - p.time_s) for p in ps]])

    for shading in ("flat", "smooth", "phong", "program", None):
        ps = [p for p in loc if p.params.get("shading") == shading]
        if ps:
            ax.errorbar([p.time_s for p in ps], [p.error for p in ps], xerr=xerr(ps), fmt="none",
                        ecolor=LOCAL, elinewidth=0.8, capsize=2, alpha=0.7, zorder=2)
            ax.scatter([p.time_s for p in ps], [p.error for p in ps], marker=marker[shading], s=26,
                       color=LOCAL, edgecolor="white", linewidth=0.5, zorder=3,
                       label={"flat": "local flat", "smooth": "local Gouraud", "phong": "local per-pixel",
                              "program": "GLSL program (OpenGL)", None: "local, as the scene shades it"}[shading])
    if ref:
        t = [p.time_s for p in ref]
        e = [p.error for p in ref]
        lo = [p.error_lo if math.isfinite(p.error_lo) else p.error for p in ref]
        hi = [p.error_hi if math.isfinite(p.error_hi) else p.error for p in ref]
        ax.plot(t, e, "-", color=REFERENCE, lw=1.2, zorder=3)
        ax.errorbar(t, e, xerr=xerr(ref), yerr=[np.subtract(e, lo), np.subtract(hi, e)], fmt="o", ms=4,
                    color=REFERENCE, ecolor=REFERENCE, elinewidth=0.8, capsize=2, zorder=3,
                    label="path tracer, spp ×2 (bars: seeds)")
        for p in ref:
            ax.annotate(f"{p.params['spp']}", (p.time_s, p.error), textcoords="offset points", xytext=(4, 3),
                        fontsize=6.5, color=REFERENCE)
    front = sorted((p for p in points if p.pareto), key=lambda p: p.time_s)
    if front:
        xs, ys = [], []
        for p in front:
            if xs:
                xs.append(p.time_s)
                ys.append(ys[-1])
            xs.append(p.time_s)
            ys.append(p.error)
        ax.plot(xs, ys, color="black", lw=0.9, ls="--", zorder=2, label="Pareto front")
        ax.scatter([p.time_s for p in front], [p.error for p in front], s=70, facecolor="none",
                   edgecolor="black", lw=0.8, zorder=4)
    cold = [p for p in points if p.cold_s is not None and math.isfinite(p.cold_s) and p.cold_s > 0]
    for p in cold:
        ax.annotate("", (p.cold_s, p.error), (p.time_s, p.error), zorder=2,
                    arrowprops=dict(arrowstyle="-", color=LOCAL, alpha=0.45, lw=0.8, shrinkA=4, shrinkB=4))
    if cold:
        ax.scatter([p.cold_s for p in cold], [p.error for p in cold], marker="D", s=30, facecolor="white",
                   edgecolor=LOCAL, lw=1.0, zorder=4, label="first frame, cold (set-up included)")
    busy = [p for p in points if p.flagged]
    if busy:
        ax.scatter([p.time_s for p in busy], [p.error for p in busy], s=120, facecolor="none", edgecolor=BAD,
                   lw=1.0, zorder=5, label="runs spread > 2× (busy)")
    if floor is not None and math.isfinite(floor) and floor > 0:
        ax.axhline(floor, color=GREY, ls=":", lw=0.9, label="reference noise floor")
    times = [v for p in points for v in (p.time_s, *p.time_spread, p.cold_s or p.time_s) if math.isfinite(v) and v > 0]
    errors = [v for p in points for v in (p.error, p.error_lo, p.error_hi) if math.isfinite(v) and v > 0]
    if floor is not None and math.isfinite(floor) and floor > 0:
        errors.append(floor)
    if times and errors:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(min(times) / 1.5, max(times) * 1.5)
        ax.set_ylim(min(errors) / 1.25, max(errors) * 1.25)
        _log_axis(ax.xaxis, min(times) / 1.5, max(times) * 1.5, _fmt_seconds)
        _log_axis(ax.yaxis, min(errors) / 1.25, max(errors) * 1.25, _fmt_plain)
    ax.grid(which="minor", color="#f0f1f3", lw=0.4)
    ax.set_xlabel("time a frame, warm: median of the runs (bars: min–max)")
    ax.set_ylabel(f"{metric} against the converged reference")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), borderaxespad=0.0, ncols=3)  # below, clear of the data
    return _save(fig, path)


def sweep(curve, path: Path, *, metric: str = "RMSE") -> Path:
    """One sweep: the error (mean over seeds) with its min–max band."""
    fig, ax = plt.subplots(figsize=(4.6, 2.7))
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in curve.values)
    x = list(curve.values) if numeric else list(range(len(curve.values)))
    ax.plot(x, curve.error, "-o", color=LOCAL if curve.renders != "reference" else REFERENCE, ms=3.5, lw=1.2,
            label=metric)
    ax.fill_between(x, curve.lo, curve.hi, color=LOCAL if curve.renders != "reference" else REFERENCE,
                    alpha=0.2, lw=0)
    if numeric and len(x) > 2 and min(x) > 0 and max(x) / min(x) >= 20:
        ax.set_xscale("log")
    if not numeric:
        ax.set_xticks(x)
        ax.set_xticklabels([str(v) for v in curve.values], fontsize=7)
    ax.set_xlabel(curve.key)
    ax.set_ylabel(metric)
    ax.set_title(curve.title, loc="left")
    return _save(fig, path)


def chromaticity(local_linear: np.ndarray, ref_linear: np.ndarray, path: Path, *,
                 max_points: int = 4000, seed: int = 0, rgb_reference: np.ndarray | None = None) -> Path:
    """Both images' pixels on the CIE 1931 xy diagram with the sRGB gamut
    (colour-science's plotting). Linear sRGB → XYZ → xy; black pixels are left out.
    Pixels whose linear value exceeds 1 in any channel (clipped on display) are ringed.
    `rgb_reference`: a scene with spectra's RGB reference, beside the spectral one."""
    import colour
    from colour.plotting import plot_RGB_colourspaces_in_chromaticity_diagram_CIE1931

    fig, ax = plt.subplots(figsize=(4.4, 4.4))
    plot_RGB_colourspaces_in_chromaticity_diagram_CIE1931(
        ["sRGB"], axes=ax, show=False, title=False,
        show_whitepoints=False, plot_kwargs=[{"color": "black", "linewidth": 1.0}],
        legend=False, diagram_opacity=0.28)
    rng = np.random.default_rng(seed)
    space = colour.RGB_COLOURSPACES["sRGB"]
    images = [(ref_linear, REFERENCE, "reference", "o"), (local_linear, LOCAL, "local", "x")]
    if rgb_reference is not None:
        images = [(ref_linear, REFERENCE, "spectral reference", "o"), (rgb_reference, "tab:green", "RGB reference", "+"),
                  (local_linear, LOCAL, "local", "x")]
    for img, colour_, label, m in images:
        rgb = np.asarray(img, np.float64).reshape(-1, 3)
        rgb = rgb[rgb.sum(axis=1) > 1e-6]
        if len(rgb) > max_points:
            rgb = rgb[rng.choice(len(rgb), max_points, replace=False)]
        if not len(rgb):
            continue
        xy = colour.XYZ_to_xy(colour.RGB_to_XYZ(rgb, space, apply_cctf_decoding=False))
        ax.scatter(xy[:, 0], xy[:, 1], s=4 if m == "o" else 5, marker=m, color=colour_, alpha=0.45,
                   lw=0.5, label=f"{label} ({len(rgb)} px)")
        over = np.any(rgb > 1.0, axis=1)
        if over.any():
            ax.scatter(xy[over, 0], xy[over, 1], s=16, facecolor="none", edgecolor=colour_, lw=0.5,
                       label=f"{label}: > 1, clipped on display ({over.mean():.1%})")
    ax.set_xlim(-0.05, 0.8)
    ax.set_ylim(-0.05, 0.9)
    ax.set_title("CIE 1931 chromaticity, sRGB gamut", loc="left")
    ax.legend(loc="upper right", fontsize=6.5, markerscale=2)
    return _save(fig, path)
