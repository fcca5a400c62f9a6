"""Scenario files: TOML, read with tomllib, schema in docs/scenarios.md.

This module knows nothing about FMUs: it checks the file's own structure
(keys, types, the time grid, quantities) and produces a :class:`Scenario`.
Whether the named variables exist is checked against the FMUs in
:mod:`orchestrator.interface`.

Every problem is a :class:`ScenarioError` naming the file, the key and the
value, printed by the CLI as one line.
"""
from __future__ import annotations

import difflib
import math
import re
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .units import SCENARIO_UNITS, UnitError, parse_quantity, to_si

ORDERINGS = ("gauss-seidel", "jacobi")
SOURCE_TYPES = ("constant", "step", "table", "csv")
INTERPOLATIONS = ("previous", "linear")
GRID_RTOL = 1e-9
FMI_INTEGER = (-2**31, 2**31 - 1)    # an FMI 2.0 Integer is a C int
# names that end up in the CSV header and in generated TOML (docs/scenarios.md, "Names")
COMPONENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*\Z")
_BAD_IN_VARIABLE = re.compile(r'[,"\x00-\x1f\x7f]')


def component_name_problem(name) -> str | None:
    """Why ``name`` cannot be a component name, or None."""
    if not isinstance(name, str) or not COMPONENT_NAME.match(name):
        return ("a component name is a letter or '_' followed by letters, digits, '_' or '-' "
                "(it becomes part of CSV column names)")
    return None


def variable_name_problem(name) -> str | None:
    """Why ``name`` cannot be a (recorded) variable name, or None."""
    if not isinstance(name, str) or not name or name != name.strip():
        return "a variable name must be non-empty, without leading or trailing spaces"
    bad = _BAD_IN_VARIABLE.search(name)
    if bad:
        return f"a variable name must not contain {bad.group()!r} (it would break the CSV header)"
    return None


def integer_problem(x) -> str | None:
    """Why ``x`` is not an FMI Integer (a 32-bit signed int), or None."""
    lo, hi = FMI_INTEGER
    if not lo <= x <= hi:
        return f"out of the range of an FMI Integer ({lo} .. {hi})"
    return None


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def one_line(text: str) -> str:
    """``text`` with control characters escaped: a message stays one line whatever
    a file's names and keys hold."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def _clip(text: str, n: int = 200) -> str:
    """A value as shown in a message: a crafted megabyte of it is not."""
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


class ScenarioError(Exception):
    """Bad input: the file, the key, the value and what is wrong, in one line."""

    def __init__(self, file, key: str | None, value: Any, problem: str):
        self.file, self.key, self.value, self.problem = str(file), key, value, problem
        where = self.file + (f": {key}" if key else "")
        shown = "" if value is _NOVALUE else f" = {_clip(repr(value))}"
        super().__init__(one_line(f"{where}{shown}: {problem}"))


_NOVALUE = object()


def suggest(name: str, candidates, n: int = 3) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.6)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""


@dataclass
class Value:
    """A parameter or start value as written: ``value`` is SI, ``unit`` the SI
    unit the quantity carried (None for a bare number, a bool, a string)."""

    value: Any
    unit: str | None
    key: str
    raw: Any = None


@dataclass
class Experiment:
    start: float
    stop: float
    step: float
    n_steps: int
    ordering: str = "gauss-seidel"
    order: list[str] | None = None
    seed: int | None = None


@dataclass
class MapEntry:
    """A contract name of a component mapped to the FMU's own variable:
    contract value = factor * FMU value + offset (SSP's LinearTransformation).
    ``unit`` is the FMU-side unit as written (then factor is its factor to SI,
    ``si_unit`` the contract's unit); a bare factor/offset has no unit."""

    contract: str
    fmu_name: str
    key: str
    factor: float = 1.0
    offset: float = 0.0
    unit: str | None = None
    si_unit: str | None = None
    file: Any = None        # where it was written (the scenario, or a --map file)

    @property
    def linear(self) -> bool:
        return self.factor != 1.0 or self.offset != 0.0


@dataclass
class Component:
    name: str
    fmu: Path
    key: str
    parameters: dict[str, Value] = field(default_factory=dict)
    start: dict[str, Value] = field(default_factory=dict)
    map: dict[str, MapEntry] = field(default_factory=dict)


@dataclass
class Connection:
    src: tuple[str, str]
    dst: list[tuple[str, str]]
    key: str


@dataclass
class Source:
    """A signal for an otherwise unconnected input; values SI."""

    target: tuple[str, str]
    type: str
    key: str
    value: float = 0.0                     # constant
    time: float = 0.0                      # step
    before: float = 0.0
    after: float = 0.0
    times: list[float] = field(default_factory=list)   # table and csv
    values: list[float] = field(default_factory=list)
    interpolation: str = "previous"
    file: Path | None = None
    unit: str | None = None                # SI unit of the values, when written with one

    @property
    def constant(self) -> bool:
        """Set once before the first step, never moved again."""
        return self.type == "constant"


@dataclass
class Record:
    patterns: list[tuple[str, str]]
    decimation: int
    key: str


@dataclass
class Scenario:
    path: Path
    text: str
    experiment: Experiment
    components: dict[str, Component]
    connections: list[Connection]
    sources: list[Source]
    record: Record
    overrides: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.stem


# -- helpers -------------------------------------------------------------------------
class _Reader:
    def __init__(self, path: Path, confine: Path | None = None):
        self.path = path
        self.confine = confine     # files the scenario names must lie under it (an SSP archive's)

    def err(self, key, value, problem) -> ScenarioError:
        return ScenarioError(self.path, key, value, problem)

    def table(self, obj, key: str) -> dict:
        if not isinstance(obj, dict):
            raise self.err(key, obj, "must be a table")
        return obj

    def keys(self, table: dict, key: str, allowed, required=()) -> None:
        for k, v in table.items():
            if k not in allowed:
                raise self.err(f"{key}.{k}" if key else k, v,
                               f"unknown key{suggest(k, allowed)} (allowed: {', '.join(allowed)})")
        for k in required:
            if k not in table:
                raise self.err(f"{key}.{k}" if key else k, _NOVALUE, "missing")

    def number(self, value, key: str, unit_of: str | None = None) -> tuple[float, str | None]:
        """A real number: bare (SI) or a quantity string; returns (SI value, SI unit or None)."""
        if isinstance(value, bool):
            raise self.err(key, value, "must be a number")
        if isinstance(value, (int, float)):
            v, unit = float(value), None
            if unit_of is not None:
                v, unit = self._convert(v, unit_of, key, value)
        elif isinstance(value, str):
            try:
                v, unit = parse_quantity(value)
            except UnitError as exc:
                raise self.err(key, value, str(exc)) from None
        else:
            raise self.err(key, value, "must be a number or a quantity string such as '-25 deg'")
        if not math.isfinite(v):
            raise self.err(key, value, "must be finite")
        return v, unit

    def _convert(self, v, unit, key, raw):
        try:
            return to_si(v, unit)
        except UnitError as exc:
            raise self.err(key, raw, str(exc)) from None

    def ref(self, text, key: str) -> tuple[str, str]:
        if not isinstance(text, str) or "." not in text.strip(".") or text.startswith("."):
            raise self.err(key, text, "must be 'component.variable'")
        comp, var = text.split(".", 1)
        if not comp or not var:
            raise self.err(key, text, "must be 'component.variable'")
        return comp, var


def grid_steps(start: float, stop: float, step: float) -> int:
    """Number of steps if ``stop - start`` is a whole number of ``step``, else -1.

    Accepted misfit: GRID_RTOL of the step count, plus the rounding of the
    endpoints themselves (a span far from t = 0 carries their rounding)."""
    n = (stop - start) / step
    if not math.isfinite(n) or n > 2**62:   # round(inf) raises; no grid has that many steps
        return -1
    k = round(n)
    slack = GRID_RTOL * max(1.0, abs(n)) + 4 * sys.float_info.epsilon * max(abs(start), abs(stop)) / step
    if k < 1 or abs(n - k) > slack:
        return -1
    return int(k)


# -- the parser ----------------------------------------------------------------------
def load_scenario(path, overrides: dict | None = None) -> Scenario:
    """Read and check a scenario file; ``overrides`` as for :func:`run_scenario`."""
    from .files import read_text

    path = Path(path)
    return parse_scenario(read_text(path, "scenario file"), path, overrides)


def decode_toml(text: str, path) -> dict:
    """Every TOML file the master reads (scenario, map, sweep) is decoded here."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # tomllib's message ends in "(at line L, column C)"
        raise ScenarioError(path, None, _NOVALUE, f"malformed TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(path, None, _NOVALUE, "malformed TOML: arrays or tables nested too deeply") from None


def parse_scenario(text: str, path, overrides: dict | None = None, *, confine=None) -> Scenario:
    """A scenario file's text (read from ``path``) as a checked Scenario
    (``confine`` as for :func:`build_scenario`)."""
    path = Path(path)
    return build_scenario(decode_toml(text, path), path, text, overrides, confine=confine)


def build_scenario(doc: dict, path, text: str, overrides: dict | None = None, *, confine=None) -> Scenario:
    """A scenario document (the tables of a scenario file, as tomllib decodes them)
    as a checked Scenario; every front end's document passes the same checks.
    ``text`` is what the run's metadata keeps as the scenario's content;
    ``confine``: a directory every file the scenario names must lie in (an unpacked archive)."""
    path = Path(path)
    r = _Reader(path, confine)
    # [sweep] is read by `slfm sweep` (orchestrator/sweep/design.py); a run ignores it
    r.keys(doc, "", ("experiment", "components", "connections", "sources", "record", "sweep"),
           required=("experiment", "components"))
    base = path.resolve().parent
    exp = _experiment(r, r.table(doc["experiment"], "experiment"))
    comps = _components(r, r.table(doc["components"], "components"), base)
    conns = _connections(r, doc.get("connections", []))
    sources = _sources(r, r.table(doc.get("sources", {}), "sources"), base)
    record = _record(r, r.table(doc.get("record", {}), "record"))
    sc = Scenario(path=path, text=text, experiment=exp, components=comps, connections=conns,
                  sources=sources, record=record)
    if overrides:
        apply_overrides(sc, overrides)
    _check_names(r, sc)
    return sc


def _experiment(r: _Reader, t: dict) -> Experiment:
    r.keys(t, "experiment", ("start", "stop", "step", "ordering", "order", "seed"), required=("stop", "step"))
    vals = {}
    for name in ("start", "stop", "step"):
        raw = t.get(name, 0.0)
        v, u = r.number(raw, f"experiment.{name}")
        if u not in (None, "s"):
            raise r.err(f"experiment.{name}", raw, f"must be a time, not in {u}")
        vals[name] = v
    start, stop, step = vals["start"], vals["stop"], vals["step"]
    if step <= 0:
        raise r.err("experiment.step", t["step"], "must be > 0")
    if stop <= start:
        raise r.err("experiment.stop", t["stop"], f"must be after experiment.start = {start!r}")
    # t_k = start + k*h must be distinct points: h well above the float spacing at the ends
    resolution = 2**10 * sys.float_info.epsilon * max(abs(start), abs(stop))
    if step < resolution:
        raise r.err("experiment.step", t["step"], f"is below the time resolution at t = {max(abs(start), abs(stop))!r} s "
                                                  f"(a step must be >= {resolution!r} s there)")
    from .limits import hint, limit

    span = (stop - start) / step
    if not math.isfinite(span) or span > limit("steps") + 0.5:
        raise r.err("experiment.stop", t["stop"], f"(stop - start) / step = {span!r} steps: too many; "
                                                  f"{hint('steps')}")
    n = grid_steps(start, stop, step)
    if n < 0:
        raise r.err("experiment.stop", t["stop"],
                    f"stop - start = {stop - start!r} s is not a whole number of steps of {step!r} s "
                    f"({(stop - start) / step!r} steps)")
    ordering = t.get("ordering", "gauss-seidel")
    if ordering not in ORDERINGS:
        raise r.err("experiment.ordering", ordering, f"must be one of {', '.join(ORDERINGS)}{suggest(str(ordering), ORDERINGS)}")
    order = t.get("order")
    if order is not None and (not isinstance(order, list) or not all(isinstance(c, str) for c in order)):
        raise r.err("experiment.order", order, "must be a list of component names")
    seed = t.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31):
        raise r.err("experiment.seed", seed, "must be an integer in 0 .. 2**31-1 (an FMI Integer)")
    return Experiment(start=start, stop=stop, step=step, n_steps=n, ordering=ordering, order=order, seed=seed)


def _values(r: _Reader, t: dict, key: str) -> dict[str, Value]:
    out = {}
    for name, raw in r.table(t, key).items():
        k = f"{key}.{name}"
        if isinstance(raw, (bool, int)):
            out[name] = Value(raw, None, k, raw)
        elif isinstance(raw, float):
            if not math.isfinite(raw):
                raise r.err(k, raw, "must be finite")
            out[name] = Value(raw, None, k, raw)
        elif isinstance(raw, str):
            try:
                v, unit = parse_quantity(raw)
                out[name] = Value(v, unit, k, raw)
            except UnitError:
                out[name] = Value(raw, None, k, raw)  # a String variable, or a typo the FMU check reports
        else:
            raise r.err(k, raw, "must be a number, a boolean, a string or a quantity such as '-25 deg'")
    return out


def _components(r: _Reader, t: dict, base: Path) -> dict[str, Component]:
    if not t:
        raise r.err("components", t, "at least one component is needed")
    comps = {}
    for name, c in t.items():
        key = f"components.{name}"
        problem = component_name_problem(name)
        if problem:
            raise r.err(key, name, problem)
        c = r.table(c, key)
        r.keys(c, key, ("fmu", "parameters", "start", "map"), required=("fmu",))
        if not isinstance(c["fmu"], str):
            raise r.err(f"{key}.fmu", c["fmu"], "must be a path string")
        comps[name] = Component(name=name, fmu=(base / c["fmu"]), key=f"{key}.fmu",
                                parameters=_values(r, c.get("parameters", {}), f"{key}.parameters"),
                                start=_values(r, c.get("start", {}), f"{key}.start"),
                                map=_map(r, c.get("map", {}), f"{key}.map"))
    return comps


MAP_KEYS = ("name", "unit", "factor", "offset")


def _map(r: _Reader, t, key: str) -> dict[str, MapEntry]:
    """``contract = "fmu_name"`` or ``contract = { name = ..., unit = ... | factor = ..., offset = ... }``."""
    out: dict[str, MapEntry] = {}
    taken: dict[str, str] = {}
    for contract, spec in r.table(t, key).items():
        k = f"{key}.{contract}"
        problem = variable_name_problem(contract)
        if problem:
            raise r.err(k, contract, problem)
        if isinstance(spec, str):
            spec = {"name": spec}
        if not isinstance(spec, dict):
            raise r.err(k, spec, "must be the FMU's variable name or a table { name = ..., unit = ... }")
        r.keys(spec, k, MAP_KEYS, required=("name",))
        name = spec["name"]
        if not isinstance(name, str) or not name:
            raise r.err(f"{k}.name", name, "must be the FMU's variable name (a string)")
        if name in taken:
            raise r.err(f"{k}.name", name, f"FMU variable already mapped by {taken[name]}")
        taken[name] = k
        e = MapEntry(contract, name, k, file=r.path)
        unit = spec.get("unit")
        if unit is not None:
            if "factor" in spec or "offset" in spec:
                raise r.err(f"{k}.unit", unit, "give either a unit or factor/offset, not both")
            if not isinstance(unit, str) or unit not in SCENARIO_UNITS:
                shown = unit if isinstance(unit, str) else str(unit)
                raise r.err(f"{k}.unit", unit, f"unknown unit{suggest(shown, SCENARIO_UNITS)} "
                                               f"(known: {', '.join(SCENARIO_UNITS)})")
            e.unit = unit
            e.si_unit, e.factor = SCENARIO_UNITS[unit]
        for attr in ("factor", "offset"):
            if attr in spec:
                v = spec[attr]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise r.err(f"{k}.{attr}", v, "must be a finite number")
                setattr(e, attr, float(v))
        if e.factor == 0.0:
            raise r.err(f"{k}.factor", spec.get("factor"), "must not be 0 (the inverse is needed for inputs)")
        out[contract] = e
    return out


def _connections(r: _Reader, lst) -> list[Connection]:
    if not isinstance(lst, list):
        raise r.err("connections", lst, "must be an array of tables: [[connections]] from = ..., to = ...")
    out = []
    for i, c in enumerate(lst):
        key = f"connections[{i}]"
        c = r.table(c, key)
        r.keys(c, key, ("from", "to"), required=("from", "to"))
        src = r.ref(c["from"], f"{key}.from")
        to = c["to"] if isinstance(c["to"], list) else [c["to"]]
        if not to:
            raise r.err(f"{key}.to", c["to"], "needs at least one target")
        out.append(Connection(src, [r.ref(d, f"{key}.to") for d in to], key))
    return out


def _sources(r: _Reader, t: dict, base: Path) -> list[Source]:
    out = []
    for target, spec in t.items():
        key = f'sources."{target}"'
        ref = r.ref(target, key)
        if not isinstance(spec, dict):
            v, unit = r.number(spec, key)
            out.append(Source(ref, "constant", key, value=v, unit=unit))
            continue
        typ = spec.get("type")
        if typ not in SOURCE_TYPES:
            raise r.err(f"{key}.type", typ, f"must be one of {', '.join(SOURCE_TYPES)}{suggest(str(typ), SOURCE_TYPES)}")
        allowed = {"constant": ("type", "value", "unit"),
                   "step": ("type", "time", "before", "after", "unit"),
                   "table": ("type", "times", "values", "interpolation", "unit"),
                   "csv": ("type", "file", "interpolation", "unit")}[typ]
        required = {"constant": ("value",), "step": ("time", "after"), "table": ("times", "values"),
                    "csv": ("file",)}[typ]
        r.keys(spec, key, allowed, required)
        unit = spec.get("unit")
        if unit is not None and not isinstance(unit, str):
            raise r.err(f"{key}.unit", unit, "must be a unit string such as 'deg'")
        src = Source(ref, typ, key, interpolation=spec.get("interpolation", "previous"))
        units = set()

        def num(value, k, unit=unit, units=units, key=key):
            v, u = r.number(value, k, unit_of=unit)
            if unit is not None and isinstance(value, str):
                declared = r._convert(1.0, unit, f"{key}.unit", unit)[1]
                if u != declared:
                    raise r.err(k, value, f"is in {u!r} but {key}.unit = {unit!r} is in {declared!r}")
            units.add(u)
            return v

        def when(value, k):
            v, u = r.number(value, k)
            if u not in (None, "s"):
                raise r.err(k, value, f"must be a time, not in {u}")
            return v

        if src.interpolation not in INTERPOLATIONS:
            raise r.err(f"{key}.interpolation", src.interpolation,
                        f"must be one of {', '.join(INTERPOLATIONS)}{suggest(str(src.interpolation), INTERPOLATIONS)}")
        if typ == "constant":
            src.value = num(spec["value"], f"{key}.value")
        elif typ == "step":
            src.time = when(spec["time"], f"{key}.time")
            src.before = num(spec.get("before", 0.0), f"{key}.before")
            src.after = num(spec["after"], f"{key}.after")
        elif typ == "table":
            times, values = spec["times"], spec["values"]
            for k, lst in (("times", times), ("values", values)):
                if not isinstance(lst, list) or not lst:
                    raise r.err(f"{key}.{k}", lst, "must be a non-empty array")
            if len(times) != len(values):
                raise r.err(f"{key}.values", values, f"has {len(values)} entries, times has {len(times)}")
            src.times = [when(x, f"{key}.times[{i}]") for i, x in enumerate(times)]
            src.values = [num(x, f"{key}.values[{i}]") for i, x in enumerate(values)]
            _check_times(r, src.times, f"{key}.times")
        else:
            if not isinstance(spec["file"], str):
                raise r.err(f"{key}.file", spec["file"], "must be a path string")
            src.file = base / spec["file"]
            if r.confine is not None and not _inside(src.file, r.confine):
                # an archive's scenario: a path out of it is neither read nor shown
                raise r.err(f"{key}.file", _NOVALUE, "a CSV source must lie inside the archive")
            src.times, src.values = _read_csv(r, src.file, f"{key}.file", spec["file"])
            if unit is not None:
                src.values = [r._convert(v, unit, f"{key}.unit", unit)[0] for v in src.values]
                units.add(to_si(1.0, unit)[1])
        units.discard(None)
        if len(units) > 1:
            raise r.err(key, spec, f"mixes units {sorted(units)}")
        src.unit = units.pop() if units else None
        out.append(src)
    return out


def _check_times(r, times, key):
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            raise r.err(f"{key}[{i}]", times[i], f"times must not decrease (previous {times[i - 1]!r})")


def _inside(path: Path, root: Path) -> bool:
    return Path(path).resolve().is_relative_to(Path(root).resolve())


def _read_csv(r: _Reader, file: Path, key: str, raw: str):
    import csv
    import io

    from .files import read_text

    text = read_text(file, "CSV file", where=r.path, key=key, value=raw)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise ScenarioError(file, None, _NOVALUE, f"malformed CSV: {exc}") from None
    if not rows or [c.strip() for c in rows[0][:2]] != ["time", "value"]:
        raise ScenarioError(file, "header", rows[0] if rows else "", "first line must be 'time,value'")
    times, values = [], []
    for i, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            t, v = float(row[0]), float(row[1])
        except (ValueError, IndexError):
            raise ScenarioError(file, f"line {i}", ",".join(row), "expected two numbers 'time,value'") from None
        if not (math.isfinite(t) and math.isfinite(v)):
            raise ScenarioError(file, f"line {i}", ",".join(row), "values must be finite")
        times.append(t)
        values.append(v)
    if not times:
        raise ScenarioError(file, "line 2", "", "no data rows")
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            raise ScenarioError(file, f"line {i + 2}", times[i], "time must not decrease")
    return times, values


def _record(r: _Reader, t: dict) -> Record:
    r.keys(t, "record", ("variables", "decimation"))
    pats = t.get("variables", ["*.*"])
    if isinstance(pats, str):
        pats = [pats]
    if not isinstance(pats, list):
        raise r.err("record.variables", pats, "must be a list of 'component.variable' or 'component.*'")
    refs = [r.ref(p, f"record.variables[{i}]") for i, p in enumerate(pats)]
    dec = t.get("decimation", 1)
    if isinstance(dec, bool) or not isinstance(dec, int) or dec < 1:
        raise r.err("record.decimation", dec, "must be an integer >= 1")
    return Record(refs, dec, "record")


def _check_names(r: _Reader, sc: Scenario) -> None:
    """Component names used anywhere must be declared; each input driven once."""
    names = list(sc.components)

    def known(comp, key, value):
        if comp not in sc.components:
            raise r.err(key, value, f"unknown component {comp!r}{suggest(comp, names)} (components: {', '.join(names)})")

    order = sc.experiment.order
    if order is not None:
        for i, c in enumerate(order):
            known(c, f"experiment.order[{i}]", c)
        if sorted(order) != sorted(names):
            missing = [c for c in names if c not in order]
            dup = sorted({c for c in order if order.count(c) > 1})
            raise r.err("experiment.order", order,
                        f"must name every component once (missing: {missing}, repeated: {dup})")
    drivers: dict[tuple[str, str], str] = {}
    for c in sc.connections:
        known(c.src[0], f"{c.key}.from", ".".join(c.src))
        for d in c.dst:
            known(d[0], f"{c.key}.to", ".".join(d))
            if d in drivers:
                raise r.err(f"{c.key}.to", ".".join(d), f"input driven twice: already driven by {drivers[d]}")
            drivers[d] = f"{c.key} (from {'.'.join(c.src)})"
    for s in sc.sources:
        known(s.target[0], s.key, ".".join(s.target))
        if s.target in drivers:
            raise r.err(s.key, s.type, f"input driven twice: already driven by {drivers[s.target]}")
        drivers[s.target] = s.key
    for i, (comp, var) in enumerate(sc.record.patterns):
        if not any(ch in comp for ch in "*?["):
            known(comp, f"record.variables[{i}]", f"{comp}.{var}")


def load_map(path, comp: str) -> dict[str, MapEntry]:
    """A map file (``--map comp=file.toml``): the body of a ``[components.<comp>.map]`` table."""
    from .files import read_text

    path = Path(path)
    text = read_text(path, "map file", where="--map", key=comp, value=str(path))
    return _map(_Reader(path), decode_toml(text, path), "map")


def parse_cli_value(text: str):
    """A value from the command line: a TOML value (``1``, ``2.5``, ``true``,
    ``"x"``), otherwise the text itself (``-25 deg``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return text


OVERRIDES = ("fmu", "param", "start", "map", "scale", "seed")


def scale_source(sc: Scenario, ref: str, factor, key: str) -> None:
    """Multiply the values of the source that drives ``ref`` (``comp.var``) by ``factor``."""
    r = _Reader(sc.path)
    comp, var = r.ref(ref, key)
    try:
        f = float(parse_cli_value(factor) if isinstance(factor, str) else factor)
    except (TypeError, ValueError):
        raise ScenarioError(key, ref, factor, "a scale factor must be a number") from None
    if not math.isfinite(f) or isinstance(factor, bool):
        raise ScenarioError(key, ref, factor, "a scale factor must be a finite number")
    for src in sc.sources:
        if src.target == (comp, var):
            src.value, src.before, src.after = src.value * f, src.before * f, src.after * f
            src.values = [v * f for v in src.values]
            return
    driven = [f"{c}.{v}" for c, v in (s.target for s in sc.sources)]
    raise ScenarioError(key, ref, factor, f"no source drives {ref} in {sc.path}{suggest(ref, driven)}"
                        + (f" (sources drive: {', '.join(driven)})" if driven else " (it has no sources)"))


def apply_overrides(sc: Scenario, overrides: dict) -> None:
    """``{"fmu": {comp: path}, "param": {"comp.var": value}, "start": {...},
    "map": {comp: map}, "scale": {"comp.var": factor}, "seed": int}``;
    FMU paths are relative to the working directory, values as in the file;
    ``scale`` multiplies the source that drives the input; ``seed`` replaces
    experiment.seed."""
    r = _Reader(sc.path)
    unknown = set(overrides) - set(OVERRIDES)
    if unknown:
        raise ScenarioError(sc.path, "overrides", sorted(unknown), f"allowed: {', '.join(OVERRIDES)}")
    seed = overrides.get("seed")
    if seed is not None:
        try:
            seed = parse_cli_value(seed) if isinstance(seed, str) else seed
            if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
                raise TypeError
        except TypeError:
            raise ScenarioError("--seed", "seed", overrides["seed"], "must be an integer in 0 .. 2**31-1") from None
        sc.experiment.seed = seed
    names = list(sc.components)
    for comp, p in (overrides.get("fmu") or {}).items():
        if comp not in sc.components:
            raise ScenarioError("--fmu", comp, str(p), f"unknown component{suggest(comp, names)} (components: {', '.join(names)})")
        sc.components[comp].fmu = Path(p).resolve()
        sc.components[comp].key = f"--fmu {comp}"
    for comp, spec in (overrides.get("map") or {}).items():
        if comp not in sc.components:
            raise ScenarioError("--map", comp, str(spec), f"unknown component{suggest(comp, names)} (components: {', '.join(names)})")
        sc.components[comp].map = load_map(spec, comp) if isinstance(spec, (str, Path)) else \
            _map(_Reader(Path("--map")), spec, f"--map {comp}")
    for kind, attr in (("param", "parameters"), ("start", "start")):
        for ref, raw in (overrides.get(kind) or {}).items():
            comp, var = r.ref(ref, f"--{kind}")
            if comp not in sc.components:
                raise ScenarioError(f"--{kind}", ref, raw, f"unknown component{suggest(comp, names)} (components: {', '.join(names)})")
            vals = _values(r, {var: parse_cli_value(raw) if isinstance(raw, str) else raw}, f"--{kind} {comp}")
            v = vals[var]
            v.key = f"--{kind} {ref}"
            getattr(sc.components[comp], attr)[var] = v
    for ref, factor in (overrides.get("scale") or {}).items():
        scale_source(sc, ref, factor, f"--scale {ref}")
    sc.overrides = {k: (str(v) if k == "seed" else {kk: str(vv) for kk, vv in (v or {}).items()})
                    for k, v in overrides.items() if v is not None}
