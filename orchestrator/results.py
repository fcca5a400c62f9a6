"""Results of a run: a NumPy structured array, a CSV and a JSON metadata file.

CSV: ``time`` first, then one column per ``component.variable`` (the FMI
cross-check style), numbers in their shortest round-trip form, so reading it
back gives the recorded float64 values bit for bit.

Both files are written to ``<name>.part`` and renamed.  If the CSV cannot be
written (a full disk, ``ulimit -f``), its part file is cut at its last whole
row and kept as ``<stem>.partial.csv``, the JSON says so (``write_error``,
``rows_written``), and :class:`~orchestrator.files.OutputError` says what was
kept and where (docs/reliability.md).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Result:
    data: np.ndarray                      # structured: 'time' and one field per 'comp.var'
    meta: dict
    status: str                           # "ok" or "failed"
    error: str | None = None
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def columns(self) -> list[str]:
        return list(self.data.dtype.names)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]


def structured(times: np.ndarray, columns: list[str], rows: np.ndarray) -> np.ndarray:
    dtype = np.dtype([("time", np.float64)] + [(c, np.float64) for c in columns])
    data = np.empty(len(times), dtype=dtype)
    data["time"] = times
    for j, c in enumerate(columns):
        data[c] = rows[:, j]
    return data


def recorded_data(rec, exp) -> np.ndarray:
    """The rows a :class:`~orchestrator.run_observers.Recorder` took, with their
    times on the grid of ``exp`` (an Experiment)."""
    from .signals import time_grid

    n = rec.n
    times = time_grid(exp.start, exp.step, exp.n_steps)[rec.steps[:n]] if n else time_grid(exp.start, exp.step, 0)[:0]
    return structured(times, rec.columns, rec.rows[:n])


def _csv_lines(data: np.ndarray):
    names = data.dtype.names
    plain = data.view(np.float64).reshape(len(data), len(names)) if len(data) else np.empty((0, len(names)))
    yield ",".join(names) + "\n"
    for row in plain.tolist():
        yield ",".join(map(repr, row)) + "\n"


class CsvWriteError(OSError):
    """The CSV could not be written; ``kept`` is the partial file (or None), ``rows`` its data rows."""

    def __init__(self, path: Path, cause: OSError, kept: Path | None, rows: int):
        super().__init__(cause.errno, cause.strerror)
        self.path, self.cause, self.kept, self.rows = path, cause, kept, rows


def write_csv(path: Path, data: np.ndarray) -> None:
    from .files import part_name

    path = Path(path)
    tmp = part_name(path)
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.writelines(_csv_lines(data))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise CsvWriteError(path, exc, *_keep_whole_rows(tmp, path)) from None


def _keep_whole_rows(tmp: Path, path: Path) -> tuple[Path | None, int]:
    """The part file cut after its last complete line, as ``<stem>.partial.csv``."""
    try:
        size = tmp.stat().st_size
        with open(tmp, "rb") as f:
            tail = size
            while tail > 0:   # the last newline, read backwards in blocks
                start = max(0, tail - 65536)
                f.seek(start)
                block = f.read(tail - start)
                i = block.rfind(b"\n")
                if i >= 0:
                    tail = start + i + 1
                    break
                tail = start
        if tail == 0:
            tmp.unlink()
            return None, 0
        os.truncate(tmp, tail)
        kept = path.with_name(path.stem + ".partial.csv")
        os.replace(tmp, kept)
        with open(kept, "rb") as f:
            lines = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b""))
        return kept, max(lines - 1, 0)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
        return None, 0


def read_csv(path: Path) -> np.ndarray:
    """The structured array back from a CSV written by :func:`write_csv`."""
    with open(path, encoding="utf-8") as f:
        names = f.readline().strip().split(",")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return structured(rows[:, 0], names[1:], rows[:, 1:]) if rows.size else structured(
        np.empty(0), names[1:], np.empty((0, len(names) - 1)))


def jsonable(x):
    """``x`` as JSON can hold it: paths as text, numpy numbers as Python ones, NaN and inf as their repr."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else repr(v)   # JSON has no NaN/inf
    return x


def write(out_dir: Path, stem: str, result: Result) -> dict[str, Path]:
    """``<stem>.csv`` and ``<stem>.json`` in ``out_dir``; an OutputError (after writing
    what it can) if either fails."""
    from .files import OutputError, atomic_write

    out_dir = Path(out_dir)
    csv_path, json_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output directory {out_dir}: {exc.strerror}; "
                          f"nothing was written ({len(result.data)} rows computed)") from None
    files = {"csv": csv_path, "json": json_path}
    meta = dict(result.meta)
    failure = None
    try:
        write_csv(csv_path, result.data)
    except CsvWriteError as exc:
        failure = exc
        files = {"csv_partial": exc.kept, "json": json_path} if exc.kept else {"json": json_path}
        meta["write_error"] = f"{csv_path}: {exc.strerror}"
        meta["rows_written"] = exc.rows
    meta["files"] = {k: str(v) for k, v in files.items()}
    text = (json.dumps(jsonable(meta), indent=2) + "\n").encode("utf-8")
    try:
        atomic_write(json_path, lambda f: f.write(text))
        json_ok = True
    except OSError as exc:
        json_ok = False
        json_error = exc.strerror
        files.pop("json")
    if failure is None and json_ok:
        return files
    n = len(result.data)
    if failure is not None:
        kept = (f"the first {failure.rows} of {n} rows in {failure.kept}" if failure.kept
                else f"none of the {n} rows")
        what = f"cannot write {csv_path}: {failure.strerror}; kept {kept}"
        what += f", the metadata in {json_path}" if json_ok else f"; the metadata not either ({json_error})"
    else:
        what = f"cannot write {json_path}: {json_error}; kept all {n} rows in {csv_path}"
    err = OutputError(what)
    err.files = files
    raise err
