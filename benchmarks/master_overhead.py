"""Master overhead per communication step, for a chain of trivial FMUs.

    .venv/bin/python benchmarks/master_overhead.py [--n 5] [--steps 20000] [--repeat 5]

Prints microseconds per communication step for

- raw:    the same FMUs driven by a bare loop of ctypes fmi2SetReal + fmi2DoStep
          + fmi2GetReal per FMU (preallocated arrays, no value moves, no
          checks): the time spent inside the FMUs and the FFI, the baseline;
- master: ``run_scenario`` on the chain, stepping phase only (value moves,
          status and NaN checks, recording every output at every step), on the FMI
          path (``SLFM_DIRECT_CALLS=0``) as raw is, and on the master's direct path to
          our Python FMUs (orchestrator/direct_calls.py: no FMI crossing);
- direct: the same Python block classes called directly, without FMI;

and the master's own overhead (master - raw) as a share of raw.  Each number
is the best of ``--repeat`` runs (a shared machine is noisy; the minimum is
the least disturbed).
"""
from __future__ import annotations

import argparse
import ctypes
import os
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from components.fmi.build import build_all
from components.testing import CATALOG as TEST_CATALOG
from orchestrator.api import run_scenario
from orchestrator.interface import read_fmu
from orchestrator.slave import Extracted, Slave


def chain_scenario(dest: Path, gain_fmu: Path, n: int, steps: int, ordering: str) -> Path:
    lines = ["[experiment]", f"stop = {steps * 1e-3!r}", "step = 1e-3", f'ordering = "{ordering}"', ""]
    for i in range(n):
        lines += [f"[components.g{i}]", f'fmu = "{gain_fmu}"', "parameters = { k = 1.0 }", ""]
    # a time-varying source, so that g0 too gets its fmi2SetReal every step, as in the raw loop
    lines += ["[sources]", '"g0.u" = { type = "step", time = 1e9, before = 1.0, after = 2.0 }', ""]
    for i in range(1, n):
        lines += ["[[connections]]", f'from = "g{i - 1}.y"', f'to = "g{i}.u"', ""]
    lines += ["[record]", 'variables = ["*.*"]']
    p = dest / f"chain_{ordering}.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def raw_us(gain_fmu: Path, n: int, steps: int) -> float:
    info = read_fmu(gain_fmu)
    ex = Extracted()
    slaves = []
    try:
        for i in range(n):
            s = Slave(f"raw{i}", info, ex.get(gain_fmu))
            s.instantiate()
            s.setup(0.0, steps * 1e-3)
            s.enter_init()
            s.exit_init()
            slaves.append(s)
        ivr = (ctypes.c_uint * 1)(info.vars["u"].vr)
        ovr = (ctypes.c_uint * 1)(info.vars["y"].vr)
        plan = [(s.setReal, s.doStep, s.getReal, s.c, (ctypes.c_double * 1)(1.0), (ctypes.c_double * 1)())
                for s in slaves]
        h = 1e-3
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * h
            for sr, ds, gr, c, ib, ob in plan:
                sr(c, ivr, 1, ib)
                ds(c, t, h, 1)
                gr(c, ovr, 1, ob)
        return (time.perf_counter() - t0) / steps * 1e6
    finally:
        for s in slaves:
            s.close()
        ex.cleanup()


def direct_us(n: int, steps: int) -> float:
    from components.testing.blocks import Gain

    blocks = [Gain(instance_name=f"d{i}", resources=None) for i in range(n)]
    for b in blocks:
        b.k = 1.0
        b.enter_initialization_mode()  # the base enforces FMI's call sequence
        b.exit_initialization_mode()
    h = 1e-3
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * h
        u = 1.0
        for b in blocks:
            b.u = u
            b.do_step(t, h)
            u = b.y
    return (time.perf_counter() - t0) / steps * 1e6


def _master(scenario: Path, direct: str) -> float:
    """``run_scenario``'s stepping cost per step, with the master's direct path on ("1") or off."""
    with mock.patch.dict(os.environ, {"SLFM_DIRECT_CALLS": direct}):
        return run_scenario(scenario).meta["metrics"]["us_per_step"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=5, help="number of Gain FMUs in the chain")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="slfm_bench_") as td:
        d = Path(td)
        gain = build_all(d, ["Gain"], catalog=TEST_CATALOG)[0]
        gs = chain_scenario(d, gain, args.n, args.steps, "gauss-seidel")
        jac = chain_scenario(d, gain, args.n, args.steps, "jacobi")
        runs = {"raw": lambda: raw_us(gain, args.n, args.steps),
                "master gauss-seidel": lambda: _master(gs, "0"),
                "master jacobi": lambda: _master(jac, "0"),
                "master g-s, direct path": lambda: _master(gs, "1"),
                "direct": lambda: direct_us(args.n, args.steps)}
        # interleaved, so that a change in the machine's load hits every variant alike
        res = {label: float("inf") for label in runs}
        for _ in range(args.repeat):
            for label, fn in runs.items():
                res[label] = min(res[label], fn())
    raw = res["raw"]
    print(f"chain of {args.n} Gain FMUs, {args.steps} steps, best of {args.repeat}")
    print(f"  raw ctypes set+doStep+get  {raw:8.2f} us/step  ({raw / args.n:.2f} us per FMU)")
    for label in ("master gauss-seidel", "master jacobi"):
        m = res[label]
        print(f"  {label:<26} {m:8.2f} us/step  master's own overhead {m - raw:6.2f} us/step "
              f"= {100 * (m - raw) / raw:5.1f} % of raw")
    print(f"  {'master g-s, direct path':<26} {res['master g-s, direct path']:8.2f} us/step  "
          "(the master calling the Python blocks itself, no FMI crossing)")
    print(f"  direct Python calls        {res['direct']:8.2f} us/step  "
          f"(FMI master / direct = {res['master gauss-seidel'] / res['direct']:.1f}x)")


if __name__ == "__main__":
    main()
