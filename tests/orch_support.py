"""pytest plugin of the orchestrator tests (``pytest_plugins = ("orch_support",)``):
the small test FMUs, built once per session into a temporary directory
(never into fmus/).  Helpers are in orch_helpers.py."""
from __future__ import annotations

from pathlib import Path

import pytest

TEST_MODELS = ("Gain", "Product", "UnitDelay", "Integrator", "FaultInjector")


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    from components.fmi.build import build_all
    from components.testing import CATALOG as TEST_CATALOG

    dest = tmp_path_factory.mktemp("orch_fmus")
    paths = build_all(dest, list(TEST_MODELS), catalog=TEST_CATALOG)
    return {p.stem: p for p in paths}

