"""Signal sources for inputs no connection drives, sampled on the grid.

The master holds every input constant over a communication step, so a source
is only ever needed at the communication points t_k: it is evaluated there
once, before stepping, as one array per source.  A change scheduled at a time
within ``1e-9 * h`` of a grid point takes effect at that grid point (t_k is
computed as ``t0 + k*h`` and may differ from the written time in the last
bit).
"""
from __future__ import annotations

import numpy as np

from .scenario import GRID_RTOL, Source


def time_grid(start: float, step: float, n_steps: int) -> np.ndarray:
    """``t_k = start + k*step`` for k = 0..n_steps, never accumulated."""
    return start + np.arange(n_steps + 1, dtype=np.float64) * step


def grid_time(start: float, step: float, k: int) -> float:
    """The same value as ``time_grid(...)[k]``, bit for bit."""
    return start + float(k) * step


def sample(src: Source, t: np.ndarray, step: float) -> np.ndarray:
    tol = GRID_RTOL * step
    if src.type == "constant":
        return np.full(t.shape, src.value)
    if src.type == "step":
        return np.where(t >= src.time - tol, src.after, src.before)
    times = np.asarray(src.times, dtype=np.float64)
    values = np.asarray(src.values, dtype=np.float64)
    if src.interpolation == "linear":
        return np.interp(t, times, values)
    # piecewise constant: the value of the last breakpoint at or before t,
    # the first value before the first breakpoint
    idx = np.searchsorted(times, t + tol, side="right") - 1
    return values[np.clip(idx, 0, len(values) - 1)]
