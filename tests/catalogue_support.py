"""Helpers of the bad-input catalogue (docs/reliability.md): run the CLI and
check every promise a refusal makes."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root``: (size, mtime_ns), to see what a command wrote."""
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            try:
                st = p.lstat()
            except OSError:
                continue
            out[str(p)] = (st.st_size, st.st_mtime_ns)
    return out


def written(before: dict, after: dict) -> list[str]:
    return sorted(p for p, v in after.items() if before.get(p) != v)


def ssp_leftovers() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("slfm_ssp_*")}


def refused(capsys, root: Path, *argv, code: int = 2, names=(), allowed: Path | None = None,
            absent=()) -> str:
    """Run ``slfm *argv`` in-process and check a refusal: exit ``code``, one line
    on stderr naming each of ``names``, no traceback, nothing written under
    ``root`` outside ``allowed``, none of ``absent`` in the message.  The line."""
    from orchestrator.cli import main

    before, leftovers = tree(root), ssp_leftovers()
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    check_refusal(rc, err, code, names, absent)
    new = written(before, tree(root))
    stray = [p for p in new if allowed is None or not Path(p).is_relative_to(allowed)]
    assert not stray, f"written outside the output directory: {stray}"
    assert ssp_leftovers() <= leftovers, "an unpacked archive was left behind"
    return err.strip()


def check_refusal(rc: int, err: str, code: int, names=(), absent=()) -> None:
    lines = err.strip().splitlines()
    assert rc == code, f"exit {rc}, wanted {code}: {err}"
    assert "Traceback" not in err, err
    assert len(lines) == 1, f"{len(lines)} lines: {err}"
    for piece in names:
        assert str(piece) in lines[0], f"{piece!r} not in {lines[0]!r}"
    for piece in absent:
        assert str(piece) not in lines[0], f"{piece!r} shown in {lines[0]!r}"


def slfm(*args, cwd=ROOT, env=None, preexec_fn=None, timeout=300):
    """``slfm`` in a subprocess (for an exit code under ulimit, a fast exit, a signal)."""
    e = dict(os.environ, **(env or {}))
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=timeout, preexec_fn=preexec_fn)
