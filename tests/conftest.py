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
def _session_cache(tmp_path_factory):
    """One session cache (session_cache.py) for the whole session: under
    pytest-xdist, in the session's base directory that every worker's sits in."""
    import os

    import session_cache

    base = tmp_path_factory.getbasetemp()
    session_cache.configure((base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "session-cache")
    yield
    session_cache.configure(None)


@pytest.fixture(scope="session", autouse=True)
def _own_temporary_directory(tmp_path_factory):
    """Each test process unpacks into a temporary directory of its own, so that a check of what a
    command left behind there (the catalogue's) sees only its own process under parallel workers."""
    import tempfile

    before = tempfile.tempdir
    tempfile.tempdir = str(tmp_path_factory.mktemp("tmp"))
    yield
    tempfile.tempdir = before


# Test files by their CPU time on two workers, heaviest first (docs/testing.md,
# "Order"): with `--dist loadfile --no-loadscope-reorder` (the Makefile's test
# target) a worker that is free takes the next file in this order, so the long
# files start early and the short ones fill the end.  The order changes how fast,
# never what: a file's tests keep their order, and a file not listed runs after these.
HEAVY_FIRST = (
    "test_native_sources.py", "test_sweep.py", "test_native_observer.py", "test_sweep_executors.py",
    # test_native_ttarc.py and test_paper.py read the recorded paper runs that test_native_observer.py
    # makes first (session_cache.py): two files later, so that they rarely wait on its lock
    "test_sweep_cli.py", "test_fmu_interrupt.py", "test_native_ttarc.py", "test_paper.py", "test_ssp.py",
    "test_observer.py", "test_fmi3.py", "test_conform.py", "test_win64.py", "test_native_plant.py",
    "test_settling.py",
    "test_catalogue_fmu.py", "test_native_set.py", "test_native_layer.py", "test_export_fmu.py",
    "test_catalogue_cli.py", "test_fmi_sim.py", "test_foreign_host.py", "test_catalogue_ssp.py",
    "test_orchestrator_parser.py", "test_native_blocks.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))   # sort is stable: order within a file kept
