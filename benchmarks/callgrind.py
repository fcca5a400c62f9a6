"""What the instruction-counting benchmarks share (block_instructions.py, loop_instructions.py):
the tools they need, callgrind's client requests as a small library for ctypes to call, the
command and environment a counted run gets, and the count read back from callgrind's file.

Instruction counts do not depend on the machine's load, unlike any timing on a shared
machine.  ``OPENBLAS_NUM_THREADS=1`` (an idle BLAS worker thread counts nothing) and
``PYTHONHASHSEED=0`` make them repeat."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

# callgrind's client requests: count_on/count_off switch instrumentation and collection on
# and off together, so that only the code between them is counted
TOGGLE_C = r"""
#include <valgrind/callgrind.h>
void count_on(void) { CALLGRIND_START_INSTRUMENTATION; CALLGRIND_TOGGLE_COLLECT; }
void count_off(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_STOP_INSTRUMENTATION; }
"""

ENV = {"OPENBLAS_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}


def missing_tool() -> str | None:
    """What is missing to count, in one line, or None."""
    if shutil.which("valgrind") is None:
        return "valgrind is not installed (Debian: apt-get install valgrind)"
    if shutil.which("cc") is None:
        return "no C compiler: cc is not installed (Debian: apt-get install gcc)"
    return None


def toggle_library(d: Path) -> Path | str:
    """The client requests compiled into ``d`` (the library's path), or why not in one line."""
    src, so = d / "toggle.c", d / "toggle.so"
    src.write_text(TOGGLE_C)
    r = subprocess.run(["cc", "-shared", "-fPIC", "-O1", str(src), "-o", str(so)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        first = (r.stderr.strip().splitlines() or ["no message"])[0]
        return (f"cannot compile callgrind's client requests ({first}): valgrind's callgrind.h is missing? "
                "(Debian: apt-get install valgrind)")
    return so


def command(out: Path) -> list[str]:
    """The valgrind prefix of a counted run: nothing counted until ``count_on``; the counts in ``out``."""
    return ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
            f"--callgrind-out-file={out}"]


def environment(extra: dict | None = None) -> dict:
    """This process's environment with ENV (and ``extra``) for a counted run."""
    return {**os.environ, **ENV, **(extra or {})}


def total(out: Path) -> int:
    """The instructions (Ir) callgrind collected, from its output file: its ``totals`` line
    (the ``summary`` line in the header is 0 when instrumentation starts switched off)."""
    return int(re.search(r"^totals:\s+(\d+)", out.read_text(), re.M).group(1))
