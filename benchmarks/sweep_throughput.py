"""Sweep throughput: runs per minute with 1 and 2 local workers and on a 2-worker Dask cluster.

    python benchmarks/sweep_throughput.py [--runs N] [--repeat R] [--stop S]

The same N-run sweep of paper_soft (a grid over ttarc.Gamma, full 14 s runs
unless --stop cuts them) is run by each executor into a fresh directory.
Two figures per executor:

- loop: runs per minute from the first submission to the last row, the
  workers already started and warmed (their FMUs loaded): the steady rate a
  long study sees;
- end to end: the same N runs including starting and warming the workers.

The ceiling: the same runs in 1 and then 2 plain processes that share nothing
(no pool, no Dask; each runs its share of the N runs with fresh FMUs), which is
what this machine gives two independent Python processes.

Targets on the 2-core machine (issue 8): loop rate 2 workers / 1 worker >= 1.8,
Dask within 10 % of the local pool with the same number of workers.  The
best of R repeats is kept (the machine is shared); the tables of all
executors are checked to be identical apart from wall times.
"""
from __future__ import annotations

import argparse
import copy
import csv
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.sweep import load_design, run_sweep  # noqa: E402


def table(path: Path) -> list[list[str]]:
    return [r[:-1] for r in csv.reader(io.StringIO(path.read_text()))]


CHILD = """
import sys, copy
sys.path.insert(0, {root!r})
from orchestrator.api import load_scenario, run_scenario
sc = load_scenario({scenario!r})
if {stop!r} is not None:
    sc.experiment.stop = {stop!r}
    sc.experiment.n_steps = round(({stop!r} - sc.experiment.start) / sc.experiment.step)
run_scenario(sc)                                  # warm-up, as a sweep worker is warmed
sys.stdout.write("ready\\n"); sys.stdout.flush()
sys.stdin.readline()
for g in {gammas!r}:
    run_scenario(sc, param={{"ttarc.Gamma": g}})
"""


def ceiling(gammas: list[float], n_proc: int, stop) -> float:
    """Runs per minute of n_proc independent processes sharing the runs (timed after their warm-up)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    procs = []
    for k in range(n_proc):
        code = CHILD.format(root=str(ROOT), scenario=str(ROOT / "scenarios" / "paper_soft.toml"), stop=stop,
                            gammas=gammas[k::n_proc])
        procs.append(subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True, env=env))
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    t0 = time.perf_counter()
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    for p in procs:
        p.wait()
    return 60.0 * len(gammas) / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--stop", type=float, default=None, help="cut the runs to this many seconds")
    args = ap.parse_args()
    gammas = [round(0.3 + 0.4 * i / max(args.runs - 1, 1), 6) for i in range(args.runs)]
    values = ",".join(repr(g) for g in gammas)
    design, sc = load_design(ROOT / "scenarios" / "paper_soft.toml", grid=[f"ttarc.Gamma={values}"])
    if args.stop is not None:
        sc = copy.deepcopy(sc)
        sc.experiment.stop = args.stop
        sc.experiment.n_steps = round((args.stop - sc.experiment.start) / sc.experiment.step)
    ways = (("local, 1 worker", "local", 1), ("local, 2 workers", "local", 2), ("Dask LocalCluster, 2 workers", "dask", 2))
    best: dict[str, tuple[float, float]] = {}
    tables = {}
    ceil: dict[int, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            for n in (1, 2):
                ceil[n] = max(ceil.get(n, 0.0), ceiling(gammas, n, args.stop))
                print(f"  [{rep + 1}/{args.repeat}] ceiling, {n} independent process{'es' if n > 1 else ''}: "
                      f"{ceil[n]:.1f} runs/min", flush=True)
            for name, kind, n in ways:
                out = Path(tmp) / f"{kind}{n}_{rep}"
                res = run_sweep(design, sc, out, executor=kind, workers=n)
                assert res.n_computed == args.runs and res.n_failed == 0, (name, res.n_failed)
                loop = res.runs_per_minute
                e2e = 60.0 * res.n_computed / (res.wall_s + res.setup_s)
                old = best.get(name, (0.0, 0.0))
                best[name] = (max(old[0], loop), max(old[1], e2e))
                tables[name] = table(res.table)
                print(f"  [{rep + 1}/{args.repeat}] {name}: loop {loop:.1f} runs/min, end to end {e2e:.1f} runs/min "
                      f"(start-up {res.setup_s:.1f} s)", flush=True)
    print(f"\n{args.runs} runs of paper_soft ({sc.experiment.n_steps} steps each), best of {args.repeat}, "
          f"{os.cpu_count()} cores:")
    for name, (loop, e2e) in best.items():
        print(f"  {name:30s} loop {loop:7.1f} runs/min   end to end {e2e:7.1f} runs/min")
    print(f"  {'ceiling: 1 / 2 plain processes':30s} {ceil[1]:7.1f} / {ceil[2]:.1f} runs/min "
          f"({ceil[2] / ceil[1]:.2f}x: what this machine gives two processes that share nothing)")
    one, two, dask = (best[w[0]][0] for w in ways)
    print(f"  speed-up 1 -> 2 local workers (loop): {two / one:.2f}x (target >= 1.8x)")
    print(f"  Dask / local pool, 2 workers (loop): {dask / two:.3f} (target >= 0.90)")
    same = all(t == tables[ways[0][0]] for t in tables.values())
    print(f"  tables identical apart from wall time: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
