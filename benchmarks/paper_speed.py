"""How fast the main job runs: paper_soft (five FMUs, 14 s at 1 ms).

Prints, for the Python set, the native set (every component with a native twin
in fmus/native/, as ``slfm run --native``) and the native plant alone, side by side:
  - the wall time of the stepping loop alone (best of N in-process runs), its
    CPU time per step (the figure a loaded machine disturbs least), and the wall
    time of the whole ``slfm run`` process (start-up, FMU loading and result
    writing included), with the real-time factor of each;
  - microseconds per communication step inside each FMU and in the master
    itself.  The split comes from a separate instrumented run in which every
    FMU entry point the loop calls is wrapped with a timer; the master's share
    is the uninstrumented loop time minus the time inside the FMUs;
and the native set closed in the compiled C host of tests/c/host.c (when every
component is native), microseconds per step.

The Python set runs twice: on the master's direct path to the Python FMUs (the default,
orchestrator/direct_calls.py) and on the FMI path (``SLFM_DIRECT_CALLS=0``), the per-FMU
split coming from the latter.

Issue 15's figures, each beside its "before-style" twin in the same run (the
Python set with every FMI call through pythonfmu, SLFM_PYTHONFMU_CALLS=1, and
each process unzipping its FMUs anew, SLFM_FMU_CACHE empty; the imports
avoided since, scipy.stats by filterpy, cannot be switched back on):
  - the whole ``slfm run`` process of a one-step version of the scenario;
  - the stepping loop and the whole process of the scenario;
  - our master (Jacobi) against ``fmpy.ssp.simulate_ssp`` on the exported
    scenario (``--ssp``; whole calls, FMU loading included).

``--before DIR`` adds, to every one of those figures, the Python FMUs of DIR
(a copy of an earlier tree's fmus/, same file names), run in turn with this
tree's: a before/after comparison in one run, on the same machine state.

    .venv/bin/python benchmarks/paper_speed.py [scenario] [--runs N] [--fmu comp=path ...] [--ssp] [--before DIR]
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from unittest import mock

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
    """Seconds inside each FMU's FMI entry points, on the FMI path (the direct path's calls
    are lines of the kernel, not functions to wrap)."""
    with _env({"SLFM_DIRECT_CALLS": "0"}):
        return _instrumented_run(scenario, fmu)


def _instrumented_run(scenario: Path, fmu: dict) -> tuple[dict[str, float], int]:
    buckets: dict[str, list] = {}
    original = algorithm._compile

    def compile_timed(plan, slaves, exp):
        for name, s in slaves.items():
            b = buckets.setdefault(name, [0.0])
            for attr in ("setReal", "setRealRaw", "doStep", "doStepRaw", "getReal", "getRealRaw", "setInteger",
                         "getInteger", "setBoolean", "getBoolean"):
                setattr(s, attr, _Timed(getattr(s, attr), b))
        return original(plan, slaves, exp)

    algorithm._compile = compile_timed
    try:
        r = run_scenario(scenario, fmu=fmu)
    finally:
        algorithm._compile = original
    return {k: v[0] for k, v in buckets.items()}, r.meta["experiment"]["n_steps"]


# the before-style of issue 15: every FMI call through pythonfmu, every process unzipping anew
BEFORE_STYLE = {"SLFM_PYTHONFMU_CALLS": "1", "SLFM_FMU_CACHE": ""}
# each set's environment: the FMI-path twin of the Python set has the direct path off
SET_ENV = {"python before": BEFORE_STYLE, "python FMI path": {"SLFM_DIRECT_CALLS": "0"}}


def _env(env: dict):
    """os.environ with ``env`` added for the block (read by the loader at fmi2Instantiate)."""
    return mock.patch.dict(os.environ, env)


def _process(scenario: Path, fmu: dict, env: dict) -> float:
    cmd = [str(ROOT / ".venv" / "bin" / "slfm"), "run", str(scenario), "--quiet", "--out", "/tmp/slfm_bench"]
    for comp, path in fmu.items():
        cmd += ["--fmu", f"{comp}={path}"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, **env})
    return time.perf_counter() - t0


def shortened_copy(scenario: Path, dest: Path, stop: float | None = None) -> Path:
    """The scenario stopped at ``stop`` (default: one step after its start), its FMU paths
    made absolute, written into ``dest``."""
    from orchestrator.scenario_file import load_scenario

    exp = load_scenario(scenario).experiment
    text = scenario.read_text()

    def absolute(m):
        p = Path(m.group(2))
        return m.group(1) + str(p if p.is_absolute() else (scenario.parent / p).resolve()) + '"'

    text = re.sub(r'^(\s*fmu\s*=\s*")([^"]+)"', absolute, text, flags=re.M)
    stop = exp.start + exp.step if stop is None else stop
    text, n = re.subn(r"^stop\s*=.*$", f"stop = {stop!r}", text, count=1, flags=re.M)
    if n != 1:
        raise SystemExit(f"{scenario}: no 'stop =' line to shorten")
    out = dest / f"{scenario.stem}_{'one_step' if stop == exp.start + exp.step else f'{stop:g}s'}.toml"
    out.write_text(text)
    return out


def one_step_copy(scenario: Path, dest: Path) -> Path:
    """The scenario with its stop time one step after its start, its FMU paths made absolute."""
    return shortened_copy(scenario, dest)


def one_step_processes(scenario: Path, runs: int, before: dict | None = None) -> dict[str, list[float]]:
    """Whole ``slfm run`` processes of one step of the Python set, after- and before-style
    (and with the ``before`` FMUs) alternately."""
    times: dict[str, list[float]] = {"after": [], "before-style": []}
    if before:
        times["--before"] = []
    with tempfile.TemporaryDirectory(prefix="slfm_one_step_") as td:
        one = one_step_copy(scenario, Path(td))
        _process(one, {}, {})  # the cache filled, as after any earlier run
        if before:
            _process(one, before, {})
        for _ in range(runs):
            times["after"].append(_process(one, {}, {}))
            times["before-style"].append(_process(one, {}, BEFORE_STYLE))
            if before:
                times["--before"].append(_process(one, before, {}))
    return times


def ssp_comparison(scenario: Path, runs: int, fmu: dict | None = None) -> dict[str, list[float]]:
    """Our master (Jacobi) and fmpy.ssp.simulate_ssp on the exported scenario (with ``fmu``
    in it, if given), alternately."""
    from orchestrator.scenario import Overrides
    from orchestrator.ssp import export_ssp, read_ssp

    sys.path.insert(0, str(ROOT / "tests"))
    from ssp_fmpy import fmpy_simulate  # the cross-check lives with the tests

    times: dict[str, list[float]] = {"ours": [], "fmpy": []}
    with tempfile.TemporaryDirectory(prefix="slfm_ssp_") as td:
        ssp = export_ssp(scenario, Path(td) / (scenario.stem + ".ssp"), Overrides(fmu=dict(fmu or {})))
        for _ in range(runs):
            sc = read_ssp(ssp)
            sc.experiment.ordering = "jacobi"
            t0 = time.perf_counter()
            assert run_scenario(sc).status == "ok"
            times["ours"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            fmpy_simulate(ssp)
            times["fmpy"].append(time.perf_counter() - t0)
    return times


def before_set(scenario: Path, folder: Path) -> dict[str, str]:
    """Each component's FMU of the scenario, by file name, from ``folder``."""
    from orchestrator.api import check_scenario

    w = check_scenario(scenario)
    missing = [str(folder / cw.info.path.name) for cw in w.comps.values() if not (folder / cw.info.path.name).is_file()]
    if missing:
        raise SystemExit(f"--before {folder}: no {', '.join(missing)}")
    return {name: str(folder / cw.info.path.name) for name, cw in w.comps.items()}


def _ratios(xs: list[float], ys: list[float]) -> str:
    r = sorted(x / y for x, y in zip(xs, ys))
    return f"median {r[len(r) // 2]:.2f} (min {r[0]:.2f}, max {r[-1]:.2f})"


def _spread(xs: list[float]) -> str:
    return f"{min(xs):.3f} (median {sorted(xs)[len(xs) // 2]:.3f}, max {max(xs):.3f})"


class _DirectSlaves:
    """How many of the run's slaves took the master's direct path (orchestrator/direct_calls.py)."""

    def __init__(self):
        self.count = 0

    def __enter__(self):
        self.original = original = algorithm._compile

        def spied(plan, slaves, exp):
            kernel = original(plan, slaves, exp)
            self.count = sum(1 for s in slaves.values() if s.direct is not None)
            return kernel

        algorithm._compile = spied
        return self

    def __exit__(self, *exc):
        algorithm._compile = self.original


class _LoopCpu:
    """The CPU time of this thread inside the master's stepping loop (algorithm._step), which
    a loaded machine inflates far less than the wall time: the time slices other processes
    take are not counted."""

    def __init__(self):
        self.seconds = 0.0

    def __enter__(self):
        self.original = original = algorithm._step

        def timed(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds = time.thread_time() - t0

        algorithm._step = timed
        return self

    def __exit__(self, *exc):
        algorithm._step = self.original


def _loops_and_processes(scenario: Path, sets: dict[str, tuple[dict, dict]], runs: int) -> dict[str, dict]:
    """For each set (label -> (fmu, env)), ``runs`` stepping loops in-process, whole ``slfm run``
    processes and instrumented runs.  The sets take turns run by run (A B A B ...), so that a
    change of the machine's load falls on all of them alike."""
    res = {label: {"loops": [], "cpus": [], "walls": [], "procs": [], "inside": {}} for label in sets}
    for _ in range(runs):
        for label, (fmu, env) in sets.items():
            with _env(env), _LoopCpu() as cpu, _DirectSlaves() as direct:
                r = run_scenario(scenario, fmu=fmu)
            res[label]["direct"] = direct.count
            assert r.status == "ok", r.error
            res[label]["loops"].append(r.meta["metrics"]["stepping_wall_time_s"])
            res[label]["cpus"].append(cpu.seconds)
            res[label]["walls"].append(r.meta["wall_time_s"])
            exp = r.meta["experiment"]
            res[label].update(n=exp["n_steps"], h=exp["step"])
    for _ in range(runs):
        for label, (fmu, env) in sets.items():
            res[label]["procs"].append(_process(scenario, fmu, env))
    # per FMU the best of several instrumented runs: one run on a shared
    # machine scatters by 10-20 %, more than the master's own share
    for _ in range(runs):
        for label, (fmu, env) in sets.items():
            if label == "python":
                continue  # its split is its FMI-path twin's (instrumented_run)
            with _env(env):
                got, _n = instrumented_run(scenario, fmu)
            inside = res[label]["inside"]
            for k, v in got.items():
                inside[k] = min(v, inside.get(k, v))
    return res


def c_host_loop(scenario: Path, fmu: dict, steps: int) -> tuple[float | None, str]:
    """Microseconds per step of the scenario's FMUs closed in tests/c/host.c (no Python
    in the loop), or None and why not: every FMU must be native.  The host links all
    outputs at t_k before any step (Jacobi); sources hold their inputs' start values."""
    import fmpy

    from orchestrator.api import check_scenario
    from orchestrator.interface import to_fmu

    w = check_scenario(scenario, fmu=fmu)
    python = [n for n, cw in w.comps.items() if cw.info.path.parent.name != "native"]
    if python:
        return None, f"no native twin for {', '.join(python)}"
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None, "no C compiler"
    with tempfile.TemporaryDirectory(prefix="slfm_bench_") as td:
        td = Path(td)
        exe = td / "host"
        subprocess.run([cc, "-O2", f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(ROOT / "tests" / "c" / "host.c"),
                        "-o", str(exe), "-ldl"], check=True)
        lines = []
        for name, cw in w.comps.items():
            d = td / name
            with zipfile.ZipFile(cw.info.path) as zf:
                zf.extractall(d)
            lines.append(f"fmu {name} {d} {cw.info.model_identifier} {cw.info.guid}")
            for v, value, _key in cw.parameters + cw.start:
                x = to_fmu(v, value)
                lines.append(f"real {name} {v.vr} {float(x)!r}" if v.type == "Real" else f"int {name} {v.vr} {int(x)}")
        for name, cw in w.comps.items():
            for drv in cw.inputs:
                if drv.src is not None:
                    src = w.comps[drv.src[0]].info.vars[drv.src[1]]
                    lines.append(f"link {drv.src[0]} {src.vr} {name} {drv.var.vr}")
        comp, var = w.record[0]  # one column, as a tool would show one signal
        lines.append(f"record {comp} {var.vr}")

        def run(n: int) -> float:
            script = td / "script.txt"
            script.write_text("\n".join(lines + [f"run {w.scenario.experiment.step!r} {n} {td / 'out.csv'}"]) + "\n")
            t0 = time.perf_counter()
            out = subprocess.run([str(exe), str(script)], check=True, capture_output=True, text=True)
            bad = [ln for ln in out.stdout.splitlines() if ln.startswith("status") and int(ln.split()[-1]) > 1]
            if bad:
                raise RuntimeError(f"C host: {bad[0]}")
            return time.perf_counter() - t0

        # the difference of two runs (each the best of 3) removes process start and model set-up
        long = 10 * steps
        best = min(run(long) for _ in range(3)) - min(run(0) for _ in range(3))
        return best / long * 1e6, f"{len(w.comps)} native FMUs, {long} steps"


def _print_split(label: str, res: dict) -> None:
    n = res["n"]
    loop = min(res["loops"])
    print(f"  {label}: microseconds per communication step (best of {len(res['loops'])} instrumented runs):")
    total = 0.0
    for name, t in sorted(res["inside"].items(), key=lambda kv: -kv[1]):
        print(f"    {name:10s} {t / n * 1e6:8.1f}  (set + doStep + get, through the FMI C API)")
        total += t
    print(f"    {'FMUs':10s} {total / n * 1e6:8.1f}")
    if res.get("direct"):  # the split is the FMI path's, the loop is not
        print(f"    {'master':10s}      -    (the loop runs {res['direct']} FMUs on the direct path)")
        return
    print(f"    {'master':10s} {loop / n * 1e6 - total / n * 1e6:8.1f}  (uninstrumented loop {loop / n * 1e6:.1f} - FMUs)")


def main() -> int:
    from orchestrator.native import with_native
    from orchestrator.scenario_file import load_scenario

    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "paper_soft.toml"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--fmu", action="append", default=[], help="comp=path, as for slfm run (a fourth set)")
    ap.add_argument("--ssp", action="store_true", help="also our master against fmpy.ssp.simulate_ssp")
    ap.add_argument("--before", type=Path, help="a folder of earlier Python FMUs (an fmus/ copy), run in turn")
    args = ap.parse_args()
    scenario = Path(args.scenario)
    sc = load_scenario(scenario)
    before = before_set(scenario, args.before) if args.before else None
    one = one_step_processes(scenario, args.runs, before)
    print(f"one-step slfm run of {scenario.name} (Python set), seconds, best of {args.runs}, alternated:")
    for label, ts in one.items():
        print(f"  {label:14s} {_spread(ts)}")
    print(f"  after / before-style, pair by pair: {_ratios(one['after'], one['before-style'])}")
    if before:
        print(f"  after / --before, pair by pair: {_ratios(one['after'], one['--before'])}")
    sets = {"python": {}, "python FMI path": {}, "python before": {}, "native": with_native({}, sc).fmu}
    if "plant" in sets["native"]:
        sets["native plant"] = {"plant": sets["native"]["plant"]}
    if args.fmu:
        sets["--fmu"] = dict(a.split("=", 1) for a in args.fmu)
    if before:
        sets["--before"] = before
    results = _loops_and_processes(
        scenario, {label: (fmu, SET_ENV.get(label, {})) for label, fmu in sets.items()}, args.runs)
    any_res = next(iter(results.values()))
    n, h = any_res["n"], any_res["h"]
    sim_time = n * h
    print(f"{scenario.name}: {n} steps of {h} s = {sim_time:g} s simulated; best of {args.runs}")
    print(f"  native set: {', '.join(sorted(sets['native'])) or 'none'} native, "
          f"{', '.join(sorted(set(sc.components) - set(sets['native']))) or 'none'} Python")
    print(f"  {'set':14s} {'loop s':>8s} {'x real':>7s} {'us/step':>8s} {'cpu us/step':>12s} {'process s':>10s} "
          f"{'x real':>7s}")
    for label, res in results.items():
        loop, proc, cpu = min(res["loops"]), min(res["procs"]), min(res["cpus"])
        print(f"  {label:14s} {loop:8.3f} {sim_time / loop:7.1f} {loop / n * 1e6:8.1f} {cpu / n * 1e6:12.1f} "
              f"{proc:10.3f} {sim_time / proc:7.1f}")
    a, b, f = results["python"], results["python before"], results["python FMI path"]
    for what, name in (("loops", "loop"), ("cpus", "loop CPU"), ("procs", "process")):
        print(f"  python / python FMI path, {name} pair by pair: {_ratios(a[what], f[what])}")
    for what, name in (("loops", "loop"), ("procs", "process")):
        print(f"  python / python before, {name} pair by pair: {_ratios(a[what], b[what])}")
    if before:
        for what, name in (("loops", "loop"), ("cpus", "loop CPU"), ("procs", "process")):
            print(f"  python / --before, {name} pair by pair: {_ratios(a[what], results['--before'][what])}")
    for label, res in results.items():
        if label != "python":
            _print_split(label, res)
    print("  (python: the master's direct path to the Python FMUs; python FMI path: the same with "
          "SLFM_DIRECT_CALLS=0;\n   python before: every FMI call through pythonfmu and no FMU cache, the before-style "
          "of issue 15)")
    us, what = c_host_loop(scenario, sets["native"], n)
    print("  the native set in the C host of tests/c/host.c, closed loop: "
          + (f"{us:.2f} us per step ({what})" if us is not None else f"skipped: {what}"))
    if args.ssp:
        for label, fmu in (("", None), (" (--before FMUs)", before)) if before else (("", None),):
            t = ssp_comparison(scenario, args.runs, fmu)
            print(f"exported {scenario.stem}.ssp{label}, whole calls, seconds, best of {args.runs}, alternated:")
            print(f"  our master, jacobi       {_spread(t['ours'])}")
            print(f"  fmpy.ssp.simulate_ssp    {_spread(t['fmpy'])}")
            print(f"  fmpy / ours: {min(t['fmpy']) / min(t['ours']):.2f} best against best; "
                  f"pair by pair {_ratios(t['fmpy'], t['ours'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
