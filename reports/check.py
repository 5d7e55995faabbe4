"""`lightgap check`: fresh renders against stored baselines, and the comparisons the
regression tests use.

    lightgap check [SCENE|DIR ...] --baseline DIR [--update]

For each scene (default: the built-in suite) both renderers run and are compared
with `DIR/<name>.phong.exr` and `DIR/<name>.reference.exr`, where <name> is the
scene file's stem made safe for a file name (letters, digits, `._-`; anything else
becomes `_`, no leading dot), never the scene's `name` key, so a baseline cannot
land outside DIR. Two scene files that would share a baseline (`a/red.toml` and
`b/red.toml`) are refused (exit status 2): check them against separate baselines.

| renderer  | test                                                                  |
|-----------|-----------------------------------------------------------------------|
| phong     | deterministic: every RGBA channel within `LOCAL_ATOL` of the baseline, |
|           | except at most `LOCAL_MAX_FRACTION` of the pixels (edge pixels a      |
|           | rounding difference can flip)                                         |
| reference | (1) per-pixel Z-test with Šidák correction, as Mitsuba's own render   |
|           | tests (src/render/tests/test_render.py): z = (a − b)/sqrt(var_a +     |
|           | var_b), two-sided p-values, α per channel = 1 − (1 − α)^(1/N) for     |
|           | α = 0.01 over N channels; passes when at most `Z_MAX_FRACTION` of     |
|           | them fail. (2) pooled: the image mean of each channel, fresh against  |
|           | baseline, with var(mean) = Σ var_i / N² from the variance layers      |
|           | (pixels are independent: box filter), Šidák-corrected over the three  |
|           | channels at `POOLED_ALPHA`. (1) sees local changes, (2) a global one  |
|           | (a light 2 % brighter) that is far inside each pixel's noise. Both    |
|           | must pass.                                                            |

The fresh reference uses the scene's seed + 1, the baseline the scene's seed, so
the two estimates are independent, as the Z-tests assume. Exit status: 0 when
everything passes, 1 when anything drifted or a baseline is missing (a table says
which; the fresh image, the baseline and a difference map of each drifted check go
to `<DIR>-drift/` beside the baseline folder, e.g. `tests/base` → `tests/base-drift/`,
and the run clears that folder's earlier files of the checks it runs), 2 for a scene
that does not load or whose geometry does not build. `--update` writes the
baselines instead, each atomically (a temporary file renamed into place). A
baseline keeps what the check compares: RGBA, plus the variance layer for the
reference.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scenes import Frame, Scene

from . import renderers
from .errors import UsageError
from .targets import scene_paths
from .terminal import table

RENDERERS = ("phong", "reference")  # the registry's renderers a baseline holds (reports.renderers)

# -- tolerances --------------------------------------------------------------------

LOCAL_ATOL = 1e-3  # per channel, linear: a quarter of an 8-bit step at mid-grey
LOCAL_MAX_FRACTION = 0.001  # of the pixels, beyond LOCAL_ATOL
Z_ALPHA = 0.01  # family-wise significance of the Z-test
Z_MAX_FRACTION = 0.0025  # of the channels may fail (Mitsuba: 99.75 % must pass)
SAMPLE_VARIANCE_FLOOR = 1e-4  # per sample (Mitsuba's floor); divided by the spp of each image
POOLED_ALPHA = 1e-4  # significance of the pooled test of the image means (over the 3 channels)


def drift_dir(baseline: str | Path) -> Path:
    """Where `lightgap check` puts what drifted: `<baseline>-drift/` beside the
    baseline folder."""
    b = Path(baseline).resolve()
    return b.parent / f"{b.name}-drift"


# -- results -------------------------------------------------------------------------


@dataclass
class Comparison:
    """One renderer's fresh frame against its baseline."""

    scene: str
    renderer: str
    passed: bool
    summary: str  # one line: what was measured, against what
    failing: np.ndarray | None = field(default=None, repr=False)  # (H, W) bool: pixels that drifted
    difference: np.ndarray | None = field(default=None, repr=False)  # (H, W, 3) signed, fresh − baseline
    stats: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        return "pass" if self.passed else "DRIFT"


def _shape_problem(fresh: Frame, stored: Frame) -> str | None:
    if fresh.rgba.shape != stored.rgba.shape:
        (h, w), (hs, ws) = fresh.rgba.shape[:2], stored.rgba.shape[:2]
        return f"image size changed: {w}×{h}, baseline {ws}×{hs}"
    return None


def _nonfinite(frame: Frame) -> int:
    return int(np.count_nonzero(~np.isfinite(frame.rgba)))


def compare_local(fresh: Frame, stored: Frame, *, scene: str = "", atol: float = LOCAL_ATOL,
                  max_fraction: float = LOCAL_MAX_FRACTION) -> Comparison:
    """The deterministic local model: RGBA within `atol` per channel, except at most
    `max_fraction` of the pixels."""
    if (problem := _shape_problem(fresh, stored)) is not None:
        return Comparison(scene, "phong", False, problem)
    if (bad := _nonfinite(fresh)) > 0:
        return Comparison(scene, "phong", False, f"{bad} channels are NaN or infinite")
    delta = fresh.rgba.astype(np.float64) - stored.rgba.astype(np.float64)
    off = (np.abs(delta) > atol).any(axis=-1)
    n_off, n = int(np.count_nonzero(off)), off.size
    allowed = int(math.floor(max_fraction * n))
    max_abs = float(np.abs(delta).max()) if delta.size else 0.0
    passed = n_off <= allowed
    summary = f"{n_off}/{n} px off by > {atol:g} (≤ {allowed} allowed); max |Δ| {max_abs:.2g}"
    return Comparison(scene, "phong", passed, summary, off, delta[..., :3],
                      {"off": n_off, "pixels": n, "max_abs": max_abs})


def z_test(a: np.ndarray, var_a: np.ndarray, b: np.ndarray, var_b: np.ndarray, *,
           alpha: float = Z_ALPHA) -> tuple[np.ndarray, np.ndarray, float]:
    """Two-sided Z-test of equal means per element, Šidák-corrected for all of them.

    a, b : estimates (any shape, the same); var_a, var_b : the variances of those
    estimates (already floored). Returns (z, p, α per element): an element differs
    significantly when p < α per element, so that the chance of any false alarm
    over the whole image is `alpha`.
    """
    from scipy.stats import norm

    z = (a - b) / np.sqrt(var_a + var_b)
    p = 2.0 * norm.sf(np.abs(z))
    n = max(z.size, 1)
    alpha_each = -math.expm1(math.log1p(-alpha) / n)  # 1 − (1 − α)^(1/N), without cancellation
    return z, p, alpha_each


def pooled_test(a: np.ndarray, var_a: np.ndarray, b: np.ndarray, var_b: np.ndarray, *,
                alpha: float = POOLED_ALPHA) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Two-sided Z-test of equal image means per channel, Šidák-corrected over the channels.

    a, b : (H, W, C) estimates; var_a, var_b : their per-pixel variances. The mean
    of N independent pixels has variance Σ var_i / N². Returns (z, p, α per
    channel, relative change of each channel's mean, a against b)."""
    from scipy.stats import norm

    a, b = a.reshape(-1, a.shape[-1]), b.reshape(-1, b.shape[-1])
    n = max(a.shape[0], 1)
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    va = var_a.reshape(a.shape).sum(axis=0) / n ** 2
    vb = var_b.reshape(b.shape).sum(axis=0) / n ** 2
    z = (ma - mb) / np.sqrt(va + vb)
    p = 2.0 * norm.sf(np.abs(z))
    alpha_each = -math.expm1(math.log1p(-alpha) / max(z.size, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(mb != 0, (ma - mb) / np.abs(mb), 0.0)
    return z, p, alpha_each, rel


def _floored_variance(frame: Frame) -> np.ndarray:
    var = frame.layers.get("variance")
    var = np.zeros_like(frame.rgb, np.float64) if var is None else np.asarray(var, np.float64)
    if var.ndim == 2:
        var = np.repeat(var[..., None], 3, axis=-1)
    spp = max(int(frame.metadata.get("spp", 1) or 1), 1)
    return np.maximum(np.nan_to_num(var, nan=np.inf), SAMPLE_VARIANCE_FLOOR / spp)


def compare_reference(fresh: Frame, stored: Frame, *, scene: str = "", alpha: float = Z_ALPHA,
                      max_fraction: float = Z_MAX_FRACTION, pooled_alpha: float = POOLED_ALPHA) -> Comparison:
    """The path tracer: a per-pixel, per-channel Z-test of the RGB estimates with
    their variance layers, and a pooled test of the image means (module docstring)."""
    if (problem := _shape_problem(fresh, stored)) is not None:
        return Comparison(scene, "reference", False, problem)
    if (bad := _nonfinite(fresh)) > 0:
        return Comparison(scene, "reference", False, f"{bad} channels are NaN or infinite")
    if "variance" not in stored.layers:
        return Comparison(scene, "reference", False,
                          "the baseline has no variance layer (write it with --update)")
    a, b = fresh.rgb.astype(np.float64), stored.rgb.astype(np.float64)
    var_a, var_b = _floored_variance(fresh), _floored_variance(stored)
    z, p, alpha_each = z_test(a, var_a, b, var_b, alpha=alpha)
    fail = p < alpha_each
    n_fail, n = int(np.count_nonzero(fail)), fail.size
    allowed = int(math.floor(max_fraction * n))
    pixels_ok = n_fail <= allowed
    worst = float(p.min()) if p.size else 1.0
    zm, pm, alpha_mean, rel = pooled_test(a, var_a, b, var_b, alpha=pooled_alpha)
    mean_ok = bool(np.all(pm >= alpha_mean))
    passed = pixels_ok and mean_ok
    max_z = float(np.abs(z).max()) if z.size else 0.0
    summary = (f"per pixel: {n_fail}/{n} channels fail (≤ {allowed} allowed; α = {alpha:g} Šidák, "
               f"max |z| {max_z:.1f}){'' if pixels_ok else ' DRIFT'}; image mean: "
               f"{float(np.mean(rel)):+.2%}, z = {', '.join(f'{v:.1f}' for v in zm)} (R, G, B; "
               f"α = {pooled_alpha:g}){'' if mean_ok else ' DRIFT'}")
    return Comparison(scene, "reference", passed, summary, fail.any(axis=-1), a - b,
                      {"fail": n_fail, "channels": n, "alpha_each": alpha_each, "min_p": worst,
                       "z": z, "pixels_passed": pixels_ok, "mean_passed": mean_ok, "mean_z": zm,
                       "mean_p": pm, "mean_alpha_each": alpha_mean, "mean_rel": rel})


COMPARE = {"phong": compare_local, "reference": compare_reference}


# -- rendering and baselines ------------------------------------------------------------


def render(scene: Scene, renderer: str, *, seed_offset: int = 0, spp: int | None = None, session=None) -> Frame:
    """The frame a baseline holds: the local model at the scene's own settings, or
    the reference at the scene's seed + `seed_offset` (and `spp` if given); on the
    dask cluster of `session` (`reports.cluster`) when given."""
    if session is not None and renderer in ("phong", "reference"):
        return (session.local(scene) if renderer == "phong" else
                session.reference(scene, spp=spp, seed=scene.reference.seed + seed_offset))
    if renderer not in RENDERERS:
        raise ValueError(f"renderer {renderer!r}: allowed: {', '.join(RENDERERS)}")
    options = {} if renderers.get(renderer).local else {"spp": spp, "seed": scene.reference.seed + seed_offset}
    return renderers.render(renderer, scene, **options)


def resized(scene: Scene, width: int) -> Scene:
    """The scene at `width` pixels across, its aspect ratio kept (the small variants
    the stored regression references are rendered at)."""
    from scenes.model import replace

    w, h = scene.camera.resolution
    return scene.replace(camera=replace(scene.camera, resolution=(width, max(1, round(width * h / w)))))


def baseline_path(directory: str | Path, scene_name: str, renderer: str) -> Path:
    return Path(directory) / f"{scene_name}.{renderer}.exr"


def baseline_frame(frame: Frame) -> Frame:
    """What a baseline keeps of a frame: RGBA, the variance layer, the metadata."""
    keep = {k: v for k, v in frame.layers.items() if k == "variance"}
    return Frame(frame.rgba, keep, dict(frame.metadata))


def write_baseline(frame: Frame, directory: str | Path, scene_name: str, renderer: str) -> Path:
    """Atomically (Frame.write_exr writes a temporary file and renames it)."""
    return baseline_frame(frame).write_exr(baseline_path(directory, scene_name, renderer))


def check_frame(scene_name: str, renderer: str, fresh: Frame, stored: Frame, *,
                artifacts: str | Path | None = None) -> Comparison:
    """Compare; on drift write the fresh image, the baseline and a difference map
    into `artifacts` (if given), on a pass remove that check's earlier ones."""
    result = COMPARE[renderer](fresh, stored, scene=scene_name)
    if artifacts is not None:
        if result.passed:
            for old in Path(artifacts).glob(f"{scene_name}.{renderer}.*"):
                old.unlink(missing_ok=True)
        else:
            result.stats["artifacts"] = write_artifacts(result, fresh, stored, artifacts)
    return result


def write_artifacts(result: Comparison, fresh: Frame, stored: Frame, directory: str | Path) -> list[Path]:
    """`<scene>.<renderer>.fresh.{exr,png}`, `.baseline.png`, `.diff.png` (red: brighter
    than the baseline, blue: darker, scaled to the largest difference; failing pixels
    outlined in yellow when the sizes match)."""
    from PIL import Image

    from scenes.frame import srgb_encode

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stem = f"{result.scene}.{result.renderer}"
    paths = list(fresh.write(directory / f"{stem}.fresh.exr"))
    paths.append(stored.write_png(directory / f"{stem}.baseline.png"))
    if result.difference is not None:
        d = result.difference.mean(axis=-1)
        scale = float(np.abs(d).max()) or 1.0
        rgb = np.zeros((*d.shape, 3))
        rgb[..., 0] = np.clip(d / scale, 0, 1)
        rgb[..., 2] = np.clip(-d / scale, 0, 1)
        if result.failing is not None:
            rgb[result.failing] = np.maximum(rgb[result.failing], [0.6, 0.6, 0.0])
        p = directory / f"{stem}.diff.png"
        Image.fromarray(srgb_encode(rgb)).save(p)
        paths.append(p)
    return paths


# -- the command ---------------------------------------------------------------------




def baseline_name(path: str | Path) -> str:
    """The name a scene file's baselines have: its stem made safe (module docstring)."""
    from .targets import slug

    return slug(Path(path).stem)


def _named(paths: list[Path]) -> list[tuple[str, Path]]:
    """(baseline name, path) per scene file, each file once; two files with the same
    name are a usage error."""
    seen: dict[str, Path] = {}
    out = []
    for p in paths:
        name = baseline_name(p)
        if name in seen:
            if seen[name].resolve() == p.resolve():
                continue  # the same file named twice (a folder and a file in it)
            raise UsageError(f"{seen[name]} and {p} would share the baselines {name}.*.exr; rename one "
                         f"or check them against separate --baseline folders")
        seen[name] = p
        out.append((name, p))
    return out


def _clear(directory: Path, name: str, renderer: str) -> None:
    if directory.is_dir():
        for old in directory.glob(f"{name}.{renderer}.*"):
            old.unlink(missing_ok=True)


def _remove_if_empty(directory: Path) -> None:
    try:
        directory.rmdir()
    except OSError:
        pass


def run_check(args) -> int:
    """`lightgap check`: args.scenes (paths, folders or built-in names; none: the
    suite), args.baseline (folder), args.update (write instead of compare); the
    renders on a dask cluster with --scheduler, --scheduler-file or --workers."""
    from .cluster import opened

    with opened(args) as session:
        return _run_check(args, session)


def _run_check(args, session) -> int:
    import scenes
    from scenes.geometry import build

    try:
        named = _named(scene_paths(list(args.scenes or [])))
    except UsageError as e:
        print(f"lightgap check: {e}", file=sys.stderr)
        return 2
    # A bad scene stops everything (exit 2, the SceneError paragraph) before any
    # render, including one whose geometry does not build.
    loaded = []
    for name, p in named:
        s = scenes.load(p)
        build(s)
        loaded.append((name, s))
    baseline = Path(args.baseline)
    artifacts = drift_dir(baseline)
    t0 = time.perf_counter()
    if args.update:
        for name, s in loaded:
            for r in RENDERERS:
                t = time.perf_counter()
                path = write_baseline(render(s, r, session=session), baseline, name, r)
                _clear(artifacts, name, r)  # drift images of the old baseline are stale now
                print(f"wrote {path}  ({time.perf_counter() - t:.1f} s)")
        _remove_if_empty(artifacts)
        print(f"{len(loaded)} scene(s), {len(loaded) * len(RENDERERS)} baselines in "
              f"{time.perf_counter() - t0:.1f} s")
        return 0

    rows = [("scene", "renderer", "result", "measured")]
    drifted = missing = 0
    for name, s in loaded:
        for r in RENDERERS:
            _clear(artifacts, name, r)
            path = baseline_path(baseline, name, r)
            if not path.is_file():
                rows.append((name, r, "MISSING", f"no {path} (write it with --update)"))
                missing += 1
                continue
            stored = Frame.read_exr(path)
            result = check_frame(name, r, render(s, r, seed_offset=1, session=session), stored, artifacts=artifacts)
            drifted += not result.passed
            rows.append((name, r, result.status, result.summary))
    _remove_if_empty(artifacts)
    print(table(rows))
    took = time.perf_counter() - t0
    if drifted or missing:
        said = [f"{drifted} drifted" if drifted else "", f"{missing} missing" if missing else ""]
        print(f"\n{' and '.join(x for x in said if x)} of {len(rows) - 1} checks ({took:.1f} s)"
              + (f"; images, baselines and difference maps of the drifted ones: {artifacts}/" if drifted else ""))
        return 1
    print(f"\nall {len(rows) - 1} checks pass ({took:.1f} s)")
    return 0
