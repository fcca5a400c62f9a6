"""Helpers for the tests of the native FMUs (fmus/native/): which exist, and
how to drive one FMU through fmpy on given inputs."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from conftest import FMU_DIR, fmu_file
from fmu_driver import FmuDriver

from components.fmi.build import native_blocks, native_model_name

NATIVE_DIR = FMU_DIR / "native"


def native_models() -> list[str]:
    """Model names of every native block in the source tree (each has fmus/native/<Model>.fmu)."""
    return [native_model_name(b) for b in native_blocks()]


def native_fmu(model: str) -> Path:
    """fmus/native/<model>.fmu, built (with all FMUs) if missing or stale."""
    fmu_file(model)
    return NATIVE_DIR / f"{model}.fmu"


def outputs(path: Path) -> list[str]:
    d = FmuDriver(path, "probe")
    try:
        return [v.name for v in d.md.modelVariables if v.causality == "output"]
    finally:
        d.close()


def smooth_inputs(path: Path, n: int, h: float = 1e-3) -> dict[str, np.ndarray]:
    """For every Real input, its start value plus a smooth non-negative excursion:
    it moves every input without leaving the side of zero its start is on."""
    d = FmuDriver(path, "probe")
    try:
        t = np.arange(n) * h
        out = {}
        for v in d.md.modelVariables:
            if v.causality == "input" and v.type == "Real":
                s = float(v.start or 0.0)
                out[v.name] = s + 0.05 * (1.0 + abs(s)) * (1.0 - np.cos(2 * math.pi * t))
        return out
    finally:
        d.close()


def drive(path: Path, params: dict | None, inputs: dict[str, np.ndarray], h: float = 1e-3,
          names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Step the FMU at ``path`` with parameters ``params``; before step k the inputs
    take ``inputs[name][k]``.  Returns every output (or ``names``), at t = 0 and
    after each step."""
    n = len(next(iter(inputs.values()))) if inputs else 0
    d = FmuDriver(path, "drive")
    try:
        names = names or [v.name for v in d.md.modelVariables if v.causality == "output"]
        if params:
            d.set(**params)
        if inputs:  # the start values of the inputs, as a master sets them before initialisation
            d.set(**{k: v[0] for k, v in inputs.items()})
        d.initialize()
        rows = [d.get(*names)]
        for k in range(n):
            d.set(**{name: values[k] for name, values in inputs.items()})
            d.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)  # t0 + k h, as the master
            rows.append(d.get(*names))
    finally:
        d.close()
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return {name: data[:, j] for j, name in enumerate(names)}
