"""The ``slfm`` command line."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _cmd_build(args) -> int:
    from components.fmi.build import BuildError, build_all

    try:
        paths = build_all(Path(args.dest), args.model or None)
    except BuildError as exc:
        raise CliError(str(exc)) from None
    if not args.quiet:
        for p in paths:
            print(f"built {p}")
    return 0


def _cmd_demo(args) -> int:
    from orchestrator import demo

    return demo.main(Path(args.out), quiet=args.quiet)


def _assignments(items, flag: str, ref: bool) -> dict:
    """``c=path`` (--fmu) or ``c.v=value`` (--param, --start) into a dict."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name or (ref and ("." not in name or name.startswith(".") or name.endswith("."))):
            want = "component.variable=value" if ref else "component=path"
            raise CliError(f"{flag} {item!r}: expected {want}")
        out[name] = value.strip()
    return out


def _overrides(args):
    """The command line's overrides, typed (orchestrator.scenario.Overrides)."""
    from orchestrator.scenario import Overrides

    return Overrides(fmu=_assignments(args.fmu, "--fmu", False),
                     param=_assignments(args.param, "--param", True),
                     start=_assignments(args.start, "--start", True),
                     map=_assignments(args.map, "--map", False),
                     scale=_assignments(args.scale, "--scale", True),
                     seed=args.seed, native=args.native)


def _load(path: Path):
    """A scenario file, or an SSP archive (``.ssp``) read into a Scenario."""
    if path.suffix.lower() == ".ssp":
        from orchestrator.ssp import read_ssp

        return read_ssp(path)
    return path


def _cmd_run(args) -> int:
    from orchestrator.api import run_scenario
    from orchestrator.files import check_output_dir

    overrides = _overrides(args)
    scenario = Path(args.scenario)
    out = check_output_dir(Path(args.out) if args.out else Path("results") / scenario.stem, "--out")
    result = run_scenario(_load(scenario), overrides, out_dir=out, quiet=args.quiet)
    files = ", ".join(str(f) for f in result.files.values())
    if result.status != "ok":
        print(f"slfm: run failed: {result.error} (results up to the failure in {files})", file=sys.stderr)
        return 1
    if not args.quiet:
        m = result.meta["metrics"]
        print(f"{scenario}: {result.meta['experiment']['n_steps']} steps in {m.get('stepping_wall_time_s', 0):.2f} s, "
              f"{len(result.data)} rows -> {files}")
    return 0


def _cmd_check(args) -> int:
    from orchestrator.api import check_scenario

    overrides = _overrides(args)
    src = _load(Path(args.scenario))
    w = check_scenario(src, overrides)
    if not args.quiet:
        exp = w.scenario.experiment
        delayed = "all" if exp.ordering == "jacobi" else (", ".join(f"{a} -> {b}" for a, b in w.delayed) or "none")
        print(f"{args.scenario}: ok: {len(w.comps)} components, {exp.n_steps} steps of {exp.step!r} s, "
              f"{exp.ordering} order {' -> '.join(w.order)}; one-step delays: {delayed}; "
              f"{len(w.record)} recorded variables")
    return 0


def _cmd_export_ssp(args) -> int:
    from orchestrator.files import check_output_file
    from orchestrator.ssp import export_ssp

    overrides = _overrides(args)
    check_output_file(Path(args.out), "export-ssp out")
    path = export_ssp(Path(args.scenario), Path(args.out), overrides)
    if not args.quiet:
        print(f"{args.scenario} -> {path}")
    return 0


def _cmd_export_fmu(args) -> int:
    from orchestrator.api import load_scenario
    from orchestrator.export_fmu import export_fmu, timing_changes
    from orchestrator.interface import wire

    src = Path(args.scenario)
    sc = load_scenario(src, _overrides(args) or None)
    members = [c.strip() for c in args.components.split(",") if c.strip()]
    from components.fmi.build import BuildError

    if not Path(args.out).stem.isidentifier():
        raise CliError(f"-o {args.out}: the file name (without .fmu) becomes the model identifier; "
                       "use letters, digits and _")
    try:
        fmu, scenario, plan = export_fmu(sc, members, Path(args.out), model_name=Path(args.out).stem,
                                         container=args.container)
    except BuildError as exc:  # no C compiler, or it failed: one line, not a traceback
        raise CliError(f"export-fmu: {str(exc).splitlines()[0]}") from None
    if not args.quiet:
        print(f"{args.scenario}: {', '.join(members)} -> {fmu} ({len(plan.inputs)} inputs, {len(plan.outputs)} "
              f"outputs, {len(plan.parameters)} parameters, {len(plan.inside)} connections inside); "
              f"the rest with it: {scenario}")
        lines = timing_changes(wire(sc), plan, args.container)
        print("  timing: " + ("as in the scenario" if not lines else f"{len(lines)} connections change their delay"))
        for line in lines:
            print(f"  timing: {line}")
    return 0


def _cmd_study(args) -> int:
    from orchestrator.analysis.study import main as study

    rc = study(Path(args.out), quiet=args.quiet, native=args.native)
    return int(rc or 0)


def _cmd_sweep(args) -> int:
    from orchestrator.sweep import SweepProgress, load_design, run_sweep
    from orchestrator.sweep.report import write_report

    base = _overrides(args)   # --native's twins become --fmu overrides of every run (and of --reproduce's command)
    _check_sweep_args(args)
    design, sc = load_design(Path(args.sweep), grid=args.grid, vary=args.vary, samples=args.samples,
                             seed=args.sweep_seed, metrics=args.metrics, base_overrides=base)
    stem = Path(args.sweep).stem
    out = Path(args.out) if args.out else Path("results") / "sweeps" / stem
    if args.dry_run is not None or args.reproduce is not None:
        return _list_sweep(args, design, out)
    executor = "dask" if (args.scheduler is not None or args.dask_local is not None) else "local"
    workers = args.dask_local if args.dask_local is not None else args.workers
    observers = [] if args.quiet else [SweepProgress()]
    try:
        res = run_sweep(design, sc, out, executor=executor, workers=workers, scheduler=args.scheduler,
                        save_runs=args.save_runs, retry_failed=args.retry_failed, fresh=args.fresh,
                        observers=observers)
    except ConnectionError as exc:
        raise CliError(str(exc)) from None
    except KeyboardInterrupt:
        print(f"slfm: sweep interrupted; the table keeps every finished run ({out / 'table.csv'}); "
              "run the same command again to resume", file=sys.stderr)
        return 130
    try:
        files = write_report(design, res, out)
    except OSError as exc:
        from orchestrator.files import OutputError

        raise OutputError(f"cannot write the sweep's report in {out}: {exc.strerror}; "
                          f"the table keeps every run ({res.table})") from None
    if not args.quiet:
        print(f"{args.sweep}: {res.n_runs} runs ({res.n_computed} computed, {res.n_from_table} already in the "
              f"table, {res.n_failed} not ok) on {res.executor}; "
              + (f"{res.runs_per_minute:.1f} runs/min; " if res.n_computed else "")
              + f"-> {', '.join(str(f) for f in [res.table, *files])}")
    return 1 if res.n_failed and args.strict else 0


def _check_sweep_args(args) -> None:
    """The executor flags and --dry-run, refused before anything is read."""
    from orchestrator.files import check_output_dir
    from orchestrator.limits import hint, limit

    given = [f for f, v in (("--workers", args.workers), ("--scheduler", args.scheduler),
                            ("--dask-local", args.dask_local)) if v is not None]
    if len(given) > 1:
        raise CliError(f"{' and '.join(given)}: give one executor (local --workers N, --scheduler, or --dask-local N)")
    for flag, v in (("--workers", args.workers), ("--dask-local", args.dask_local)):
        if v is not None and v < 1:
            raise CliError(f"{flag} {v}: needs at least 1 worker")
        if v is not None and v > limit("workers"):
            raise CliError(f"{flag} {v}: too many workers; {hint('workers')}")
    if args.dry_run not in (None, "all"):
        n = args.dry_run.strip()
        if not n.isdigit():
            raise CliError(f"--dry-run {args.dry_run}: give the number of runs to list (>= 0), or none for all")
        args.dry_run = int(n)
    if args.out:
        check_output_dir(Path(args.out), "--out")


def _list_sweep(args, design, out: Path) -> int:
    """--reproduce (the slfm run line of one run, with --run also its result) or --dry-run."""
    from itertools import islice

    from orchestrator.cli_text import run_line
    from orchestrator.sweep import reproduce
    from orchestrator.sweep.design import describe

    if args.reproduce is not None:
        if not 0 <= args.reproduce < design.n_runs:
            raise CliError(f"--reproduce {args.reproduce}: the sweep has runs 0 .. {design.n_runs - 1}")
        print(run_line(design.scenario, design.base_overrides, design.run(args.reproduce).overrides))
        if args.run:
            r = reproduce(design, args.reproduce, out_dir=out / "reproduced" / f"run_{args.reproduce:05d}")
            print(f"run {args.reproduce}: {r.status}" + (f": {r.error}" if r.error else "")
                  + f" -> {', '.join(str(f) for f in r.files.values())}")
        return 0
    print(describe(design))
    for r in islice(design.iter_runs(), None if args.dry_run == "all" else args.dry_run):
        print(f"  run {r.index}: seed {r.seed}, " + ", ".join(f"{k} = {v!r}" for k, v in r.values.items()))
    return 0


def _cmd_conform(args) -> int:
    from orchestrator.conform import conform

    params = {}
    for item in args.param or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise CliError(f"--param {item!r}: expected NAME=VALUE (a contract name of the block)")
        params[name.strip()] = value.strip()
    fmu = Path(args.fmu)
    out = Path(args.out) if args.out else Path("results") / "conform" / f"{fmu.stem}-{args.kind}"
    report = conform(args.kind, fmu, map_file=args.map, params=params, out_dir=out)
    for line in report.lines():
        print(line)
    print(f"{report.summary()} -> {', '.join(str(f) for f in report.files)}")
    return 0 if report.ok else 1


def _cmd_info(args) -> int:
    from orchestrator.cli_text import info_table
    from orchestrator.interface import read_fmu

    print(info_table(read_fmu(Path(args.fmu))))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="slfm", description="SLFM compliance control as FMI 2.0 co-simulation",
        epilog="run, check, export-ssp, sweep and study take --native: every component whose FMU has a native "
               "(C) twin in fmus/native/ uses it (docs/native.md); --fmu COMP=PATH still picks one component's FMU.")
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build every component's FMU into fmus/")
    b.add_argument("model", nargs="*", help="models to build (default: all)")
    b.add_argument("--dest", default=str(ROOT / "fmus"))
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=_cmd_build)
    d = sub.add_parser("demo", help="run the main job and write results/")
    d.add_argument("--out", default=str(ROOT / "results"))
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_demo)
    st = sub.add_parser("study", help="run the study (orchestrator/analysis/study.py) and write its results")
    st.add_argument("--out", default=str(ROOT / "results" / "study"))
    st.add_argument("--quiet", action="store_true")
    st.add_argument("--native", action="store_true", help="use the native (C) twin of every component whose FMU has one, fmus/native/<Model>.fmu beside fmus/<Model>.fmu (docs/native.md); --fmu still picks a component's FMU")
    st.set_defaults(func=_cmd_study)
    for name, func, help_ in (("run", _cmd_run, "run a scenario file (or an .ssp) and write results/<scenario>/"),
                              ("check", _cmd_check, "validate a scenario and the FMU interfaces, without stepping"),
                              ("export-ssp", _cmd_export_ssp, "write a scenario as an SSP 1.0 archive (.ssp)")):
        r = sub.add_parser(name, help=help_)
        r.add_argument("scenario", help="scenario TOML file" + ("" if name == "export-ssp" else " or .ssp archive"))
        if name == "run":
            r.add_argument("--out", help="output directory (default: results/<scenario stem>/)")
        if name == "export-ssp":
            r.add_argument("out", help="the .ssp file to write")
        r.add_argument("--fmu", action="append", metavar="COMP=PATH", help="replace a component's FMU")
        r.add_argument("--native", action="store_true", help="use the native (C) twin of every component whose FMU has one, fmus/native/<Model>.fmu beside fmus/<Model>.fmu (docs/native.md); --fmu still picks a component's FMU")
        r.add_argument("--map", action="append", metavar="COMP=MAP.toml",
                       help="name/unit map of a component (the body of [components.<comp>.map])")
        r.add_argument("--param", action="append", metavar="COMP.VAR=VALUE", help="set a parameter")
        r.add_argument("--start", action="append", metavar="COMP.VAR=VALUE", help="set an input's start value")
        r.add_argument("--scale", action="append", metavar="COMP.VAR=FACTOR",
                       help="multiply the source that drives an input (e.g. plant.env_K_e=1.5)")
        r.add_argument("--seed", type=int, metavar="N", help="replace experiment.seed")
        r.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
        r.set_defaults(func=func)
    sw = sub.add_parser("sweep", help="run a parameter sweep or Monte Carlo study (a sweep file or a scenario)")
    sw.add_argument("sweep", help="sweep file (a [sweep] table naming its scenario), or a scenario file")
    sw.add_argument("--grid", action="append", metavar="COMP.VAR=V1,V2,...",
                    help="a grid factor: values, or linspace:A,B,N; COMP.VAR*=... multiplies the base value")
    sw.add_argument("--vary", action="append", metavar="COMP.VAR=DIST:A,B",
                    help="a Monte Carlo factor: uniform:LOW,HIGH, loguniform:LOW,HIGH, normal:MEAN,STD "
                         "(COMP.VAR*= for a factor on the base value)")
    sw.add_argument("--samples", type=int, metavar="N", help="Monte Carlo samples per grid point")
    sw.add_argument("--sweep-seed", type=int, metavar="N", help="the sweep seed (every run's seed derives from it)")
    sw.add_argument("--metrics", choices=("auto", "paper", "signals"), help="the metric set of the table")
    sw.add_argument("--out", help="output directory (default: results/sweeps/<file stem>/)")
    sw.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    sw.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask distributed cluster")
    sw.add_argument("--dask-local", type=int, metavar="N", help="start a Dask LocalCluster of N workers and use it")
    sw.add_argument("--save-runs", action="store_true", help="also write every run's CSV and JSON under runs/")
    sw.add_argument("--retry-failed", action="store_true", help="on resume, run again the rows that are not ok")
    sw.add_argument("--fresh", action="store_true", help="discard the table in --out and start again")
    sw.add_argument("--strict", action="store_true", help="exit 1 if any run is not ok")
    sw.add_argument("--dry-run", nargs="?", const="all", metavar="N",
                    help="list the runs (all, or the first N) without running them")
    sw.add_argument("--reproduce", type=int, metavar="I", help="print the slfm run command that repeats run I")
    sw.add_argument("--run", action="store_true", help="with --reproduce: also run it, into <out>/reproduced/")
    sw.add_argument("--fmu", action="append", metavar="COMP=PATH", help="replace a component's FMU in every run")
    sw.add_argument("--native", action="store_true", help="use the native (C) twin of every component whose FMU has one, fmus/native/<Model>.fmu beside fmus/<Model>.fmu (docs/native.md); --fmu still picks a component's FMU")
    sw.add_argument("--map", action="append", metavar="COMP=MAP.toml", help="name/unit map of a component")
    sw.add_argument("--param", action="append", metavar="COMP.VAR=VALUE", help="set a parameter in every run")
    sw.add_argument("--start", action="append", metavar="COMP.VAR=VALUE", help="set a start value in every run")
    sw.add_argument("--scale", action="append", metavar="COMP.VAR=FACTOR", help="scale a source in every run")
    sw.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
    sw.set_defaults(func=_cmd_sweep, seed=None)
    from orchestrator.conform import KINDS

    c = sub.add_parser("conform", help="run a block's behavioural contract on an FMU (docs/conformance.md)")
    c.add_argument("kind", choices=KINDS, help="the block the FMU claims to be")
    c.add_argument("fmu", help="the FMU under test")
    c.add_argument("--map", metavar="MAP.toml", help="name/unit map of the FMU (the body of a [components.<c>.map])")
    c.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="set a parameter the FMU declares, or state one it does not (used by the oracles)")
    c.add_argument("--out", help="report directory (default: results/conform/<fmu stem>-<kind>/)")
    c.set_defaults(func=_cmd_conform)
    ef = sub.add_parser("export-fmu", help="write some components of a scenario as one FMI 2.0 co-simulation FMU")
    ef.add_argument("scenario", help="scenario TOML file")
    ef.add_argument("--components", required=True, metavar="A,B,...", help="the components to put in the FMU")
    ef.add_argument("-o", "--out", required=True, help="the .fmu to write (and beside it the scenario of the rest)")
    ef.add_argument("--container", choices=("slfm", "fmpy"), default="slfm",
                    help="slfm: ours, the members stepped in the scenario's order (default); fmpy: fmpy's "
                         "container FMU, every inside connection one step late")
    ef.add_argument("--fmu", action="append", metavar="COMP=PATH", help="replace a component's FMU")
    ef.add_argument("--native", action="store_true", help="use the native (C) twin of every component whose FMU has one")
    ef.add_argument("--param", action="append", metavar="COMP.VAR=VALUE", help="set a parameter")
    ef.add_argument("--quiet", action="store_true", help="no summary line")
    ef.set_defaults(func=_cmd_export_fmu, map=None, start=None, scale=None, seed=None)
    i = sub.add_parser("info", help="list an FMU's variables: causality, type, unit, start, description")
    i.add_argument("fmu")
    i.set_defaults(func=_cmd_info)
    return ap


def main(argv: list[str] | None = None) -> int:
    from orchestrator.files import OutputError
    from orchestrator.scenario import ScenarioError, one_line

    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except (CliError, ScenarioError) as exc:
        print(f"slfm: error: {one_line(str(exc))}", file=sys.stderr)
        rc = 2
    except OutputError as exc:
        print(f"slfm: error: {one_line(str(exc))}", file=sys.stderr)
        rc = 1
    except KeyboardInterrupt:
        print("slfm: interrupted", file=sys.stderr)
        rc = 130
    finally:
        ssp = sys.modules.get("orchestrator.ssp")
        if ssp is not None:
            ssp.remove_unpacked()   # an archive the command read: gone however it ended
    if argv is None and args.command in ("run", "sweep") and not os.environ.get("SLFM_FULL_EXIT"):
        _exit_now(rc)
    return rc


def _exit_now(rc: int) -> None:
    """Leave without interpreter teardown once every result file is closed.

    FMUs built before the loader's exit-time fix (commit add1cc8) aborted the
    teardown of a process that had created and freed many pythonfmu instances
    (glibc ``corrupted double-linked list``, see docs/orchestrator.md).  An FMU's
    exit-time bug must not turn a finished run into exit status 134.
    SLFM_FULL_EXIT=1 restores the normal exit."""
    from orchestrator.slave import Extracted

    Extracted.remove_all()  # os._exit skips atexit handlers
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


if __name__ == "__main__":
    sys.exit(main())
