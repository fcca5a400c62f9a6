"""Instructions per communication step of the plant's and the observer's FMU facades (callgrind).

    .venv/bin/python benchmarks/block_instructions_plant_obs.py [--steps 6000] [--block plant obs] [--keep DIR]

Timings on this shared 2-core machine scatter by tens of percent; instruction counts do
not. So, for each block: the inputs it was given in the first ``--steps`` steps of the
all-Python paper_soft are recorded once (a normal run), replayed on the facade alone
(set_real + do_step + get_real, the calls the loader makes, in Python) with a check that
it gives the recorded outputs bit for bit, then replayed again under valgrind's callgrind
with collection switched on only around the replay loop (callgrind's client requests, in
a two-line C function compiled here), ``OPENBLAS_NUM_THREADS=1`` (no BLAS worker thread)
and ``PYTHONHASHSEED=0``. The printed figure is the instructions (Ir) of the loop divided
by the steps; the same tree gives the same count within 0.1 %. Under valgrind OpenBLAS
picks other kernels (valgrind has no AVX-512), so the check is made outside it.
"""
from __future__ import annotations

import argparse
import copy
import ctypes
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

H = 1e-3
BLOCKS = {"plant": ("components.plant.fmu", "FlexibleLinkPlant"),
          "obs": ("components.observer.fmu", "ForceObserver")}
# collection on around the loop only, by callgrind's client requests (a no-op outside valgrind)
_REGION_C = """#include <valgrind/callgrind.h>
void slfm_cg_region(void (*f)(void)) { CALLGRIND_TOGGLE_COLLECT; f(); CALLGRIND_TOGGLE_COLLECT; }
"""


def record(steps: int, path: Path) -> None:
    """The inputs, parameters and outputs of the plant and the observer in paper_soft's first steps."""
    from fmpy import read_model_description

    from orchestrator.api import run_scenario
    from orchestrator.scenario import Record
    from orchestrator.scenario_file import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "paper_soft.toml")
    sc = copy.deepcopy(sc)
    sc.experiment.stop = sc.experiment.start + steps * sc.experiment.step
    sc.experiment.n_steps = steps
    pats, arrays = [], {}
    for name in BLOCKS:
        md = read_model_description(str(sc.components[name].fmu))
        pats += [(name, v.name) for v in md.modelVariables if v.causality in ("input", "output")]
    sc.record = Record(pats, 1, "record")
    result = run_scenario(sc)
    sourced = {src.target for src in sc.sources}
    if result.status != "ok":
        raise SystemExit(f"block_instructions.py: the recording run failed: {result.error}")
    for name in BLOCKS:
        comp = result.meta["components"][name]
        md = read_model_description(comp["fmu"])
        ins = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        arrays[f"{name}.in_vr"] = np.array([v.valueReference for v in ins])
        # a connected input holds, for the step from t_k, the value recorded at t_k+1 (the
        # blocks before it in the order have stepped); a source's is its value at t_k
        cols = [np.asarray(result.data[f"{name}.{v.name}"], dtype=float) for v in ins]
        arrays[f"{name}.init"] = np.array([c[0] for c in cols])
        arrays[f"{name}.in"] = np.array([c[:-1] if (name, v.name) in sourced else c[1:]
                                         for c, v in zip(cols, ins)]).T
        arrays[f"{name}.out_vr"] = np.array([v.valueReference for v in outs])
        arrays[f"{name}.out"] = np.array([result.data[f"{name}.{v.name}"] for v in outs], dtype=float).T
        params = dict(comp["parameters_set"])
        arrays[f"{name}.param_names"] = np.array(list(params), dtype=str)
        arrays[f"{name}.param_values"] = np.array(list(params.values()), dtype=float)
    np.savez(path, **arrays)


def _facade(block: str, data):
    import importlib

    module, cls = BLOCKS[block]
    slave = getattr(importlib.import_module(module), cls)(instance_name=block, resources=tempfile.mkdtemp())
    for name, value in zip(data[f"{block}.param_names"], data[f"{block}.param_values"]):
        kind = slave._spec[str(name)].type
        setattr(slave, str(name), kind(value))
    vrs = [int(v) for v in data[f"{block}.in_vr"]]
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.set_real(vrs, data[f"{block}.init"].tolist())
    slave.exit_initialization_mode()
    return slave, vrs


def replay(block: str, path: Path, region, check: bool) -> int:
    """Steps ``block`` on the recorded inputs inside ``region``; ``check``: that it gave the recorded
    outputs (not under valgrind, where OpenBLAS picks another kernel: valgrind has no AVX-512)."""
    data = np.load(path)
    slave, in_vr = _facade(block, data)
    out_vr = [int(v) for v in data[f"{block}.out_vr"]]
    rows = data[f"{block}.in"].tolist()
    steps = len(rows)
    got = []

    def loop():
        set_real, do_step, get_real, append = slave.set_real, slave.do_step, slave.get_real, got.append
        for k, row in enumerate(rows):
            set_real(in_vr, row)
            do_step(k * H, H)
            append(get_real(out_vr))

    region(loop)
    if check and not np.array_equal(np.array(got), data[f"{block}.out"][1:]):
        raise SystemExit(f"block_instructions.py: {block}: the replay's outputs differ from the recorded run's")
    return steps


def _region_library(tmp: Path):
    src, lib = tmp / "region.c", tmp / "region.so"
    src.write_text(_REGION_C)
    subprocess.run(["cc", "-O1", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    f = ctypes.CDLL(str(lib)).slfm_cg_region
    proto = ctypes.CFUNCTYPE(None)

    def region(fn):
        f(proto(fn))
    return region


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--block", nargs="+", choices=sorted(BLOCKS), default=sorted(BLOCKS, reverse=True))
    ap.add_argument("--keep", metavar="DIR", help="keep the recorded inputs (reused when there) and callgrind's "
                    "output files in DIR")
    ap.add_argument("--replay", help=argparse.SUPPRESS)   # internal: the run under valgrind
    ap.add_argument("--data", help=argparse.SUPPRESS)
    ap.add_argument("--check", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--lib", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.replay:
        tmp = Path(a.lib)
        replay(a.replay, Path(a.data), _region_library(tmp), check=a.check)
        return 0
    for tool, package in (("valgrind", "valgrind"), ("cc", "gcc")):
        if shutil.which(tool) is None:
            print(f"block_instructions.py: {tool} is not installed (Debian package {package})", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(a.keep or d)
        tmp.mkdir(parents=True, exist_ok=True)
        data = tmp / f"inputs-{a.steps}.npz"
        if not (a.keep and data.exists()):
            record(a.steps, data)
        for block in a.block:
            out = tmp / f"callgrind.{block}"
            replay_cmd = [sys.executable, __file__, "--replay", block, "--data", str(data), "--lib", str(tmp)]
            subprocess.run([*replay_cmd, "--check"], check=True)
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONHASHSEED="0")
            subprocess.run(["valgrind", "--tool=callgrind", "--collect-atstart=no",
                            f"--callgrind-out-file={out}", *replay_cmd], check=True, env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            totals = re.search(r"^totals:\s+(\d+)", out.read_text(), re.M)
            print(f"{block}: {int(totals.group(1)) / a.steps:,.0f} Ir per step ({a.steps} steps replayed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
