"""The scenario, typed: what every front end (a scenario file, an SSP
archive, the command line, a sweep) builds and the master runs.

A :class:`Scenario` holds the experiment, the components, the connections,
the sources and the record list, every value in SI; :class:`Overrides` are
the changes a front end makes to one (``--fmu``, ``--param``, a sweep run's
values).  Nothing here reads a file: scenario_file.py reads the TOML files,
ssp/load.py the archives, overrides.py applies the overrides.

Every problem is a :class:`ScenarioError` naming the file, the key and the
value, printed by the CLI as one line.
"""
from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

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
    overrides: Overrides = field(default_factory=lambda: Overrides())

    @property
    def name(self) -> str:
        return self.path.stem


_SCALARS = ("seed", "native")   # the fields of Overrides that are one value, not a table


@dataclass(frozen=True)
class Overrides:
    """Changes to a scenario, as a front end gives them: ``fmu`` {component:
    path (relative to the working directory)}, ``param`` and ``start``
    {"comp.var": value as in a scenario file; text is read as a TOML value
    or a quantity}, ``map`` {component: a map file or a map table},
    ``scale`` {"comp.var": factor on the source that drives the input},
    ``seed`` (replaces experiment.seed), ``native`` (every component whose
    FMU has a native twin uses it, ``fmu`` entries still win; applying the
    overrides turns it into ``fmu`` entries, orchestrator/native.py)."""

    fmu: dict = field(default_factory=dict)
    param: dict = field(default_factory=dict)
    start: dict = field(default_factory=dict)
    map: dict = field(default_factory=dict)
    scale: dict = field(default_factory=dict)
    seed: Any = None
    native: bool = False

    @classmethod
    def of(cls, given, where="overrides") -> Overrides:
        """``given`` as Overrides: None, Overrides, or the API's plain mapping of the same names."""
        if given is None:
            return cls()
        if isinstance(given, Overrides):
            return given
        names = [f.name for f in fields(cls)]
        unknown = set(given) - set(names)
        if unknown:
            raise ScenarioError(where, "overrides", sorted(unknown), f"allowed: {', '.join(names)}")
        return cls(**{k: (v if k in _SCALARS else dict(v or {})) for k, v in given.items()})

    def merged(self, other: Overrides) -> Overrides:
        """These overrides with ``other``'s added; ``other`` wins where both set an entry."""
        tables = {f.name: {**getattr(self, f.name), **getattr(other, f.name)} for f in fields(self)
                  if f.name not in _SCALARS}
        return Overrides(**tables, seed=other.seed if other.seed is not None else self.seed,
                         native=self.native or other.native)

    def given(self) -> dict:
        """The fields that are set, by name (the sweep's fingerprint, the run's metadata)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if (getattr(self, f.name) is not None if f.name == "seed" else getattr(self, f.name))}

    def __bool__(self) -> bool:
        return bool(self.given())
