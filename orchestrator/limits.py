"""Bounds on every size the master allocates or loops over (docs/reliability.md).

Each bound has a default and an environment variable that changes it; a
scenario, sweep or archive beyond one is refused before anything is
allocated or stepped (by ``slfm check`` too), with a message that gives the
bound and the variable.
"""
from __future__ import annotations

import os

# name: (environment variable, default, what it bounds)
LIMITS: dict[str, tuple[str, int, str]] = {
    "input_mb": ("SLFM_MAX_INPUT_MB", 64, "size of one input file (scenario, CSV, map, sweep) in MiB"),
    "steps": ("SLFM_MAX_STEPS", 10**9, "communication steps of one run"),
    "memory_mb": ("SLFM_MAX_MEMORY_MB", 4096, "memory of one run's recorded rows and source tables in MiB"),
    "substeps": ("SLFM_MAX_SUBSTEPS", 10**4, "internal substeps per communication step (h / max_substep)"),
    "runs": ("SLFM_MAX_RUNS", 10**5, "runs of one sweep (grid points x samples)"),
    "workers": ("SLFM_MAX_WORKERS", 256, "worker processes of one sweep"),
    "ssp_mb": ("SLFM_MAX_SSP_MB", 2048, "unpacked size of one SSP archive in MiB"),
    "ssp_entries": ("SLFM_MAX_SSP_ENTRIES", 10**4, "files in one SSP archive"),
}


def limit(name: str) -> int:
    env, default, _ = LIMITS[name]
    raw = os.environ.get(env)
    if raw is None or raw == "":
        return default
    from .scenario import ScenarioError

    try:
        v = int(raw)
    except ValueError:
        v = 0
    if v < 1:
        raise ScenarioError(env, None, raw, "must be a whole number >= 1 (the environment variable of a bound)")
    return v


def hint(name: str) -> str:
    """``"the bound is N [MiB] (SLFM_X changes it)"``."""
    env = LIMITS[name][0]
    unit = " MiB" if name.endswith("_mb") else ""
    return f"the bound is {limit(name)}{unit} ({env} changes it)"


def run_memory_bytes(n_steps: int, decimation: int, n_columns: int, n_varying_sources: int) -> int:
    """What the Recorder and the source tables of one run take.

    Recorded rows: float64 per column plus the time, and the int64 step index;
    a time-varying source: its float64 table and the Python list the stepping
    kernel copies it into (about 40 bytes a value)."""
    rows = n_steps // decimation + 1
    return rows * (8 * (n_columns + 1) + 8) + (n_steps + 1) * 48 * n_varying_sources
