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
import functools
import hashlib
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from .algorithm import simulate
from .files import OutputError, check_output_file
from .interface import Wiring, wire
from .overrides import apply_overrides
from .results import Result, structured, write
from .run_observers import Observer, ProgressBar, StepTimer
from .scenario import Overrides, Scenario, ScenarioError
from .scenario_file import load_scenario
from .signals import time_grid

__all__ = ["Overrides", "Result", "Scenario", "ScenarioError", "check_scenario", "load_scenario", "run_scenario"]


def _overrides(path_or_scenario, overrides, fmu, param, start) -> Overrides:
    """The API's overrides, typed: ``overrides`` (Overrides or a mapping of the same
    names) with the keyword arguments added."""
    where = path_or_scenario.path if isinstance(path_or_scenario, Scenario) else Path(path_or_scenario)
    keywords = Overrides(fmu=dict(fmu or {}), param=dict(param or {}), start=dict(start or {}))
    return Overrides.of(overrides, where).merged(keywords)


def _scenario(path_or_scenario, overrides: Overrides) -> Scenario:
    if isinstance(path_or_scenario, Scenario):
        sc = copy.deepcopy(path_or_scenario)
        if overrides:
            apply_overrides(sc, overrides)
        return sc
    return load_scenario(path_or_scenario, overrides or None)


def check_scenario(path_or_scenario, overrides: Overrides | dict | None = None, *, fmu=None, param=None,
                   start=None) -> Wiring:
    """Validate the scenario and every FMU interface it uses, without stepping."""
    return wire(_scenario(path_or_scenario, _overrides(path_or_scenario, overrides, fmu, param, start)))


@functools.cache
def _versions() -> tuple:
    from importlib import metadata

    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for pkg in ("slfm", "fmpy", "pythonfmu", "numpy", "scipy", "tqdm"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return tuple(out.items())


def versions() -> dict:
    """Python, platform and package versions (read once per process: they do not change under it)."""
    return dict(_versions())


def _as_given(ov: Overrides) -> dict:
    """The overrides as the metadata shows them: every value as text."""
    return {k: (str(v) if k == "seed" else {kk: str(vv) for kk, vv in v.items()}) for k, v in ov.given().items()}


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_scenario(path_or_scenario, overrides: Overrides | dict | None = None, out_dir=None, quiet: bool = True, *,
                 fmu: dict | None = None, param: dict | None = None, start: dict | None = None,
                 observers: list[Observer] | None = None, slaves_from=None) -> Result:
    """Run a scenario (a path or a :class:`Scenario`).

    ``overrides``: :class:`~orchestrator.scenario.Overrides`, or the same as a mapping
    ``{"fmu": {comp: path}, "param": {"comp.var": value}, "start": {...}, ...}``
    (``fmu``, ``param``, ``start`` also as keyword arguments).
    Files (``<stem>.csv``, ``<stem>.json``) are written to ``out_dir`` if given,
    also for a failed run.  ``quiet=False`` shows a progress bar on runs
    longer than about 2 s.  ``slaves_from`` lends the FMU instances (default:
    fresh ones, freed after the run; a sweep worker passes a ReusedSlaves)."""
    t_wall = time.perf_counter()
    started_at = datetime.now(UTC).isoformat(timespec="seconds")
    sc = _scenario(path_or_scenario, _overrides(path_or_scenario, overrides, fmu, param, start))
    wiring = wire(sc)
    if out_dir is not None:
        for ext in ("csv", "json"):   # the directory, and no directory where a result file goes
            check_output_file(Path(out_dir) / f"{sc.name}.{ext}", "out_dir")
    exp = sc.experiment
    timer = StepTimer()
    obs = [timer] + list(observers or [])
    if not quiet:
        obs.append(ProgressBar(label=sc.name))
    outcome, rec, _ = simulate(wiring, obs, slaves_from=slaves_from)
    n = rec.n
    times = time_grid(exp.start, exp.step, exp.n_steps)[rec.steps[:n]] if n else time_grid(exp.start, exp.step, 0)[:0]
    data = structured(times, rec.columns, rec.rows[:n])
    meta = {
        "status": outcome.status,
        "error": outcome.error,
        "scenario": {"path": str(sc.path.resolve()), "content": sc.text, "overrides": _as_given(sc.overrides)},
        "experiment": {"start": exp.start, "stop": exp.stop, "step": exp.step, "n_steps": exp.n_steps,
                       "steps_done": outcome.steps_done, "ordering": exp.ordering, "order": wiring.order,
                       "delayed_connections": ("all" if exp.ordering == "jacobi"
                                               else [f"{a} -> {b}" for a, b in wiring.delayed]),
                       "decimation": sc.record.decimation},
        "seed": exp.seed,
        "components": {name: {"fmu": str(cw.info.path), "model_name": cw.info.model_name, "guid": cw.info.guid,
                              "sha256": _sha256(cw.info.path),
                              "parameters_set": {v.name: val for v, val, _ in cw.parameters},
                              "start_set": {v.name: val for v, val, _ in cw.start},
                              "map": {v.name: {"fmu_name": v.fmu_name, "factor": v.factor, "offset": v.offset}
                                      for v in cw.info.vars.values() if v.fmu_name is not None},
                              "parameters": outcome.parameters.get(name, {})}
                       for name, cw in wiring.comps.items()},
        "columns": ["time"] + rec.columns,
        "rows": n,
        "versions": versions(),
        "started_at": started_at,
        "metrics": timer.metrics(),
        "fmu_log": outcome.fmu_log,
    }
    result = Result(data=data, meta=meta, status=outcome.status, error=outcome.error)
    meta["wall_time_s"] = time.perf_counter() - t_wall
    if out_dir is not None:
        try:
            result.files = write(Path(out_dir), sc.name, result)
        except OutputError as exc:
            result.files = getattr(exc, "files", {})
            exc.result = result
            raise
    if outcome.interrupted:
        raise KeyboardInterrupt(outcome.error)
    return result
