"""reference.cache: a reference render stored by content — hits give the same
pixels, bad entries are rendered again with a warning, the key follows what
determines the pixels and nothing else, and `lightgap cache` shows and clears it."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import scenes
from reference import cache

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
PLY = (SCENES / "cache-tetra.ply").read_text()
SCENE = (SCENES / "cache-tetra.toml").read_text()  # a tetrahedron on a floor, its diffuse red 0.7


def scene_text(description: str, d: float) -> str:
    return SCENE.replace('"a tetrahedron on a floor"', f'"{description}"').replace("[0.7, 0.5, 0.3]", f"[{d}, 0.5, 0.3]")


def write_scene(folder: Path, *, description="a tetrahedron on a floor", d=0.7, ply=PLY) -> scenes.Scene:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tetra.ply").write_text(ply)
    (folder / "scene.toml").write_text(scene_text(description, d))
    return scenes.load(folder / "scene.toml")


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """An empty cache of this test's own."""
    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_location_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("LIGHTGAP_CACHE", str(tmp_path / "a"))
    assert cache.location() == tmp_path / "a"
    monkeypatch.delenv("LIGHTGAP_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.location() == tmp_path / "xdg" / "lightgap"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.location() == tmp_path / "home" / ".cache" / "lightgap"


def test_a_hit_gives_the_same_frame_every_layer(own_cache, tmp_path):
    s = write_scene(tmp_path / "s")
    a = cache.render(s, spp=16, seed=2)
    assert a.metadata["cached"] is False and len(cache.entries()) == 1
    b = cache.render(s, spp=16, seed=2)
    assert b.metadata["cached"] is True and b.metadata["cache_key"] == a.metadata["cache_key"]
    np.testing.assert_array_equal(a.rgba, b.rgba)
    assert set(b.layers) == set(a.layers) == {"direct", "indirect", "variance"}
    for k in a.layers:
        np.testing.assert_array_equal(a.layers[k], b.layers[k])
    for k in ("spp", "relative_error", "converged", "convergence_notes", "integrator_mode", "energy_scaled"):
        assert b.metadata[k] == a.metadata[k]
    # off: renders, neither reads nor writes
    c = cache.render(s, spp=16, seed=2, use_cache=False)
    assert c.metadata["cached"] is False and len(cache.entries()) == 1


def test_no_cache_in_the_environment_turns_it_off(own_cache, tmp_path, monkeypatch):
    s = write_scene(tmp_path / "s")
    monkeypatch.setenv("LIGHTGAP_NO_CACHE", "1")
    assert cache.render(s, spp=4).metadata["cached"] is False
    assert cache.entries() == []


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_bad_entry_is_rendered_again_with_one_warning(own_cache, tmp_path, damage):
    s = write_scene(tmp_path / "s")
    a = cache.render(s, spp=8, seed=1)
    (entry,) = cache.entries()
    data = entry.path.read_bytes()
    if damage == "truncate":
        data = data[: len(data) - 100]
    elif damage == "flip":
        i = len(data) - 50
        data = data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:]
    elif damage == "garbage":
        data = b"not a cache entry"
    else:
        data = b""
    entry.path.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        b = cache.render(s, spp=8, seed=1)
    assert b.metadata["cached"] is False
    np.testing.assert_array_equal(a.rgba, b.rgba)
    (w,) = [w for w in caught if "reference cache" in str(w.message)]
    assert "\n" not in str(w.message) and "rendering it again" in str(w.message)
    # replaced: the next one is a clean hit
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="reference cache")
        assert cache.render(s, spp=8, seed=1).metadata["cached"] is True


def test_the_key_follows_the_content_not_the_path_or_description(tmp_path):
    base = write_scene(tmp_path / "a")
    k = cache.key(base)
    # the same content elsewhere, described otherwise: the same key
    assert cache.key(write_scene(tmp_path / "b", description="something else entirely")) == k
    # what determines the pixels changes it
    moved = PLY.replace("0 1.2 0", "0 1.3 0")
    assert cache.key(write_scene(tmp_path / "c", ply=moved)) != k
    assert cache.key(write_scene(tmp_path / "d", d=0.6)) != k
    assert cache.key(base, spp=16) != k
    assert cache.key(base, seed=1) != k
    assert cache.key(base, max_depth=2) != cache.key(base, max_depth=3)
    assert cache.key(base, bsdf="gl") != k


def test_the_key_follows_the_code_version(tmp_path, monkeypatch):
    s = write_scene(tmp_path / "a")
    k = cache.key(s)
    monkeypatch.setattr(cache, "REFERENCE_DIR", tmp_path / "a")  # "the reference's source" differs
    assert cache.key(s) != k


def test_the_metadata_about_the_scene_is_the_asked_for_scenes(own_cache, tmp_path):
    """Entries are shared by content: a hit says the asking scene's name."""
    a = write_scene(tmp_path / "one")
    (tmp_path / "two").mkdir()
    (tmp_path / "two" / "tetra.ply").write_text(PLY)
    (tmp_path / "two" / "other-name.toml").write_text(scene_text("x", 0.7))
    b = scenes.load(tmp_path / "two" / "other-name.toml")
    cache.render(a, spp=4)
    hit = cache.render(b, spp=4)
    assert hit.metadata["cached"] is True and hit.metadata["scene"] == b.name


def test_cli_cache_shows_and_clears(tmp_path, cli_process):
    env = {"LIGHTGAP_CACHE": str(tmp_path / "cache")}
    write_scene(tmp_path / "s")
    scene_file = str(tmp_path / "s" / "scene.toml")
    out = cli_process("cache", env=env)
    assert out.returncode == 0, out.stderr
    assert str(tmp_path / "cache") in out.stdout and "0 entries" in out.stdout
    r = cli_process("render", scene_file, "--renderer", "reference", "-o", str(tmp_path / "r.exr"), env=env)
    assert r.returncode == 0, r.stderr
    r = cli_process("render", scene_file, "--renderer", "reference", "--no-cache", "--spp", "4",
                    "-o", str(tmp_path / "r2.exr"), env=env)
    assert r.returncode == 0, r.stderr
    out = cli_process("cache", env=env)
    assert "1 entry" in out.stdout and "scene" in out.stdout
    out = cli_process("cache", "clear", env=env)
    assert out.returncode == 0 and "removed 1 entry" in out.stdout
    assert "0 entries" in cli_process("cache", env=env).stdout
