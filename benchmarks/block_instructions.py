"""Instructions per communication step of one Python block, counted by callgrind.

Timings on this shared 2-core machine scatter by tens of percent; an instruction
count does not.  The block's inputs in the all-Python paper_soft run are recorded
once (tests/native_support.py's ``recorded_inputs``, the rows its master set), and
then replayed on the block's FMU facade alone, in Python, as our loader calls it:
``set_real`` of every input, ``do_step``, ``get_real`` of the outputs the scenario
reads.  The replay runs under ``valgrind --tool=callgrind`` with instrumentation
switched on by a client request only around the replayed steps (after a warm-up),
so the imports and the set-up count nothing.  Each replay also prints the sha256 of
every output of every step: a change that keeps the results keeps that hash.

    .venv/bin/python benchmarks/block_instructions.py [--steps N] [--blocks ttarc,imp,traj] [--inputs DIR]

``--inputs DIR`` keeps the recorded inputs there (DIR/<block>.npz) and reuses them:
the results do not change with a change that keeps them bit for bit, and a recording
runs paper_soft (and rebuilds the FMUs when a source is newer).

Needs valgrind (with its callgrind.h) and a C compiler; ``OPENBLAS_NUM_THREADS=1``
and ``PYTHONHASHSEED=0`` are set for the replay so that the counts repeat.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
WARM_UP = 200

# component of paper_soft -> (facade, outputs its master reads each step: connected or recorded)
BLOCKS = {
    "ttarc": ("components.ttarc.fmu:TTARC", ("u", "e_r", "y_G", "u_fast")),
    "imp": ("components.impedance.fmu:Impedance", ("y_r", "dy_r", "ddy_r")),
    "traj": ("components.trajectory.fmu:Trajectory", ("y_d", "dy_d", "ddy_d")),
}

# valgrind's client requests, one C function each, for ctypes to call
_TOGGLE_C = r"""
#include <valgrind/callgrind.h>
void count_on(void) { CALLGRIND_START_INSTRUMENTATION; CALLGRIND_TOGGLE_COLLECT; }
void count_off(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_STOP_INSTRUMENTATION; }
"""


def record(block: str, path: Path) -> None:
    """The block's parameters and per-step inputs in paper_soft, as a data-only .npz."""
    sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
    from native_support import recorded_inputs

    rec = recorded_inputs("paper_soft", block)
    names = sorted(rec.inputs)
    params = sorted(rec.params.items())
    np.savez(path, names=np.array(names), inputs=np.column_stack([rec.inputs[n] for n in names])
             if names else np.zeros((rec.steps + 1, 0)),
             param_names=np.array([k for k, _ in params]), param_values=np.array([float(v) for _, v in params]))


def replay(block: str, path: Path, steps: int, toggle: Path | None) -> None:
    """Replay ``steps`` recorded steps on the facade; print the outputs' hash."""
    import ctypes
    import importlib

    sys.path.insert(0, str(ROOT))
    mod, cls = BLOCKS[block][0].split(":")
    facade = getattr(importlib.import_module(mod), cls)
    data = np.load(path)
    names, inputs = data["names"].tolist(), data["inputs"]
    if len(inputs) < WARM_UP + steps + 1:
        raise SystemExit(f"{path}: {len(inputs) - 1} recorded steps, fewer than {WARM_UP + steps}")
    f = facade(instance_name="count", resources=None)
    vr = {v.name: v.value_reference for v in f.vars.values()}
    for k, v in zip(data["param_names"].tolist(), data["param_values"].tolist()):
        spec = f._spec[k]
        setattr(f, k, spec.type(v))
    in_vr = [vr[n] for n in names]
    out_vr = [vr[n] for n in BLOCKS[block][1]]
    rows = inputs.tolist()
    f.setup_experiment(0.0)
    f.enter_initialization_mode()
    f.set_real(in_vr, rows[0])
    f.exit_initialization_mode()
    got = [f.get_real(out_vr)]
    lib = ctypes.CDLL(str(toggle)) if toggle else None
    set_real, do_step, get_real = f.set_real, f.do_step, f.get_real
    for k in range(WARM_UP):
        set_real(in_vr, rows[k + 1])
        do_step(k * H, H)
        got.append(get_real(out_vr))
    if lib:
        lib.count_on()
    for k in range(WARM_UP, WARM_UP + steps):
        set_real(in_vr, rows[k + 1])
        do_step(k * H, H)
        got.append(get_real(out_vr))
    if lib:
        lib.count_off()
    assert not f.failed
    print("outputs sha256", hashlib.sha256(np.array(got, dtype=float).tobytes()).hexdigest()[:16])


def _toggle_library(d: Path) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None or shutil.which("valgrind") is None:
        raise SystemExit("block_instructions: needs valgrind and a C compiler")
    src, so = d / "toggle.c", d / "toggle.so"
    src.write_text(_TOGGLE_C)
    subprocess.run([cc, "-shared", "-fPIC", "-O1", str(src), "-o", str(so)], check=True)
    return so


def count(block: str, data: Path, steps: int, d: Path, toggle: Path) -> tuple[float, str]:
    out = d / f"callgrind.{block}.out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    r = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
                        f"--callgrind-out-file={out}", sys.executable, __file__, "--replay", block,
                        "--data", str(data), "--steps", str(steps), "--toggle", str(toggle)],
                       capture_output=True, text=True, env=env, check=False)
    if r.returncode != 0:
        raise SystemExit(f"replay of {block} failed:\n{r.stdout}\n{r.stderr}")
    total = next(int(m.group(1)) for line in out.read_text().splitlines()
                 if (m := re.match(r"totals: (\d+)", line)))
    sha = next(line.split()[-1] for line in r.stdout.splitlines() if line.startswith("outputs sha256"))
    return total / steps, sha


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--blocks", default=",".join(BLOCKS))
    ap.add_argument("--inputs", type=Path, help="keep and reuse the recorded inputs in this directory")
    ap.add_argument("--replay", choices=list(BLOCKS), help=argparse.SUPPRESS)
    ap.add_argument("--data", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--toggle", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.replay:
        return replay(a.replay, a.data, a.steps, a.toggle)
    blocks = a.blocks.split(",")
    for b in blocks:
        if b not in BLOCKS:
            raise SystemExit(f"--blocks: {b!r} is not one of {', '.join(BLOCKS)}")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        toggle = _toggle_library(d)
        for b in blocks:
            data = (a.inputs or d) / f"{b}.npz"
            if a.inputs is None or not data.is_file():
                data.parent.mkdir(parents=True, exist_ok=True)
                record(b, data)
            ir, sha = count(b, data, a.steps, d, toggle)
            print(f"{b}: {ir:,.0f} Ir per step ({a.steps} steps after {WARM_UP}), outputs sha256 {sha}")


if __name__ == "__main__":
    main()
