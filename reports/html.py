"""The HTML report: an index of scenes and one page per scene.

Self-contained and offline: the pages, their CSS and JS, and every image sit in one
folder tree with relative links (PNG for display, EXR for download); nothing is
fetched from anywhere. Jinja2 autoescapes everything, so text from a scene file
(its description, its source) is shown as text, never markup.

The flip viewer works on the linear images: each is shipped as little-endian
float16 RGB in base64 inside `data.js` (loaded by a `<script>` tag, which file://
allows where fetch() does not); the page applies exposure and the sRGB curve — the
same display transform as `reports.metrics.display` — on a canvas.
"""

from __future__ import annotations

import base64
import json
import math
import os
import platform
import shutil
from pathlib import Path

import numpy as np

from scenes.frame import srgb_encode

from . import metrics as M
from . import program as program_
from . import results as results_
from .timing import cpu_model

TEMPLATES = Path(__file__).parent / "templates"
ASSETS = ("style.css", "viewer.js", "sort.js")
KEY_METRICS = ("rmse", "flip", "ssim", "ciede2000")


def machine() -> dict:
    """Which machine the times were measured on."""
    return {"platform": platform.platform(), "cpu": cpu_model(), "cores": os.cpu_count() or 0,
            "python": platform.python_version()}


def _env():
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _num
    env.filters["ms"] = lambda s: "—" if s is None or not math.isfinite(s) else (
        f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.2f} s")
    env.filters["sortval"] = lambda v: "" if not isinstance(v, (int, float)) or not math.isfinite(v) else repr(float(v))
    from .analysis import format_noise

    env.filters["noise"] = format_noise
    env.filters["signed"] = lambda v: "—" if v is None or not math.isfinite(v) else f"{v:+.4f}"
    return env


def _num(v, fmt="{:.4g}"):
    if v is None:
        return "—"
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
    return fmt.format(v)


def copy_assets(root: Path) -> Path:
    out = Path(root) / "assets"
    out.mkdir(parents=True, exist_ok=True)
    for name in ASSETS:
        shutil.copyfile(TEMPLATES / name, out / name)
    return out


# -- images -----------------------------------------------------------------------


def _png(path: Path, rgb8: np.ndarray) -> str:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(rgb8)).save(path, format="PNG", optimize=False)
    return path.name


def _png_linear(path: Path, linear: np.ndarray) -> str:
    return _png(path, srgb_encode(linear))


def _png_signed(path: Path, diff: np.ndarray, scale: float | None = None) -> tuple[str, float]:
    """A signed difference (after − before, mean over channels): blue = darker,
    red = brighter, white = no change; symmetric scale at the 99th percentile."""
    d = np.asarray(diff, np.float64).mean(axis=2)
    s = scale or float(np.percentile(np.abs(d), 99)) or float(np.abs(d).max()) or 1.0
    t = np.clip(d / s, -1, 1)
    pos, neg = np.clip(t, 0, 1), np.clip(-t, 0, 1)
    rgb = np.stack([1 - neg * 0.8, 1 - (pos + neg) * 0.75, 1 - pos * 0.8], axis=2)
    return _png(path, np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)), s


def _png_map(path: Path, m: np.ndarray, vmax: float | None = None, cmap: str = "magma") -> str:
    import matplotlib

    v = np.asarray(m, np.float64)
    vmax = vmax or float(np.percentile(v, 99.5)) or 1.0
    rgba = matplotlib.colormaps[cmap](np.clip(v / vmax, 0, 1))
    return _png(path, np.round(rgba[..., :3] * 255).astype(np.uint8))


def _half_b64(linear: np.ndarray) -> str:
    a = np.clip(np.nan_to_num(np.asarray(linear, np.float64)[..., :3]), -65000, 65000).astype("<f2")
    return base64.b64encode(a.tobytes()).decode("ascii")


# -- the scene page -------------------------------------------------------------------


def copy_mesh_files(scene, folder: Path, notes: list) -> None:
    """The mesh files the scene names, beside its scene.toml at the same relative
    paths, so the page's scene file renders again from the report folder."""
    if scene.path is None:
        return
    from scenes.obj import companion_files

    base = Path(scene.path).resolve().parent
    for obj in scene.objects:
        if obj.file is None:
            continue
        for file in (obj.file, *companion_files(obj.file)):  # an OBJ's MTL libraries too
            try:
                rel = Path(file).resolve().relative_to(base)
            except ValueError:
                notes.append(f"{obj.name}: mesh file {file} lies outside the scene's folder; not copied")
                continue
            target = folder / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(file, target)


def write_scene(a, folder: Path, *, assets: str = "assets", index_href: str | None = None,
                quick: bool = False, took_s: float | None = None, machine_: dict | None = None,
                sceneview: bool = True) -> dict:
    """Write one scene's page and its images into `folder`; return its summary for
    the index (JSON-serializable)."""
    from . import charts
    from .analysis import ERROR

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    scene = a.scene
    notes = list(a.notes)

    a.local.write(folder / "local")
    a.reference.write(folder / "reference")
    ref_rgb = a.reference.rgb
    loc_rgb = a.local.rgb
    layers = []
    for name in ("emission", "ambient", "diffuse", "specular"):
        if name in a.local.layers:
            layers.append({"name": name, "src": _png_linear(folder / f"layer_{name}.png", a.local.layers[name]),
                           "max": float(np.max(a.local.layers[name]))})
    for name in ("direct", "indirect"):
        if name in a.reference.layers and a.reference.layers[name].ndim == 3:
            layers.append({"name": f"reference {name}", "src": _png_linear(folder / f"ref_{name}.png",
                                                                              a.reference.layers[name]),
                           "max": float(np.max(a.reference.layers[name]))})
    flip_png = _png_map(folder / "flip.png", a.maps["flip"], vmax=1.0) if "flip" in a.maps else None
    maps = []
    for name in ("rmse", "ssim", "ciede2000"):
        if name in a.maps:
            m = a.maps[name]
            src = _png_map(folder / f"map_{name}.png", 1 - m if name == "ssim" else m,
                           vmax=1.0 if name == "ssim" else None, cmap="viridis")
            maps.append({"name": M.METRICS[name].map_label + (" (1 − SSIM)" if name == "ssim" else ""), "src": src})

    chain = []
    for i, c in enumerate(a.chain):
        chain.append({"key": c.key, "label": c.label, "error": c.error, "flip": c.side.get("flip"),
                      "src": _png_linear(folder / f"chain_{i}_{c.key}.png", c.rgb), "spp": c.spp})
    steps = []
    for i, s in enumerate(a.steps):
        src, scale = _png_signed(folder / f"step_{i + 1}_{s.key}.png", s.diff)
        steps.append({"n": i + 1, "cause": s.cause, "detail": s.detail, "before": s.before, "after": s.after,
                      "change": s.change, "delta": s.delta, "src": src, "scale": scale, "noise": s.noise,
                      "resolved": s.resolved, "verdict": s.verdict})
    opengl_png = None
    if a.opengl is not None:
        a.opengl.write(folder / "opengl")
        opengl_png = "opengl.png"
    program_html = program_.write_section(a, folder)  # a user's GLSL program, graded (reports.program)

    figs = {}
    if a.chain:
        figs["waterfall"] = charts.waterfall(a.waterfall, folder / "waterfall.png").name
    if a.speed:
        figs["speed"] = charts.speed_accuracy(a.speed, folder / "speed.png", floor=a.floor.get(ERROR),
                                              metric=M.METRICS[ERROR].label).name
    sweeps = []
    for i, sw in enumerate(a.sweeps):
        sweeps.append({"curve": sw, "src": charts.sweep(sw, folder / f"sweep_{i}.png", metric="relative RMSE").name,
                       "rows": list(zip(sw.values, sw.error, sw.lo, sw.hi))})
    try:
        rgb_reference = next((c.rgb for c in a.chain if c.key == "ref_full_rgb"), None)  # a scene with spectra
        figs["chromaticity"] = charts.chromaticity(loc_rgb, ref_rgb, folder / "chromaticity.png",
                                                   rgb_reference=rgb_reference).name
    except Exception as e:
        notes.append(f"chromaticity diagram failed: {type(e).__name__}: {e}")
    view = None
    if sceneview:
        from .sceneview import render_view

        try:
            view = render_view(scene, folder / "sceneview.png")
        except Exception as e:
            notes.append(f"scene view failed: {type(e).__name__}: {e}")

    (folder / "scene.toml").write_text(scene.source, encoding="utf-8")
    copy_mesh_files(scene, folder, notes)
    viewer_images = [{"key": f"chain_{i}", "label": f"chain {i} · {c.label}", "b64": _half_b64(c.rgb)}
                     for i, c in enumerate(a.chain)]
    if a.opengl is not None:
        viewer_images.insert(0, {"key": "opengl", "label": "real OpenGL", "b64": _half_b64(a.opengl.rgb)})
    data = {"width": a.local.width, "height": a.local.height, "images": viewer_images,
            "local": _half_b64(loc_rgb), "reference": _half_b64(ref_rgb),
            "flip": base64.b64encode(np.round(np.clip(a.maps["flip"], 0, 1) * 255).astype(np.uint8).tobytes()).decode()
            if "flip" in a.maps else None}
    (folder / "data.js").write_text("window.LIGHTGAP_DATA = " + json.dumps(data) + ";\n", encoding="ascii")

    rows = []
    for name, m in M.METRICS.items():
        v, f = a.metrics.get(name), a.floor.get(name)
        rows.append({"name": name, "label": m.label, "domain": m.domain, "value": m.format(v), "floor": m.format(f),
                     "better": "higher" if m.higher_is_better else "lower", "noise": M.within_noise(name, v, f)})
    top = max((s for s in a.steps if s.resolved), key=lambda s: abs(s.delta), default=None)
    summary = {"name": scene.name, "status": a.status, "message": "; ".join(a.problems), "href": None,
               "problems": list(a.problems), "warnings": list(a.warnings),
               "reference_spp": a.reference.metadata.get("spp"),
               "relative_error": a.reference.metadata.get("relative_error"), "thumb": "local.png",
               "thumb_ref": "reference.png", "metrics": {k: a.metrics.get(k) for k in M.METRICS},
               "floor": {k: a.floor.get(k) for k in M.METRICS},
               "noise": {k: M.within_noise(k, a.metrics.get(k), a.floor.get(k)) for k in M.METRICS},
               "top_cause": top.cause if top else "", "top_delta": top.delta if top else None,
               "best_k": a.best_fit.get("k"), "time_s": took_s, "quick": quick,
               "description": scene.description.strip().split("\n\n")[0][:300],
               "program": program_.summary(a)}
    html = _env().get_template("scene.html").render(
        a=a, scene=scene, rows=rows, layers=layers, maps=maps, flip_png=flip_png, chain=chain, steps=steps,
        opengl_png=opengl_png, program_html=program_html,
        figs=figs, sweeps=sweeps, view=view, notes=notes, assets=assets, index_href=index_href, quick=quick,
        took_s=took_s, machine=machine_ or machine(), summary=summary, metrics=M.METRICS, error_name=ERROR,
        local_meta=json.dumps(a.local.metadata, default=str, indent=1),
        ref_meta=json.dumps(a.reference.metadata, default=str, indent=1), failed=False)
    (folder / "index.html").write_text(html, encoding="utf-8")
    results_.write(folder / "results.json", results_.scene_results(a))
    return summary


def write_failed(folder: Path, *, name: str, message: str, detail: str = "", source: str = "",
                 description: str = "", assets: str = "assets", index_href: str | None = None,
                 quick: bool = False, took_s: float | None = None, machine_: dict | None = None) -> dict:
    """The page of a scene that failed: what failed and why, and its file."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    html = _env().get_template("failed.html").render(
        name=name, message=message, detail=detail, source=source, description=description, assets=assets,
        index_href=index_href, quick=quick, took_s=took_s, machine=machine_ or machine())
    (folder / "index.html").write_text(html, encoding="utf-8")
    results_.write(folder / "results.json", results_.failed_results(name, message))
    return {"name": name, "status": "failed", "message": message, "href": None, "thumb": None, "thumb_ref": None,
            "metrics": {}, "floor": {}, "noise": {}, "top_cause": "", "top_delta": None, "best_k": None,
            "time_s": took_s, "quick": quick, "description": description.strip()[:300]}


def write_index(root: Path, summaries: list[dict], *, total_s: float | None = None, quick: bool = False,
                machine_: dict | None = None, jobs: int = 1) -> Path:
    root = Path(root)
    html = _env().get_template("index.html").render(
        rows=summaries, metrics=M.METRICS, key_metrics=KEY_METRICS, total_s=total_s, quick=quick,
        assets="assets", index_href=None,
        machine=machine_ or machine(), jobs=jobs, failed=sum(s["status"] == "failed" for s in summaries),
        warned=sum(s["status"] == "warn" for s in summaries))
    path = root / "index.html"
    path.write_text(html, encoding="utf-8")
    results_.write_report(root, [results_.report_row(s, str(Path(s.get("href") or s["name"]).parent))
                                 for s in summaries])
    return path


__all__ = ["write_scene", "write_failed", "write_index", "copy_assets", "machine"]
