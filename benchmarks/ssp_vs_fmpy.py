"""Our master against fmpy's SSP master (``fmpy.ssp.simulation.simulate_ssp``)
on the same exported system (default scenarios/paper_soft.toml).

Prints
  - wall times: our master (Gauss-Seidel and Jacobi, from the .ssp) and
    simulate_ssp, each the whole call (FMU loading included), best of N;
  - per variable, the largest difference between simulate_ssp and our Jacobi
    run, for fmpy as it is and with its two own behaviours replaced one at a
    time (docs/orchestrator.md, "SSP"): the zeroed connectors at the first
    step, and the accumulated time ``t += h``.

fmpy's row i holds the values after its step i (labelled with the step's start
time), so it is compared with our row i + 1.

    .venv/bin/python benchmarks/ssp_vs_fmpy.py [scenario] [--runs N]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.api import run_scenario  # noqa: E402
from orchestrator.ssp import export_ssp, read_ssp  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))
from ssp_fmpy import fmpy_simulate  # noqa: E402  (the cross-check lives with the tests)


def differences(fmpy_data, ours) -> dict[str, tuple[float, int]]:
    """column -> (max |fmpy - ours|, first fmpy row with a difference > 1e-12, or -1)."""
    n = min(len(fmpy_data), len(ours) - 1)
    out = {}
    for name in fmpy_data.dtype.names[1:]:
        if name in ours.dtype.names:
            d = np.abs(fmpy_data[name][:n].astype(float) - ours[name][1:n + 1])
            out[name] = (float(d.max()), int(np.argmax(d > 1e-12)) if (d > 1e-12).any() else -1)
    return out


def best(fn, runs: int):
    times, value = [], None
    for _ in range(runs):
        t = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t)
    return min(times), value


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "paper_soft.toml"))
    ap.add_argument("--runs", type=int, default=1)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="slfm_ssp_bench_") as td:
        ssp = export_ssp(Path(args.scenario), Path(td) / (Path(args.scenario).stem + ".ssp"))
        sc = read_ssp(ssp)
        n = sc.experiment.n_steps

        def ours(ordering):
            s = read_ssp(ssp)
            s.experiment.ordering = ordering
            return run_scenario(s)

        t_gs, _ = best(lambda: ours("gauss-seidel"), args.runs)
        t_j, jac = best(lambda: ours("jacobi"), args.runs)
        t_f, (plain, _) = best(lambda: fmpy_simulate(ssp), args.runs)
        print(f"{sc.name}: {n} steps of {sc.experiment.step!r} s, {len(sc.components)} FMUs")
        print(f"  our master, gauss-seidel   {t_gs:7.2f} s  ({1e6 * t_gs / n:6.1f} us/step)")
        print(f"  our master, jacobi         {t_j:7.2f} s  ({1e6 * t_j / n:6.1f} us/step)")
        print(f"  fmpy simulate_ssp          {t_f:7.2f} s  ({1e6 * t_f / n:6.1f} us/step; {len(plain)} steps: "
              f"'while time < stop: time += h' takes one more)")
        variants = {"fmpy as is": plain,
                    "+ our initial exchange": fmpy_simulate(ssp, our_initialisation=True)[0],
                    "+ grid time": fmpy_simulate(ssp, grid_time=True)[0],
                    "+ both": fmpy_simulate(ssp, our_initialisation=True, grid_time=True)[0]}
        diffs = {k: differences(v, jac.data) for k, v in variants.items()}
        cols = list(diffs["fmpy as is"])
        print("\n  max |fmpy - ours (jacobi)| per variable (first differing fmpy row)")
        print("  " + "variable".ljust(20) + "".join(k.rjust(28) for k in variants))
        for c in cols:
            print("  " + c.ljust(20) + "".join(f"{diffs[k][c][0]:.3e} ({diffs[k][c][1]:>5d})".rjust(28) for k in variants))
    return 0


if __name__ == "__main__":
    sys.exit(main())
