"""The kernel's raw entry points keep the GIL for our Python FMUs only (orchestrator/slave.py)."""
from __future__ import annotations

import ctypes
from pathlib import Path

import pytest
from conftest import fmu_file
from native_support import native_fmu

from orchestrator.slave import Extracted, Slave


def _raw_functions(path: Path, model: str) -> list:
    dll = ctypes.CDLL(str(Path(Extracted().get(path)) / "binaries" / "linux64" / f"{model}.so"))
    s = Slave.__new__(Slave)  # only the binding is under test: no instance
    s._bind(dll)
    return [s.setRealRaw, s.getRealRaw, s.doStepRaw]


@pytest.mark.parametrize("python", [True, False])
def test_gil_kept_only_across_python_fmus(python):
    path = fmu_file("Trajectory") if python else native_fmu("Trajectory")
    for fn in _raw_functions(path, "Trajectory"):
        # ctypes keeps the GIL across a call exactly when the prototype has this flag
        assert bool(type(fn)._flags_ & ctypes._FUNCFLAG_PYTHONAPI) is python
