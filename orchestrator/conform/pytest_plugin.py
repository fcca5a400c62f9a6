"""pytest entry point of the conformance kit (docs/conformance.md).

Enable it in a ``conftest.py``::

    pytest_plugins = ["orchestrator.conform.pytest_plugin"]

    def test_vendor_plant(slfm_conform):
        report = slfm_conform("plant", "vendor/HubPlant.fmu", map_file="vendor/hub_map.toml",
                              params={"m_p": 0, "A_f": 0})
        assert not report.not_checked      # optional: insist that every property ran

``slfm_conform`` runs the contract and fails the test, naming every failed
property with its measured value and limit; it returns the Report.  Reports are
written under the test's tmp_path, or under ``--slfm-conform-out DIR``.
"""
from __future__ import annotations

from pathlib import Path

import pytest


def pytest_addoption(parser):
    parser.addoption("--slfm-conform-out", metavar="DIR", default=None,
                     help="write each conformance report (report.md, figure, scenarios) under DIR")


def assert_conforms(report) -> None:
    """Fail the calling test unless every property of ``report`` holds."""
    if report.failed:
        lines = "\n".join(o.line(report.kind) for o in report.failed)
        pytest.fail(f"{report.summary()}:\n{lines}", pytrace=False)


@pytest.fixture
def slfm_conform(request, tmp_path):
    """``slfm_conform(kind, fmu, map_file=None, params=None, strict=True)`` -> Report;
    with ``strict`` (default) a failed property fails the test."""
    base = request.config.getoption("--slfm-conform-out")

    def run(kind: str, fmu, map_file=None, params: dict | None = None, strict: bool = True):
        from orchestrator.conform import conform

        out = (Path(base) / f"{request.node.name}" if base else tmp_path / "conform") / f"{Path(fmu).stem}-{kind}"
        report = conform(kind, fmu, map_file=map_file, params=params, out_dir=out)
        if strict:
            assert_conforms(report)
        return report

    return run
