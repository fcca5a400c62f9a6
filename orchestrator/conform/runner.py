"""Run one block's contract on an FMU and collect its outcomes."""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path

from orchestrator.scenario import ScenarioError

from . import KINDS
from .contract import FAIL, NOT_CHECKED, PASS, Dut, Outcome, Panel


@dataclass
class Report:
    kind: str
    fmu: Path
    map_file: Path | None
    params: dict
    outcomes: list[Outcome]
    panels: list[Panel] = field(default_factory=list)
    scenarios: dict[str, Path] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == FAIL]

    @property
    def passed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == PASS]

    @property
    def not_checked(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == NOT_CHECKED]

    @property
    def ok(self) -> bool:
        return not self.failed

    def outcome(self, prop: str) -> Outcome:
        for o in self.outcomes:
            if o.prop == prop:
                return o
        raise KeyError(f"{self.kind} contract has no property {prop!r}")

    def lines(self) -> list[str]:
        return [o.line(self.kind) for o in self.outcomes]

    def summary(self) -> str:
        return (f"{self.fmu.name} as {self.kind}: {len(self.passed)} passed, {len(self.failed)} failed, "
                f"{len(self.not_checked)} not checked")


def detect_kind(fmu) -> str | None:
    """The kind whose contract names the FMU has as they are (no map), if one fits."""
    from orchestrator.interface import read_fmu

    info = read_fmu(Path(fmu))
    for kind in KINDS:
        itf = importlib.import_module(f"{__package__}.{kind}").INTERFACE
        if all(info.vars.get(n) is not None and info.vars[n].causality == c
               for names, c in ((itf.inputs, "input"), (itf.outputs, "output")) for n in names):
            return kind
    return None


def conform(kind: str, fmu, map_file=None, params: dict | None = None, out_dir=None,
            figure: bool = True) -> Report:
    """Run the ``kind`` contract on ``fmu``; with ``out_dir`` the report (report.md, a
    figure, the scenarios of the runs) is written there.  Bad input (an unknown kind,
    an FMU not of that kind, a map that does not fit) raises ScenarioError."""
    if kind not in KINDS:
        raise ScenarioError("conform", "KIND", kind, f"unknown kind (kinds: {', '.join(KINDS)})")
    block = importlib.import_module(f"{__package__}.{kind}")
    if map_file is not None and not Path(map_file).is_file():
        raise ScenarioError("--map", kind, str(map_file), "map file not found")
    work = Path(out_dir) / "scenarios" if out_dir is not None else None
    dut = Dut(kind, fmu, block.INTERFACE, block.PARAMS, map_file=map_file, params=params, work_dir=work)
    try:
        outcomes, panels = block.run_contract(dut)
        report = Report(kind, dut.fmu, dut.map_file, dict(params or {}), outcomes, panels,
                        dict(dut.scenarios) if out_dir is not None else {})
        if out_dir is not None:
            from .report import write_report

            report.files = write_report(report, Path(out_dir), figure=figure)
    finally:
        dut.close()
    return report
