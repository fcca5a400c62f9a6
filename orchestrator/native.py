"""The native set: run a scenario with the C twin of every component's FMU that has one.

An FMU's native twin is the file of the same name in a ``native/`` directory
beside it: ``make fmus`` builds ``fmus/<Model>.fmu`` (Python) and
``fmus/native/<Model>.fmu`` (C, docs/native.md).  A component whose FMU has no
twin keeps it, and so does one whose FMU the caller chose explicitly (``--fmu``):
mixed sets stay possible.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

from .scenario import Overrides, Scenario


def native_twin(fmu: Path) -> Path | None:
    twin = Path(fmu).parent / "native" / Path(fmu).name
    return twin if twin.is_file() and twin.resolve() != Path(fmu).resolve() else None


def native_fmus(sc: Scenario, keep: Iterable[str] = ()) -> dict[str, str]:
    """``{component: twin path}`` for every component of ``sc`` but those in ``keep``."""
    keep = set(keep)
    out = {}
    for name, comp in sc.components.items():
        twin = native_twin(comp.fmu) if name not in keep else None
        if twin is not None:
            out[name] = str(twin.resolve())
    return out


def with_native(overrides: Overrides | dict, sc: Scenario) -> Overrides:
    """``overrides`` with ``fmu`` extended by the native twins; its own ``fmu`` entries win.
    The result's ``native`` is off: it is resolved, and applies to ``sc`` alone."""
    ov = Overrides.of(overrides, sc.path)
    return replace(Overrides.of({"fmu": native_fmus(sc, keep=ov.fmu)}).merged(ov), native=False)
