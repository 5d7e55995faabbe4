"""The translated scene as a Mitsuba 3 XML file, its meshes as PLY beside it.

`export_mitsuba(scene, out_xml)` writes what `reference.render` renders: the same
dictionary as `reference.translate`, spelled as XML. It loads with `mi.load_file`
once `reference` is imported (its BSDFs, spot emitter and integrator are Python
plugins). With `portable=True` only Mitsuba's built-in plugins are used, for tools
that cannot load Python plugins; the returned notes say what that changes:

| reference                  | portable                                                   |
|----------------------------|------------------------------------------------------------|
| lightgap_physical / _gl    | `twosided` `diffuse` (s_m = 0) or `roughplastic`, α = sqrt(2/(s+2)) (Walter et al. 2007) |
| lightgap_spot              | `spot`, cutoff_angle = cutoff, beam_width where s^e = ½    |
| lightgap_path              | `path` (no direct/indirect split; shadow rays stop at masks) |
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path
import xml.etree.ElementTree as ET

import scenes.runtime
from scenes.atomic import temp_dir
from scenes.model import Scene

mi = scenes.runtime.mitsuba()

from .sampling import sampler_count  # noqa: E402
from .translate import Translation, make_mesh, translate  # noqa: E402

CATEGORY = {"bsdf": "bsdf", "front": "bsdf", "back": "bsdf", "emitter": "emitter", "sampler": "sampler",
            "film": "film", "rfilter": "rfilter", "integrator": "integrator", "sensor": "sensor"}
SHAPES = ("sphere", "ply", "obj", "rectangle", "disk", "cube", "cylinder")


def _num(x) -> str:
    return repr(float(x))


def _xyz(tag: str, name: str | None, v) -> ET.Element:
    return _el(tag, name, x=_num(v[0]), y=_num(v[1]), z=_num(v[2]))


def _el(tag: str, name: str | None, **attrs) -> ET.Element:
    e = ET.Element(tag)
    if name is not None:
        e.set("name", name)
    for k, v in attrs.items():
        e.set(k, v)
    return e


def _xml(name: str | None, value) -> ET.Element:
    """One property (or nested plugin) as an XML element."""
    if isinstance(value, dict) and "type" in value:
        if value["type"] == "rgb":
            return _el("rgb", name, value=", ".join(_num(c) for c in value["value"]))
        # a nested plugin: its tag from the key (or the type); order is kept (twosided: front, back)
        e = _el(CATEGORY.get(name, "shape" if value["type"] in SHAPES else "emitter"), None, type=value["type"])
        e.extend(_xml(k, v) for k, v in value.items() if k != "type")
        return e
    if isinstance(value, bool):
        return _el("boolean", name, value=str(value).lower())
    if isinstance(value, int):
        return _el("integer", name, value=str(value))
    if isinstance(value, float):
        return _el("float", name, value=_num(value))
    if isinstance(value, str):
        return _el("string", name, value=value)
    if isinstance(value, mi.ScalarPoint3f):
        return _xyz("point", name, value)
    if isinstance(value, mi.ScalarVector3f):
        return _xyz("vector", name, value)
    if isinstance(value, mi.ScalarTransform4f):
        e = _el("transform", name)
        m = [value.matrix[i][j] for i in range(4) for j in range(4)]
        e.append(_el("matrix", None, value=" ".join(_num(c) for c in m)))
        return e
    raise TypeError(f"export: no XML form for {name} = {value!r} ({type(value).__name__})")


# -- portable mapping ---------------------------------------------------------

def _portable_bsdf(d: dict, front, back, two_side: bool, notes: set) -> dict:
    """lightgap_* → Mitsuba's built-ins (inside a `twosided`: the reference reflects on both sides)."""
    def one(m):
        if not any(c > 0 for c in m.specular):
            return {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(m.diffuse)}}
        notes.add("specular materials → roughplastic (GGX, α = sqrt(2/(s+2)), IOR 1.49): its Fresnel "
                  "coating makes highlights weaker and tints nothing; the diffuse part is attenuated "
                  "by the coating's transmission")
        return {"type": "roughplastic", "distribution": "ggx", "alpha": math.sqrt(2.0 / (m.shininess + 2.0)),
                "diffuse_reflectance": {"type": "rgb", "value": list(m.diffuse)},
                "specular_reflectance": {"type": "rgb", "value": list(m.specular)}}
    if d.get("type") == "lightgap_gl" or (d.get("type") == "mask" and d["bsdf"]["type"] == "lightgap_gl"):
        notes.add("the gl BSDF (not a physical BSDF) has no built-in counterpart: mapped like physical")
    out = {"type": "twosided", "front": one(front)} if not (two_side and back is not front) else \
        {"type": "twosided", "front": one(front), "back": one(back)}
    if front.alpha < 1.0:
        out = {"type": "mask", "opacity": float(front.alpha), "bsdf": out}
    return out


def _portable_emitter(d: dict, notes: set) -> dict:
    if d["type"] != "lightgap_spot":
        return d
    e, cutoff = d["exponent"], d["cutoff"]
    beam = cutoff if e == 0 else min(cutoff, math.degrees(math.acos(0.5 ** (1.0 / e))))
    notes.add("spot lights → Mitsuba's spot: a smooth fall-off from beam_width (where s^e = ½) to the "
              "cutoff, not OpenGL's s^exponent profile")
    return {"type": "spot", "intensity": d["intensity"], "cutoff_angle": float(cutoff), "beam_width": float(beam),
            "to_world": mi.ScalarTransform4f().look_at(
                origin=list(d["position"]), target=[d["position"][i] + d["direction"][i] for i in range(3)],
                up=_any_up(d["direction"]))}


def _any_up(d) -> list[float]:
    return [0.0, 0.0, 1.0] if abs(d[1]) > 0.9 * math.sqrt(sum(c * c for c in d)) else [0.0, 1.0, 0.0]


# -- the file -----------------------------------------------------------------

def export_mitsuba(scene: Scene, out_xml, portable: bool = False) -> list[str]:
    """Write `out_xml` and its meshes (``<stem>-meshes/object_<i>.ply``); return the
    notes: what the reference cannot represent, and what `portable` changes."""
    out_xml = Path(out_xml)
    ref = scene.reference
    # translate first: a scene that fails leaves nothing behind
    t: Translation = translate(scene, spp=sampler_count(ref.spp), seed=ref.seed)
    final_mesh_dir = out_xml.with_name(out_xml.stem + "-meshes")
    staging = temp_dir(out_xml.parent, f".{out_xml.stem}-export-")
    try:
        notes = _write(scene, t, staging / out_xml.name, staging / final_mesh_dir.name, portable)
        if final_mesh_dir.exists():
            shutil.rmtree(final_mesh_dir)
        os.replace(staging / final_mesh_dir.name, final_mesh_dir)
        os.replace(staging / out_xml.name, out_xml)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return notes


def _write(scene: Scene, t: Translation, out_xml: Path, mesh_dir: Path, portable: bool) -> list[str]:
    mesh_dir.mkdir()
    notes = list(t.notes)
    changed: set[str] = set()

    integrator = dict(t.integrator)
    if portable:
        integrator = {"type": "path", "max_depth": int(t.max_depth)}
        changed.add("integrator lightgap_path → path: no direct/indirect layers; shadow rays are "
                    "blocked by alpha masks instead of passing their transmission")
    bsdfs = {k: (_portable_bsdf(d, *t.materials[k], scene.light_model.two_side, changed) if portable else d)
             for k, d in t.bsdfs.items()}
    bsdf_ids = {k: f"material_{i}" for i, k in enumerate(bsdfs)}

    root = ET.Element("scene", version="3.0.0")
    root.append(ET.Comment(f" lightgap: {scene.name.replace('-', '‑')}{' (portable)' if portable else ''}; "
                           f"{'Mitsuba built-in plugins only' if portable else 'load after `import reference` (Python plugins)'} "))
    root.append(_xml("integrator", integrator))
    root.append(_xml("sensor", t.sensor))
    for k, d in bsdfs.items():
        e = _xml("bsdf", d)
        e.set("id", bsdf_ids[k])
        root.append(e)
    for md in t.meshes:
        ply = mesh_dir / f"{md.id}.ply"
        make_mesh(md, mi.load_dict({"type": "diffuse"})).write_ply(str(ply))
        shape = ET.SubElement(root, "shape", type="ply", id=md.id)
        shape.append(_el("string", "filename", value=f"{mesh_dir.name}/{ply.name}"))
        shape.append(_el("boolean", "face_normals", value="false"))
        shape.append(ET.Element("ref", id=bsdf_ids[md.bsdf_key]))
        if md.emission is not None:
            shape.append(_xml("emitter", {"type": "area", "radiance": {"type": "rgb", "value": list(md.emission)}}))
    for key, d in t.emitters.items():
        if portable:
            d = _portable_emitter(d, changed)
            if d["type"] == "sphere":
                d = dict(d, bsdf={"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}})
        root.append(_xml(None, d))
    ET.indent(root, space="    ")
    out_xml.write_text('<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    return notes + sorted(changed)
