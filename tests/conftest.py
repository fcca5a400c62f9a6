"""Shared fixtures: the built FMUs, and a small by-name driver for one FMU."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from fmu_driver import FmuDriver  # noqa: E402

FMU_DIR = ROOT / "fmus"

# the conformance kit's fixture (slfm_conform) and its --slfm-conform-out option
pytest_plugins = ["orchestrator.conform.pytest_plugin"]


def fmu_file(model: str) -> Path:
    """Path of a built FMU; builds all FMUs once if it is missing or stale."""
    from components.fmi.build import build_all

    path = FMU_DIR / f"{model}.fmu"
    stamp = FMU_DIR / ".built"
    sources = [p for p in (ROOT / "components").rglob("*") if p.suffix in (".py", ".c", ".h")]
    newest = max(p.stat().st_mtime for p in sources)
    if not path.is_file() or not stamp.is_file() or stamp.stat().st_mtime < newest:
        build_all(FMU_DIR)
        stamp.touch()
    return path


@pytest.fixture(scope="session")
def plant_fmu() -> Path:
    return fmu_file("FlexibleLinkPlant")


@pytest.fixture
def driver():
    """``driver(path, name=..., **params)`` -> initialised FmuDriver; freed after the test."""
    made: list[FmuDriver] = []

    def make(path, instance="inst", start=None, **params):
        d = FmuDriver(path, instance)
        made.append(d)
        d.set(**params)
        if start:
            d.set(**start)
        d.initialize()
        return d

    yield make
    for d in made:
        d.close()


@pytest.fixture(scope="session", autouse=True)
def _shared_runs(tmp_path_factory):
    """One cache of shared runs (shared_runs.py) for the whole session: under
    pytest-xdist, in the session's base directory that every worker's sits in."""
    import os

    import shared_runs

    base = tmp_path_factory.getbasetemp()
    shared_runs.configure((base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared-runs")
    yield
    shared_runs.configure(None)


@pytest.fixture(scope="session", autouse=True)
def _own_temporary_directory(tmp_path_factory):
    """Each test process unpacks into a temporary directory of its own, so that a check of what a
    command left behind there (the catalogue's) sees only its own process under parallel workers."""
    import tempfile

    before = tempfile.tempdir
    tempfile.tempdir = str(tmp_path_factory.mktemp("tmp"))
    yield
    tempfile.tempdir = before
