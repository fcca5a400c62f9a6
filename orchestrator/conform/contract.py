"""What every block's contract is made of: the device under test (an FMU, its
map and the values given for it), the outcome of one property, and the runs.

A run is an ordinary scenario (written as TOML into the report's folder, so a
person can repeat it with ``slfm run``): the FMU under test is the component
named after its kind (``plant``, ``ttarc``, ...), its map and parameters go
through the scenario machinery (orchestrator.scenario_file / interface), and our
reference blocks, where a property needs them, are further components.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from components.params import PHYSICAL
from orchestrator.api import check_scenario, run_scenario
from orchestrator.interface import FmuInfo, read_fmu
from orchestrator.scenario import Overrides, ScenarioError
from orchestrator.scenario_values import parse_cli_value
from orchestrator.toml_text import toml_value as _toml
from orchestrator.units import UnitError, parse_quantity

ROOT = Path(__file__).resolve().parents[2]
# the shared physical parameters and their SI units (components/params.py)
PHYSICAL_UNITS: dict[str, str] = {name: unit for name, (_, unit, _) in PHYSICAL.items()}
_REFERENCE = {"plant": "FlexibleLinkPlant.fmu", "trajectory": "Trajectory.fmu"}


def reference(block: str) -> Path:
    """Our own FMU of ``block``, which some contracts put around the FMU under test."""
    path = ROOT / "fmus" / _REFERENCE[block]
    if not path.is_file():
        raise ScenarioError("conform", None, str(path), f"our reference {block} is not built (run make fmus)")
    return path


PASS, FAIL, NOT_CHECKED = "pass", "FAIL", "not checked"


@dataclass
class Outcome:
    """One property: what was checked, the measured value, its limit, the verdict."""

    prop: str            # short name, e.g. "force_sign"
    what: str            # one phrase a person reads
    measured: float | None = None
    limit: str = ""      # e.g. "> 0", "<= 1 %"
    unit: str = ""
    status: str = NOT_CHECKED
    why: str = ""        # for "not checked", and a remark otherwise

    def line(self, kind: str) -> str:
        head = f"{self.status.upper():<11} {kind}.{self.prop}: {self.what}"
        if self.status == NOT_CHECKED:
            return f"{head}: {self.why}"
        return f"{head}: measured {fmt(self.measured)}{' ' + self.unit if self.unit else ''}, limit {self.limit}" + (
            f" ({self.why})" if self.why else "")


def fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    x = float(x)
    if x == 0 or not math.isfinite(x):
        return repr(x)
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.3e}"


def verdict(ok: bool) -> str:
    return PASS if ok else FAIL


def check(prop, what, measured, ok, limit, unit="", why="") -> Outcome:
    return Outcome(prop, what, float(measured) if measured is not None else None, limit, unit,
                   verdict(bool(ok) and measured is not None and math.isfinite(float(measured))), why)


def not_checked(prop, what, why) -> Outcome:
    return Outcome(prop, what, status=NOT_CHECKED, why=why)


@dataclass
class Panel:
    """One subplot of the report's figure: curves (label, t, values) and reference lines."""

    title: str
    ylabel: str
    curves: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)
    hlines: list[tuple[str, float]] = field(default_factory=list)


@dataclass(frozen=True)
class Interface:
    """The contract's names (after the map): inputs and outputs with their SI units."""

    inputs: dict[str, str]
    outputs: dict[str, str]
    discrete: tuple[str, ...] = ()   # names that may also be Integer or Boolean (a 0/1 flag)


class Dut:
    """The FMU under test as the contract sees it (through its map).

    ``params`` (contract name -> value as text or number, SI or a quantity):
    a name the FMU declares is set on it in every run; a name it does not
    declare but the contract uses is a data-sheet value (``m_p = 0`` for a
    vendor plant without payload), used by the oracles only."""

    def __init__(self, kind: str, fmu, interface: Interface, contract_params: dict[str, str | None],
                 map_file=None, params: dict | None = None, work_dir=None):
        read_fmu(Path(fmu))  # an FMU that cannot be read is named as it was given
        self.kind, self.fmu = kind, Path(fmu).resolve()
        self.map_file = Path(map_file).resolve() if map_file is not None else None
        self.scenarios: dict[str, Path] = {}
        # the interface check's scenario in a scratch folder; the runs' where asked (the report's)
        self._tmp = tempfile.TemporaryDirectory(prefix="slfm_conform_")
        self._interface_file = Path(self._tmp.name) / "interface.toml"
        try:
            self.info = self._mapped_info()
            self._check_interface(interface)
            self.set_params, self.sheet = self._split_params(params or {}, contract_params)
        except BaseException:
            self.close()
            raise
        self.work_dir = Path(work_dir) if work_dir is not None else Path(self._tmp.name)
        self.work_dir.mkdir(parents=True, exist_ok=True)

    # -- the interface ----------------------------------------------------------------
    def _overrides(self, params: dict | None = None) -> Overrides:
        return Overrides(param={f"{self.kind}.{k}": v for k, v in (params or {}).items()},
                         map={self.kind: str(self.map_file)} if self.map_file is not None else {})

    def _mapped_info(self) -> FmuInfo:
        """The FMU's variables under contract names: the map applied by the scenario
        machinery (a map that does not fit raises its ScenarioError here)."""
        path = self._interface_file
        path.write_text(scenario_text({self.kind: (self.fmu, {})}, stop=0.001, step=0.001,
                                      record=[f"{self.kind}.*"]))
        return check_scenario(path, self._overrides()).comps[self.kind].info

    def _check_interface(self, itf: Interface) -> None:
        where = str(self.map_file or self.fmu)
        missing, wrong = [], []
        for names, causality in ((itf.inputs, "input"), (itf.outputs, "output")):
            for name, unit in names.items():
                v = self.info.vars.get(name)
                types = ("Real", "Integer", "Boolean") if name in itf.discrete else ("Real",)
                if v is None or v.causality != causality or v.type not in types:
                    missing.append(f"{causality} {name}")
                elif v.type == "Real" and v.unit is not None and v.unit != unit:
                    wrong.append(f"{name} is in {v.unit!r}, the contract's unit is {unit!r}")
        if missing:
            raise ScenarioError(where, None, str(self.fmu.name),
                                f"not a {self.kind} FMU: no Real {', '.join(missing)} (after the map; "
                                f"{self.fmu.name} has {', '.join(self.info.vars) or 'no variables'}); "
                                "name the FMU's variables in a map (--map)")
        if wrong:
            raise ScenarioError(where, None, str(self.fmu.name), f"{'; '.join(wrong)}: give the unit in the map "
                                "(name = ..., unit = ...)")

    def _split_params(self, params: dict, known: dict[str, str | None]) -> tuple[dict, dict]:
        declared = {n for n, v in self.info.vars.items() if v.causality == "parameter"}
        set_, sheet = {}, {}
        for name, raw in params.items():
            if name in declared:
                set_[name] = raw
            elif name in known:
                sheet[name] = _si(name, raw, known[name])
            else:
                raise ScenarioError("--param", name, raw,
                                    f"{self.fmu.name} declares no parameter {name} and the {self.kind} contract "
                                    f"uses none of that name (parameters: {', '.join(sorted(declared)) or 'none'})")
        if set_:  # checked exactly like a scenario's --param (type, unit) before any run
            check_scenario(self._interface_file, self._overrides(set_))
        for name, raw in set_.items():
            sheet[name] = _si(name, raw)
        return set_, sheet

    def declares(self, name: str) -> bool:
        v = self.info.vars.get(name)
        return v is not None and v.causality == "parameter"

    def has_output(self, name: str) -> bool:
        v = self.info.vars.get(name)
        return v is not None and v.causality == "output" and v.type == "Real"

    def value(self, name: str) -> float | None:
        """A parameter's value in SI: given (--param), else the FMU's own start value, else None."""
        if name in self.sheet:
            return self.sheet[name]
        v = self.info.vars.get(name)
        if v is None or v.causality != "parameter" or v.start is None:
            return None
        try:
            return float(v.start)
        except (TypeError, ValueError):
            return None

    def values(self, names) -> tuple[dict[str, float], list[str]]:
        got = {n: self.value(n) for n in names}
        return {n: v for n, v in got.items() if v is not None}, [n for n, v in got.items() if v is None]

    # -- runs -------------------------------------------------------------------------
    def run(self, name: str, *, stop: float, step: float = 1e-3, params: dict | None = None,
            others: dict | None = None, sources: dict | None = None, connections: list | None = None,
            record: list[str] | None = None, order: list[str] | None = None):
        """One scenario around the FMU; ``params`` (the run's own) win over the given ones."""
        own = {k: v for k, v in (params or {}).items() if self.declares(k)}
        # the given parameters go into the file too, so that it repeats the run with only --map
        given = {k: parse_cli_value(v) if isinstance(v, str) else v for k, v in self.set_params.items()}
        comps = {self.kind: (self.fmu, {**given, **own}), **(others or {})}
        text = scenario_text(comps, stop=stop, step=step, sources=sources or {}, connections=connections or [],
                             record=[f"{self.kind}.*", *(record or [])], order=order)
        path = self.work_dir / f"{name}.toml"
        path.write_text(text)
        self.scenarios[name] = path
        res = run_scenario(path, self._overrides())
        return res

    def close(self) -> None:
        self._tmp.cleanup()


def _si(name: str, raw, unit: str | None = None) -> float:
    """A --param value in SI; a quantity must be in the contract's unit of ``name`` (when known)."""
    value = parse_cli_value(raw) if isinstance(raw, str) else raw
    if isinstance(value, str):
        try:
            value, si = parse_quantity(value)
        except UnitError as exc:
            raise ScenarioError("--param", name, raw, str(exc)) from None
        if unit is not None and si != unit:
            raise ScenarioError("--param", name, raw, f"{name} is in {unit!r}, not {si!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError("--param", name, raw, "must be a finite number or a quantity such as '25 deg'")
    return float(value)


def scenario_text(components: dict, *, stop: float, step: float, sources: dict | None = None,
                  connections: list | None = None, record: list[str] | None = None,
                  order: list[str] | None = None) -> str:
    """A scenario file: ``components`` = {name: (fmu, parameters)}, ``sources`` =
    {"comp.input": value or table}, ``connections`` = [(from, [to, ...])]."""
    lines = ["# written by slfm conform", "[experiment]", f"stop = {stop!r}", f"step = {step!r}"]
    if order:
        lines.append(f"order = {_toml(list(order))}")
    lines.append("")
    for name, (fmu, params) in components.items():
        lines += [f"[components.{name}]", f"fmu = {_toml(str(fmu))}"]
        if params:
            lines.append(f"parameters = {_toml(params)}")
        lines.append("")
    for src, dst in connections or []:
        lines += ["[[connections]]", f"from = {_toml(src)}", f"to = {_toml(list(dst))}", ""]
    if sources:
        lines.append("[sources]")
        lines += [f"{_toml(k)} = {_toml(v)}" for k, v in sources.items()]
        lines.append("")
    lines += ["[record]", f"variables = {_toml(list(record or ['*.*']))}", ""]
    return "\n".join(lines)


def table(times, values) -> dict:
    """A piecewise-constant source (the value of the last breakpoint at or before t)."""
    return {"type": "table", "times": [float(t) for t in times], "values": [float(v) for v in values]}


def column(result, name: str) -> np.ndarray:
    return np.asarray(result.data[name], dtype=float)


def run_failed(prop: str, what: str, result) -> Outcome:
    """A run the FMU stopped: the property fails, and says where."""
    return Outcome(prop, what, status=FAIL, limit="the run completes",
                   why=f"the run failed: {result.error}")
