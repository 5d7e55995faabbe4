"""The verdict: lint warnings, causes named right, steps the reference resolves,
an unconverged reference said at the top, results as data (issue 9, items 3–5).

Real renders (the local model and Mitsuba) at 64×48 and a few samples."""

import csv
import json
import math
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest

import scenes
from reports import results as RS
from reports.analysis import Plan, Renderers, analyze
from reports.cli import main
from scenes.lint import lint, reference_mapping

HERE = Path(__file__).parent / "misattribution"
SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
BASE = (SCENES / "lint-base.toml").read_text()


def _scene(extra: str):
    return scenes.parse(BASE + extra)


def _analyze(path, **kw):
    s = scenes.load(path)
    for k, v in kw.items():
        s = s.replace(reference=scenes.model.replace(s.reference, **{k: v}))
    r = Renderers.default()
    r.opengl = None  # not needed here: the compare test shows it
    return analyze(s, Plan.make(s, quick=True), renderers=r, sections=("chain",))


# -- scenes.lint ---------------------------------------------------------------


def test_lint_is_silent_on_a_plain_scene_and_the_suite():
    assert lint(_scene('[[lights]]\nposition = [1.0, 2.0, 3.0, 1.0]\nattenuation = [0.0, 0.0, 1.0]\n')) == []
    for p in scenes.builtin_scenes():
        assert lint(scenes.load(p)) == [], p.stem


@pytest.mark.parametrize("extra, words", [
    ('[[lights]]\nposition = [0.0, 1.0, 0.0, 1.0]\nlocal_only = true\nattenuation = [0.0, 0.0, 1.0]\n',
     ("lights[0]", "local_only", "no object of the scene is emissive")),
    ('[light_model]\ntwo_side = false\n[materials.a]\nback = "b"\n[materials.b]\ndiffuse = [0.1, 0.1, 0.1]\n',
     ("materials.a", "back", "unused", "two_side")),
    ('[[lights]]\nposition = [0.0, 1.0, 0.0, 0.0]\nattenuation = [1.0, 0.5, 0.0]\n',
     ("lights[0]", "attenuation", "directional", "unused")),
    ('[[lights]]\nposition = [0.0, 1.0, 0.0, 0.0]\nspot_cutoff = 30.0\n',
     ("lights[0]", "spot_cutoff", "directional", "constant")),
    ('[[lights]]\nposition = [1.0, 2.0, 3.0, 1.0]\n',
     ("lights[0]", "attenuation (1, 0, 0)", "1/d²", "[0, 0, 1]")),
    ('[[lights]]\nposition = [1.0, 2.0, 3.0, 1.0]\nattenuation = [0.0, 0.0, 1.0]\nambient = [0.1, 0.1, 0.1]\n',
     ("lights[0]", "ambient", "drops")),
])
def test_lint_names_what_is_silently_unused(extra, words):
    found = lint(_scene(extra))
    assert len(found) == 1, found
    for w in words:
        assert w in found[0], (w, found[0])


def test_reference_mapping_states_what_the_reference_ignores():
    said = " ".join(reference_mapping(_scene('[[lights]]\nposition = [1.0, 2.0, 3.0, 1.0]\n')))
    assert "1/d²" in said and "ambient" in said


def test_cli_prints_lint_warnings(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(BASE + '[[lights]]\nposition = [0.0, 1.0, 0.0, 0.0]\nattenuation = [1.0, 0.5, 0.0]\n')
    assert main(["validate", str(p)]) == 0
    err = capsys.readouterr().err
    assert "lightgap validate: warning:" in err and "directional" in err


# -- causes named right ----------------------------------------------------------


def _causes(a):
    return [s.cause for s in a.steps]


def test_tube_inside_one_sided_is_two_sided_lighting_not_brdf():
    a = _analyze(HERE / "tube-one-sided.toml")
    causes = _causes(a)
    assert "two-sided lighting" in causes
    two = a.steps[causes.index("two-sided lighting")]
    brdf = next(s for s in a.steps if s.cause.startswith("BRDF"))
    assert two.resolved and abs(two.delta) > 5 * abs(brdf.delta)
    assert causes.index("two-sided lighting") < causes.index("visibility")


def test_point_stand_in_is_its_own_step_not_shadows():
    a = _analyze(HERE / "panel-stand-in.toml")
    causes = _causes(a)
    assert "point stand-in vs the emitter it replaces" in causes
    stand_in = a.steps[causes.index("point stand-in vs the emitter it replaces")]
    assert stand_in.resolved and "panel" in stand_in.detail
    vis = a.steps[causes.index("visibility")]
    # the stand-in's change is not booked under visibility: it is the larger one here
    assert abs(stand_in.delta) > abs(vis.delta)
    assert not any("shadow" in c for c in causes)


def test_step_0_is_the_scenes_own_configuration_with_its_shadow_map():
    a = _analyze(HERE / "shadow-map-step0.toml")
    assert "shadow map" in a.chain[0].label
    np.testing.assert_array_equal(a.chain[0].rgb, a.local.rgb.astype(np.float64))
    assert a.chain[0].error == pytest.approx(a.metrics["rmse"], rel=1e-9)
    assert "shadow map errors" in _causes(a)


# -- steps the reference resolves --------------------------------------------------


def test_unresolved_steps_are_marked_and_two_seeds_agree():
    a, b = _analyze(HERE / "tube-one-sided.toml", seed=0), _analyze(HERE / "tube-one-sided.toml", seed=500)
    assert a.reference.metadata["halves"] != b.reference.metadata["halves"]
    # the matte material: gl and physical BSDFs agree, so that step is below its noise
    brdf = next(s for s in a.steps if s.cause.startswith("BRDF"))
    assert not brdf.resolved and "not resolved by this reference (±" in brdf.verdict
    for s, t in zip(a.steps, b.steps):
        assert s.cause == t.cause
        both = math.hypot(s.noise, t.noise)
        if s.resolved and t.resolved:
            assert abs(s.delta - t.delta) <= 3 * both + 1e-6, (s.cause, s.delta, t.delta, both)
        if abs(s.delta) > 10 * max(s.noise, t.noise) or abs(t.delta) > 10 * max(s.noise, t.noise):
            assert s.resolved and t.resolved, s.cause


def test_noise_floor_is_half_against_whole():
    from reports import metrics as M

    a = _analyze(HERE / "tube-one-sided.toml")
    ha, hb = a.halves
    between_halves = M.rmse(ha.rgb, hb.rgb).value
    assert a.floor["rmse"] == pytest.approx(between_halves / 2, rel=1e-6)
    # SSIM between two halves is far more lenient than half against whole
    assert a.floor["ssim"] > M.ssim(ha.rgb, hb.rgb).value


# -- the verdict at the top, results as data ----------------------------------------

TINY = (SCENES / "tiny-verdict.toml").read_text()


def test_unconverged_reference_is_warn_on_page_index_and_results(tmp_path, capsys):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    out = tmp_path / "rep"
    assert main(["report", str(p), "-o", str(out), "--quick"]) == 0  # a warning is not a failure
    said = capsys.readouterr().out
    assert "WARN" in said and "with a reference that did not converge" in said
    index = (out / "index.html").read_text()
    assert "badge warn" in index and "unconverged reference" in index
    assert "all ok" not in index
    page = (out / "tiny" / "index.html").read_text()
    head = page[:page.index("Local against reference")]
    assert "The reference did not converge" in head and "above the target 0.0001" in head
    assert "local against the converged" not in page
    rec = json.loads((out / "tiny" / "results.json").read_text())
    jsonschema.validate(rec, RS.SCENE_SCHEMA)
    assert rec["status"] == "warn" and rec["notes"][0].startswith("the reference did not converge")
    root = json.loads((out / "results.json").read_text())
    jsonschema.validate(root, RS.REPORT_SCHEMA)
    assert [(s["name"], s["status"], s["folder"]) for s in root["scenes"]] == [("tiny-verdict", "warn", "tiny")]
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert rows[0]["name"] == "tiny-verdict" and rows[0]["status"] == "warn" and float(rows[0]["rmse"]) > 0


def test_compare_results_json_and_page(tmp_path, capsys):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY.replace("target_error = 0.0001\n", "").replace("spp = 4", "spp = 16"))
    out = tmp_path / "cmp"
    assert main(["compare", str(p), "-o", str(out), "--quick", "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "± noise" in text
    rec = json.loads((out / "results.json").read_text())
    jsonschema.validate(rec, RS.SCENE_SCHEMA)
    assert rec["schema"] == 1 and rec["reference"]["seed"] == 3 and rec["reference"]["spp"] >= 16
    assert set(rec["metrics"]) == {"rmse", "relmse", "psnr", "ssim", "flip", "ciede2000"}
    assert [c["cause"] for c in rec["chain"]][-1] == "indirect vs ambient"
    assert all(c["noise"] is not None and c["noise"] >= 0 for c in rec["chain"])
    assert rec["speed"] and {q["kind"] for q in rec["speed"]} == {"local", "reference"}
    page = (out / "index.html").read_text()
    assert "± noise" in page and 'id="pickA"' in page
    assert ("opengl.png" in page) or ("no real-OpenGL image" in page)
    data = (out / "data.js").read_text()
    assert '"key": "chain_0"' in data


def test_docs_hold_the_schemas_the_code_writes():
    doc = (Path(__file__).parent.parent / "docs" / "results.md").read_text(encoding="utf-8")
    blocks = [json.loads(b) for b in re.findall(r"```json\n(.*?)\n```", doc, re.S)]
    assert blocks == [RS.SCENE_SCHEMA, RS.REPORT_SCHEMA]
    jsonschema.Draft202012Validator.check_schema(RS.SCENE_SCHEMA)
    jsonschema.Draft202012Validator.check_schema(RS.REPORT_SCHEMA)


def test_ssim_within_noise_is_not_granted_by_a_noisy_reference():
    """The issue's symptom: on an 8-light scene at few samples, SSIM between the two
    halves is so low that the local model, far off, scored "within noise". Against
    half-vs-whole it does not."""
    from reports import metrics as M
    from scenes.model import replace

    s = scenes.load(Path(__file__).parent / "conformance" / "eight_lights.toml")
    s = s.replace(camera=replace(s.camera, resolution=(64, 48)), reference=replace(s.reference, spp=8))
    r = Renderers.default()
    r.opengl = None
    a = analyze(s, Plan.make(s, quick=True), renderers=r, sections=())
    ha, hb = a.halves
    halves_floor = M.ssim(ha.rgb, hb.rgb).value
    # (here the local SSIM, about 0.31, is above the halves' 0.29: the old floor said "within noise")
    assert not a.within_noise("ssim") and a.floor["ssim"] > halves_floor + 0.2
    assert not any(a.within_noise(k) for k in ("rmse", "flip", "ciede2000"))


def test_a_second_analysis_takes_the_same_rounds_from_the_cache(tmp_path, monkeypatch):
    """The budget counts recorded render time, so a run served by the reference cache
    makes the same decisions: the same rounds, every render a cache hit, the same steps."""
    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("LIGHTGAP_NO_CACHE", raising=False)
    s = scenes.load(HERE / "tube-one-sided.toml")
    r = Renderers.default()
    r.opengl = None
    plan = Plan.make(s, quick=True, time_budget=3.0)
    first, second = (analyze(s, plan, renderers=r, sections=("chain",)) for _ in range(2))
    assert len(first.rounds) >= 2  # the budget bought more samples than the first round
    assert [x["reference_spp"] for x in second.rounds] == [x["reference_spp"] for x in first.rounds]
    assert not first.reference.metadata.get("cached") and second.reference.metadata.get("cached") is True
    assert [(t.cause, t.delta, t.noise) for t in second.steps] == [(t.cause, t.delta, t.noise) for t in first.steps]


def test_merged_references_say_each_kind_of_convergence_note_once():
    """Halves and rounds each carry their own firefly sentence; the merged reference
    says it once, with in how many renders it was said."""
    import numpy as np

    from reports.estimate import merge_frames
    from scenes import Frame

    def frame(k):
        return Frame(np.ones((4, 4, 4), np.float32), {"variance": np.full((4, 4, 3), 1e-4, np.float32)},
                     {"spp": 8, "seed": k, "converged": False,
                      "convergence_notes": [f"fireflies: {10 + k} pixels made by at most 4 of their samples"]})

    notes = merge_frames([frame(k) for k in range(4)]).metadata["convergence_notes"]
    assert len(notes) == 1 and notes[0].startswith("fireflies: 10 pixels") and "4 of the 4 renders" in notes[0]
