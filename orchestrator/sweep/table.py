"""The sweep's results table: one CSV row per run, written as each run ends.

Rows are appended (and flushed to disk) in the order runs finish, so a sweep
that is killed keeps every row it had; at the end the file is rewritten
sorted by run index (to a temporary file, then renamed), so the same sweep
gives the same file whatever the executor and the order runs finished in.
Only ``wall_time_s`` (the last column) differs between two such files.

Numbers are written with ``repr`` (the shortest text that reads back to the
same float), a value the run did not produce as an empty cell.  A line cut
short by a kill (the last one, without its newline) is dropped on reading,
and that run is computed again.
"""
from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from ..scenario import ScenarioError

LEAD = ["run", "seed"]
TAIL = ["status", "error"]
LAST = ["wall_time_s"]


def cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)
    return str(v)


class Table:
    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        self.columns = list(columns)
        self._fh = None

    def read(self) -> dict[int, list[str]]:
        """Rows already in the file, by run index; checks the header."""
        if not self.path.exists():
            return {}
        from ..files import read_text

        text = read_text(self.path, "sweep table")
        if not text:
            return {}
        complete = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
        rows = list(csv.reader(io.StringIO(complete)))
        if not rows:
            return {}
        if rows[0] != self.columns:
            raise ScenarioError(self.path, "header", ",".join(rows[0][:6]) + ",...",
                                "written by a different sweep (its columns differ); "
                                "use another --out, or --fresh to start this one again")
        out = {}
        for line, r in enumerate(rows[1:], start=2):
            if len(r) != len(self.columns):
                raise ScenarioError(self.path, f"line {line}", ",".join(r[:3]) + ",...",
                                    f"has {len(r)} cells, the header {len(self.columns)}")
            try:
                out[int(r[0])] = r
            except ValueError:
                raise ScenarioError(self.path, f"line {line}", r[0], "the run index is not a whole number") from None
        return out

    def open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fresh = not self.path.exists() or self.path.stat().st_size == 0
        if not fresh:
            text = self.path.read_text(encoding="utf-8")
            if not text.endswith("\n"):     # a torn last line: cut it off before appending
                with open(self.path, "r+", encoding="utf-8") as fh:
                    fh.truncate(len(text[: text.rfind("\n") + 1].encode("utf-8")))
        self._fh = open(self.path, "a", encoding="utf-8", newline="")
        self._w = csv.writer(self._fh, lineterminator="\n")
        if fresh:
            self._w.writerow(self.columns)
            self._flush()

    def append(self, row: dict) -> None:
        try:
            self._w.writerow([cell(row.get(c)) for c in self.columns])
            self._flush()
        except OSError as exc:
            from ..files import OutputError

            raise OutputError(f"cannot append run {row.get('run')} to {self.path}: {exc.strerror}; the table "
                              "keeps every run written before it (run the same command again to resume)") from None

    def _flush(self) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def finalise(self) -> dict[int, list[str]]:
        """Rewrite sorted by run index, atomically; the rows, by run index."""
        self.close()
        rows = self.read()
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                w = csv.writer(fh, lineterminator="\n")
                w.writerow(self.columns)
                for i in sorted(rows):
                    w.writerow(rows[i])
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            from ..files import OutputError

            tmp.unlink(missing_ok=True)
            raise OutputError(f"cannot rewrite {self.path} sorted: {exc.strerror}; it keeps every run, "
                              "in the order they finished") from None
        return rows
