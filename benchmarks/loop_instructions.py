"""Instructions per communication step of the master's stepping loop (callgrind).

Runs a scenario (default paper_soft cut to 6 s, as docs/paper.md's passes counted) under
``valgrind --tool=callgrind`` once per variant, with collection switched on only inside
the master's stepping loop (``algorithm._step``) by callgrind's client request, and prints
the loop's instructions (Ir) per step.  Instruction counts do not depend on the machine's
load, unlike any timing on a shared machine.  Variants: the direct path to our Python FMUs
(orchestrator/direct_calls.py) and the FMI path (``SLFM_DIRECT_CALLS=0``).
``OPENBLAS_NUM_THREADS=1`` (idle BLAS threads count nothing) and ``PYTHONHASHSEED=0``.

    .venv/bin/python benchmarks/loop_instructions.py [scenario] [--stop 6.0]

Needs valgrind with its headers (Debian: valgrind) and a C compiler; says so otherwise.
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import callgrind  # noqa: E402
from paper_speed import shortened_copy  # noqa: E402

# run inside valgrind: the scenario cut to STOP, collection toggled around algorithm._step
CHILD = r"""
import json, ctypes, sys
sys.path.insert(0, sys.argv[1])
from orchestrator import algorithm
from orchestrator.api import run_scenario
lib = ctypes.CDLL(sys.argv[2])
original = algorithm._step
def counted(*args, **kwargs):
    lib.count_on()
    try:
        return original(*args, **kwargs)
    finally:
        lib.count_off()
algorithm._step = counted
r = run_scenario(sys.argv[3])
print(json.dumps({"status": r.status, "steps": r.meta["experiment"]["steps_done"]}))
"""


def count(scenario: Path, env: dict, lib: Path, td: Path) -> tuple[int, int]:
    """(instructions inside the loop, steps) for one variant."""
    out = td / f"callgrind.{len(list(td.iterdir()))}.out"
    cmd = [*callgrind.command(out), sys.executable, "-c", CHILD, str(ROOT), str(lib), str(scenario)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=callgrind.environment(env), check=True)
    steps = int(re.findall(r'"steps": (\d+)', p.stdout)[-1])
    return callgrind.total(out), steps


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "paper_soft.toml"))
    ap.add_argument("--stop", type=float, default=6.0, help="the scenario's stop time for the count (s)")
    args = ap.parse_args()
    if (missing := callgrind.missing_tool()) is not None:
        print(f"skipped: {missing}")
        return 0
    with tempfile.TemporaryDirectory(prefix="slfm_cg_") as td:
        td = Path(td)
        lib = callgrind.toggle_library(td)
        if isinstance(lib, str):
            print(f"skipped: {lib}")
            return 0
        work = td / "out"
        work.mkdir()
        short = shortened_copy(Path(args.scenario), td, args.stop)
        print(f"{Path(args.scenario).name} to {args.stop:g} s, callgrind, instructions of the stepping loop per step:")
        results = {}
        for label, env in (("FMI path (SLFM_DIRECT_CALLS=0)", {"SLFM_DIRECT_CALLS": "0"}),
                           ("direct path", {"SLFM_DIRECT_CALLS": "1"})):
            ir, steps = count(short, env, lib, work)
            results[label] = ir / steps
            print(f"  {label:32s} {ir / steps:12,.0f} Ir/step  ({ir:,} in {steps} steps)")
        a, b = results.values()
        print(f"  direct / FMI: {b / a:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
