"""`lightgap`: the command line.

Bad input (a scene that does not validate, a bad option) ends with a one-paragraph
message on stderr and exit status 2, never a traceback. Each verb's work lives in
its own module; this file only parses arguments and dispatches.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from scenes import SceneError, budget
from scenes.budget import parse_size
from scenes.errors import printable
from scenes.model import RANGES
from scenes.runtime import RuntimeSetupError

from reports.cluster import ClusterError
from reports import renderers
from reports.errors import UsageError
from reports.targets import load_scene


def _option(convert, ok, allowed: str):
    """An argparse type: `convert` the text, check it with `ok`, or say what is allowed."""
    def check(text: str):
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}") from None
        if not ok(v):  # said as the scene file says it (scenes.model.Range)
            raise argparse.ArgumentTypeError(f"{text} is out of range; allowed: {allowed}")
        return v
    return check


def _ranged(name: str):
    """An argparse type for a render option, its range from `scenes.model.RANGES` (the
    scene file's and the renderers' range)."""
    r = RANGES[name]
    return _option(int if r.integer else float, r.contains, r.allowed)


_positive_int = _option(int, lambda v: v >= 1, "a whole number ≥ 1")


# -- verbs ---------------------------------------------------------------------


_ABBREVIATIONS = ("al", "e.g", "i.e", "cf", "etc", "vs", "Fig", "fig", "eq", "Eq", "approx")


def first_sentence(text: str) -> str:
    """The first sentence of a description, on one line ("Foley et al." does not end one)."""
    import re

    text = " ".join(text.split())
    for m in re.finditer(r"\.\s+(?=[A-Z(])", text):
        word = text[:m.start()].rsplit(" ", 1)[-1]
        if word not in _ABBREVIATIONS and not re.fullmatch(r"[A-Z]", word):
            return text[:m.start() + 1]
    return text


def cmd_scenes(args) -> int:
    import scenes

    paths = scenes.builtin_scenes()
    if not paths:
        print("no built-in scenes found", file=sys.stderr)
        return 1
    width = max(len(p.stem) for p in paths)
    for p in paths:
        s = scenes.load(p)
        print(f"{s.name:<{width}}  {first_sentence(s.description) or '(no description)'}")
    return 0


def warn_lint(verb: str, scene) -> None:
    from reports.compare import warn_lint as warn

    warn(verb, scene)


def cmd_validate(args) -> int:
    """Load each scene and build its geometry (mesh files, degenerate meshes fail there)."""
    from scenes.geometry import build

    bad = 0
    for path in args.paths:
        try:
            s = load_scene(path)
            geom = build(s)
            print(f"ok     {printable(path)}  ({len(s.objects)} objects, {geom.triangle_count} triangles, {len(s.lights)} lights)")
            warn_lint("validate", s)
        except SceneError as e:
            bad += 1
            print(f"error  {e.message()}", file=sys.stderr)
    return 2 if bad else 0


def cmd_render(args) -> int:
    scene = load_scene(args.scene)
    warn_lint("render", scene)
    out = Path(args.output)
    if out.suffix.lower() != ".exr":
        raise UsageError(f"-o {args.output}: the output must be an .exr file (the .png preview is written beside it)")
    _check_renderer_options(args, scene)
    t0 = time.perf_counter()
    r = renderers.get(args.renderer)
    frame = renderers.render(r.name, scene, **{o: getattr(args, o, None) for o in r.options if o != "progress"},
                             **({"progress": True} if "progress" in r.options else {}))
    exr, png = frame.write(out)
    took = time.perf_counter() - t0
    print(f"{scene.name}: {args.renderer} {frame.width}×{frame.height} in {took:.2f} s → {exr}, {png}")
    return 0


def _given_options(args) -> dict:
    """The renderer options given on the command line (None: not given)."""
    names = {o for r in renderers.RENDERERS.values() for o in r.options + r.env_options}
    return {o: getattr(args, o) for o in sorted(names) if o != "progress" and getattr(args, o, None) is not None}


def _check_renderer_options(args, scene) -> None:
    """Another renderer's option is refused (it would be ignored); a scene's [render]
    shader, drawn by --renderer opengl only, is said to be ignored by the others."""
    import warnings

    renderers.refuse_foreign(args.renderer, _given_options(args))
    if "shader" not in renderers.get(args.renderer).options and scene.render.shader is not None:
        warnings.warn(f"{scene.name}: [render] shader is drawn by --renderer opengl only; "
                      f"--renderer {args.renderer} ignores it", RuntimeWarning, stacklevel=2)


def cmd_export(args) -> int:
    from reference.export import export_mitsuba

    out = Path(args.output)
    if out.suffix.lower() != ".xml" or out.is_dir():
        raise UsageError(f"-o {args.output}: the output must be an .xml file (its meshes go beside it, "
                         f"in {out.stem}-meshes/)")
    scene = load_scene(args.scene)
    notes = export_mitsuba(scene, out, portable=args.portable)
    print(f"{scene.name}: wrote {args.output}")
    for n in notes or ():
        print(f"  note: {n}")
    return 0


def cmd_scene_from(args) -> int:
    """The scene a bare OBJ makes, written as TOML to edit (scenes.objscene.write_scene_toml)."""
    from scenes.objscene import write_scene_toml

    out = Path(args.output)
    if out.suffix.lower() != ".toml" or out.is_dir():
        raise UsageError(f"-o {args.output}: the output must be a .toml file")
    if out.exists() and not args.force:
        raise UsageError(f"-o {args.output}: the file exists (pass --force to replace it)")
    if Path(args.obj).suffix.lower() != ".obj":
        raise UsageError(f"{args.obj}: scene-from reads an .obj file")
    write_scene_toml(Path(args.obj), out)
    print(f"wrote {out} (from {args.obj}; `lightgap render {out}` renders what `lightgap render {args.obj}` does)")
    return 0


def cmd_doctor(args) -> int:
    from reports import doctor

    info = doctor.report()
    width = max(len(k) for k in info)
    for k, v in info.items():
        print(f"{k:<{width}}  {v}")
    return 0


def cmd_cache(args) -> int:
    """`lightgap cache`: where the reference cache is, its size and entries; `clear` empties it."""
    from reference import cache

    from reports import speedcache

    def size(n: int) -> str:
        return f"{n / 2 ** 20:.1f} MiB" if n >= 2 ** 20 else f"{n / 2 ** 10:.1f} KiB"

    def entries(n: int) -> str:
        return f"{n} entr{'y' if n == 1 else 'ies'}"

    if args.action == "clear":
        count, total = cache.clear()
        print(f"reference cache {cache.location()}: removed {entries(count)} ({size(total)})")
        count, total = speedcache.clear()
        print(f"stored speed timings: removed {entries(count)} ({size(total)})")
        return 0
    found = cache.entries()
    print(f"reference cache {cache.location()}: {entries(len(found))}, {size(sum(e.bytes for e in found))}"
          + ("" if cache.enabled() else " (off: LIGHTGAP_NO_CACHE is set)"))
    for e in found:
        spp = f"{e.spp} spp" if e.spp is not None else "?"
        print(f"  {e.created or '?':20s}  {size(e.bytes):>10s}  {spp:>9s}  scene {e.scene}  {e.path.name[:16]}…")
    timed = speedcache.entries()
    print(f"stored speed timings (this machine's; --retime measures again): {entries(len(timed))}, "
          f"{size(sum(p.stat().st_size for p in timed))}")
    return 0


def cmd_compare(args) -> int:
    from reports.compare import run_compare

    _grade_shader(args)
    return run_compare(args)


def cmd_report(args) -> int:
    from reports.batch import run_report

    _grade_shader(args)
    return run_report(args)


def _grade_shader(args) -> None:
    """--shader VERT FRAG: graded on every scene of the run (reports.program)."""
    if getattr(args, "shader", None):
        from reports import program

        missing = [p for p in args.shader if not Path(p).is_file()]
        if missing:
            raise UsageError(f"--shader: {', '.join(missing)}: no such file (a GLSL vertex and a fragment shader)")
        program.set_shader(args.shader)


def cmd_check(args) -> int:
    from reports.check import run_check

    return run_check(args)


# -- the parser ----------------------------------------------------------------


def _cluster_options(s) -> None:
    """--scheduler, --scheduler-file, --workers (and --jobs, its old name): where the
    work runs (reports.cluster). Without any, it runs on this machine as it always did."""
    g = s.add_argument_group("on a dask cluster (without these: in this process, no cluster)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing dask.distributed cluster, e.g. tcp://host:8786")
    x.add_argument("--scheduler-file", metavar="PATH", help="the same, its address from a scheduler file")
    x.add_argument("--workers", "--jobs", dest="workers", type=_positive_int, metavar="N",
                   help="start a local cluster of N worker processes here (--jobs is an alias)")


TIME_BUDGET_HELP = ("seconds for the reference per scene: samples are added until every step of the chain is "
                    "resolved (its noise at most a third of it) or this much rendering is spent; default 20 (--quick: 0, "
                    "one round)")


SHADER_HELP = ("grade this GLSL program (vertex and fragment shader files) against the local model and the "
               "reference: one more local configuration on every page (docs/shaders.md)")


def _verb(sub, name: str, summary: str, example: str, description: str = "", table: str = ""):
    """A verb's parser: its one-line summary (the verb list), a description (wrapped;
    `table` below it as written) and an example."""
    import textwrap

    text = textwrap.fill(description or summary, 79) + ("\n" + table if table else "")
    return sub.add_parser(name, help=summary, description=text,
                          epilog="example:\n  " + example.replace("\n", "\n  "),
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def parser() -> argparse.ArgumentParser:
    from scenes.model import BSDFS, SHADINGS, SHADOWS
    from scenes.spectra import SPECTRAL_CHOICES

    R = renderers.RENDERERS
    p = argparse.ArgumentParser(
        prog="lightgap",
        description="Render one scene two ways — OpenGL's local illumination model and a Mitsuba 3 "
                    "path-traced reference — and show where and why they differ.",
        epilog="examples:\n  lightgap scenes\n  lightgap compare cornell-box -o out/cornell\n"
               "  lightgap report --quick\n  lightgap VERB --help   (each verb's options)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="verb", metavar="VERB", required=True)

    s = _verb(sub, "render", "render one scene to OUT.exr (+ OUT.png preview)",
              "lightgap render cornell-box --renderer reference --spp 256 -o out/cornell.exr",
              "Render one scene with one renderer to a linear OpenEXR file (its layers included) and an "
              "sRGB PNG preview beside it. The renderers:",
              "\n".join(f"  {r.name:<10} {r.description}" for r in R.values()))
    s.add_argument("scene", help="a scene file (.toml or .obj), or a built-in scene's name")
    s.add_argument("--renderer", choices=tuple(R), default="phong",
                   help="which renderer (default: phong, the local model; see above)")
    g = s.add_argument_group("the local model (--renderer phong or opengl)")
    g.add_argument("--shading", choices=SHADINGS,
                   help="shade every object flat, smooth (Gouraud: per vertex) or per pixel (`phong` shading); "
                        "default: each object's own")
    g.add_argument("--shadows", choices=SHADOWS, help="none, or shadow maps (default: the scene's [render] shadows)")
    g.add_argument("--supersampling", type=_ranged("supersampling"), metavar="N",
                   help="N × N samples a pixel (default: the scene's)")
    g.add_argument("--shader", nargs=2, metavar=("VERT", "FRAG"),
                   help="--renderer opengl only: draw with this GLSL program (docs/shaders.md)")
    g = s.add_argument_group("the reference (--renderer reference)")
    g.add_argument("--spp", type=_ranged("spp"), metavar="N",
                   help="samples per pixel (default: the scene's [reference] spp)")
    g.add_argument("--max-depth", type=_ranged("max_depth"), metavar="D",
                   help="path length as Mitsuba counts it: 1 sees emitters, 2 is direct light only, -1 unbounded")
    g.add_argument("--bsdf", choices=BSDFS,
                   help="the reference's BSDF: physical (energy-normalized) or gl (reproduces the local model "
                        "under direct light); default: the scene's")
    g.add_argument("--target-error", type=_ranged("target_error"), metavar="E",
                   help="render in passes until the image's relative standard error is at most E")
    g.add_argument("--time-budget", type=_ranged("time_budget"), metavar="SECONDS",
                   help="start no pass that would overrun this many seconds")
    g.add_argument("--seed", type=_ranged("seed"), metavar="S", help="the sampler's seed (default: the scene's)")
    s.add_argument("-o", "--output", required=True, metavar="OUT.exr", help="the .exr file to write (the .png beside it)")
    s.set_defaults(run=cmd_render)

    s = _verb(sub, "compare", "render both, print the metrics, write DIR/index.html",
              "lightgap compare cornell-box -o out/cornell --quick",
              "Render one scene with the local model and the reference, print the metrics and the chain of "
              "causes between them, and write the scene's HTML page to DIR.")
    s.add_argument("scene", help="a scene file (.toml or .obj), or a built-in scene's name")
    s.add_argument("-o", "--output", metavar="DIR", help="the page's folder (default: out/compare/<scene name>)")
    s.add_argument("--spp", type=_ranged("spp"), metavar="N",
                   help="the reference's samples per pixel (default: the plan's)")
    s.add_argument("--quick", action="store_true", help="fewer samples, smaller sweeps (said on the page)")
    s.add_argument("--seed", type=_ranged("seed"), metavar="S",
                   help="the reference's seed (its halves and further rounds take S, S + 1, …)")
    s.add_argument("--time-budget", type=_ranged("time_budget"), metavar="SECONDS", help=TIME_BUDGET_HELP)
    s.add_argument("--shader", nargs=2, metavar=("VERT", "FRAG"), help=SHADER_HELP)
    _cluster_options(s)
    s.set_defaults(run=cmd_compare)

    s = _verb(sub, "report", "the batch HTML report (default: the built-in suite → out/report)",
              "lightgap report scenes/ my-scene.toml -o out/report --quick",
              "Compare every scene named (files, folders of scenes, built-in names; none: the built-in "
              "suite) and write one HTML report: an index and a page per scene.")
    s.add_argument("scenes", nargs="*", metavar="SCENE|DIR",
                   help="scene files, folders of scenes or built-in names (default: the built-in suite)")
    s.add_argument("-o", "--output", default="out/report", metavar="DIR", help="the report's folder (default: out/report)")
    s.add_argument("--quick", action="store_true", help="fewer samples, smaller sweeps (said on every page)")
    s.add_argument("--time-budget", type=_ranged("time_budget"), metavar="SECONDS", help=TIME_BUDGET_HELP)
    s.add_argument("--shader", nargs=2, metavar=("VERT", "FRAG"), help=SHADER_HELP)
    _cluster_options(s)
    s.set_defaults(run=cmd_report)

    s = _verb(sub, "check", "compare fresh renders with stored baselines",
              "lightgap check my-scene.toml --baseline out/base --update\nlightgap check my-scene.toml --baseline out/base",
              "Render each scene (default: the built-in suite) with the local model and the reference and "
              "compare them with the baselines in DIR: the local model within a tolerance, the reference "
              "by a pooled statistical test; exit 1 on drift.")
    s.add_argument("scenes", nargs="*", metavar="SCENE|DIR",
                   help="scene files, folders of scenes or built-in names (default: the built-in suite)")
    s.add_argument("--baseline", required=True, metavar="DIR", help="the folder of stored baselines (<scene>.<renderer>.exr)")
    s.add_argument("--update", action="store_true", help="write the baselines instead of checking")
    _cluster_options(s)
    s.set_defaults(run=cmd_check)

    s = _verb(sub, "scenes", "list the built-in scene suite", "lightgap scenes",
              "List the built-in scenes by name, each with the first sentence of its description; "
              "every verb takes these names.")
    s.set_defaults(run=cmd_scenes)

    s = _verb(sub, "validate", "check scene files; exit 2 if any is bad", "lightgap validate scenes/*.toml",
              "Load and validate each scene file, print ok or the error (file, key path, what is allowed), "
              "and the warnings; exit 2 if any is bad.")
    s.add_argument("paths", nargs="+", metavar="PATH", help="scene files (.toml or .obj)")
    s.set_defaults(run=cmd_validate)

    s = _verb(sub, "export-mitsuba", "write the reference's scene as Mitsuba XML + PLY meshes",
              "lightgap export-mitsuba cornell-box -o out/cornell.xml --portable",
              "Write the scene as the reference renders it: Mitsuba 3 XML and its meshes as PLY files in "
              "<stem>-meshes/ beside it (load it after `import reference`, or --portable for plain Mitsuba).")
    s.add_argument("scene", help="a scene file (.toml or .obj), or a built-in scene's name")
    s.add_argument("-o", "--output", required=True, metavar="scene.xml", help="the .xml file to write")
    s.add_argument("--portable", action="store_true",
                   help="map the BSDFs to Mitsuba's built-in plugins (diffuse, roughplastic)")
    s.set_defaults(run=cmd_export)

    s = _verb(sub, "scene-from", "write the scene a bare .obj makes (camera, lights, MTL materials) as TOML",
              "lightgap scene-from model.obj -o model.toml",
              "Write the scene that a bare Wavefront OBJ becomes — its camera framing the model, a light "
              "for each emissive MTL group (or the default light), its MTL materials — as a TOML scene to edit.")
    s.add_argument("obj", metavar="MODEL.obj", help="the Wavefront OBJ file (its MTL files beside it)")
    s.add_argument("-o", "--output", required=True, metavar="scene.toml", help="the TOML scene file to write")
    s.add_argument("--force", action="store_true", help="replace an existing output file")
    s.set_defaults(run=cmd_scene_from)

    s = _verb(sub, "doctor", "what was found: Mitsuba variant, libLLVM, OpenGL/EGL, GPU", "lightgap doctor",
              "Say what this machine offers the renderers: the Mitsuba variant and libLLVM, OpenGL through "
              "EGL, a GPU; and what to install when one is missing.")
    s.set_defaults(run=cmd_doctor)

    s = _verb(sub, "cache", "the reference cache: its location, size and entries; `cache clear` empties it",
              "lightgap cache\nlightgap cache clear",
              "Show the reference cache (where, how big, its entries), or empty it. Its place: "
              "$LIGHTGAP_CACHE, else $XDG_CACHE_HOME/lightgap, else ~/.cache/lightgap.")
    s.add_argument("action", nargs="?", choices=("clear",), help="clear: remove every entry")
    s.set_defaults(run=cmd_cache)
    for verb in ("render", "compare", "report", "check"):  # every verb that renders a reference
        sub.choices[verb].add_argument(
            "--no-cache", action="store_true", default=None,
            help="render the reference again, neither reading nor writing the reference cache "
                 "(also LIGHTGAP_NO_CACHE=1)")
    for verb in ("compare", "report"):  # the speed axis' stored timings (reports.speedcache)
        sub.choices[verb].add_argument(
            "--retime", action="store_true", default=None,
            help="time the speed-accuracy section again instead of reusing this machine's stored timings "
                 "of the same scene, reference and code (and store the new ones; also LIGHTGAP_RETIME=1)")
    for verb in ("render", "compare", "report", "check"):  # the spectral reference (scenes.spectra)
        sub.choices[verb].add_argument(
            "--spectral", choices=SPECTRAL_CHOICES, default=None,
            help="render the reference spectrally (Mitsuba's *_spectral variant): auto (the default) when "
                 "the scene gives a spectrum, or the scene's [reference] spectral; on; off "
                 "(also LIGHTGAP_SPECTRAL)")
    for verb in ("render", "compare", "report", "check"):  # the memory budget (scenes.budget)
        sub.choices[verb].add_argument(
            "--max-memory", type=_option(parse_size, lambda v: v > 0, "a size such as 4G or 512M"),
            metavar="SIZE", help="refuse a render whose estimated peak memory exceeds SIZE "
                                 "(default: the memory available; also LIGHTGAP_MAX_MEMORY)")
    return p


def main(argv: list[str] | None = None) -> int:
    import warnings

    args = parser().parse_args(argv)

    def say(message, category, filename, lineno, file=None, line=None):
        print(f"lightgap {args.verb}: warning: {printable(str(message))}", file=sys.stderr)

    shown, env = warnings.showwarning, {k: v for k, v in os.environ.items() if k.startswith("LIGHTGAP_")}
    warnings.showwarning = say  # one line each, not Python's file:line and source
    # The options below reach worker processes through the environment; they last as long
    # as the command (main() called twice in one process does not inherit the first's).
    if getattr(args, "max_memory", None):
        os.environ[budget.ENV] = str(args.max_memory)  # workers started from here inherit it
    if getattr(args, "no_cache", False):
        os.environ["LIGHTGAP_NO_CACHE"] = "1"  # read by reference.cache, here and in workers
    if getattr(args, "retime", False):
        os.environ["LIGHTGAP_RETIME"] = "1"  # read by reports.speedcache, here and in workers
    if getattr(args, "spectral", None):
        os.environ["LIGHTGAP_SPECTRAL"] = args.spectral  # read by scenes.spectra, here and in workers
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Escaping(sys.stdout), _Escaping(sys.stderr)
    try:
        return args.run(args)
    except MemoryError:  # what the budget's estimate missed: said, not a traceback
        print(f"lightgap {args.verb}: out of memory; lower the resolution, supersampling, shadow map size or "
              f"spp, or see --max-memory", file=sys.stderr)
        return 2
    except SceneError as e:
        print(f"lightgap {args.verb}: {e.message()}", file=sys.stderr)
        return 2
    except (UsageError, RuntimeSetupError, ClusterError) as e:
        print(f"lightgap {args.verb}: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `lightgap scenes | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("lightgap: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.stdout, sys.stderr = streams
        warnings.showwarning = shown
        for k in [k for k in os.environ if k.startswith("LIGHTGAP_") and k not in env]:
            del os.environ[k]
        os.environ.update(env)


class _Escaping:
    """A terminal stream that writes control characters other than newline, tab and
    carriage return as escapes: a string from a scene cannot move the cursor, clear
    the screen or recolour what follows (names are one line: the loader says so)."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(printable(text, keep="\n\t\r"))
        return len(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


if __name__ == "__main__":
    sys.exit(main())
