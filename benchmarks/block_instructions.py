"""Instructions per communication step of a Python block's FMU facade, counted by callgrind.

Timings on this shared 2-core machine scatter by tens of percent; an instruction
count does not.  So the first ``--steps`` steps (after a warm-up) of the all-Python
paper_soft are run once with every input and output of every block recorded (a
normal run of our master), and each block's recorded inputs are then replayed on its
FMU facade alone, in Python, as our loader calls it: ``set_real`` of every input,
``do_step``, ``get_real`` of the outputs the master reads in paper_soft (connected or
recorded there).

Each block is replayed twice, each time in a fresh interpreter:

- outside valgrind, with a check that the replay gives the recorded outputs bit for
  bit (it fails, naming the block, if not).  The check cannot be made under valgrind:
  valgrind's CPU has no AVX-512, so OpenBLAS picks other kernels there, whose sums may
  round differently;
- under ``valgrind --tool=callgrind``, instrumentation switched on by a client request
  only around the counted steps (after the warm-up: the imports, the set-up and the
  first calls count nothing), ``OPENBLAS_NUM_THREADS=1`` (no BLAS worker thread) and
  ``PYTHONHASHSEED=0``.  The figure printed is that region's instructions (Ir) divided
  by the steps; the same tree gives the same count within 0.1 %.

Both replays print the sha256 of every output got at every step: outside valgrind it
is the recorded run's, and a change that keeps the results keeps it.

    .venv/bin/python benchmarks/block_instructions.py [--blocks plant,obs,ttarc,imp,traj] [--steps 6000] [--inputs DIR]

``--inputs DIR`` keeps the recording there (DIR/paper_soft-<200 + steps>.npz, data only) and
reuses it; a recording rebuilds the FMUs first when a source is newer.  Needs valgrind
(Debian: ``apt-get install valgrind``, which has callgrind.h) and a C compiler; exits 2
with one line naming what is missing.
"""
from __future__ import annotations

import argparse
import copy
import fnmatch
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # callgrind.py, also when loaded by path (tests)
import callgrind  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper_soft.toml"
WARM_UP = 200

# component of paper_soft -> its FMU facade
BLOCKS = {
    "plant": "components.plant.fmu:FlexibleLinkPlant",
    "obs": "components.observer.fmu:ForceObserver",
    "ttarc": "components.ttarc.fmu:TTARC",
    "imp": "components.impedance.fmu:Impedance",
    "traj": "components.trajectory.fmu:Trajectory",
}

def _driver(sc, comp: str, var: str) -> str:
    """What drives ``comp.var``: "source", or the output of a block stepped "before" or "after"
    it in a Gauss-Seidel round (orchestrator/algorithm.py's docstring).  An input driven
    "before" is given, for the step from t_k, the value recorded at t_k+1, any other the one
    at t_k; at t0 one driven "after" keeps its start value."""
    order = sc.experiment.order or list(sc.components)
    for c in sc.connections:
        if (comp, var) in c.dst:
            return "before" if order.index(c.src[0]) < order.index(comp) else "after"
    return "source"


def _read_outputs(sc, comp: str, outputs: list[str]) -> list[str]:
    """The outputs of ``comp`` the master reads in the scenario: connected or recorded."""
    connected = {c.src[1] for c in sc.connections if c.src[0] == comp}
    return [v for v in outputs if v in connected
            or any(c == comp and fnmatch.fnmatchcase(v, pat) for c, pat in sc.record.patterns)]


def record(steps: int, path: Path) -> None:
    """Every block's parameters, per-step inputs and read outputs in paper_soft's first ``steps``."""
    sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
    from conftest import fmu_file
    from fmpy import read_model_description

    from orchestrator.api import run_scenario
    from orchestrator.scenario import Record
    from orchestrator.scenario_file import load_scenario

    fmu_file("FlexibleLinkPlant")  # every FMU, built if stale
    sc = load_scenario(SCENARIO)
    if sc.experiment.ordering != "gauss-seidel":
        raise SystemExit(f"block_instructions.py: {SCENARIO.name}: ordering {sc.experiment.ordering!r}, "
                         "the replay knows only 'gauss-seidel'")
    rec = copy.deepcopy(sc)
    rec.experiment.stop = sc.experiment.start + steps * sc.experiment.step
    rec.experiment.n_steps = steps
    mds = {b: read_model_description(str(sc.components[b].fmu)) for b in BLOCKS}
    rec.record = Record([(b, v.name) for b, md in mds.items() for v in md.modelVariables
                         if v.causality in ("input", "output")], 1, "record")
    result = run_scenario(rec)
    if result.status != "ok":
        raise SystemExit(f"block_instructions.py: the recording run of {SCENARIO.name} failed: {result.error}")
    arrays = {}
    for b, md in mds.items():
        ins = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        outs = _read_outputs(sc, b, [v.name for v in md.modelVariables
                                     if v.causality == "output" and v.type == "Real"])
        cols = [np.asarray(result.data[f"{b}.{n}"], dtype=float) for n in ins]
        arrays[f"{b}.inputs"] = np.array(ins, dtype=str)
        drivers = [_driver(sc, b, n) for n in ins]
        arrays[f"{b}.init_inputs"] = np.array([n for n, w in zip(ins, drivers) if w != "after"], dtype=str)
        arrays[f"{b}.init"] = np.array([c[0] for c, w in zip(cols, drivers) if w != "after"])
        arrays[f"{b}.in"] = np.array([c[1:] if w == "before" else c[:-1]
                                      for c, w in zip(cols, drivers)]).reshape(len(ins), steps).T
        arrays[f"{b}.outputs"] = np.array(outs, dtype=str)
        arrays[f"{b}.out"] = np.array([result.data[f"{b}.{n}"] for n in outs], dtype=float).T
        params = dict(result.meta["components"][b]["parameters_set"])
        arrays[f"{b}.param_names"] = np.array(list(params), dtype=str)
        arrays[f"{b}.param_values"] = np.array(list(params.values()), dtype=float)
    np.savez(path, **arrays)


def replay(block: str, path: Path, steps: int, toggle: Path | None) -> None:
    """Replay the recorded steps on the facade, counting ``steps`` after the warm-up when
    ``toggle`` (the client requests' library) is given, else checking every output got."""
    import ctypes
    import importlib

    sys.path.insert(0, str(ROOT))
    data = np.load(path)
    mod, cls = BLOCKS[block].split(":")
    f = getattr(importlib.import_module(mod), cls)(instance_name=block, resources=tempfile.gettempdir())
    for k, v in zip(data[f"{block}.param_names"].tolist(), data[f"{block}.param_values"].tolist()):
        setattr(f, k, f._spec[k].type(v))
    vr = {v.name: v.value_reference for v in f.vars.values()}
    in_vr = [vr[n] for n in data[f"{block}.inputs"].tolist()]
    out_vr = [vr[n] for n in data[f"{block}.outputs"].tolist()]
    rows = data[f"{block}.in"].tolist()
    if len(rows) < WARM_UP + steps:
        raise SystemExit(f"block_instructions.py: {path}: {len(rows)} recorded steps, fewer than {WARM_UP + steps}")
    f.setup_experiment(0.0)
    f.enter_initialization_mode()
    f.set_real([vr[n] for n in data[f"{block}.init_inputs"].tolist()], data[f"{block}.init"].tolist())
    f.exit_initialization_mode()
    got = [f.get_real(out_vr)]
    lib = ctypes.CDLL(str(toggle)) if toggle else None
    set_real, do_step, get_real, append = f.set_real, f.do_step, f.get_real, got.append
    h = 1e-3
    for k in range(WARM_UP):
        set_real(in_vr, rows[k])
        do_step(k * h, h)
        append(get_real(out_vr))
    if lib:
        lib.count_on()
    for k in range(WARM_UP, WARM_UP + steps):
        set_real(in_vr, rows[k])
        do_step(k * h, h)
        append(get_real(out_vr))
    if lib:
        lib.count_off()
    if f.failed:
        raise SystemExit(f"block_instructions.py: {block}: the facade failed in the replay")
    got = np.array(got, dtype=float).reshape(len(got), len(out_vr))
    if not lib and not np.array_equal(got, data[f"{block}.out"][:len(got)]):
        raise SystemExit(f"block_instructions.py: {block}: the replay's outputs differ from the recorded run's "
                         "(FMUs older than components/? run make fmus, or drop the --inputs recording)")
    print("outputs sha256", hashlib.sha256(got.tobytes()).hexdigest()[:16])


def _exit(msg: str) -> None:
    print(f"block_instructions.py: {msg}", file=sys.stderr)


def _run(block: str, data: Path, steps: int, valgrind: list[str], toggle: Path | None) -> str:
    cmd = [*valgrind, sys.executable, __file__, "--replay", block, "--data", str(data), "--steps", str(steps)]
    r = subprocess.run([*cmd, *(["--toggle", str(toggle)] if toggle else [])],
                       capture_output=True, text=True, env=callgrind.environment(), check=False)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or [""])[-1]
        raise SystemExit(last if last.startswith("block_instructions.py:") else
                         f"block_instructions.py: the replay of {block} failed:\n{r.stdout}{r.stderr}")
    return next(line.split()[-1] for line in r.stdout.splitlines() if line.startswith("outputs sha256"))


def count(block: str, data: Path, steps: int, d: Path, toggle: Path) -> tuple[float, str, str]:
    """(Ir per counted step, outputs' hash outside valgrind, under valgrind)."""
    sha = _run(block, data, steps, [], None)
    out = d / f"callgrind.{block}.out"
    sha_vg = _run(block, data, steps, callgrind.command(out), toggle)
    return callgrind.total(out) / steps, sha, sha_vg


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--blocks", default=",".join(BLOCKS), help="comma-separated, of " + ",".join(BLOCKS))
    ap.add_argument("--steps", type=int, default=6000, help="steps counted, after %d uncounted" % WARM_UP)
    ap.add_argument("--inputs", type=Path, metavar="DIR", help="keep and reuse the recording in DIR")
    ap.add_argument("--replay", choices=list(BLOCKS), help=argparse.SUPPRESS)  # internal: one replay
    ap.add_argument("--data", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--toggle", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.replay:
        replay(a.replay, a.data, a.steps, a.toggle)
        return 0
    blocks = a.blocks.split(",")
    bad = [b for b in blocks if b not in BLOCKS]
    if bad or a.steps < 1:
        _exit(f"--blocks: {bad[0]!r} is not one of {','.join(BLOCKS)}" if bad else f"--steps: {a.steps} is not >= 1")
        return 2
    if a.inputs is not None and a.inputs.exists() and not a.inputs.is_dir():
        _exit(f"--inputs: {a.inputs} is not a directory")
        return 2
    if (missing := callgrind.missing_tool()) is not None:
        _exit(missing)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        toggle = callgrind.toggle_library(d)
        if isinstance(toggle, str):
            _exit(toggle)
            return 2
        data = (a.inputs or d) / f"{SCENARIO.stem}-{WARM_UP + a.steps}.npz"
        if a.inputs is None or not data.is_file():
            data.parent.mkdir(parents=True, exist_ok=True)
            record(WARM_UP + a.steps, data)
        for b in blocks:
            ir, sha, sha_vg = count(b, data, a.steps, d, toggle)
            same = "" if sha_vg == sha else f" (under valgrind {sha_vg})"
            print(f"{b}: {ir:,.0f} Ir per step ({a.steps} steps after {WARM_UP}), "
                  f"outputs as recorded, sha256 {sha}{same}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
