"""Results as data: `results.json` beside every page, schema version 1.

`scene_results(a)` is one analysed scene (`compare`'s folder, each scene folder of
a report); `failed_results(...)` a scene that failed; `report_results(rows)` the
report root's list of every scene, also written as `results.csv`. The schemas are
JSON Schema (draft 2020-12) documents, `SCENE_SCHEMA` and `REPORT_SCHEMA`, and
`docs/results.md` documents them field by field. Numbers that are not finite
(PSNR of identical images, a step with no noise estimate) are written as null:
JSON has no NaN or ∞.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

SCHEMA_VERSION = 1
METRIC_NAMES = ("rmse", "relmse", "psnr", "ssim", "flip", "ciede2000")
STATUS = ("ok", "warn", "failed")

_NUMBER = {"type": ["number", "null"]}
_SPEED_PARAMS = {"type": "object", "required": ["shading", "tessellation", "shadow_map", "spp"],
                 "properties": {"shading": {"type": ["string", "null"]}, "tessellation": _NUMBER,
                                "shadow_map": {"type": ["integer", "null"]}, "spp": {"type": ["integer", "null"]}}}

SCENE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "lightgap results.json of one scene, schema 1",
    "type": "object",
    "required": ["schema", "scene", "status", "notes", "reference", "metrics", "chain", "speed"],
    "properties": {
        "schema": {"const": 1},
        "scene": {"type": "string"},
        "status": {"enum": list(STATUS)},
        "notes": {"type": "array", "items": {"type": "string"}},
        "reference": {"oneOf": [{"type": "null"}, {
            "type": "object", "required": ["spp", "seed", "relative_error", "cached", "time_s"],
            "properties": {"spp": {"type": "integer", "minimum": 0}, "seed": {"type": ["integer", "null"]},
                           "relative_error": _NUMBER, "cached": {"type": "boolean"}, "time_s": _NUMBER}}]},
        "metrics": {"type": "object", "additionalProperties": False,
                    "properties": {name: {"type": "object", "required": ["value", "noise_floor"],
                                          "properties": {"value": _NUMBER, "noise_floor": _NUMBER}}
                                   for name in METRIC_NAMES}},
        "chain": {"type": "array", "items": {
            "type": "object", "required": ["cause", "delta", "error_after", "noise", "resolved"],
            "properties": {"cause": {"type": "string"}, "delta": _NUMBER, "error_after": _NUMBER,
                           "noise": _NUMBER, "resolved": {"type": "boolean"}}}},
        "speed": {"type": "array", "items": {
            "type": "object", "required": ["label", "kind", "time_s", "time_spread", "error", "pareto", "params"],
            "properties": {"label": {"type": "string"}, "kind": {"enum": ["local", "reference"]},
                           "time_s": _NUMBER, "time_spread": {"type": "array", "items": _NUMBER,
                                                              "minItems": 2, "maxItems": 2},
                           "error": _NUMBER, "pareto": {"type": "boolean"}, "params": _SPEED_PARAMS}}},
    },
}

REPORT_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "lightgap results.json of a report (its root folder), schema 1",
    "type": "object",
    "required": ["schema", "scenes"],
    "properties": {
        "schema": {"const": 1},
        "scenes": {"type": "array", "items": {
            "type": "object", "required": ["name", "status", "folder", "notes", "metrics", "top_cause", "top_delta",
                                           "reference_spp", "relative_error", "time_s"],
            "properties": {"name": {"type": "string"}, "status": {"enum": list(STATUS)},
                           "folder": {"type": "string"}, "notes": {"type": "array", "items": {"type": "string"}},
                           "metrics": {"type": "object", "additionalProperties": False,
                                       "properties": {name: _NUMBER for name in METRIC_NAMES}},
                           "top_cause": {"type": "string"}, "top_delta": _NUMBER,
                           "reference_spp": {"type": ["integer", "null"]}, "relative_error": _NUMBER,
                           "time_s": _NUMBER}}},
    },
}

CSV_COLUMNS = ("name", "status", "folder", *METRIC_NAMES, "top_cause", "top_delta", "reference_spp",
               "relative_error", "time_s")


def _num(v):
    """A finite float, or None (JSON null)."""
    if v is None or isinstance(v, bool):
        return None
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _int(v):
    return None if _num(v) is None else int(v)


def _first_line(text) -> str:
    return (str(text).splitlines() or [""])[0]


def scene_results(a) -> dict:
    """The schema-1 record of one analysis (`reports.analysis.Analysis`)."""
    md = a.reference.metadata
    halves = [h.metadata for h in a.halves] if a.halves else [md]
    notes = ([f"the reference did not converge: {p}" for p in a.problems] +
             [f"warning: {w}" for w in a.warnings] + [_first_line(n) for n in a.notes])
    chain = [{"cause": s.cause, "delta": _num(s.delta), "error_after": _num(img.error), "noise": _num(s.noise),
              "resolved": bool(s.resolved)} for s, img in zip(a.steps, a.chain[1:])]
    speed = [{"label": p.label, "kind": p.kind, "time_s": _num(p.time_s),
              "time_spread": [_num(x) for x in tuple(getattr(p, "time_spread", (p.time_s, p.time_s)))[:2]],
              "error": _num(p.error), "pareto": bool(p.pareto),
              "params": {"shading": p.params.get("shading"), "tessellation": _num(p.params.get("tessellation")),
                         "shadow_map": _int(p.params.get("shadow_map")), "spp": _int(p.params.get("spp"))}}
             for p in a.speed]
    return {"schema": SCHEMA_VERSION, "scene": a.scene.name, "status": a.status, "notes": notes,
            "reference": {"spp": int(md.get("spp") or 0), "seed": _int(a.scene.reference.seed),
                          "relative_error": _num(md.get("relative_error")),
                          "cached": bool(halves) and all(bool(h.get("cached")) for h in halves),
                          "time_s": _num(md.get("time_s"))},
            "metrics": {k: {"value": _num(a.metrics.get(k)), "noise_floor": _num(a.floor.get(k))}
                        for k in METRIC_NAMES},
            "chain": chain, "speed": speed}


def failed_results(name: str, message: str) -> dict:
    return {"schema": SCHEMA_VERSION, "scene": name, "status": "failed", "notes": [_first_line(message)],
            "reference": None, "metrics": {}, "chain": [], "speed": []}


def write(path: Path, record: dict) -> Path:
    """`record` as JSON (strict: no NaN), atomically."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(record, indent=1, allow_nan=False, ensure_ascii=False) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def report_row(summary: dict, folder: str) -> dict:
    """One scene of the report root's list, from its index summary (html.write_scene)."""
    return {"name": summary["name"], "status": summary["status"], "folder": folder,
            "notes": [_first_line(n) for n in summary.get("problems") or []] +
                     ([_first_line(summary["message"])] if summary.get("message") else []),
            "metrics": {k: _num((summary.get("metrics") or {}).get(k)) for k in METRIC_NAMES},
            "top_cause": summary.get("top_cause") or "", "top_delta": _num(summary.get("top_delta")),
            "reference_spp": _int(summary.get("reference_spp")), "relative_error": _num(summary.get("relative_error")),
            "time_s": _num(summary.get("time_s"))}


def write_report(root: Path, rows: list[dict]) -> tuple[Path, Path]:
    """The report root's `results.json` and `results.csv`."""
    root = Path(root)
    j = write(root / "results.json", {"schema": SCHEMA_VERSION, "scenes": rows})
    c = root / "results.csv"
    with open(c, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            w.writerow([("" if (v := (r["metrics"].get(k) if k in METRIC_NAMES else r.get(k))) is None else v)
                        for k in CSV_COLUMNS])
    return j, c


__all__ = ["SCENE_SCHEMA", "REPORT_SCHEMA", "SCHEMA_VERSION", "scene_results", "failed_results", "write",
           "report_row", "write_report"]
