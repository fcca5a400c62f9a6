"""What the command line prints that is more than a sentence: the ``slfm
info`` table of an FMU, and the ``slfm run`` line that repeats a sweep's run
(``slfm sweep --reproduce``, and the sweep's metadata), formatted from the
typed overrides."""
from __future__ import annotations

import os
import shlex
from pathlib import Path

from .scenario import Overrides


def info_table(info) -> str:
    """The ``slfm info`` table of an :class:`~orchestrator.interface.FmuInfo`."""
    rows = [("name", "causality", "type", "unit", "start", "description")]
    order = {"parameter": 0, "calculatedParameter": 1, "input": 2, "output": 3, "local": 4, "independent": 5}
    for v in sorted(info.vars.values(), key=lambda v: (order.get(v.causality, 9), v.vr)):
        rows.append((v.name, v.causality, v.type, v.unit or "", "" if v.start is None else str(v.start), v.description))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    kinds = "co-simulation" + (" and model exchange" if getattr(info.md, "modelExchange", None) is not None else "")
    token = "instantiation token" if info.fmi_version.startswith("3.") else "GUID"
    lines = [f"{info.path}: {info.model_name} (FMI {info.fmi_version} {kinds}, {token} {info.guid})"]
    if info.description:
        lines.append(info.description)
    for i, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(r[:5], widths)) + "  " + r[5])
        if i == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 11)
    return "\n".join(lines)


def run_line(scenario: Path, base: Overrides, run: Overrides) -> str:
    """The ``slfm run`` line that applies ``base`` and then ``run`` to ``scenario``, as a
    sweep worker does (the run's parameters win; its scale multiplies the base's)."""
    parts = ["slfm", "run", _rel(scenario)]
    for comp, path in base.fmu.items():
        parts += ["--fmu", f"{comp}={path}"]
    for comp, path in base.map.items():
        parts += ["--map", f"{comp}={path}"]
    for kind in ("param", "start"):
        for ref, v in {**getattr(base, kind), **getattr(run, kind)}.items():
            parts += [f"--{kind}", f"{ref}={_cli(v)}"]
    scales = dict(base.scale)
    for ref, v in run.scale.items():
        scales[ref] = float(scales[ref]) * v if ref in scales else v
    for ref, v in scales.items():
        parts += ["--scale", f"{ref}={_cli(v)}"]
    seed = run.seed if run.seed is not None else base.seed
    if seed is not None:
        parts += ["--seed", str(seed)]
    return " ".join(shlex.quote(p) for p in parts)


def _rel(path: Path) -> str:
    rel = os.path.relpath(path)
    return rel if not rel.startswith("..") else str(path)


def _cli(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)
