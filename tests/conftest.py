"""Test-session set-up: the reference cache lives in a temporary folder, never in
the user's ~/.cache (subprocesses inherit it through the environment)."""

import pytest


@pytest.fixture(autouse=True, scope="session")
def _reference_cache_in_tmp(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("LIGHTGAP_CACHE", str(tmp_path_factory.mktemp("lightgap-cache")))
    mp.delenv("LIGHTGAP_NO_CACHE", raising=False)
    yield
    mp.undo()
