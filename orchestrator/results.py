"""Results of a run: a NumPy structured array, a CSV and a JSON metadata file.

CSV: ``time`` first, then one column per ``component.variable`` (the FMI
cross-check style), numbers in their shortest round-trip form, so reading it
back gives the recorded float64 values bit for bit.
"""
from __future__ import annotations

import json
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


def write_csv(path: Path, data: np.ndarray) -> None:
    names = data.dtype.names
    plain = data.view(np.float64).reshape(len(data), len(names)) if len(data) else np.empty((0, len(names)))
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(names) + "\n")
        f.writelines(",".join(map(repr, row)) + "\n" for row in plain.tolist())


def read_csv(path: Path) -> np.ndarray:
    """The structured array back from a CSV written by :func:`write_csv`."""
    with open(path, encoding="utf-8") as f:
        names = f.readline().strip().split(",")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return structured(rows[:, 0], names[1:], rows[:, 1:]) if rows.size else structured(
        np.empty(0), names[1:], np.empty((0, len(names) - 1)))


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else repr(v)   # JSON has no NaN/inf
    return x


def write(out_dir: Path, stem: str, result: Result) -> dict[str, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    write_csv(csv_path, result.data)
    files = {"csv": csv_path, "json": json_path}
    meta = dict(result.meta)
    meta["files"] = {k: str(v) for k, v in files.items()}
    json_path.write_text(json.dumps(_jsonable(meta), indent=2) + "\n", encoding="utf-8")
    return files
