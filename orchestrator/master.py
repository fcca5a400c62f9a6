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
from functools import partial
from pathlib import Path

from .algorithm import Plan, simulate
from .connections import Bus
from .failures import explain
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
    # what the algorithm runs, asked of the bus and the observers before it starts
    bus = Bus(wiring)
    env: dict = {}
    stages, tail = bus.stages(env), bus.source_lines(env) + bus.finite_check_lines(env)
    rec = Recorder(bus.record_columns, bus.record_slots, sc.experiment.n_steps, sc.record.decimation)
    tail += rec.kernel_lines(bus.out, env)
    timer = StepTimer()
    obs = [timer] + list(observers or [])
    if not quiet:
        obs.append(ProgressBar(label=sc.name))
    plan = Plan(stages, tail, env, first_row=partial(rec.first_row, bus.out), explain=partial(explain, bus, wiring),
                info={"columns": rec.columns, "recorder": rec})
    outcome = simulate(wiring, plan, obs, slaves_from=slaves_from)
    failed_check = outcome.failure is not None and outcome.failure.index < 0
    # a failed finite check: the point that holds the non-finite output is kept too
    rec.close(outcome.rows, bus.out, outcome.failure.k + 1 if failed_check else None)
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

