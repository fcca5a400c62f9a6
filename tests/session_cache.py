"""What several test files need and make the same way, made once per test
session and shared by every pytest-xdist worker (docs/testing.md): scenario runs,
and directories of built files (the orchestrator's test FMUs).

A 14 s paper run of the Python FMUs costs about 2 s of CPU, and several files
need the same few: the native-twin tests replay what the Python blocks saw,
the paper checks and the SSP round trip compare against the plain run.  Same
scenario, same overrides, same FMU files give bit-identical results (the
project's own promise, checked by test_paper.py's fresh rerun), so one run can
stand for all of them.

The first worker to ask makes the entry under an exclusive lock on it and stores
it (a run's data as .npy without pickles, the rest as the JSON its result file
would hold); a worker asking meanwhile blocks on that lock and then reads what was
stored.  Every caller, the making one included, gets the stored copy, read-only,
so a test sees the same thing whichever worker made it.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from orchestrator.results import Result, jsonable

_DIR: Path | None = None
_MEMO: dict[str, Result] = {}


def configure(directory: Path | None) -> None:
    """Where this session's workers share their runs (None: within this process only)."""
    global _DIR
    _DIR = directory
    if directory is not None:
        directory.mkdir(parents=True, exist_ok=True)


def shared_result(key: tuple, compute: Callable[[], Result], files: list[Path]) -> Result:
    """The Result ``compute()`` gives, computed once per session for ``key``.
    ``files`` are what the run reads (scenario, FMUs): their size and mtime are
    part of the key, so a rebuilt FMU is never answered with an old run."""
    stamp = [(str(Path(f).resolve()), os.stat(f).st_size, os.stat(f).st_mtime_ns) for f in files]
    digest = hashlib.sha256(repr((key, stamp)).encode()).hexdigest()[:32]
    if digest in _MEMO:
        return _MEMO[digest]
    _ensure_configured()
    with _locked(_DIR / f"{digest}.lock"):
        if not (_DIR / f"{digest}.json").is_file():
            _store_in(_DIR, digest, compute())
    result = _MEMO[digest] = _load(_DIR, digest)
    return result


def shared_directory(name: str, make: Callable[[Path], object]) -> Path:
    """The directory ``make(directory)`` fills, made once per session for ``name``."""
    _ensure_configured()
    d = _DIR / name
    with _locked(_DIR / f"{name}.lock"):
        if not (d / ".complete").is_file():   # a worker that died while making it left no mark
            shutil.rmtree(d, ignore_errors=True)
            d.mkdir()
            make(d)
            (d / ".complete").touch()
    return d


def _ensure_configured() -> None:
    if _DIR is None:   # outside a pytest session (conftest.py configures it): this process only
        import tempfile

        configure(Path(tempfile.mkdtemp(prefix="slfm-session-cache-")))


@contextlib.contextmanager
def _locked(path: Path):
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)   # blocks until the worker computing this run has stored it
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _store_in(directory: Path, digest: str, result: Result) -> None:
    np.save(directory / f"{digest}.npy", result.data, allow_pickle=False)
    text = json.dumps({"meta": jsonable(result.meta), "status": result.status, "error": result.error})
    tmp = directory / f"{digest}.json.part"
    tmp.write_text(text)
    tmp.replace(directory / f"{digest}.json")   # the .json appears last: its presence means complete


def _load(directory: Path, digest: str) -> Result:
    data = np.load(directory / f"{digest}.npy", allow_pickle=False)
    data.flags.writeable = False
    rest = json.loads((directory / f"{digest}.json").read_text())
    return Result(data=data, meta=rest["meta"], status=rest["status"], error=rest["error"])


def scenario_files(sc) -> list[Path]:
    """The files a loaded Scenario's run reads: the scenario and its FMUs."""
    return [Path(sc.path), *(Path(c.fmu) for c in sc.components.values())]


def scenario_run(path: Path, *, param: dict | None = None, fmu: dict | None = None) -> Result:
    """``run_scenario(path, param=param, fmu=fmu)``, shared (see the module doc)."""
    from orchestrator.api import load_scenario, run_scenario

    files = [*scenario_files(load_scenario(path)), *(Path(p) for p in (fmu or {}).values())]
    key = ("run", str(Path(path).resolve()), sorted((param or {}).items()), sorted((fmu or {}).items()))
    return shared_result(key, lambda: run_scenario(path, param=param, fmu=fmu), files)
