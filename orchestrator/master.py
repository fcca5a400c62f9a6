"""The master's one pipeline, the same for every run: the wiring of a typed
Scenario, the bus plan, the algorithm stepping the slaves, the observers, the
Result and its files.  It parses nothing (front ends build the Scenario:
scenario_file.py, ssp/load.py, overrides.py, api.py) and formats no command
line."""
from __future__ import annotations

import functools
import hashlib
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from .algorithm import simulate
from .files import OutputError, check_output_file
from .interface import wire
from .results import Result, structured, write
from .run_observers import Observer, ProgressBar, StepTimer
from .scenario import Overrides, Scenario
from .signals import time_grid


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
    return {k: ({kk: str(vv) for kk, vv in v.items()} if isinstance(v, dict) else str(v)) for k, v in ov.given().items()}


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run(sc: Scenario, out_dir=None, quiet: bool = True, *, observers: list[Observer] | None = None,
        slaves_from=None) -> Result:
    """Run ``sc`` (see :func:`orchestrator.api.run_scenario`)."""
    t_wall = time.perf_counter()
    started_at = datetime.now(UTC).isoformat(timespec="seconds")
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
    meta = _metadata(sc, wiring, outcome, rec, timer.metrics(), started_at)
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


def _metadata(sc: Scenario, wiring, outcome, rec, metrics: dict, started_at: str) -> dict:
    """What the JSON metadata file holds (docs/orchestrator.md, "Results")."""
    exp = sc.experiment
    n = rec.n
    return {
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
        "metrics": metrics,
        "fmu_log": outcome.fmu_log,
    }
