"""What a sweep worker pays per run to get its five FMUs ready, three ways.

    python benchmarks/sweep_reuse.py [--runs N] [--repeat R]

Each way runs paper_soft cut to one 1 ms step, N times in one process (so
the set-up dominates), after one warm-up run that pays the process's
first-time costs (loading the libraries, the FMUs' Python imports):

1. fresh:          a new instance per run, freed after it (``slfm run``);
2. reset:          instances kept; fmi2Terminate + fmi2Reset between runs;
3. reinstantiate:  instances' libraries kept; fmi2FreeInstance + fmi2Instantiate.

It also checks that a full 14 s run on recycled instances is bit-identical
to one on fresh instances, for both ways of recycling.  The best of R repeats
of the per-run time is printed (the machine is shared).
"""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from orchestrator.api import load_scenario, run_scenario  # noqa: E402
from orchestrator.slave_pool import ReusedSlaves  # noqa: E402


def per_run(sc, pool, n: int) -> float:
    run_scenario(sc, slaves_from=pool)   # warm-up
    t0 = time.perf_counter()
    for _ in range(n):
        r = run_scenario(sc, slaves_from=pool)
        assert r.status == "ok", r.error
    return (time.perf_counter() - t0) / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    full = load_scenario(ROOT / "scenarios" / "paper_soft.toml")
    one = copy.deepcopy(full)
    one.experiment.stop, one.experiment.n_steps = one.experiment.start + one.experiment.step, 1
    ways = {"fresh": lambda: None, "reset": lambda: ReusedSlaves("reset"),
            "reinstantiate": lambda: ReusedSlaves("reinstantiate")}
    best = {}
    for _ in range(args.repeat):
        for name, make in ways.items():
            t = per_run(one, make(), args.runs)
            best[name] = min(best.get(name, float("inf")), t)
    print(f"paper_soft cut to 1 step, {args.runs} runs per way, best of {args.repeat}:")
    for name, t in best.items():
        print(f"  {name:14s} {t * 1e3:7.2f} ms per run")
    ref = run_scenario(full)
    for how in ("reset", "reinstantiate"):
        pool = ReusedSlaves(how)
        run_scenario(full, param={"ttarc.Gamma": 0.3, "plant.m_p": 0.02}, slaves_from=pool)  # dirty the instances
        r = run_scenario(full, slaves_from=pool)
        same = all(np.array_equal(r.data[c], ref.data[c]) for c in ref.data.dtype.names)
        print(f"  {how}: 14 s run on recycled instances bit-identical to fresh ones: {same} "
              f"({pool.created} instances created, {pool.reused} reused)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
