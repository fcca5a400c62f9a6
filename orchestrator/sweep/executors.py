"""Where a sweep's runs execute: a local process pool or a Dask cluster.

The driver sees one interface (``workers``, ``warm``, ``submit``, ``wait``,
``close``) and one kind of future (``done()``, ``result()``, ``cancel()``),
which ``concurrent.futures`` and ``distributed`` both provide, so the sweep
loop is the same code for both.

Local pool: ``spawn``ed processes (a fork would copy the driver's threads and
any library it loaded), each started with Ctrl-C ignored (see worker.py) and
warmed by its initializer.  Dask: workers must import this project (its venv)
and open the FMU paths the scenario names (a shared file system, or the same
checkout at the same path); the scenario itself travels with each run.  A
``LocalCluster`` gets one thread per worker process.
"""
from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os

from . import worker

SINGLE_THREAD_BLAS = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


class LocalPool:
    kind = "local"

    def __init__(self, workers: int | None = None, warm_job: worker.Job | None = None):
        self.workers = int(workers or os.cpu_count() or 1)
        for k, v in SINGLE_THREAD_BLAS.items():   # inherited by the spawned workers (one run per core)
            os.environ.setdefault(k, v)
        ctx = multiprocessing.get_context("spawn")
        self._ready = ctx.Value("i", 0)   # workers that finished their initializer
        self._ex = cf.ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker,
                                          initargs=(warm_job, self._ready))

    def warm(self, job: worker.Job, timeout: float = 300.0) -> None:
        """Start every worker process now and wait until each has run its
        initializer (which warms it with the job given to the constructor)."""
        import time

        list(self._ex.map(_noop, range(self.workers)))
        t_end = time.monotonic() + timeout
        while self._ready.value < self.workers and time.monotonic() < t_end:
            time.sleep(0.01)

    def submit(self, fn, *args):
        return self._ex.submit(fn, *args)

    @staticmethod
    def wait(futures, timeout: float | None = None):
        return cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED)

    def close(self, cancel: bool = False) -> None:
        self._ex.shutdown(wait=True, cancel_futures=cancel)

    def describe(self) -> str:
        return f"local pool of {self.workers} process{'es' if self.workers != 1 else ''}"


def _init_worker(job: worker.Job | None, ready) -> None:
    worker.ignore_interrupts()
    try:
        if job is not None:
            worker.warm(job)
    except Exception:  # noqa: BLE001 - a run reports what is wrong; start-up must not kill the pool
        pass
    finally:
        with ready.get_lock():
            ready.value += 1


def _noop(i: int) -> int:
    return os.getpid()


# What a LocalCluster's workers run with (issue 8's "within 10 % of the local pool"):
# a run holds the GIL nearly all the time, and every periodic callback of a Dask
# worker's event loop takes it from the run: the statistical profiler (a stack
# sample every 10 ms), the GIL monitor, the event-loop tick (20 ms), the memory
# monitor (100 ms) and the system monitor (500 ms).  Our runs neither need
# profiling nor spill memory, so the first two are off and the others slowed.
# Dask's default MALLOC_TRIM_THRESHOLD_ of 64 KiB (memory handed back to the OS
# on every large free) is not set.  BLAS stays single-threaded, as in the local
# pool.  Figures: docs/sweeps.md, benchmarks/sweep_throughput.py.  A remote
# cluster's workers are started by their owner: docs/sweeps.md gives the settings.
LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.nanny.pre-spawn-environ": SINGLE_THREAD_BLAS,
}


class DaskPool:
    kind = "dask"

    def __init__(self, scheduler: str | None = None, local_workers: int | None = None):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:   # pragma: no cover - a dependency of the project
            raise RuntimeError(f"the Dask executor needs the 'distributed' package: {exc}") from None
        self.cluster = None
        if scheduler is None:
            import dask

            with dask.config.set(LOCAL_WORKER_CONFIG):
                self.cluster = LocalCluster(n_workers=int(local_workers or os.cpu_count() or 1), threads_per_worker=1,
                                            processes=True, dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout="10s")
            except OSError as exc:
                raise ConnectionError(f"--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}") from None
        self.addresses = sorted(self.client.scheduler_info()["workers"])
        if not self.addresses:
            self.client.wait_for_workers(1, timeout=30)
            self.addresses = sorted(self.client.scheduler_info()["workers"])
        self.workers = len(self.addresses)
        where = "local Dask cluster" if self.cluster is not None else f"Dask cluster at {scheduler}"
        self._description = f"{where} of {self.workers} worker{'s' if self.workers != 1 else ''}"

    def warm(self, job: worker.Job) -> None:
        """One warm-up task pinned to each worker, run like any task (in its task thread)."""
        fs = [self.client.submit(worker.warm, job, workers=[a], allow_other_workers=False, pure=False)
              for a in self.addresses]
        for f in fs:
            try:
                f.result()
            except Exception:  # noqa: BLE001 - the runs will report it
                pass

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    @staticmethod
    def wait(futures, timeout: float | None = None):
        from distributed import wait

        try:
            done_, not_done = wait(list(futures), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set(), set(futures)
        return set(done_), set(not_done)

    def close(self, cancel: bool = False) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()

    def describe(self) -> str:
        return self._description
