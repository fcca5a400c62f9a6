"""The sweep loop: hand runs to an executor, write each row as it comes back.

Kept apart from what a run does (worker.py), where it runs (executors.py) and
how the rows are stored (table.py).  Watching a sweep (the progress bar, a
test that interrupts it) is an observer, as for a single run.

The base Scenario is used as given (it is sent to the workers with each run),
so an API caller may change it in memory (``benchmarks/sweep_throughput.py``
cuts the runs short); ``reproduce`` reads the file again.

Resume: rows already in ``table.csv`` are not run again (``retry_failed``
re-runs those whose status is not "ok").  ``sweep.json`` holds the sweep's
fingerprint (base scenario's sha256 and experiment, base overrides, seed,
samples, factors, metric set); a resume with a different one is refused,
naming the file.

Ctrl-C: no new run starts, the runs already running finish and are recorded
(a second Ctrl-C stops at once), the table is sorted, and ``KeyboardInterrupt``
goes up to the caller (``slfm sweep`` exits 130).
"""
from __future__ import annotations

import json
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from ..cli_text import run_line
from ..scenario import Scenario, ScenarioError
from . import worker
from .design import Design, Run, describe
from .table import LAST, LEAD, TAIL, Table


class SweepObserver:
    def started(self, info: dict) -> None:
        """``info``: n_runs, n_todo, executor (a description), workers, table."""

    def row(self, row: dict) -> None:
        """A run's row, just written to the table."""

    def finished(self, status: str) -> None:
        """"ok" or "interrupted"; always called."""


class SweepProgress(SweepObserver):
    """A tqdm bar over runs: runs per second (or seconds per run) and time left."""

    def __init__(self):
        self.bar = None
        self.failed = 0

    def started(self, info: dict) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=info["n_todo"], unit="run", desc="sweep", dynamic_ncols=True, smoothing=0.1)

    def row(self, row: dict) -> None:
        if row.get("status") != "ok":
            self.failed += 1
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def finished(self, status: str) -> None:
        if self.bar is not None:
            self.bar.close()


@dataclass
class SweepResult:
    table: Path
    n_runs: int
    n_computed: int
    n_from_table: int
    n_failed: int
    wall_s: float            # the loop: first submission to last row
    setup_s: float           # starting and warming the workers
    executor: str
    rows: dict = field(default_factory=dict)   # run index -> {column: text}, the final table

    @property
    def runs_per_minute(self) -> float:
        return 60.0 * self.n_computed / self.wall_s if self.wall_s > 0 else float("nan")


def metric_columns(design: Design, sc: Scenario) -> tuple[str, list[str], int, list[str]]:
    """(metric set, its columns, contact windows, recorded columns) of this sweep."""
    from ..analysis import summary
    from ..interface import wire

    w = wire(sc)
    recorded = [f"{c}.{v.name}" for c, v in w.record]
    kind = design.metrics
    if kind == "auto":
        kind = "paper" if summary.has_paper_columns(recorded) else "signals"
    if kind == "paper":
        missing = [c for c in summary.PAPER_REQUIRES if c not in recorded]
        if missing:
            raise ScenarioError(sc.path, "record.variables", ", ".join(missing),
                                "the paper metrics need these recorded (or use metrics = \"signals\")")
        n_w = summary.source_windows(sc)
        return kind, summary.paper_columns(n_w), n_w, recorded
    return kind, summary.signal_columns(recorded), 0, recorded


def columns_of(design: Design, metric_cols: list[str]) -> list[str]:
    return LEAD + design.value_columns() + TAIL + metric_cols + LAST


def _fingerprint_check(path: Path, fp: dict, fresh: bool) -> None:
    if path.exists() and not fresh:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            old = doc.get("fingerprint") if isinstance(doc, dict) else None
            old = old if isinstance(old, dict) else None
        except (ValueError, OSError):   # not JSON, not UTF-8, unreadable: not the same sweep
            old = None
        if old != fp:
            diff = sorted(k for k in fp if old is None or old.get(k) != fp[k])
            raise ScenarioError(path, "fingerprint", ", ".join(diff) or "unreadable",
                                "this directory holds a different sweep (these differ); "
                                "use another --out, or --fresh to discard its table")


def make_executor(kind: str, workers: int | None, scheduler: str | None, warm_job: worker.Job):
    from .executors import DaskPool, LocalPool

    if kind == "dask":
        return DaskPool(scheduler=scheduler, local_workers=workers)
    return LocalPool(workers, warm_job)


def _open_table(design: Design, sc: Scenario, out: Path, kind: str, mcols: list[str], cols: list[str],
                fresh: bool) -> tuple[Table, list[Run]]:
    """The sweep's table in ``out`` and its runs, once its plots are checked against the
    metrics and its ``sweep.json`` (the fingerprint a resume is checked against) is written."""
    from ..files import OutputError, atomic_write

    for i, plot in enumerate(design.plots):
        for m in plot["values"]:
            if m not in mcols:
                raise ScenarioError(design.source, f"sweep.plot[{i}].values", m,
                                    f"not a metric of this sweep ({kind}: {', '.join(mcols)})")
    fp = design.fingerprint(sc)
    meta_path = out / "sweep.json"
    _fingerprint_check(meta_path, fp, fresh)
    table = Table(out / "table.csv", cols)
    if fresh and table.path.exists():
        table.path.unlink()
    runs = design.runs()
    meta = json.dumps({"fingerprint": fp, "description": describe(design),
                       "scenario": str(design.scenario), "sweep_file": design.source,
                       "n_runs": design.n_runs, "columns": cols,
                       "reproduce": run_line(design.scenario, design.base_overrides, runs[0].overrides)
                       + "   # run 0"}, indent=2) + "\n"
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(meta_path, lambda f: f.write(meta.encode("utf-8")))
    except OSError as exc:
        raise OutputError(f"cannot write {meta_path}: {exc.strerror}; no run was started") from None
    return table, runs


def run_sweep(design: Design, sc: Scenario, out_dir, *, executor: str = "local", workers: int | None = None,
              scheduler: str | None = None, save_runs: bool = False, retry_failed: bool = False,
              fresh: bool = False, observers: list[SweepObserver] | None = None,
              max_inflight: int | None = None) -> SweepResult:
    from ..files import check_output_dir

    out = check_output_dir(Path(out_dir), "--out")
    kind, mcols, n_windows, recorded = metric_columns(design, sc)
    cols = columns_of(design, mcols)
    table, runs = _open_table(design, sc, out, kind, mcols, cols, fresh)
    have = table.read()
    keep = {i for i, r in have.items() if not (retry_failed and r[cols.index("status")] != "ok")}
    todo = [r for r in runs if r.index not in keep]
    base = worker.Job(scenario=sc, metrics=kind, n_windows=n_windows, recorded=recorded,
                      save_dir=str(out / "runs") if save_runs else None)
    observers = list(observers or [])
    t_setup = time.perf_counter()
    computed = 0
    ex = _Holder()
    status = "ok"
    t_loop = t_setup
    table.open()
    try:
        if todo:
            ex.pool = make_executor(executor, workers, scheduler, base)
            ex.pool.warm(base)
        t_loop = time.perf_counter()
        for ob in observers:
            ob.started({"n_runs": len(runs), "n_todo": len(todo), "table": table.path,
                        "executor": ex.describe(), "workers": ex.pool.workers if ex.pool else 0})
        if todo:
            computed = _Loop(ex, todo, base, table, observers, max_inflight or 2 * ex.pool.workers,
                             lambda: make_executor(executor, workers, scheduler, base)).run()
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        wall = time.perf_counter() - t_loop
        for ob in observers:
            try:
                ob.finished(status)
            except Exception:  # noqa: BLE001 - an observer must not hide the sweep's own result
                pass
        if ex.pool is not None:
            ex.pool.close(cancel=True)
        final = table.finalise()
    rows = {i: dict(zip(cols, r)) for i, r in final.items()}
    return SweepResult(table.path, len(runs), computed, len(runs) - len(todo),
                       sum(1 for r in rows.values() if r["status"] != "ok"), wall, t_loop - t_setup,
                       ex.describe(), rows)


class _Holder:
    """The current executor (replaced when a local pool breaks)."""

    pool = None

    def describe(self) -> str:
        return self.pool.describe() if self.pool is not None else "none (every run was in the table)"


def _job(base: worker.Job, r: Run) -> worker.Job:
    return worker.Job(**{**base.__dict__, "index": r.index, "seed": r.seed, "overrides": r.overrides})


class _Loop:
    """The submit/collect loop: at most ``inflight`` runs pending; a first Ctrl-C lets the
    running ones finish, a second ends at once; a broken pool is replaced (``restart``)
    and the runs it held run again alone, to find the one that kills its worker."""

    def __init__(self, holder: _Holder, todo: list[Run], base: worker.Job, table: Table, observers,
                 inflight: int, restart):
        self.holder, self.base, self.table, self.observers = holder, base, table, observers
        self.inflight, self.restart = inflight, restart
        self.queue = list(reversed(todo))
        self.solo: list[Run] = []      # runs lost with a broken pool: run one at a time to find the culprit
        self.suspects: set[int] = set()
        self.pending: dict = {}
        self.computed = 0
        self.stopping = False

    def run(self) -> int:
        self.submit()
        while self.pending:
            try:
                done, _ = self.holder.pool.wait(list(self.pending), timeout=1.0)
            except KeyboardInterrupt:
                if self.stopping:
                    raise
                self.stopping = True   # let the running ones finish; a second Ctrl-C ends at once
                for f in list(self.pending):
                    if f.cancel():
                        del self.pending[f]
                continue
            lost = self.collect(done)
            if lost:
                self.replace_pool(lost)
            self.submit()
        if self.stopping:
            raise KeyboardInterrupt("sweep interrupted")
        return self.computed

    def submit(self) -> None:
        while not self.stopping:
            if self.solo:
                if self.pending:
                    return
                r = self.solo.pop()
            elif self.queue and len(self.pending) < self.inflight:
                r = self.queue.pop()
            else:
                return
            self.pending[self.holder.pool.submit(worker.run, _job(self.base, r))] = r

    def record(self, r: Run, row: dict) -> None:
        row = {**row, **r.values, "run": r.index, "seed": r.seed}
        self.table.append(row)
        self.computed += 1
        for ob in self.observers:
            ob.row(row)

    def collect(self, done) -> list[Run]:
        """The rows of the finished runs recorded; the runs lost with a broken pool."""
        lost = []
        for f in done:
            r = self.pending.pop(f)
            try:
                row = f.result()
            except BrokenProcessPool:
                lost.append(r)
                continue
            except Exception as exc:  # noqa: BLE001 - e.g. Dask's KilledWorker: the run's own failure
                row = {"status": "error", "error": f"{type(exc).__name__}: {exc}", "wall_time_s": None}
            self.record(r, row)
        return lost

    def replace_pool(self, lost: list[Run]) -> None:
        # a worker process died (an FMU crashed it) and took the pool with it: every run it
        # held is lost.  Each is run again alone in a fresh pool; one that kills its worker
        # while alone is the culprit and recorded as such; the others get their rows.
        alone = len(lost) == 1 and not self.pending and lost[0].index in self.suspects
        lost += list(self.pending.values())
        self.pending.clear()
        self.holder.pool.close(cancel=True)
        self.holder.pool = None
        self.holder.pool = self.restart()
        if alone:
            self.record(lost[0], {"status": "error", "error": "the worker process died during this run "
                                  "(run alone, after a first loss)", "wall_time_s": None})
        else:
            for r in sorted(lost, key=lambda r: r.index, reverse=True):
                self.suspects.add(r.index)
                self.solo.append(r)


def reproduce(design: Design, index: int, out_dir=None):
    """Run ``index`` of the sweep alone (a plain ``run_scenario``, fresh FMUs); its Result."""
    from ..api import run_scenario
    from ..scenario_file import load_scenario

    if not 0 <= index < design.n_runs:
        raise ScenarioError("--reproduce", "run", index, f"the sweep has runs 0 .. {design.n_runs - 1}")
    base = load_scenario(design.scenario, design.base_overrides or None)
    return run_scenario(base, design.run(index).overrides, out_dir=out_dir)   # as a worker applies them
