"""A user's GLSL program as one more local configuration of the analysis: the
grading view of `lightgap compare --shader VERT FRAG` and `lightgap report --shader`.

The program (`--shader`, else the scene's ``[render] shader``) is drawn by
`phong.opengl.render` and shown beside the scene's own local image with

- its metrics against the reference, as the local image's are measured;
- its difference from the exact local model — `phong` at the scene's own shading,
  the very image the page's metrics measure: the fraction of interior pixels
  within 2/255, the largest difference, and where it differs (which objects, which
  of the model's terms are present there, brighter or darker) — `phong.grade`;
- its point on the speed–accuracy chart (warm, by `reports.timing`'s protocol).

A program that does not compile or link is not a failed scene: its page says the
driver's FILE:LINE messages where the image would be, and the rest of the page
stands. `compare` and `report` hand the pair to the analysis through
`SHADER_ENV` (report workers inherit it).
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SHADER_ENV = "LIGHTGAP_SHADER"  # "VERT" + os.pathsep + "FRAG", absolute paths
TERMS = ("emission", "ambient", "diffuse", "specular")


def set_shader(pair) -> None:
    """`--shader VERT FRAG` for every analysis of this process and its workers
    (the command line has checked that both files exist)."""
    os.environ[SHADER_ENV] = os.pathsep.join(str(Path(p).resolve()) for p in pair)


def shader_for(scene) -> tuple[Path, Path] | None:
    """The program to grade on this scene: --shader, else its [render] shader."""
    given = os.environ.get(SHADER_ENV)
    if given:
        vert, frag = given.split(os.pathsep)
        return Path(vert), Path(frag)
    sh = getattr(scene.render, "shader", None)
    return (Path(sh.vertex), Path(sh.fragment)) if sh is not None else None


@dataclass
class ProgramResult:
    vertex: str
    fragment: str
    exact: str  # what it is graded against, e.g. "phong (Gouraud)"
    frame: object = None  # Frame, or None when it could not be drawn
    error: str = ""  # the driver's messages, FILE:LINE each, when it could not
    metrics: dict = field(default_factory=dict)  # against the reference, as the local image's
    grade: object = None  # phong.grade.Agreement against the exact local model
    where: list = field(default_factory=list)  # sentences: where it differs
    warnings: list = field(default_factory=list)  # NaN, layers not given, …
    time_s: float = math.nan  # warm median
    time_spread: tuple = (math.nan, math.nan)

    @property
    def label(self) -> str:
        return f"GLSL {Path(self.vertex).name} + {Path(self.fragment).name}"


def _shading_words(scene) -> str:
    from .speed import SHADING_LABEL

    modes = sorted({scene.shading_of(o) for o in scene.objects})
    return "phong (" + ", ".join(SHADING_LABEL[m] for m in modes) + ")"


def measure(scene, shader, local, ref_rgb, exposures, *, masked=lambda img: img) -> ProgramResult:
    """Draw, time and grade the program on `scene` (`local`: phong's frame at the
    scene's own shading; `masked`: the analysis' excluded pixels zeroed in an image)."""
    import warnings

    from phong import opengl
    from phong.grade import agreement

    from . import metrics as M
    from . import timing

    res = ProgramResult(str(shader[0]), str(shader[1]), _shading_words(scene))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            t, frames = timing.time_config(lambda k: opengl.render(scene, shader=shader), keep="last")
    except opengl.ShaderError as e:
        res.error = e.message()
        return res
    res.warnings = [str(w.message) for w in caught]
    frame = frames[-1]
    res.frame, res.time_s, res.time_spread = frame, t.median_s, t.spread
    res.metrics = {k: v.value for k, v in M.evaluate(masked(frame.rgb), masked(ref_rgb),
                                                     flip_exposure_from=ref_rgb).items()}
    res.grade = agreement(local, frame)
    res.where = where_it_differs(res.grade, local, scene, frame)
    if frame.metadata.get("layers_not_given"):
        res.warnings.append("not given by a program (the local model's are): "
                            + ", ".join(frame.metadata["layers_not_given"]) + " layers")
    return res


def _left_out(g, local, frame) -> tuple[list, float] | None:
    """The set of the model's terms whose sum best explains the differing pixels as
    program = model − terms (within the tolerance), and the share it explains
    (None when no set explains half of them)."""
    from itertools import combinations

    from phong.grade import TOLERANCE_8BIT

    off = g.off
    present = [t for t in TERMS if t in local.layers]
    if frame is None or not off.any() or not present:
        return None
    gap = (local.rgb[off] - frame.rgb[off]).astype(np.float64)
    best = None
    for k in range(1, len(present) + 1):
        for terms in combinations(present, k):
            rest = gap - sum(local.layers[t][off] for t in terms)
            share = float((np.abs(rest).max(axis=1) * 255 <= TOLERANCE_8BIT + 0.5).mean())
            if share >= 0.5 and (best is None or share > best[1] + 1e-9):
                best = (list(terms), share)
    return best


def where_it_differs(g, local, scene, frame=None) -> list[str]:
    """Sentences for the grading view: which objects, which terms, which way."""
    from phong.grade import TOLERANCE_8BIT, to_8bit

    off = g.off
    n_off = int(off.sum())
    if not n_off:
        return [f"nowhere: every interior pixel is within {TOLERANCE_8BIT}/255 of the local model"]
    out = []
    ids = np.rint(local.layers["object"][off]).astype(int)
    names = [f"{scene.objects[i].name} ({scene.objects[i].shape})" if 0 <= i < len(scene.objects) else "background"
             for i in ids]
    counts = sorted(((names.count(n), n) for n in set(names)), reverse=True)
    out.append("on " + ", ".join(f"{n} ({c / n_off:.0%})" for c, n in counts) + " of the differing pixels")
    best = _left_out(g, local, frame)
    if best is not None:
        terms, share = best
        out.append(f"on {share:.0%} of them the program is the model without its {' + '.join(terms)} "
                   f"term{'s' if len(terms) > 1 else ''} (within {TOLERANCE_8BIT}/255): it leaves "
                   f"{'them' if len(terms) > 1 else 'it'} out there")
    compared = g.diff >= 0
    for term in TERMS:
        if term not in local.layers:
            continue
        present = to_8bit(local.layers[term]).max(axis=2) > TOLERANCE_8BIT
        share_off, share_all = present[off].mean(), present[compared].mean()
        if share_off > share_all + 0.1:  # where the term is, more than elsewhere: telling
            out.append(f"the model's {term} term is there on {share_off:.0%} of them "
                       f"(on {share_all:.0%} of all interior pixels)")
    return out


def signed_darker(g, local, frame) -> float:
    """Fraction of the differing pixels where the program is darker than the model."""
    off = g.off
    if not off.any():
        return math.nan
    return float((frame.rgb[off].sum(axis=1) < local.rgb[off].sum(axis=1)).mean())


def analyse(a, R, ref_rgb, exposures, clock, say, *, masked=lambda img: img) -> None:
    """The analysis hook: grade the scene's program (if any) into `a.program` and
    put it on the speed–accuracy chart (`masked`: the analysis' pixel mask, as `measure`)."""
    shader = shader_for(a.scene)
    if shader is None:
        return
    say("GLSL program")
    with clock("program"):
        try:
            a.program = measure(a.scene, shader, a.local, ref_rgb, exposures, masked=masked)
        except Exception as e:  # no GL here, say: the rest of the page stands
            a.notes.append(f"the GLSL program {shader[0]} + {shader[1]} could not be graded: "
                           f"{type(e).__name__}: {e}")
            return
    res = a.program
    if res.frame is not None and a.speed:
        from . import speed
        from .metrics import ERROR

        p = speed.Point("local", res.label, res.time_s, res.metrics.get(ERROR, math.nan),
                        flip=res.metrics.get("flip", math.nan), params={"shading": "program"},
                        time_spread=res.time_spread)
        a.speed.append(p)
        speed.pareto(a.speed)


# -- the page ---------------------------------------------------------------------------

_SECTION = """
<section class="card" id="program">
  <h2>GLSL program <span class="dim">{{ r.label }}, graded against {{ r.exact }}</span></h2>
  {% if r.frame is none %}
  <p class="warn-text">The program cannot be drawn: the driver says</p>
  <pre class="small">{{ r.error }}</pre>
  {% else %}
  <div class="pair">
    <figure><img src="program.png" alt="the GLSL program's image">
      <figcaption>{{ r.label }} · <a href="program.exr" download>EXR</a></figcaption></figure>
    <figure><img src="local.png" alt="the local model"><figcaption>{{ r.exact }}: the exact local model</figcaption></figure>
    <figure><img src="program_diff.png" alt="where the program differs">
      <figcaption>|program − model| in 8-bit steps (inferno, 3–32+; blue: within {{ tol }}/255; black: not compared)</figcaption></figure>
  </div>
  <table class="grid compact">
    <tbody>
      <tr><td>interior pixels within {{ tol }}/255 of the model</td>
        <td class="num"><b>{{ '%.2f' | format(100 * r.grade.agreement) }} %</b> of {{ r.grade.compared }}</td></tr>
      <tr><td>largest difference</td><td class="num">{{ r.grade.max_diff }}/255</td></tr>
      <tr><td>coverage against the model (IoU)</td><td class="num">{{ '%.4f' | format(r.grade.iou) }}</td></tr>
      {% if darker == darker %}<tr><td>darker than the model on</td><td class="num">{{ '%.0f' | format(100 * darker) }} % of the differing pixels</td></tr>{% endif %}
      {% for k, label in metrics %}<tr><td>{{ label }} against the reference <span class="dim small">(local: {{ local_metrics[k] }})</span></td>
        <td class="num">{{ program_metrics[k] }}</td></tr>{% endfor %}
      <tr><td>time (warm median)</td><td class="num">{{ '%.1f' | format(1000 * r.time_s) }} ms</td></tr>
    </tbody>
  </table>
  <p>Where it differs: {{ r.where | join('; ') }}.</p>
  {% endif %}
  {% for w in r.warnings %}<p class="small warn-text">{{ w }}</p>{% endfor %}
  <p class="small dim">Interior pixels: covered in either image and more than 1 px from a silhouette; a pixel agrees
  when every channel of round(255·c) is within {{ tol }}. A right program for the scene's shading agrees on
  ≥ 99.9 % (docs/shaders.md, "Grading").</p>
</section>
"""


def _write_images(res: ProgramResult, folder: Path) -> None:
    """program.png/.exr and program_diff.png: the 8-bit difference from the model
    (inferno up to 32/255), blue within the tolerance, black where not compared."""
    from PIL import Image

    res.frame.write(folder / "program")
    from matplotlib import colormaps

    from phong.grade import TOLERANCE_8BIT

    d = res.grade.diff
    img = np.zeros((*d.shape, 3), np.uint8)  # black: not compared
    rgb = (colormaps["inferno"](np.clip(d / 32.0, 0.0, 1.0))[..., :3] * 255).astype(np.uint8)
    img[d > TOLERANCE_8BIT] = rgb[d > TOLERANCE_8BIT]
    img[(d >= 0) & (d <= TOLERANCE_8BIT)] = (40, 60, 140)  # within the tolerance
    Image.fromarray(img).save(folder / "program_diff.png")


def write_section(a, folder: Path) -> str:
    """The program's images into `folder` and its section of the page (HTML; the
    html hook), "" when the analysis has no program."""
    res = getattr(a, "program", None)
    if res is None:
        return ""
    import jinja2

    from phong.grade import TOLERANCE_8BIT

    from . import metrics as M

    folder = Path(folder)
    _copy_shaders(res, folder, a.scene)
    if res.frame is not None:
        _write_images(res, folder)
    keys = [k for k in ("rmse", "flip", "ssim", "ciede2000") if k in M.METRICS]
    fmt = lambda v, k: M.METRICS[k].format(v) if v is not None else "—"  # noqa: E731
    darker = signed_darker(res.grade, a.local, res.frame) if res.frame is not None else math.nan
    return jinja2.Environment(autoescape=True).from_string(_SECTION).render(
        r=res, tol=TOLERANCE_8BIT, darker=darker, metrics=[(k, M.METRICS[k].label) for k in keys],
        program_metrics={k: fmt(res.metrics.get(k), k) for k in keys},
        local_metrics={k: fmt(a.metrics.get(k), k) for k in keys})


def _copy_shaders(res: ProgramResult, folder: Path, scene) -> None:
    """The pair beside the page's scene.toml: at the scene's relative paths for its
    own [render] shader (so the page's scene renders again), else in program/."""
    sh = getattr(scene.render, "shader", None)
    base = Path(scene.path).resolve().parent if scene.path is not None else None
    for path in (res.vertex, res.fragment):
        path = Path(path)
        target = folder / "program" / path.name
        if sh is not None and base is not None and path in (Path(sh.vertex), Path(sh.fragment)):
            try:
                target = folder / path.resolve().relative_to(base)
            except ValueError:
                pass
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.is_file():
            shutil.copyfile(path, target)


def format_line(a) -> str:
    """The grade on the terminal (compare), "" without a program."""
    res = getattr(a, "program", None)
    if res is None:
        return ""
    if res.frame is None:
        return f"\n  {res.label}: does not build:\n    " + res.error.replace("\n", "\n    ")
    from phong.grade import TOLERANCE_8BIT

    from .metrics import ERROR

    g = res.grade
    return (f"\n  {res.label} against {res.exact}: {100 * g.agreement:.2f}% of {g.compared} interior pixels "
            f"within {TOLERANCE_8BIT}/255, max {g.max_diff}/255; {ERROR} against the reference "
            f"{res.metrics.get(ERROR, math.nan):.4g} (local {a.metrics.get(ERROR, math.nan):.4g}); "
            f"where it differs: {'; '.join(res.where)}")


def summary(a) -> dict | None:
    """The index's column: the grade, or why there is none."""
    res = getattr(a, "program", None)
    if res is None:
        return None
    if res.frame is None:
        return {"label": res.label, "agreement": None, "cell": "does not build", "max_diff": None}
    return {"label": res.label, "agreement": res.grade.agreement, "max_diff": res.grade.max_diff,
            "cell": f"{100 * res.grade.agreement:.1f} % (max {res.grade.max_diff}/255)"}
