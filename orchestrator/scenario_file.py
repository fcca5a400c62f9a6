"""Scenario files: TOML, read with tomllib, schema in docs/scenarios.md.

This module knows nothing about FMUs: it checks the file's own structure
(keys, types, the time grid, quantities) and produces a :class:`Scenario`.
Whether the named variables exist is checked against the FMUs in
:mod:`orchestrator.interface`.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

from .overrides import apply_overrides
from .scenario import (
    _NOVALUE,
    GRID_RTOL,
    INTERPOLATIONS,
    ORDERINGS,
    SOURCE_TYPES,
    Component,
    Connection,
    Experiment,
    Overrides,
    Record,
    Scenario,
    ScenarioError,
    Source,
    component_name_problem,
    suggest,
)
from .scenario_values import Reader, decode_toml, read_map, read_values
from .units import to_si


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
def read_scenario(path) -> Scenario:
    """Read and check a scenario file: its Scenario, as written."""
    from .files import read_text

    path = Path(path)
    return parse_scenario(read_text(path, "scenario file"), path)


def load_scenario(path, overrides: Overrides | None = None) -> Scenario:
    """Read and check a scenario file, then apply ``overrides`` (as for :func:`run_scenario`)."""
    sc = read_scenario(path)
    if overrides:
        apply_overrides(sc, overrides)
    return sc


def parse_scenario(text: str, path, *, confine=None) -> Scenario:
    """A scenario file's text (read from ``path``) as a checked Scenario
    (``confine`` as for :func:`build_scenario`)."""
    path = Path(path)
    return build_scenario(decode_toml(text, path), path, text, confine=confine)


def build_scenario(doc: dict, path, text: str, *, confine=None) -> Scenario:
    """A scenario document (the tables of a scenario file, as tomllib decodes them)
    as a checked Scenario; every front end's document passes the same checks.
    ``text`` is what the run's metadata keeps as the scenario's content;
    ``confine``: a directory every file the scenario names must lie in (an unpacked archive)."""
    path = Path(path)
    r = Reader(path, confine)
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
    _check_names(r, sc)
    return sc


def _experiment(r: Reader, t: dict) -> Experiment:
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


def _check_names(r: Reader, sc: Scenario) -> None:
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
