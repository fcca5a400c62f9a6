"""pytest plugin of the sweep tests (``pytest_plugins = ("sweep_support",)``): the
short closed-loop scenario they sweep.  Helpers are in sweep_helpers.py.

The closed-loop sweeps run paper_soft cut to 1.2 s (the FMUs, connections and
noise of the paper scenario; 1200 steps a run) so a test sweep takes seconds.
"""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def short_soft(tmp_path_factory) -> Path:
    """paper_soft cut to 1.2 s, its FMU paths absolute."""
    from conftest import fmu_file
    from orch_helpers import paper_soft_copy

    fmu_file("TTARC")  # builds the FMUs if stale
    return paper_soft_copy(tmp_path_factory.mktemp("sweep"), 1.2, "short_soft")
