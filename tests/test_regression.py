"""Fresh renders against the stored references in tests/references/.

The local model is deterministic: every pixel within `reports.check.LOCAL_ATOL`.
The path tracer is tested as Mitsuba tests its own integrators: a per-pixel
Z-test with Šidák correction (`reports.check.compare_reference`). The fresh
reference renders at `fresh_spp` with the scene's seed + 1, independent of the
stored one. On a failure the fresh image, the stored one and a difference map go
to out/test-artifacts/regression/.

When a renderer's output changes on purpose, regenerate the references with
`tools/make_references.py` and commit them with the change.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import scenes
from reports import check
from scenes import Frame
from scenes.model import replace

ROOT = Path(__file__).resolve().parents[1]
REFERENCES = ROOT / "tests" / "references"
ARTIFACTS = ROOT / "out" / "test-artifacts" / "regression"
SUITE = {p.stem: p for p in scenes.builtin_scenes()}


def _manifest() -> dict:
    m = tomllib.loads((REFERENCES / "manifest.toml").read_text())
    for r in check.RENDERERS:
        if m[r] == "suite":
            m[r] = sorted(SUITE)
    return m


MANIFEST = _manifest()


def small(name: str) -> scenes.Scene:
    return check.resized(scenes.load(SUITE[name]), MANIFEST["width"])


def stored(name: str, renderer: str) -> Frame:
    path = check.baseline_path(REFERENCES, name, renderer)
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run tools/make_references.py {name}")
    return Frame.read_exr(path)


def fresh(scene: scenes.Scene, renderer: str) -> Frame:
    return check.render(scene, renderer, seed_offset=1,
                        spp=MANIFEST["fresh_spp"] if renderer == "reference" else None)


def assert_matches(name: str, renderer: str, frame: Frame):
    result = check.check_frame(name, renderer, frame, stored(name, renderer), artifacts=ARTIFACTS)
    where = f"; see {ARTIFACTS.relative_to(ROOT)}/{name}.{renderer}.*" if not result.passed else ""
    assert result.passed, f"{name} ({renderer}) drifted from its stored reference: {result.summary}{where}"


def brighter(scene: scenes.Scene, factor: float) -> scenes.Scene:
    """Every light's diffuse and specular colour scaled by `factor`."""
    lights = tuple(replace(l, diffuse=tuple(factor * c for c in l.diffuse),
                           specular=tuple(factor * c for c in l.specular)) for l in scene.lights)
    return scene.replace(lights=lights)


# -- the stored references ---------------------------------------------------------


def test_manifest_names_suite_scenes():
    for r in check.RENDERERS:
        assert MANIFEST[r], f"manifest.toml lists no {r} scenes"
        unknown = set(MANIFEST[r]) - set(SUITE)
        assert not unknown, f"manifest.toml names scenes that are not in the suite: {sorted(unknown)}"


@pytest.mark.parametrize("name", MANIFEST["phong"])
def test_local_model_matches_stored(name):
    assert_matches(name, "phong", fresh(small(name), "phong"))


@pytest.mark.slow
@pytest.mark.parametrize("name", MANIFEST["reference"])
def test_reference_matches_stored(name):
    assert_matches(name, "reference", fresh(small(name), "reference"))


# -- the check discriminates -----------------------------------------------------------

DISCRIMINATION_SCENE = "stress-gouraud-highlight"


def test_local_check_sees_two_percent():
    scene = small(DISCRIMINATION_SCENE)
    result = check.compare_local(fresh(brighter(scene, 1.02), "phong"), stored(DISCRIMINATION_SCENE, "phong"))
    assert not result.passed, f"a light 2% brighter passed the local model's check: {result.summary}"


@pytest.mark.slow
def test_reference_check_sees_two_percent_and_passes_unchanged():
    scene = small(DISCRIMINATION_SCENE)
    baseline = stored(DISCRIMINATION_SCENE, "reference")
    same = check.compare_reference(fresh(scene, "reference"), baseline)
    assert same.passed, f"the unchanged scene failed the Z-test: {same.summary}"
    changed = check.compare_reference(fresh(brighter(scene, 1.02), "reference"), baseline)
    assert not changed.passed, f"a light 2% brighter passed the Z-test: {changed.summary}"


# -- the comparisons themselves (no rendering) -------------------------------------------


def _noisy_pair(rng, shape=(48, 64), mean=0.5, sigma=0.01, spp=256):
    truth = np.full((*shape, 3), mean)

    def frame(seed_shift):
        rgb = truth + rng.normal(0.0, sigma, truth.shape)
        rgba = np.dstack([rgb, np.ones(shape)]).astype(np.float32)
        return Frame(rgba, {"variance": np.full(truth.shape, sigma ** 2, np.float32)}, {"spp": spp})
    return frame(0), frame(1)


def test_z_test_passes_same_distribution_fails_a_shift():
    rng = np.random.default_rng(7)
    a, b = _noisy_pair(rng)
    assert check.compare_reference(a, b).passed
    # 10 standard deviations of the difference: every channel must fail
    shifted = Frame(a.rgba + np.float32(0.1 * np.sqrt(2)) * np.array([1, 1, 1, 0], np.float32),
                    a.layers, a.metadata)
    result = check.compare_reference(shifted, b)
    assert not result.passed and result.stats["fail"] > 0.99 * result.stats["channels"]
    # 1 standard deviation everywhere: far below what a single-pixel test at Šidák's
    # level can see, but a global shift the pooled test of the image means catches
    nudged = Frame(a.rgba + np.float32(0.01 * np.sqrt(2)) * np.array([1, 1, 1, 0], np.float32),
                   a.layers, a.metadata)
    result = check.compare_reference(nudged, b)
    assert result.stats["pixels_passed"] and not result.stats["mean_passed"] and not result.passed
    assert "image mean" in result.summary


def test_pooled_test_of_the_means():
    """var(mean) = Σ var_i / N²: a shift of 3 standard errors of the mean is not
    significant at α = 1e-4, one of 6 is."""
    n, var = 10_000, 0.04
    se = np.sqrt(2 * var / n)  # of the difference of the two means
    a = np.zeros((100, 100, 3))
    v = np.full_like(a, var)
    z, p, alpha_each, _ = check.pooled_test(a + 3 * se, v, a, v)
    assert np.allclose(z, 3.0) and np.all(p >= alpha_each)
    z, p, alpha_each, _ = check.pooled_test(a + 6 * se, v, a, v)
    assert np.allclose(z, 6.0) and np.all(p < alpha_each)
    assert alpha_each == pytest.approx(1 - (1 - check.POOLED_ALPHA) ** (1 / 3), rel=1e-9)


def test_z_test_sidak_level():
    z, p, alpha_each = check.z_test(np.zeros(1000), np.ones(1000), np.zeros(1000), np.ones(1000), alpha=0.01)
    assert alpha_each == pytest.approx(1 - 0.99 ** (1 / 1000), rel=1e-9)
    assert np.all(p == 1.0)
    z, p, _ = check.z_test(np.array([1.959964]), np.array([0.5]), np.array([0.0]), np.array([0.5]))
    assert p[0] == pytest.approx(0.05, rel=1e-5)  # two-sided


def test_variance_is_floored():
    """Zero variance (a pixel every sample agrees on) must not turn a rounding
    difference into infinite z."""
    rgba = np.ones((4, 4, 4), np.float32)
    a = Frame(rgba, {"variance": np.zeros((4, 4, 3), np.float32)}, {"spp": 64})
    b = Frame(rgba + np.float32(1e-6), {"variance": np.zeros((4, 4, 3), np.float32)}, {"spp": 64})
    assert check.compare_reference(a, b).passed


def test_nan_and_size_changes_fail():
    rgba = np.zeros((4, 4, 4), np.float32)
    good = Frame(rgba, {"variance": np.zeros((4, 4, 3), np.float32)}, {"spp": 4})
    bad = rgba.copy()
    bad[1, 1, 0] = np.nan
    for compare in (check.compare_local, check.compare_reference):
        assert not compare(Frame(bad, good.layers, good.metadata), good).passed
        r = compare(Frame(np.zeros((4, 5, 4), np.float32), {"variance": np.zeros((4, 5, 3), np.float32)}), good)
        assert not r.passed and "size" in r.summary


def test_local_tolerance_allows_a_few_edge_pixels():
    base = np.zeros((100, 100, 4), np.float32)
    one = base.copy()
    one[3, 3] = 1.0  # a single flipped edge pixel: within 0.1% of 10 000
    assert check.compare_local(Frame(one, {}), Frame(base, {})).passed
    many = base.copy()
    many[:2, :] = 0.01
    assert not check.compare_local(Frame(many, {}), Frame(base, {})).passed


def test_failure_writes_artifacts(tmp_path):
    base = Frame(np.zeros((8, 8, 4), np.float32), {})
    off = Frame(np.full((8, 8, 4), 0.5, np.float32), {})
    result = check.check_frame("demo", "phong", off, base, artifacts=tmp_path)
    assert not result.passed
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["demo.phong.baseline.png", "demo.phong.diff.png", "demo.phong.fresh.exr",
                     "demo.phong.fresh.png"]
    assert check.check_frame("demo", "phong", base, base, artifacts=tmp_path).passed
    assert not list(tmp_path.iterdir()), "a passing check leaves no stale artifacts"


# -- lightgap check ------------------------------------------------------------------------


def test_cli_check_update_then_pass_then_drift(tmp_path, cli_run, monkeypatch):
    monkeypatch.chdir(tmp_path)
    src = SUITE[DISCRIMINATION_SCENE].read_text()
    scene_dir = tmp_path / "scenes"
    scene_dir.mkdir()
    small_text = src.replace("resolution = [160, 120]", "resolution = [48, 36]")
    assert small_text != src
    (scene_dir / "mine.toml").write_text(small_text)
    assert cli_run("check", scene_dir, "--baseline", "base", "--update").code == 0
    assert sorted(p.name for p in (tmp_path / "base").iterdir()) == ["mine.phong.exr", "mine.reference.exr"]
    code, out, _ = cli_run("check", scene_dir / "mine.toml", "--baseline", "base")
    assert code == 0 and "all 2 checks pass" in out
    (scene_dir / "mine.toml").write_text(small_text.replace(
        "position = [1.0, 1.2, 1.5, 0.0]", "position = [1.0, 1.2, 1.5, 0.0]\ndiffuse = [1.02, 1.02, 1.02]"))
    code, out, _ = cli_run("check", scene_dir, "--baseline", "base")
    assert code == 1
    assert "DRIFT" in out and "mine" in out
    assert (tmp_path / "base-drift" / "mine.phong.diff.png").is_file()  # beside the baseline folder
    assert not (tmp_path / "out").exists()


def test_cli_check_missing_baseline_and_bad_names(tmp_path, cli_run):
    scene = tmp_path / "one.toml"
    scene.write_text('[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\nresolution = [8, 6]\n'
                     '[[objects]]\nshape = "sphere"\n')
    code, out, _ = cli_run("check", scene, "--baseline", tmp_path / "none")
    assert code == 1 and "MISSING" in out
    code, _, err = cli_run("check", tmp_path / "nope", "--baseline", tmp_path)
    assert code == 2 and "no such scene" in err
    (tmp_path / "bad.toml").write_text("[camera]\neye = [0, 0, 3]\n")
    assert cli_run("check", tmp_path / "bad.toml", "--baseline", tmp_path).code == 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-v"]))
