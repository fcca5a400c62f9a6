"""What runs in a worker process: one run of a sweep, reduced to its row.

The base scenario travels with each run (a few kilobytes: the driver's parsed
Scenario, so a remote worker needs no copy of the file, only the FMUs at the
same paths).  A worker keeps, for its whole life, one loaded instance of each
FMU (:class:`~orchestrator.slave_pool.ReusedSlaves`): between runs an instance is
recycled, not freed, so a run pays neither the library load nor the FMU's
first-time imports (about 1.3 s for the five Python FMUs), only the
recycling (see benchmarks/sweep_reuse.py for the figures behind ``REUSE``).

Runs are serialised per process (one lock): our FMU instances and their log
routing are per component name, so two runs at once in one process (a Dask
worker with several threads) would share them.  Give Dask workers one thread
(``dask worker --nthreads 1``); more threads only wait.

Nothing here raises for a bad run: a refused parameter, an FMU error, a NaN or
an unexpected exception becomes the row's status and error.
"""
from __future__ import annotations

import copy
import math
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

REUSE = "reset"   # or "reinstantiate": both bit-identical, within noise of each other (benchmarks/sweep_reuse.py)

_LOCK = threading.Lock()
_STATE: dict = {}


@dataclass
class Job:
    scenario: object              # the base Scenario, the sweep's own overrides applied (sent with every run)
    index: int = -1
    seed: int | None = None
    overrides: dict = field(default_factory=dict)
    metrics: str = "paper"        # "paper" or "signals"
    n_windows: int = 0
    recorded: list = field(default_factory=list)
    save_dir: str | None = None   # per-run result files (CSV + JSON) go here


def _pool():
    from ..slave_pool import ReusedSlaves

    if "pool" not in _STATE:
        _STATE["pool"] = ReusedSlaves(REUSE)
    return _STATE["pool"]


def ignore_interrupts() -> None:
    """Worker start-up: Ctrl-C is the driver's to handle (it lets running runs finish)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def warm(job: Job) -> int:
    """Load and initialise every FMU of the scenario once (a one-step run), so
    the first real run of this worker does not pay the FMUs' start-up."""
    from ..api import run_scenario

    with _LOCK:
        sc = copy.deepcopy(job.scenario)
        sc.experiment.stop = sc.experiment.start + sc.experiment.step
        sc.experiment.n_steps = 1
        run_scenario(sc, slaves_from=_pool())
        return os.getpid()


def run(job: Job) -> dict:
    """One run: its row (metrics, status, error, wall_time_s) keyed by column."""
    from ..analysis.summary import paper_summary, signal_summary
    from ..api import run_scenario
    from ..scenario import ScenarioError

    with _LOCK:
        t0 = time.perf_counter()
        row = {"run": job.index, "seed": job.seed}
        try:
            out = Path(job.save_dir) / f"run_{job.index:05d}" if job.save_dir else None
            r = run_scenario(job.scenario, job.overrides, out_dir=out, slaves_from=_pool())   # runs on a copy
            row.update(paper_summary(r, job.n_windows) if job.metrics == "paper" else signal_summary(r, job.recorded))
            row["status"], row["error"] = r.status, r.error
            if r.status == "ok" and not all(math.isfinite(v) for k, v in row.items()
                                            if isinstance(v, float) and k in ("tracking_rms", "t_end")):
                row["status"], row["error"] = "failed", "a metric is not finite"
        except ScenarioError as exc:   # refused before stepping: a bad value for this run
            row["status"], row["error"] = "refused", str(exc).strip().splitlines()[-1]
        except Exception as exc:  # noqa: BLE001 - one bad run must not end the sweep
            row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"
        row["wall_time_s"] = time.perf_counter() - t0
        return row

