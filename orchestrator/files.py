"""Every file the master reads or writes goes through here (docs/reliability.md).

Input: :func:`read_text` / :func:`read_bytes` turn every way a file can fail
to be read (missing, a directory, unreadable, too big, not UTF-8) into one
:class:`ScenarioError` naming the file and, where there is one, the key that
pointed at it.  Nothing else in the master opens an input file itself.

Output: :func:`check_output_dir` and :func:`check_output_file` run before any
FMU steps, so a run never computes for minutes and then finds it cannot
write; :func:`atomic_write` writes to ``<name>.part`` and renames, so a
reader never sees a half-written file under the final name.  A write that
fails anyway (a full disk, ``ulimit -f``) raises :class:`OutputError`.
"""
from __future__ import annotations

import os
from pathlib import Path

from .limits import hint, limit
from .scenario import _NOVALUE, ScenarioError


class OutputError(Exception):
    """A result could not be written; the message says what was kept and where."""


def file_version(path) -> tuple[str, int, int]:
    """The key under which the master keeps what it made of a file (an FMU's
    interface, its unzipped directory, an unpacked archive): the resolved path,
    modification time and size, so a rebuilt or replaced file is a new file."""
    path = Path(path).resolve()
    st = path.stat()
    return str(path), st.st_mtime_ns, st.st_size


def _culprit(path: Path, where, key, value):
    """(``fail(problem)``, the file as a problem shows it): the error names who pointed at
    the file (a scenario and its key), or the file itself."""
    shown = "" if where is None or where == path else f" ({path})"

    def fail(problem: str) -> ScenarioError:
        return ScenarioError(path if where is None else where, key, value, problem)

    return fail, shown


def read_bytes(path, what: str, *, where=None, key: str | None = None, value=_NOVALUE) -> bytes:
    """The file's bytes; ``what`` names it in errors ("scenario file", "CSV file").

    ``where``/``key``/``value`` say who pointed at the file (a scenario and its
    key); by default the error names the file itself."""
    path = Path(path)
    fail, shown = _culprit(path, where, key, value)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise fail(f"{what} not found{shown}") from None
    except OSError as exc:
        raise fail(f"cannot read the {what}{shown}: {exc.strerror}") from None
    if path.is_dir():
        raise fail(f"the {what} is a directory{shown}")
    bound = limit("input_mb") * 2**20
    if st.st_size > bound:
        raise fail(f"the {what}{shown} has {st.st_size} bytes, too many; {hint('input_mb')}")
    try:
        with open(path, "rb") as f:
            data = f.read(bound + 1)
    except OSError as exc:
        raise fail(f"cannot read the {what}{shown}: {exc.strerror}") from None
    if len(data) > bound:   # grew since the stat, or a device
        raise fail(f"the {what}{shown} is too large; {hint('input_mb')}")
    return data


def decode(data: bytes, path, what: str, *, where=None, key: str | None = None, value=_NOVALUE) -> str:
    """UTF-8 text without NUL characters; a bad byte is reported with its line."""
    fail, shown = _culprit(Path(path), where, key, value)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise fail(f"the {what}{shown} is not UTF-8 text (byte 0x{data[exc.start]:02x} on line {line})") from None
    if "\x00" in text:
        line = text.count("\n", 0, text.index("\x00")) + 1
        raise fail(f"the {what}{shown} holds a NUL character (line {line})")
    return text


def read_text(path, what: str, *, where=None, key: str | None = None, value=_NOVALUE) -> str:
    return decode(read_bytes(path, what, where=where, key=key, value=value), path, what,
                  where=where, key=key, value=value)


# -- output --------------------------------------------------------------------------
def check_output_dir(path, flag: str, shown=None) -> Path:
    """``path`` is a directory we can create or write into, else a ScenarioError
    naming ``flag`` (``--out``) and ``shown`` (default: the path); nothing is
    created here."""
    path = Path(path)
    shown = str(path) if shown is None else str(shown)
    p = path
    while True:
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                what = "the output directory" if p == path else f"a parent of the output directory ({p})"
                raise ScenarioError(flag, None, shown, f"{what} is a file, not a directory")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ScenarioError(flag, None, shown, f"cannot write into {p} (permission denied)")
            return path
        if p.parent == p:
            return path
        p = p.parent


def check_output_file(path, flag: str) -> Path:
    """A file we may create or replace: its directory passes :func:`check_output_dir`."""
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(flag, None, str(path), "is a directory; give a file name")
    check_output_dir(path.parent, flag, shown=path)
    return path


def part_name(path: Path) -> Path:
    return path.with_name(path.name + ".part")


def atomic_write(path, write) -> Path:
    """``write(f)`` into ``<path>.part`` (binary file), fsync, rename to ``path``.
    On an OSError the part file is removed and the error goes up."""
    path = Path(path)
    tmp = part_name(path)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    return path
