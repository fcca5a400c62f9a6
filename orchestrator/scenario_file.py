"""Scenario files: TOML, read with tomllib, schema in docs/scenarios.md.

This module knows nothing about FMUs: the values of the file, each checked
alone (keys, types, quantities, the sources' files), come from
scenario_values.py in one pass; here they are put together into a
:class:`Scenario` in another, with the checks of how they fit (the time grid,
the component names, each input driven once).
Whether the named variables exist is checked against the FMUs in
:mod:`orchestrator.interface`.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

from .overrides import apply_overrides
from .scenario import GRID_RTOL, Experiment, Overrides, Scenario, ScenarioError, suggest
from .scenario_values import ExperimentValues, decode_toml, read_document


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
    ``confine``: a directory every file the scenario names must lie in (an unpacked archive).

    Two passes, one way: every value checked alone (scenario_values.read_document),
    then how they fit together (the time grid, the names, each input driven once)."""
    path = Path(path)
    values = read_document(doc, path, confine)
    sc = Scenario(path=path, text=text, experiment=_experiment(path, values.experiment),
                  components=values.components, connections=values.connections,
                  sources=values.sources, record=values.record)
    _check_names(path, sc)
    return sc


def _experiment(path: Path, x: ExperimentValues) -> Experiment:
    """The time grid of the experiment's checked values: a step, a span, a whole number of steps."""
    from .limits import hint, limit

    start, stop, step, t = x.start, x.stop, x.step, x.written

    def err(key, value, problem):
        return ScenarioError(path, key, value, problem)

    if step <= 0:
        raise err("experiment.step", t["step"], "must be > 0")
    if stop <= start:
        raise err("experiment.stop", t["stop"], f"must be after experiment.start = {start!r}")
    # t_k = start + k*h must be distinct points: h well above the float spacing at the ends
    resolution = 2**10 * sys.float_info.epsilon * max(abs(start), abs(stop))
    if step < resolution:
        raise err("experiment.step", t["step"], f"is below the time resolution at t = {max(abs(start), abs(stop))!r} s "
                                                f"(a step must be >= {resolution!r} s there)")
    span = (stop - start) / step
    if not math.isfinite(span) or span > limit("steps") + 0.5:
        raise err("experiment.stop", t["stop"], f"(stop - start) / step = {span!r} steps: too many; "
                                                f"{hint('steps')}")
    n = grid_steps(start, stop, step)
    if n < 0:
        raise err("experiment.stop", t["stop"],
                  f"stop - start = {stop - start!r} s is not a whole number of steps of {step!r} s "
                  f"({(stop - start) / step!r} steps)")
    return Experiment(start=start, stop=stop, step=step, n_steps=n, ordering=x.ordering, order=x.order, seed=x.seed)


def _check_names(path: Path, sc: Scenario) -> None:
    """Component names used anywhere must be declared; each input driven once."""
    names = list(sc.components)

    def err(key, value, problem):
        return ScenarioError(path, key, value, problem)

    def known(comp, key, value):
        if comp not in sc.components:
            raise err(key, value, f"unknown component {comp!r}{suggest(comp, names)} (components: {', '.join(names)})")

    order = sc.experiment.order
    if order is not None:
        for i, c in enumerate(order):
            known(c, f"experiment.order[{i}]", c)
        if sorted(order) != sorted(names):
            missing = [c for c in names if c not in order]
            dup = sorted({c for c in order if order.count(c) > 1})
            raise err("experiment.order", order,
                        f"must name every component once (missing: {missing}, repeated: {dup})")
    drivers: dict[tuple[str, str], str] = {}
    for c in sc.connections:
        known(c.src[0], f"{c.key}.from", ".".join(c.src))
        for d in c.dst:
            known(d[0], f"{c.key}.to", ".".join(d))
            if d in drivers:
                raise err(f"{c.key}.to", ".".join(d), f"input driven twice: already driven by {drivers[d]}")
            drivers[d] = f"{c.key} (from {'.'.join(c.src)})"
    for s in sc.sources:
        known(s.target[0], s.key, ".".join(s.target))
        if s.target in drivers:
            raise err(s.key, s.type, f"input driven twice: already driven by {drivers[s.target]}")
        drivers[s.target] = s.key
    for i, (comp, var) in enumerate(sc.record.patterns):
        if not any(ch in comp for ch in "*?["):
            known(comp, f"record.variables[{i}]", f"{comp}.{var}")
