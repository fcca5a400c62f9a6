"""The ``slfm`` command line."""
from __future__ import annotations

import argparse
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
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CliError as exc:
        print(f"slfm: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("slfm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
