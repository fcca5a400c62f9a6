"""pytest plugin of the orchestrator tests (``pytest_plugins = ("orch_support",)``):
the small test FMUs, built once per session into a temporary directory
(never into fmus/).  Helpers are in orch_helpers.py."""
from __future__ import annotations

from pathlib import Path

import pytest

TEST_MODELS = ("Gain", "Product", "UnitDelay", "Integrator", "FaultInjector")


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    from components.fmi.build import TEST_CATALOG, build_all

    dest = tmp_path_factory.mktemp("orch_fmus")
    paths = build_all(dest, list(TEST_MODELS), catalog=TEST_CATALOG)
    return {p.stem: p for p in paths}


# -- exit without interpreter teardown ------------------------------------------------
# After many pythonfmu instances were created and freed in one process, the
# interpreter's teardown intermittently aborts with glibc heap-corruption
# reports ("corrupted double-linked list"), after every test has passed and
# been reported; the rate grows with the number of instantiations (see
# docs/orchestrator.md, "Known issues").  The CLI leaves the same way after a
# run.  SLFM_FULL_EXIT=1 keeps the normal teardown, to reproduce the abort.
_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    import os
    import sys

    if _EXIT_STATUS and not os.environ.get("SLFM_FULL_EXIT"):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
