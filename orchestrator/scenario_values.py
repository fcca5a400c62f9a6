"""Values as a scenario writes them: the checks of keys, numbers, quantities,
parameter tables and name maps, shared by the scenario file's reader and the
overrides (overrides.py), with the TOML decoding of every file the master
reads; and a whole scenario document's values in one pass
(:func:`read_document`: every section, the sources' CSV files), each value
checked alone.  How they fit together (the time grid, the names, each input
driven once) is checked where they become a Scenario (scenario_file.py)."""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .scenario import (
    _NOVALUE,
    INTERPOLATIONS,
    ORDERINGS,
    SOURCE_TYPES,
    Component,
    Connection,
    MapEntry,
    Record,
    ScenarioError,
    Source,
    Value,
    component_name_problem,
    suggest,
    variable_name_problem,
)
from .units import SCENARIO_UNITS, UnitError, parse_quantity, to_si


class Reader:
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


def decode_toml(text: str, path) -> dict:
    """Every TOML file the master reads (scenario, map, sweep) is decoded here."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # tomllib's message ends in "(at line L, column C)"
        raise ScenarioError(path, None, _NOVALUE, f"malformed TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(path, None, _NOVALUE, "malformed TOML: arrays or tables nested too deeply") from None


def read_values(r: Reader, t: dict, key: str) -> dict[str, Value]:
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


MAP_KEYS = ("name", "unit", "factor", "offset")


def read_map(r: Reader, t, key: str) -> dict[str, MapEntry]:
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


def load_map(path, comp: str) -> dict[str, MapEntry]:
    """A map file (``--map comp=file.toml``): the body of a ``[components.<comp>.map]`` table."""
    from .files import read_text

    path = Path(path)
    text = read_text(path, "map file", where="--map", key=comp, value=str(path))
    return read_map(Reader(path), decode_toml(text, path), "map")


def parse_cli_value(text: str):
    """A value from the command line: a TOML value (``1``, ``2.5``, ``true``,
    ``"x"``), otherwise the text itself (``-25 deg``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return text


# -- a scenario document, every value checked alone -------------------------------
# [sweep] is read by `slfm sweep` (orchestrator/sweep/design.py); a run ignores it
TOP_KEYS = ("experiment", "components", "connections", "sources", "record", "sweep")


@dataclass
class ExperimentValues:
    """``[experiment]``'s values; whether they make a time grid is scenario_file's to check."""

    start: float
    stop: float
    step: float
    ordering: str
    order: list[str] | None
    seed: int | None
    written: dict     # the table as written, for the messages


@dataclass
class Document:
    """A scenario document's values, each checked alone, in SI."""

    experiment: ExperimentValues
    components: dict[str, Component]
    connections: list[Connection]
    sources: list[Source]
    record: Record


def read_document(doc: dict, path: Path, confine: Path | None = None) -> Document:
    """Every value of a decoded scenario document, section by section in the
    file's order, each checked alone (the sources' files read, confined to
    ``confine`` if given)."""
    r = Reader(path, confine)
    r.keys(doc, "", TOP_KEYS, required=("experiment", "components"))
    base = path.resolve().parent
    return Document(experiment=_experiment_values(r, r.table(doc["experiment"], "experiment")),
                    components=_components(r, r.table(doc["components"], "components"), base),
                    connections=_connections(r, doc.get("connections", [])),
                    sources=_sources(r, r.table(doc.get("sources", {}), "sources"), base),
                    record=_record(r, r.table(doc.get("record", {}), "record")))


def _experiment_values(r: Reader, t: dict) -> ExperimentValues:
    r.keys(t, "experiment", ("start", "stop", "step", "ordering", "order", "seed"), required=("stop", "step"))
    vals = {}
    for name in ("start", "stop", "step"):
        raw = t.get(name, 0.0)
        v, u = r.number(raw, f"experiment.{name}")
        if u not in (None, "s"):
            raise r.err(f"experiment.{name}", raw, f"must be a time, not in {u}")
        vals[name] = v
    ordering = t.get("ordering", "gauss-seidel")
    if ordering not in ORDERINGS:
        raise r.err("experiment.ordering", ordering, f"must be one of {', '.join(ORDERINGS)}{suggest(str(ordering), ORDERINGS)}")
    order = t.get("order")
    if order is not None and (not isinstance(order, list) or not all(isinstance(c, str) for c in order)):
        raise r.err("experiment.order", order, "must be a list of component names")
    seed = t.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31):
        raise r.err("experiment.seed", seed, "must be an integer in 0 .. 2**31-1 (an FMI Integer)")
    return ExperimentValues(vals["start"], vals["stop"], vals["step"], ordering, order, seed, t)


def _components(r: Reader, t: dict, base: Path) -> dict[str, Component]:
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
                                parameters=read_values(r, c.get("parameters", {}), f"{key}.parameters"),
                                start=read_values(r, c.get("start", {}), f"{key}.start"),
                                map=read_map(r, c.get("map", {}), f"{key}.map"))
    return comps



def _connections(r: Reader, lst) -> list[Connection]:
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


_SOURCE_KEYS = {"constant": ("type", "value", "unit"),
                "step": ("type", "time", "before", "after", "unit"),
                "table": ("type", "times", "values", "interpolation", "unit"),
                "csv": ("type", "file", "interpolation", "unit")}
_SOURCE_REQUIRED = {"constant": ("value",), "step": ("time", "after"), "table": ("times", "values"), "csv": ("file",)}


def _sources(r: Reader, t: dict, base: Path) -> list[Source]:
    out = []
    for target, spec in t.items():
        key = f'sources."{target}"'
        ref = r.ref(target, key)
        if not isinstance(spec, dict):
            v, unit = r.number(spec, key)
            out.append(Source(ref, "constant", key, value=v, unit=unit))
        else:
            out.append(_source(r, ref, key, spec, base))
    return out


def _source(r: Reader, ref: tuple[str, str], key: str, spec: dict, base: Path) -> Source:
    """One source table, checked in the file's key order (the order of the messages)."""
    typ = spec.get("type")
    if typ not in SOURCE_TYPES:
        raise r.err(f"{key}.type", typ, f"must be one of {', '.join(SOURCE_TYPES)}{suggest(str(typ), SOURCE_TYPES)}")
    r.keys(spec, key, _SOURCE_KEYS[typ], _SOURCE_REQUIRED[typ])
    unit = spec.get("unit")
    if unit is not None and not isinstance(unit, str):
        raise r.err(f"{key}.unit", unit, "must be a unit string such as 'deg'")
    src = Source(ref, typ, key, interpolation=spec.get("interpolation", "previous"))
    units = set()

    def num(value, k):
        v, u = r.number(value, k, unit_of=unit)
        if unit is not None and isinstance(value, str):
            declared = r._convert(1.0, unit, f"{key}.unit", unit)[1]
            if u != declared:
                raise r.err(k, value, f"is in {u!r} but {key}.unit = {unit!r} is in {declared!r}")
        units.add(u)
        return v

    if src.interpolation not in INTERPOLATIONS:
        raise r.err(f"{key}.interpolation", src.interpolation,
                    f"must be one of {', '.join(INTERPOLATIONS)}{suggest(str(src.interpolation), INTERPOLATIONS)}")
    if typ == "csv":
        _csv_values(r, src, spec, base, unit, units)
    else:
        _written_values(r, src, spec, num)
    units.discard(None)
    if len(units) > 1:
        raise r.err(key, spec, f"mixes units {sorted(units)}")
    src.unit = units.pop() if units else None
    return src


def _when(r: Reader, value, k: str) -> float:
    v, u = r.number(value, k)
    if u not in (None, "s"):
        raise r.err(k, value, f"must be a time, not in {u}")
    return v


def _written_values(r: Reader, src: Source, spec: dict, num) -> None:
    """A constant, step or table source's values, as the file writes them."""
    key = src.key
    if src.type == "constant":
        src.value = num(spec["value"], f"{key}.value")
    elif src.type == "step":
        src.time = _when(r, spec["time"], f"{key}.time")
        src.before = num(spec.get("before", 0.0), f"{key}.before")
        src.after = num(spec["after"], f"{key}.after")
    else:
        times, values = spec["times"], spec["values"]
        for k, lst in (("times", times), ("values", values)):
            if not isinstance(lst, list) or not lst:
                raise r.err(f"{key}.{k}", lst, "must be a non-empty array")
        if len(times) != len(values):
            raise r.err(f"{key}.values", values, f"has {len(values)} entries, times has {len(times)}")
        src.times = [_when(r, x, f"{key}.times[{i}]") for i, x in enumerate(times)]
        src.values = [num(x, f"{key}.values[{i}]") for i, x in enumerate(values)]
        _check_times(r, src.times, f"{key}.times")


def _csv_values(r: Reader, src: Source, spec: dict, base: Path, unit: str | None, units: set) -> None:
    """A CSV source's values, from its file (inside the archive, for an archive's scenario)."""
    key = src.key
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


def _check_times(r, times, key):
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            raise r.err(f"{key}[{i}]", times[i], f"times must not decrease (previous {times[i - 1]!r})")


def _inside(path: Path, root: Path) -> bool:
    return Path(path).resolve().is_relative_to(Path(root).resolve())


def _read_csv(r: Reader, file: Path, key: str, raw: str):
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


def _record(r: Reader, t: dict) -> Record:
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
