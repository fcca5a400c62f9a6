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


def _overrides(args) -> dict:
    return {"fmu": _assignments(args.fmu, "--fmu", False),
            "param": _assignments(args.param, "--param", True),
            "start": _assignments(args.start, "--start", True),
            "map": _assignments(args.map, "--map", False)}


def _load(path: Path):
    """A scenario file, or an SSP archive (``.ssp``) read into a Scenario."""
    if path.suffix.lower() == ".ssp":
        from orchestrator.ssp import read_ssp

        return read_ssp(path)
    return path


def _cmd_run(args) -> int:
    from orchestrator.api import run_scenario

    scenario = Path(args.scenario)
    out = Path(args.out) if args.out else Path("results") / scenario.stem
    result = run_scenario(_load(scenario), _overrides(args), out_dir=out, quiet=args.quiet)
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

    w = check_scenario(_load(Path(args.scenario)), _overrides(args))
    if not args.quiet:
        exp = w.scenario.experiment
        delayed = "all" if exp.ordering == "jacobi" else (", ".join(f"{a} -> {b}" for a, b in w.delayed) or "none")
        print(f"{args.scenario}: ok: {len(w.comps)} components, {exp.n_steps} steps of {exp.step!r} s, "
              f"{exp.ordering} order {' -> '.join(w.order)}; one-step delays: {delayed}; "
              f"{len(w.record)} recorded variables")
    return 0


def _cmd_export_ssp(args) -> int:
    from orchestrator.ssp import export_ssp

    path = export_ssp(Path(args.scenario), Path(args.out), _overrides(args))
    if not args.quiet:
        print(f"{args.scenario} -> {path}")
    return 0


def _cmd_study(args) -> int:
    from orchestrator.analysis.study import main as study

    rc = study(Path(args.out), quiet=args.quiet)
    return int(rc or 0)


def _cmd_info(args) -> int:
    from orchestrator.interface import describe, read_fmu

    print(describe(read_fmu(Path(args.fmu))))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="slfm", description="SLFM compliance control as FMI 2.0 co-simulation")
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
        r.add_argument("--map", action="append", metavar="COMP=MAP.toml",
                       help="name/unit map of a component (the body of [components.<comp>.map])")
        r.add_argument("--param", action="append", metavar="COMP.VAR=VALUE", help="set a parameter")
        r.add_argument("--start", action="append", metavar="COMP.VAR=VALUE", help="set an input's start value")
        r.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
        r.set_defaults(func=func)
    i = sub.add_parser("info", help="list an FMU's variables: causality, type, unit, start, description")
    i.add_argument("fmu")
    i.set_defaults(func=_cmd_info)
    return ap


def main(argv: list[str] | None = None) -> int:
    from orchestrator.scenario import ScenarioError

    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except (CliError, ScenarioError) as exc:
        print(f"slfm: error: {exc}", file=sys.stderr)
        rc = 2
    except KeyboardInterrupt:
        print("slfm: interrupted", file=sys.stderr)
        rc = 130
    if argv is None and args.command == "run" and not os.environ.get("SLFM_FULL_EXIT"):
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
