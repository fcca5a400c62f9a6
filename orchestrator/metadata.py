"""What a run's JSON metadata file holds (docs/orchestrator.md, "Results"): the
scenario as given, the experiment as run, each component's FMU and the values
it reported, the versions, the timing, the FMUs' log."""
from __future__ import annotations

import functools
import hashlib
import platform
import sys
from pathlib import Path

from .scenario import Overrides, Scenario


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


def metadata(sc: Scenario, wiring, outcome, rec, metrics: dict, started_at: str) -> dict:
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
