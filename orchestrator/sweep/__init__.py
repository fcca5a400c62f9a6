"""Parameter sweeps and Monte Carlo studies over a scenario (``slfm sweep``).

    from orchestrator.sweep import load_design, run_sweep
    design, sc = load_design("scenarios/sweeps/gamma_pfd.toml")
    res = run_sweep(design, sc, "results/sweeps/gamma_pfd", workers=2)
    res.table, res.runs_per_minute

design.py (what runs), worker.py (one run in a worker), executors.py (local
pool, Dask), table.py (the CSV), driver.py (the loop), report.py (figures and
the summary).  See docs/sweeps.md.
"""
from .design import Design, Factor, Run, load_design, run_seed
from .driver import SweepObserver, SweepProgress, SweepResult, reproduce, run_sweep

__all__ = ["Design", "Factor", "Run", "SweepObserver", "SweepProgress", "SweepResult", "load_design",
           "reproduce", "run_seed", "run_sweep"]
