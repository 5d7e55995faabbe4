"""Test-session set-up and shared fixtures: the reference cache lives in a temporary
folder, never in the user's ~/.cache (subprocesses inherit it through the
environment); the shared test scenes (tests/scenes/); command-line runs, in this
process (`cli_run`) and in their own (`cli_process`)."""

import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest


@pytest.fixture(autouse=True, scope="session")
def _reference_cache_in_tmp(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("LIGHTGAP_CACHE", str(tmp_path_factory.mktemp("lightgap-cache")))
    mp.delenv("LIGHTGAP_NO_CACHE", raising=False)
    yield
    mp.undo()


# -- the shared scenes: tests/scenes/NAME.toml ----------------------------------------

SCENES = Path(__file__).parent / "scenes"


def read_scene(name: str) -> str:
    """The text of the test scene tests/scenes/NAME.toml."""
    return (SCENES / f"{name}.toml").read_text(encoding="utf-8")


@pytest.fixture(scope="session")
def scene_text():
    """`scene_text(NAME)`: the text of tests/scenes/NAME.toml (edit it with str.replace)."""
    return read_scene


@pytest.fixture(scope="session")
def tiny_text() -> str:
    """The shared tiny scene (48×32: a sphere on a plane, one positional light, 16 spp)."""
    return read_scene("tiny")


@pytest.fixture
def tiny(tmp_path, tiny_text) -> Path:
    """The shared tiny scene written to tmp_path/tiny.toml."""
    p = tmp_path / "tiny.toml"
    p.write_text(tiny_text)
    return p


# -- command lines ---------------------------------------------------------------------

LIGHTGAP = Path(sys.executable).parent / "lightgap"


class Run(NamedTuple):
    """A command line's exit status and what it printed: `code, out, err = cli_run(...)`."""
    code: int
    out: str
    err: str


@pytest.fixture
def cli_run(capsys):
    """`cli_run(*argv)` → Run(code, out, err): `lightgap ARGV` in this process (reports.cli.main),
    its terminal output captured."""
    from reports.cli import main

    def run(*argv) -> Run:
        capsys.readouterr()
        code = main([str(a) for a in argv])
        said = capsys.readouterr()
        return Run(code, said.out, said.err)
    return run


def lightgap(*args, timeout: float = 120, env: dict | None = None, cwd=None) -> subprocess.CompletedProcess:
    """`lightgap ARGS` in its own process (the installed entry point), output captured,
    Python's warnings off; `env`: variables added to this process's environment."""
    return subprocess.run([str(LIGHTGAP), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, env={**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})})


@pytest.fixture(scope="session")
def cli_process():
    """`cli_process(*args, timeout=, env=, cwd=)`: `lightgap ARGS` in its own process."""
    return lightgap
