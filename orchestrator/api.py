"""Public API of the orchestrator (stable; see docs/orchestrator.md).

    from orchestrator.api import run_scenario, load_scenario

    result = run_scenario("scenarios/plant_pulse.toml", param={"plant.env_dir": 1})
    result.status            # "ok" or "failed" (then result.error says why)
    result.data["plant.theta"], result.data["time"]
    result.meta              # what the JSON metadata file holds

Bad input (the scenario, an override, an FMU that does not fit, an output
directory that cannot be written) raises :class:`ScenarioError`, before any
FMU steps; a run that an FMU stops returns a Result with status "failed" and
the values up to the failure; results that cannot be written raise
:class:`~orchestrator.files.OutputError` (its ``result`` holds them).
"""
from __future__ import annotations

import copy
from pathlib import Path

from .interface import Wiring, wire
from .master import run
from .overrides import apply_overrides
from .results import Result
from .run_observers import Observer
from .scenario import Overrides, Scenario, ScenarioError
from .scenario_file import load_scenario, read_scenario

__all__ = ["Overrides", "Result", "Scenario", "ScenarioError", "check_scenario", "load_scenario", "run_scenario"]


def _scenario(path_or_scenario, overrides, fmu, param, start) -> Scenario:
    """What a front end hands the master, in this order: the overrides typed
    (``overrides``, Overrides or a mapping of the same names, with the keyword
    arguments added), the Scenario (a file read, or a copy of the one given: the
    caller's stays as it is), the overrides applied to it."""
    given = isinstance(path_or_scenario, Scenario)
    keywords = Overrides(fmu=dict(fmu or {}), param=dict(param or {}), start=dict(start or {}))
    ov = Overrides.of(overrides, path_or_scenario.path if given else Path(path_or_scenario)).merged(keywords)
    sc = copy.deepcopy(path_or_scenario) if given else read_scenario(path_or_scenario)
    if ov:   # none: a given Scenario keeps the overrides it was made with
        apply_overrides(sc, ov)
    return sc


def check_scenario(path_or_scenario, overrides: Overrides | dict | None = None, *, fmu=None, param=None,
                   start=None) -> Wiring:
    """Validate the scenario and every FMU interface it uses, without stepping."""
    sc = _scenario(path_or_scenario, overrides, fmu, param, start)
    return wire(sc)


def run_scenario(path_or_scenario, overrides: Overrides | dict | None = None, out_dir=None, quiet: bool = True, *,
                 fmu: dict | None = None, param: dict | None = None, start: dict | None = None,
                 observers: list[Observer] | None = None, slaves_from=None) -> Result:
    """Run a scenario (a path or a :class:`Scenario`).

    ``overrides``: :class:`~orchestrator.scenario.Overrides`, or the same as a mapping
    ``{"fmu": {comp: path}, "param": {"comp.var": value}, "start": {...}, ..., "native": True}``
    (``fmu``, ``param``, ``start`` also as keyword arguments).
    Files (``<stem>.csv``, ``<stem>.json``) are written to ``out_dir`` if given,
    also for a failed run.  ``quiet=False`` shows a progress bar on runs
    longer than about 2 s.  ``slaves_from`` lends the FMU instances (default:
    fresh ones, freed after the run; a sweep worker passes a ReusedSlaves)."""
    sc = _scenario(path_or_scenario, overrides, fmu, param, start)
    return run(sc, out_dir, quiet, observers=observers, slaves_from=slaves_from)
