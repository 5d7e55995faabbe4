"""The chain of `docs/lighting-model.md` §3: the local model's image turned into the
reference one cause at a time, and each step measured.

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

Each image of the chain is measured against the full reference (RMSE, linear;
the analysis' mask left out):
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from scenes import Frame, Scene
from scenes.model import replace
from scenes.spectra import spectral_reference

from . import metrics as M
from .estimate import mean_frame, merge_frames
from .masks import masked, measure
from .metrics import ERROR
from .records import ChainImage, Step

# What each chain image records against the reference. HDR-FLIP costs 0.2–1 s a call
# at 160×120 (one LDR-FLIP per stop of exposure), so only the final local image and
# the noise floor get it; the chain, speed–accuracy and sweeps record the error.
CHAIN_METRICS = (ERROR,)


def unclamped_colour(frame: Frame) -> np.ndarray:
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


def ambient_layer(frame: Frame) -> np.ndarray:
    """The local frame's ambient term A (zeros where it has no ambient layer)."""
    a = frame.layers.get("ambient")
    return np.zeros(frame.rgb.shape) if a is None else a.astype(np.float64)


def _with_lights(scene: Scene, **changes) -> Scene:
    return scene.replace(lights=tuple(replace(l, **changes) for l in scene.lights))


def _with_invsq(scene: Scene) -> Scene:
    return scene.replace(lights=tuple(l if l.directional else replace(l, attenuation=(0.0, 0.0, 1.0))
                                      for l in scene.lights))



# The direct-only images' seeds start here (the reference's halves take seed + 0, 1, 2 …),
# so no two renders of one analysis share a sample sequence.
DIRECT_SEEDS = 1 << 16
# A step is resolved when |Δ| exceeds this many times its noise.
RESOLVED = 3.0
# A step whose RESOLVED·noise is below this fraction of the chain's starting error
# is not worth more samples: it stays unresolved, and negligible.
NEGLIGIBLE = 0.02


def _step_noise(before: ChainImage, after: ChainImage, ref: ChainImage, mask) -> float:
    """How much of Δ = e(after, R) − e(before, R) (e = RMSE) the Monte Carlo images'
    noise can account for, from their per-pixel variances.

    Spread, by first-order propagation: Var Δ ≈ Σ (g_a − g_b)² Var R + Σ g_a² Var after
    + Σ g_b² Var before, g_x = (x − R) / (N e(x, R)); the reference against itself has
    e ≡ 0 (g = 0). Bias: noise inflates e² by the mean variances of both images,
    e(x)² = e_true² + v_x, which does not cancel between two images of different
    noise (a direct-only render against a local image); the step's share of it,
    b = (e_a − √(e_a² − v_a)) − (e_b − √(e_b² − v_b)), is added in quadrature.
    The result shrinks as samples are added. The pixels of `mask` are left out."""
    R = masked(ref.rgb, mask)
    var_R = None if ref.var is None else masked(ref.var, mask)

    def grad(img):
        if img is ref or not img.error > 0:
            return np.zeros_like(R)
        return (masked(img.rgb, mask) - R) / (R.size * img.error)

    def bias(img):
        if img is ref:
            return 0.0
        v = sum(float(np.mean(x)) for x in (var_R, None if img.var is None else masked(img.var, mask)) if x is not None)
        return img.error - math.sqrt(max(img.error ** 2 - v, 0.0))

    g_a, g_b = grad(after), grad(before)
    var = 0.0
    for g, v in ((g_a - g_b, var_R), (g_a, None if after is ref or after.var is None else masked(after.var, mask)),
                 (g_b, None if before.var is None else masked(before.var, mask))):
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
    full: bool = False  # global illumination: rendered with the reference's samples, not the direct images'


def _measure_chain(sources: list, ref: Frame, exposures, mask) -> tuple[list, list]:
    """The chain's images and steps, with each step's noise, against `ref` (`mask` left out)."""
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
        img.side = measure(img.rgb, ref.rgb, exposures, CHAIN_METRICS, mask=mask)
        img.error = img.side[ERROR]
        images.append(img)
    steps = []
    for src, prev, img in zip(sources[1:], images, images[1:]):
        noise = _step_noise(prev, img, images[-1], mask)
        delta = img.error - prev.error
        steps.append(Step(src.key, src.cause, src.detail, prev.key, img.key, (img.rgb - prev.rgb).astype(np.float32),
                          measure(img.rgb, prev.rgb, exposures, mask=mask), delta, noise,
                          bool(abs(delta) > RESOLVED * noise)))
    return images, steps


def _render_s(frames: list) -> float:
    """The render time the frames record (reference.render's metadata time_s)."""
    return sum(float(f.metadata.get("time_s") or 0.0) for f in frames)


def _settled(images: list, steps: list) -> bool:
    """Every step resolved, or too small to matter (module docstring)."""
    start = images[0].error if images else 0.0
    return all(s.resolved or RESOLVED * s.noise <= NEGLIGIBLE * start for s in steps)


def run(scene: Scene, plan, R, local: Frame, halves: tuple, ref: Frame, *, mask, notes: list, clock, say,
        seed: int, half: int) -> tuple[list, list, list, list, Frame]:
    """The chain rendered and measured, with rounds of more reference samples (added
    to `halves`, new seeds) until every step is resolved or the plan's time budget is
    spent: (images, steps, named factors, rounds, the reference of the last round).
    `R`: the analysis' renderers; `mask`: the pixels left out of every error."""
    rounds = []
    say("chain")
    with clock("chain"):
        sources, factors = _sources(scene, plan, R, local, notes)
        direct_spp, r = plan.direct_spp, 0
        ref_spp = sum(int(f.metadata.get("spp") or half) for f in halves[0] + halves[1])
        for src in sources:
            if src.render is not None:
                src.frames.append(src.render(ref_spp if src.full else direct_spp, seed + DIRECT_SEEDS))
    # The budget counts render time as the renders record it (metadata time_s, which
    # the reference cache keeps), not wall time: a second run that reads every
    # render from the cache takes the same rounds, and so hits the cache again.
    t_round = _render_s(halves[0] + halves[1] + [f for src in sources for f in src.frames])
    spent = t_round
    while True:
        chain, steps = _measure_chain(sources, ref, M.flip_exposures(ref.rgb), mask)
        rounds.append({"round": r, "reference_spp": int(ref.metadata.get("spp") or plan.ref_spp),
                       "direct_spp": next((sum(int(f.metadata.get("spp") or 0) for f in src.frames)
                                           for src in reversed(sources) if src.frames and not src.full), 0),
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
    return chain, steps, factors, rounds, ref


def energy_factor(scene: Scene, ref: Frame) -> str:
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


def _sources(scene, plan, R, local_scene_cfg, notes):
    """The chain's images in order (`_Source`s: the Monte Carlo ones not yet rendered)
    and the named factors."""
    original = scene
    sources: list[_Source] = []
    factors: list[tuple[str, str]] = []

    def add(key, label, rgb=None, cause=None, detail="", render=None, plus=0.0, full=False):
        sources.append(_Source(key, label, cause, detail, None if rgb is None else np.asarray(rgb, np.float64),
                               render, plus, full=full))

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
    adds_up = float(np.abs(np.clip(unclamped_colour(f1), 0, 1) - f1.rgb).max()) < 1e-3
    colour = unclamped_colour if adds_up else (lambda f: f.rgb.astype(np.float64))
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
    A = ambient_layer(last)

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

    energy = energy_factor(original, Frame(np.zeros((1, 1, 4))))
    add("ref_direct_physical", "reference direct, physical BSDF", None,
        "BRDF normalization and energy" if energy else "BRDF normalization",
        "the gl BSDF (not energy conserving) → the normalized physical BSDF" +
        ("; materials reflecting more than they receive are scaled to conserve energy" if energy else ""),
        **direct(original, "physical"))
    if rgb_only:
        add("ref_full_rgb", "reference, full global illumination, RGB", None, "indirect vs ambient",
            "the constant ambient term A → interreflection and colour bleeding",
            render=lambda spp, seed: R.reference(original, spp=spp, seed=seed, spectral=False), full=True)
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
