"""The conformance kit (docs/conformance.md): a block's behavioural contract run on
any FMU through the same name/unit map as a scenario.

    from orchestrator.conform import conform
    report = conform("plant", "vendor/HubPlant.fmu", map_file="hub_map.toml", params={"m_p": 0})
    report.ok, report.failed          # every property, and the ones that failed
"""
from __future__ import annotations

# the kinds of block with a contract: each has a module here with INTERFACE, PARAMS, run_contract
KINDS = ("plant", "ttarc", "impedance", "observer", "trajectory")

__all__ = ["KINDS", "Report", "conform", "detect_kind"]


def __getattr__(name):
    # the runner imports the master and numpy: only when asked (the CLI's parser needs KINDS alone)
    if name in ("Report", "conform", "detect_kind"):
        from . import runner

        return getattr(runner, name)
    raise AttributeError(name)
