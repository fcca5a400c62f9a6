"""Values as a scenario writes them: the reader's checks of keys, numbers,
quantities, parameter tables and name maps, shared by the scenario file's
reader (scenario_file.py) and the overrides (overrides.py), with the TOML
decoding of every file the master reads."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .scenario import _NOVALUE, MapEntry, ScenarioError, Value, suggest, variable_name_problem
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

