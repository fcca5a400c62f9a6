"""How fast the main job runs: paper_soft (five FMUs, 14 s at 1 ms).

Prints
  - the wall time of the stepping loop alone (best of N in-process runs) and of
    the whole ``slfm run`` process (start-up, FMU loading and result writing
    included), with the real-time factor of each;
  - microseconds per communication step inside each FMU and in the master
    itself.  The split comes from a separate instrumented run in which every
    FMU entry point the loop calls is wrapped with a timer; the master's share
    is the uninstrumented loop time minus the time inside the FMUs.

    .venv/bin/python benchmarks/paper_speed.py [scenario] [--runs N] [--fmu comp=path ...]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator import algorithm  # noqa: E402
from orchestrator.api import run_scenario  # noqa: E402


class _Timed:
    """A ctypes entry point with the time spent inside it accumulated."""

    def __init__(self, fn, bucket: list):
        self.fn, self.bucket = fn, bucket

    def __call__(self, *args):
        t0 = time.perf_counter()
        r = self.fn(*args)
        self.bucket[0] += time.perf_counter() - t0
        return r


def instrumented_run(scenario: Path, fmu: dict) -> tuple[dict[str, float], int]:
    buckets: dict[str, list] = {}
    original = algorithm._compile

    def compile_timed(bus, slaves, wiring, rec):
        for name, s in slaves.items():
            b = buckets.setdefault(name, [0.0])
            for attr in ("setReal", "doStep", "getReal", "setInteger", "getInteger", "setBoolean", "getBoolean"):
                setattr(s, attr, _Timed(getattr(s, attr), b))
        return original(bus, slaves, wiring, rec)

    algorithm._compile = compile_timed
    try:
        r = run_scenario(scenario, fmu=fmu)
    finally:
        algorithm._compile = original
    return {k: v[0] for k, v in buckets.items()}, r.meta["experiment"]["n_steps"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "paper_soft.toml"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--fmu", action="append", default=[], help="comp=path, as for slfm run")
    args = ap.parse_args()
    fmu = dict(a.split("=", 1) for a in args.fmu)
    scenario = Path(args.scenario)

    loops, walls = [], []
    for _ in range(args.runs):
        r = run_scenario(scenario, fmu=fmu)
        assert r.status == "ok", r.error
        loops.append(r.meta["metrics"]["stepping_wall_time_s"])
        walls.append(r.meta["wall_time_s"])
    n = r.meta["experiment"]["n_steps"]
    sim_time = n * r.meta["experiment"]["step"]
    loop = min(loops)

    cmd = [str(ROOT / ".venv" / "bin" / "slfm"), "run", str(scenario), "--quiet", "--out", "/tmp/slfm_bench"]
    for comp, path in fmu.items():
        cmd += ["--fmu", f"{comp}={path}"]
    procs = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        procs.append(time.perf_counter() - t0)
    proc = min(procs)

    # per FMU the best of several instrumented runs: one run on a shared
    # machine scatters by 10-20 %, more than the master's own share
    inside: dict[str, float] = {}
    for _ in range(args.runs):
        got, n2 = instrumented_run(scenario, fmu)
        for k, v in got.items():
            inside[k] = min(v, inside.get(k, v))
    print(f"{scenario.name}: {n} steps of {r.meta['experiment']['step']} s = {sim_time:g} s simulated"
          + (f", swapped: {fmu}" if fmu else ""))
    print(f"  stepping loop     {loop:7.3f} s  real-time factor {sim_time / loop:6.1f}x  (best of {args.runs}: "
          + ", ".join(f"{x:.3f}" for x in loops) + ")")
    print(f"  whole slfm run    {proc:7.3f} s  real-time factor {sim_time / proc:6.1f}x  (best of {args.runs}: "
          + ", ".join(f"{x:.3f}" for x in procs) + ")")
    print(f"  in-process run_scenario total (best) {min(walls):.3f} s")
    print(f"  microseconds per communication step (best of {args.runs} instrumented runs):")
    total_inside = 0.0
    for name, t in sorted(inside.items(), key=lambda kv: -kv[1]):
        print(f"    {name:10s} {t / n2 * 1e6:8.1f}  (set + doStep + get, through the FMI C API)")
        total_inside += t
    per_step = loop / n * 1e6
    print(f"    {'FMUs':10s} {total_inside / n2 * 1e6:8.1f}")
    print(f"    {'master':10s} {per_step - total_inside / n2 * 1e6:8.1f}  (uninstrumented loop {per_step:.1f} - FMUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
