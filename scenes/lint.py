"""What a valid scene says that the renderers will not use: warnings, and the plain
statements of what the reference takes from a scene and what it ignores.

`lint(scene)` lists input that is legal but meaningless or silently unused — a
`local_only` stand-in with nothing to stand in for, a back material without
two-sided lighting, attenuation or a spot exponent that OpenGL never reads, an
attenuation the reference overrides. `reference_mapping(scene)` states, for this
scene, what the reference does differently from the local model by design
(docs/lighting-model.md §2.1). Both are pure: they read the `Scene` and render
nothing. The command line prints `lint` as warnings; report pages show both.
"""

from __future__ import annotations

from .model import Light, Scene

INVERSE_SQUARE = (0.0, 0.0, 1.0)


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


def _light_warnings(i: int, light: Light, scene: Scene) -> list[str]:
    key = f"lights[{i}]"
    out = []
    default = Light()
    if light.local_only and not any(scene.material_of(o).emissive or scene.back_material_of(o).emissive
                                    for o in scene.objects):
        out.append(f"{key}: local_only, but no object of the scene is emissive: the reference has no light in "
                   "its place and is lit by the other lights only (give the lamp's object an emission, or "
                   "drop local_only)")
    if light.directional:
        if tuple(light.attenuation) != tuple(default.attenuation):
            out.append(f"{key}: attenuation {_fmt(light.attenuation)} on a directional light is unused: "
                       "OpenGL attenuates positional lights only (w = 1)")
        if light.spot:
            out.append(f"{key}: spot_cutoff {light.spot_cutoff:g} on a directional light: OpenGL applies the spot "
                       "factor as one constant for the whole scene (0 when the light's direction lies outside "
                       "the cone), not as a cone of light")
    elif not light.local_only and tuple(light.attenuation) != INVERSE_SQUARE:
        out.append(f"{key}: attenuation {_fmt(light.attenuation)}: the reference's point lights always fall off "
                   "as 1/d², so the two images differ in brightness by design; attenuation = [0, 0, 1] makes "
                   "the local model fall off the same way")
    if not light.spot and light.spot_exponent != default.spot_exponent:
        out.append(f"{key}: spot_exponent {light.spot_exponent:g} is unused without a spot_cutoff (180° means "
                   "no spot: the spot factor is 1)")
    if any(c > 0 for c in light.ambient):
        out.append(f"{key}: ambient {_fmt(light.ambient)} has no counterpart in the reference, which drops "
                   "ambient terms (indirect light is what they stand in for)")
    return out


def lint(scene: Scene) -> list[str]:
    """Warnings (one line each) for legal input that a renderer will not use as written."""
    out: list[str] = []
    for i, light in enumerate(scene.lights):
        out += _light_warnings(i, light, scene)
    from .obj import scene_notes  # what a scene's OBJ and MTL files say that is not read

    out += scene_notes(scene)
    from .spectra import gamut_warnings  # spectra whose colour the RGB renderers take clipped

    out += gamut_warnings(scene)
    if not scene.light_model.two_side:
        for key, m in scene.materials.items():
            if m.back is not None:
                out.append(f"materials.{key}: back = {m.back!r} is unused: OpenGL uses a back material only with "
                           "light_model.two_side = true (both models light back faces with the front material)")
    return out


def reference_mapping(scene: Scene) -> list[str]:
    """What the reference takes from this scene differently from the local model, by
    design, stated in plain words (shown on the page; not warnings)."""
    out = []
    positional = [i for i, l in enumerate(scene.lights) if not l.directional and not l.local_only]
    if positional:
        out.append("positional lights fall off as 1/d² in the reference, whatever their attenuation "
                   "coefficients say")
    if any(c > 0 for c in scene.light_model.ambient) or any(any(c > 0 for c in l.ambient) for l in scene.lights):
        out.append("the reference drops the ambient terms (global and per light): it computes the indirect "
                   "light they stand in for")
    if any(tuple(l.specular) != tuple(l.diffuse) for l in scene.lights if not l.local_only):
        out.append("a light's specular colour differs from its diffuse: the reference uses the diffuse colour "
                   "for both (a real light has one colour)")
    if any(l.local_only for l in scene.lights):
        out.append("local_only lights are the local model's stand-ins: the reference leaves them out and is lit "
                   "by the emissive objects instead")
    if any(l.radius > 0 for l in scene.lights):
        out.append("lights with a radius are spheres of the same power in the reference (soft shadows); points "
                   "in the local model")
    return out


__all__ = ["lint", "reference_mapping"]
