"""What each FMU offers, and whether a scenario's use of it fits.

:func:`read_fmu` reads a modelDescription; :func:`wire` checks every variable
a scenario connects, drives, sets or records against the FMUs (existence,
causality, type, unit) and resolves the scenario into a :class:`Wiring`: per
component, which values the master moves and sets.  Nothing here
instantiates an FMU, so ``slfm check`` runs it alone.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

from .scenario import (
    Connection,
    Scenario,
    ScenarioError,
    Source,
    Value,
    integer_problem,
    suggest,
    variable_name_problem,
)
from .units import SCENARIO_UNITS

_NOVALUE = object()


@dataclass(frozen=True)
class VarInfo:
    name: str
    vr: int
    type: str          # Real, Integer, Boolean, String (an Enumeration counts as Integer)
    causality: str
    variability: str
    unit: str | None
    start: Any
    description: str
    # a mapped variable (components.<c>.map): ``name`` is the contract's name,
    # ``fmu_name`` the FMU's; contract value = factor * FMU value + offset
    fmu_name: str | None = None
    factor: float = 1.0
    offset: float = 0.0

    @property
    def converts(self) -> bool:
        return self.factor != 1.0 or self.offset != 0.0


def to_fmu(v: VarInfo, x):
    """A contract (SI) value as the FMU wants it."""
    return (x - v.offset) / v.factor if v.converts else x


def to_contract(v: VarInfo, x):
    return x * v.factor + v.offset if v.converts and x is not None else x


@dataclass
class FmuInfo:
    path: Path
    guid: str
    model_name: str
    model_identifier: str
    description: str
    vars: dict[str, VarInfo]
    md: Any = None
    fmi_version: str = "2.0"

    def outputs(self) -> list[str]:
        return [v.name for v in self.vars.values() if v.causality == "output"]


_READ: dict[tuple, FmuInfo] = {}


def read_fmu(path: Path, scenario_file=None, key: str | None = None) -> FmuInfo:
    """The FMU's interface; a missing or unreadable FMU is a ScenarioError
    naming the scenario key that points at it.  Kept per process by file, time
    and size (a sweep worker wires hundreds of runs over the same FMUs; a
    rebuilt FMU is read again); callers never modify an FmuInfo."""
    where = scenario_file if scenario_file is not None else path
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(where, key, str(path), "the FMU is a directory, not a file")
    if not path.is_file():
        raise ScenarioError(where, key, str(path), "FMU file not found")
    from .files import file_version

    cache_key = file_version(path)
    if cache_key not in _READ:
        _READ[cache_key] = _read_fmu(path, where, key)
    info = _READ[cache_key]
    return info if info.path == path else FmuInfo(path, info.guid, info.model_name, info.model_identifier,
                                                  info.description, info.vars, info.md, info.fmi_version)


def _read_fmu(path: Path, where, key) -> FmuInfo:
    from fmpy import read_model_description
    try:
        md = read_model_description(str(path), validate=False)
    except (zipfile.BadZipFile, KeyError, OSError, Exception) as exc:  # noqa: BLE001 - any unreadable FMU is bad input
        raise ScenarioError(where, key, str(path), f"not a readable FMU: {exc}") from None
    if md.fmiVersion not in ("2.0", "3.0") or md.coSimulation is None:
        raise ScenarioError(where, key, str(path),
                            f"not an FMI 2.0 or 3.0 co-simulation FMU (fmiVersion {md.fmiVersion})")
    _check_binary(path, md.coSimulation.modelIdentifier, where, key, md.fmiVersion)
    vars_ = {}
    for v in md.modelVariables:
        if v.causality == "independent":
            continue  # FMI 3.0's time: the master's own clock, never wired
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        typ = "Integer" if v.type == "Enumeration" else FMI3_TYPES.get(v.type, v.type)
        vars_[v.name] = VarInfo(v.name, v.valueReference, typ, v.causality, v.variability, unit or None,
                                v.start, v.description or "")
    return FmuInfo(path, md.guid, md.modelName, md.coSimulation.modelIdentifier, md.description or "", vars_, md,
                   md.fmiVersion)


# FMI 3.0 types the master moves, under their FMI 2.0 names; any other type
# keeps its FMI 3.0 name, which no check accepts (an FMI 3.0 Float32 cannot be wired)
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer"}


def _check_binary(path: Path, model_identifier: str, where, key, fmi_version: str = "2.0") -> None:
    """The FMU must carry a binary this master can load (a vendor FMU may be Windows-only)."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    plat = platform_tuple if fmi_version.startswith("3.") else platform  # FMI 3.0: x86_64-linux, not linux64
    want = f"binaries/{plat}/{model_identifier}{sharedLibraryExtension}"
    if want not in names:
        have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        raise ScenarioError(where, key, str(path), f"has no {want} (binaries for: {', '.join(have) or 'none'})")


# -- the resolved scenario -----------------------------------------------------------
@dataclass
class Driver:
    """What feeds one input: an output of another component or a source."""

    var: VarInfo
    src: tuple[str, str] | None = None   # (component, output)
    source: Source | None = None
    key: str = ""

    @property
    def constant(self) -> bool:
        """Driven by a constant source: set in initialisation, never moved."""
        return self.source is not None and self.source.constant

    @property
    def varying(self) -> bool:
        """Driven by a time-varying source."""
        return self.source is not None and not self.source.constant


@dataclass
class CompWiring:
    name: str
    info: FmuInfo
    parameters: list[tuple[VarInfo, Any, str]] = field(default_factory=list)  # (var, value, key)
    start: list[tuple[VarInfo, Any, str]] = field(default_factory=list)
    inputs: list[Driver] = field(default_factory=list)
    outputs: list[VarInfo] = field(default_factory=list)   # outputs the master reads each step

    def upstream(self) -> set[str]:
        return {d.src[0] for d in self.inputs if d.src is not None}


@dataclass
class Wiring:
    scenario: Scenario
    comps: dict[str, CompWiring]
    record: list[tuple[str, VarInfo]]   # (component, variable), in column order
    order: list[str]                    # Gauss-Seidel order (also the initialisation order)
    delayed: list[tuple[str, str]]      # connections with a one-step delay under that order


def load_infos(sc: Scenario) -> dict[str, FmuInfo]:
    return {name: read_fmu(c.fmu, sc.path if not c.key.startswith("--") else "--fmu", c.key)
            for name, c in sc.components.items()}


def apply_map(sc: Scenario, comp: str, info: FmuInfo) -> FmuInfo:
    """The FMU's interface as the scenario sees it: mapped variables under their
    contract names (and in contract units), the FMU's names of them gone, so
    the checks below apply after mapping."""
    entries = sc.components[comp].map
    if not entries:
        return info
    used = _names_used(sc, comp)
    mapped = {}
    for contract, e in entries.items():
        file = e.file if e.file is not None else sc.path
        if e.fmu_name not in info.vars:
            pool = list(info.vars)
            raise ScenarioError(file, f"{e.key}.name", e.fmu_name,
                                f"{info.path.name} has no variable {e.fmu_name!r}" + _hint(e.fmu_name, pool, "a variable"))
        if not any(fnmatchcase(contract, pat) for pat in used):
            raise ScenarioError(file, e.key, e.fmu_name,
                                f"the scenario never uses {comp}.{contract} (a contract name this map would rename)"
                                + suggest(contract, [u for u in used if not _is_glob(u)]))
        v = info.vars[e.fmu_name]
        if (e.unit is not None or e.linear) and v.type != "Real":
            raise ScenarioError(file, e.key, e.fmu_name,
                                f"{comp}: {e.fmu_name} is {v.type}: only a Real can be converted (map it by name only)")
        if e.unit is not None and v.unit is not None and v.unit in SCENARIO_UNITS and v.unit != e.unit:
            raise ScenarioError(file, f"{e.key}.unit", e.unit,
                                f"{info.path.name} declares {e.fmu_name} in {v.unit!r}, not {e.unit!r}")
        unit = e.si_unit if e.unit is not None else (None if e.linear else v.unit)
        start = v.start
        if e.linear or e.unit is not None:
            try:
                start = float(start) * e.factor + e.offset if start is not None else None
            except (TypeError, ValueError):
                start = None
        mapped[contract] = VarInfo(contract, v.vr, v.type, v.causality, v.variability, unit, start,
                                   v.description, fmu_name=v.name, factor=e.factor, offset=e.offset)
    # the FMU's variable order is kept ("g.*" lists outputs as the FMU does)
    by_fmu = {v.fmu_name: v for v in mapped.values()}
    vars_ = {}
    for name, v in info.vars.items():
        m = by_fmu.get(name)
        if m is not None:
            vars_[m.name] = m
        elif name not in mapped:
            vars_[name] = v
    return FmuInfo(info.path, info.guid, info.model_name, info.model_identifier, info.description, vars_, info.md,
                   info.fmi_version)


def _names_used(sc: Scenario, comp: str) -> list[str]:
    """The variable names (or record patterns) the scenario uses on ``comp``."""
    c = sc.components[comp]
    used = list(c.parameters) + list(c.start)
    for conn in sc.connections:
        used += [v for cc, v in [conn.src, *conn.dst] if cc == comp]
    used += [s.target[1] for s in sc.sources if s.target[0] == comp]
    used += [v for cc, v in sc.record.patterns if fnmatchcase(comp, cc)]
    if sc.experiment.seed is not None:
        used.append("seed")
    return used


def wire(sc: Scenario, infos: dict[str, FmuInfo] | None = None) -> Wiring:
    """Check the scenario against its FMUs and resolve it (see the module's text);
    the checks run in the file's order: values, connections, sources, the record."""
    infos = infos or load_infos(sc)
    infos = {name: apply_map(sc, name, infos[name]) for name in sc.components}
    comps = {name: CompWiring(name, infos[name]) for name in sc.components}
    chk = _Checker(sc, infos)
    _wire_values(sc, chk, comps)
    needed: dict[str, dict[str, VarInfo]] = {n: {} for n in comps}
    _wire_connections(sc, chk, comps, needed)
    _wire_sources(sc, chk, comps)
    record = _wire_record(sc, chk, comps, needed)
    for name, cw in comps.items():
        cw.outputs = list(needed[name].values())
    order = gauss_seidel_order(sc, comps)
    pos = {c: i for i, c in enumerate(order)}
    delayed = []
    for conn in sc.connections:
        for d in conn.dst:
            if pos[conn.src[0]] >= pos[d[0]]:
                delayed.append((".".join(conn.src), ".".join(d)))
    wiring = Wiring(sc, comps, record, order, delayed)
    check_sizes(wiring)
    return wiring


def _wire_values(sc: Scenario, chk: _Checker, comps: dict[str, CompWiring]) -> None:
    """Parameters (and the experiment's seed, where an FMU has one) and start values."""
    for name, c in sc.components.items():
        cw = comps[name]
        for var, val in c.parameters.items():
            v = chk.var(name, var, val.key, val.raw, ("parameter",), "a parameter")
            cw.parameters.append((v, chk.typed(v, val, name), val.key))
        if sc.experiment.seed is not None and "seed" in chk.infos[name].vars and "seed" not in c.parameters:
            v = chk.infos[name].vars["seed"]
            if v.causality == "parameter" and v.type == "Integer":
                cw.parameters.append((v, int(sc.experiment.seed), "experiment.seed"))
        for var, val in c.start.items():
            v = chk.var(name, var, val.key, val.raw, ("input",), "an input")
            cw.start.append((v, chk.typed(v, val, name), val.key))


def _wire_connections(sc: Scenario, chk: _Checker, comps: dict[str, CompWiring], needed: dict) -> None:
    for conn in sc.connections:
        src = chk.var(conn.src[0], conn.src[1], f"{conn.key}.from", ".".join(conn.src), ("output",), "an output")
        needed[conn.src[0]][src.name] = src
        for d in conn.dst:
            dst = chk.var(d[0], d[1], f"{conn.key}.to", ".".join(d), ("input",), "an input")
            chk.compatible(conn, src, dst, d)
            comps[d[0]].inputs.append(Driver(dst, src=conn.src, key=conn.key))


def _wire_sources(sc: Scenario, chk: _Checker, comps: dict[str, CompWiring]) -> None:
    for s in sc.sources:
        v = chk.var(s.target[0], s.target[1], s.key, ".".join(s.target), ("input",), "an input")
        if v.type != "Real" and not s.constant:
            raise ScenarioError(sc.path, s.key, s.type, f"{'.'.join(s.target)} is {v.type}: only a constant source can drive it")
        if v.type in ("Integer", "Boolean") and float(s.value) != int(s.value):
            raise ScenarioError(sc.path, s.key, s.value, f"{'.'.join(s.target)} is {v.type}: needs a whole number")
        if v.type == "Integer" and integer_problem(int(s.value)):
            raise ScenarioError(sc.path, s.key, s.value, f"{'.'.join(s.target)}: {integer_problem(int(s.value))}")
        if v.type == "String":
            raise ScenarioError(sc.path, s.key, s.type, f"{'.'.join(s.target)} is a String input: not supported")
        if s.unit is not None and v.unit is not None and s.unit != v.unit:
            raise ScenarioError(sc.path, s.key, s.unit,
                                f"unit mismatch: the source's values are in {s.unit!r} but {'.'.join(s.target)} is in {v.unit!r}")
        comps[s.target[0]].inputs.append(Driver(v, source=s, key=s.key))


def _wire_record(sc: Scenario, chk: _Checker, comps: dict[str, CompWiring], needed: dict) -> list:
    """The record columns, (component, variable) in order; the outputs they need are added to ``needed``."""
    infos = chk.infos
    record = []
    seen = set()
    for i, (comp, var) in enumerate(sc.record.patterns):
        key = f"record.variables[{i}]"
        pattern = f"{comp}.{var}"
        targets = [c for c in comps if fnmatchcase(c, comp)] if _is_glob(comp) else [comp]
        found = []
        for c in targets:
            if _is_glob(var):
                # a wildcard selects outputs: inputs are recorded by name
                found += [(c, infos[c].vars[n]) for n in infos[c].outputs() if fnmatchcase(n, var)]
            elif _is_glob(comp):
                if var in infos[c].vars and infos[c].vars[var].causality in ("output", "input"):
                    found.append((c, infos[c].vars[var]))
            else:
                found.append((c, chk.var(c, var, key, pattern, ("output", "input"), "an output or an input")))
        if not found:
            raise ScenarioError(sc.path, key, pattern, "matches no output" + (
                f" (components: {', '.join(comps)})" if _is_glob(comp) else
                f" of {comp}{suggest(var, infos[comp].outputs())}"))
        for c, v in found:
            problem = variable_name_problem(v.name)
            if problem:
                raise ScenarioError(sc.path, key, f"{c}.{v.name}", f"{infos[c].path.name}: {problem}; "
                                    "rename it with [components.<name>.map]")
            if v.type == "String":
                raise ScenarioError(sc.path, key, f"{c}.{v.name}", "String variables cannot be recorded")
            if (c, v.name) not in seen:
                seen.add((c, v.name))
                record.append((c, v))
                if v.causality == "output":
                    needed[c][v.name] = v
    return record


def check_sizes(w: Wiring) -> None:
    """The run's memory and the FMUs' substeps within their bounds (limits.py)."""
    from .limits import hint, limit, run_memory_bytes

    sc, exp = w.scenario, w.scenario.experiment
    varying = sum(1 for cw in w.comps.values() for d in cw.inputs if d.varying)
    need = run_memory_bytes(exp.n_steps, sc.record.decimation, len(w.record), varying)
    if need > limit("memory_mb") * 2**20:
        raise ScenarioError(sc.path, "record", f"{exp.n_steps} steps x {len(w.record)} recorded variables",
                            f"needs about {need / 2**20:.0f} MiB; {hint('memory_mb')}; record fewer variables "
                            "or raise record.decimation")
    for name, cw in w.comps.items():
        # a block that integrates in substeps of at most max_substep (plant, observer)
        v = cw.info.vars.get("max_substep")
        if v is None or v.causality != "parameter" or v.type != "Real":
            continue
        given = [(val, key) for pv, val, key in cw.parameters if pv.name == "max_substep"]
        val, key = given[-1] if given else (v.start, f"components.{name}.fmu")
        try:
            val = float(val)
        except (TypeError, ValueError):
            continue
        if not val > 0:
            continue   # the FMU itself refuses it, naming the parameter
        n_sub = exp.step / val
        if n_sub > limit("substeps"):
            file = key.split(" ", 1)[0] if key.startswith("--") else sc.path
            raise ScenarioError(file, key, val, f"{name}.max_substep gives {n_sub:.3g} substeps per step of "
                                                f"{exp.step!r} s; {hint('substeps')}")


def gauss_seidel_order(sc: Scenario, comps: dict[str, CompWiring]) -> list[str]:
    """The scenario's ``order``, else a topological order of the connection
    graph; a cycle is broken at the first remaining component in the file's
    order, whose inputs from the rest of the cycle then lag one step."""
    if sc.experiment.order:
        return list(sc.experiment.order)
    remaining = list(comps)
    done: list[str] = []
    while remaining:
        ready = [c for c in remaining if comps[c].upstream() - {c} <= set(done)]
        pick = ready[0] if ready else remaining[0]
        done.append(pick)
        remaining.remove(pick)
    return done


class _Checker:
    def __init__(self, sc: Scenario, infos: dict[str, FmuInfo]):
        self.sc, self.infos = sc, infos

    def _file(self, key: str):
        return key.split(" ", 1)[0] if key.startswith("--") else self.sc.path

    def var(self, comp: str, name: str, key: str, value, causalities, what: str) -> VarInfo:
        info = self.infos[comp]
        fmu = info.path.name
        file = self._file(key)
        pool = [v.name for v in info.vars.values() if v.causality in causalities]
        if name not in info.vars:
            raise ScenarioError(file, key, value, f"component {comp} ({fmu}) has no variable {name!r}"
                                + _hint(name, pool or list(info.vars), what))
        v = info.vars[name]
        if v.causality not in causalities:
            raise ScenarioError(file, key, value, f"{comp}.{name} is {_article(v.causality)} of {fmu}, not {what}"
                                + _hint(name, pool, what))
        return v

    def typed(self, v: VarInfo, val: Value, comp: str):
        file = self._file(val.key)
        raw = val.raw

        def bad(problem):
            return ScenarioError(file, val.key, raw, f"{comp}.{v.name}: {problem}")

        if val.unit is not None:
            if v.type != "Real":
                raise bad(f"is {v.type}; a quantity with a unit needs a Real")
            if v.unit is not None and val.unit != v.unit:
                raise bad(f"unit mismatch: value in {val.unit!r} (SI), variable declared in {v.unit!r}")
        x = val.value
        if v.type == "Real":
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise bad("is Real; expected a number or a quantity such as '-25 deg'")
            return float(x)
        if v.type == "Integer":
            if isinstance(x, bool) or not (isinstance(x, int) or (isinstance(x, float) and x.is_integer())):
                raise bad("is Integer; expected a whole number")
            if integer_problem(int(x)):
                raise bad(f"is Integer; {integer_problem(int(x))}")
            return int(x)
        if v.type == "Boolean":
            if not isinstance(x, bool):
                raise bad("is Boolean; expected true or false")
            return x
        if not isinstance(raw, str):
            raise bad("is String; expected a string")
        return raw

    def compatible(self, conn: Connection, src: VarInfo, dst: VarInfo, d) -> None:
        s, t = ".".join(conn.src), ".".join(d)
        if src.type != dst.type:
            raise ScenarioError(self.sc.path, f"{conn.key}.to", t,
                                f"type mismatch: {s} is {src.type} but {t} is {dst.type}")
        if src.type == "String":
            raise ScenarioError(self.sc.path, f"{conn.key}.to", t, "String connections are not supported")
        if src.unit is not None and dst.unit is not None and src.unit != dst.unit:
            raise ScenarioError(self.sc.path, f"{conn.key}.to", t,
                                f"unit mismatch: {s} is in {src.unit!r} but {t} is in {dst.unit!r}")


def _hint(name: str, pool: list[str], what: str) -> str:
    """Close matches, or the whole (short) list of what would fit."""
    close = suggest(name, pool)
    if close or not pool:
        return close
    kinds = what.split(" ", 1)[1] + "s" if " " in what else what
    shown = ", ".join(pool[:12]) + (", ..." if len(pool) > 12 else "")
    return f" ({kinds}: {shown})"


def _is_glob(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def _article(causality: str) -> str:
    return ("an " if causality[0] in "aeiou" else "a ") + causality
