"""The master's one pipeline, the same for every run, each step once: the
wiring of a typed Scenario (interface.py), the bus plan (connections.py), the
recorder and the other observers (run_observers.py), the algorithm stepping
the slaves (algorithm.py), the metadata (metadata.py), the Result and its
files (results.py).  It parses nothing (front ends build the Scenario:
scenario_file.py, ssp/load.py, overrides.py, api.py) and formats no command
line."""
from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path

from .algorithm import simulate
from .connections import Bus
from .files import OutputError, check_output_file
from .interface import wire
from .metadata import metadata
from .results import Result, recorded_data, write
from .run_observers import Observer, ProgressBar, Recorder, StepTimer
from .scenario import Scenario


def run(sc: Scenario, out_dir=None, quiet: bool = True, *, observers: list[Observer] | None = None,
        slaves_from=None) -> Result:
    """Run ``sc`` (see :func:`orchestrator.api.run_scenario`)."""
    t_wall = time.perf_counter()
    started_at = datetime.now(UTC).isoformat(timespec="seconds")
    wiring = wire(sc)
    if out_dir is not None:
        for ext in ("csv", "json"):   # the directory, and no directory where a result file goes
            check_output_file(Path(out_dir) / f"{sc.name}.{ext}", "out_dir")
    bus = Bus(wiring)
    rec = Recorder(bus.record_columns, bus.record_slots, sc.experiment.n_steps, sc.record.decimation)
    timer = StepTimer()
    obs = [timer] + list(observers or [])
    if not quiet:
        obs.append(ProgressBar(label=sc.name))
    outcome = simulate(wiring, bus, rec, obs, slaves_from=slaves_from)
    meta = metadata(sc, wiring, outcome, rec, timer.metrics(), started_at)
    result = Result(data=recorded_data(rec, sc.experiment), meta=meta, status=outcome.status, error=outcome.error)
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
