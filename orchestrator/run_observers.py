"""Observers: what watches a run without taking part in it.

The stepping algorithm calls observers between chunks of steps, never inside
the per-step loop, so an observer costs nothing per step.  The one exception
is the :class:`Recorder`, whose storage the loop writes into directly (one
``numpy.take`` per recorded row into a preallocated array).

Write your own by subclassing :class:`Observer` and passing it to
``run_scenario(..., observers=[...])``:

- ``started(info)``: after initialisation; ``info`` has ``n_steps``, ``t0``,
  ``h``, ``columns`` and ``recorder``;
- ``advanced(k, t)``: after step ``k`` ended at ``t``, every ``chunk`` steps;
- ``finished(status, error)``: always, also after a failure.
"""
from __future__ import annotations

import numpy as np


class Observer:
    def started(self, info: dict) -> None:
        pass

    def advanced(self, k: int, t: float) -> None:
        pass

    def finished(self, status: str, error: str | None) -> None:
        pass


class Recorder(Observer):
    """Rows at every ``decimation``-th communication point, t_0 included."""

    def __init__(self, columns: list[str], slots: np.ndarray, n_steps: int, decimation: int):
        self.columns = list(columns)
        self.slots = np.asarray(slots, dtype=np.intp)
        self.decimation = int(decimation)
        self.n_rows_max = n_steps // self.decimation + 1
        self.rows = np.empty((self.n_rows_max, len(self.columns)))
        self.steps = np.empty(self.n_rows_max, dtype=np.int64)  # grid index k of each row
        self.n = 0

    def kernel_lines(self, out: np.ndarray, env: dict) -> list[str]:
        """The per-step kernel's recording: a row of ``out`` at every
        ``decimation``-th point (``nxt``, from ``r * dec``, is the next one)."""
        env.update({"Onp": out, "slots": self.slots, "rows": self.rows, "steps": self.steps, "dec": self.decimation})
        return ["if k1 == nxt:",
                "    rows[r] = Onp[slots]",
                "    steps[r] = k1",
                "    r += 1",
                "    nxt += dec"]

    def first_row(self, out: np.ndarray) -> int:
        """The row at t_0 (after initialisation); the rows taken, which the kernel carries on."""
        self.take(out, 0)
        return self.n

    def take(self, out: np.ndarray, k: int) -> None:
        """Record the current buffer as row ``n`` (outside the fast loop)."""
        if self.n < self.n_rows_max:
            np.take(out, self.slots, out=self.rows[self.n], mode="clip")
            self.steps[self.n] = k
            self.n += 1

    def close(self, rows: int, out: np.ndarray, extra: int | None = None) -> None:
        """The run is over: ``rows`` rows were taken (the kernel's count), and
        at point ``extra`` (where a run failed, off the grid) one more from ``out``."""
        self.n = rows
        if extra is not None:
            self.extra_row(out, extra)

    def extra_row(self, out: np.ndarray, k: int) -> None:
        """A row off the decimation grid (the point where a run failed)."""
        if self.n and self.steps[self.n - 1] == k:
            return
        if self.n == self.n_rows_max:
            self.rows = np.vstack([self.rows, np.empty((1, len(self.columns)))])
            self.steps = np.append(self.steps, 0)
            self.n_rows_max += 1
        self.take(out, k)


class ProgressBar(Observer):
    """A tqdm bar that appears only if the run lasts longer than ``delay`` seconds."""

    def __init__(self, label: str = "", delay: float = 2.0):
        self.label, self.delay = label, delay
        self.bar = None
        self.last = 0

    def started(self, info: dict) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=info["n_steps"], desc=self.label, unit="step", delay=self.delay,
                        leave=False, dynamic_ncols=True, mininterval=0.25)

    def advanced(self, k: int, t: float) -> None:
        if self.bar is not None:
            self.bar.update(k + 1 - self.last)
            self.last = k + 1

    def finished(self, status: str, error: str | None) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class StepTimer(Observer):
    """A metrics hook: wall time of the stepping phase, in the run's metadata."""

    def __init__(self):
        import time

        self._clock = time.perf_counter
        self.t_start = self.t_end = None
        self.steps = 0

    def started(self, info: dict) -> None:
        self.t_start = self._clock()

    def advanced(self, k: int, t: float) -> None:
        self.steps = k + 1

    def finished(self, status: str, error: str | None) -> None:
        self.t_end = self._clock()

    def metrics(self) -> dict:
        if self.t_start is None or self.t_end is None:
            return {}
        wall = self.t_end - self.t_start
        return {"stepping_wall_time_s": wall, "steps": self.steps,
                "us_per_step": (wall / self.steps * 1e6) if self.steps else None}
