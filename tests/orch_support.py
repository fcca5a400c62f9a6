"""pytest plugin of the orchestrator tests (``pytest_plugins = ("orch_support",)``):
the small test FMUs, built once per session into a temporary directory
(never into fmus/) that every worker shares (session_cache.py).  Helpers are in
orch_helpers.py."""
from __future__ import annotations

from pathlib import Path

import pytest

TEST_MODELS = ("Gain", "Product", "UnitDelay", "Integrator", "FaultInjector")


@pytest.fixture(scope="session")
def test_fmus() -> dict[str, Path]:
    from session_cache import shared_directory

    from components.fmi.build import build_all
    from components.testing import CATALOG as TEST_CATALOG

    dest = shared_directory("orch_fmus", lambda d: build_all(d, list(TEST_MODELS), catalog=TEST_CATALOG))
    return {m: dest / f"{m}.fmu" for m in TEST_MODELS}

