"""Helpers for the tests of the native FMUs (fmus/native/): which exist, and
how to drive one FMU through fmpy on given inputs."""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from conftest import FMU_DIR, ROOT, fmu_file
from fmpy import read_model_description
from fmu_driver import FmuDriver
from session_cache import scenario_files, shared_result

from components.fmi.build import native_blocks, native_model_name

NATIVE_DIR = FMU_DIR / "native"
SCENARIOS = ROOT / "scenarios"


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
          names: list[str] | None = None, steps: int | None = None) -> dict[str, np.ndarray]:
    """Step the FMU at ``path`` with parameters ``params`` through ``steps`` steps
    (default: one less than the input samples).  Inputs as a master gives them:
    ``inputs[name][0]`` before initialisation, ``inputs[name][k + 1]`` before the
    step from t_k = k h.  Returns every output (or ``names``) at t_0 .. t_steps."""
    if steps is None:
        steps = len(next(iter(inputs.values()))) - 1 if inputs else 0
    d = FmuDriver(path, "drive")
    try:
        names = names or [v.name for v in d.md.modelVariables if v.causality == "output"]
        if params:
            d.set(**params)
        if inputs:
            d.set(**{k: v[0] for k, v in inputs.items()})
        d.initialize()
        rows = [d.get(*names)]
        for k in range(steps):
            d.set(**{name: values[k + 1] for name, values in inputs.items()})
            d.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)  # t0 + k h, as the master
            rows.append(d.get(*names))
    finally:
        d.close()
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return {name: data[:, j] for j, name in enumerate(names)}


@dataclass
class Recorded:
    """What one component of a Python run saw: its FMU's model name, the parameters the
    scenario set (SI), and per input the values it was given: ``inputs[name][0]`` before
    initialisation, ``inputs[name][k + 1]`` for the step from t_k to t_k+1."""

    model: str
    params: dict
    inputs: dict[str, np.ndarray]
    steps: int


def run_set(scenario: str, native: bool = False, param: tuple = ()):
    """scenarios/<scenario>.toml on the Python set or (``native``) the native set
    (orchestrator/native.py), with ``param`` ((ref, value), ...) overrides, recording
    every input and output of every component; made once per session (session_cache.py)."""
    from orchestrator.api import run_scenario
    from orchestrator.native import native_fmus
    from orchestrator.scenario import Record
    from orchestrator.scenario_file import load_scenario

    fmu_file("FlexibleLinkPlant")  # every FMU, built if stale
    sc = load_scenario(SCENARIOS / f"{scenario}.toml")
    fmus = native_fmus(sc) if native else None

    def compute():
        pats = []
        for name, comp in sc.components.items():
            md = read_model_description(str(comp.fmu))
            pats += [(name, v.name) for v in md.modelVariables if v.causality in ("input", "output")]
        recording = copy.deepcopy(sc)
        recording.record = Record(pats, 1, "record")
        return run_scenario(recording, fmu=fmus, param=dict(param) or None)

    files = [*scenario_files(sc), *(Path(p) for p in (fmus or {}).values())]
    result = shared_result(("run_set", scenario, native, tuple(param)), compute, files)
    assert result.status == "ok", result.error
    return result


def _recorded_run(scenario: str):
    return run_set(scenario)


def recorded_inputs(scenario: str, component: str) -> Recorded:
    """The inputs ``component`` was given in the all-Python run of ``scenario``,
    from the rows that run records (its result CSV holds the same numbers)."""
    result = _recorded_run(scenario)
    comp = result.meta["components"][component]
    md = read_model_description(comp["fmu"])
    data = result.data
    inputs = {v.name: np.array(data[f"{component}.{v.name}"], dtype=float)
              for v in md.modelVariables if v.causality == "input" and v.type == "Real"}
    return Recorded(comp["model_name"], dict(comp["parameters_set"]), inputs, len(data) - 1)


def recorded_outputs(scenario: str, component: str) -> dict[str, np.ndarray]:
    """The outputs ``component`` gave in that run, at t_0 .. t_n."""
    result = _recorded_run(scenario)
    md = read_model_description(result.meta["components"][component]["fmu"])
    return {v.name: np.array(result.data[f"{component}.{v.name}"], dtype=float)
            for v in md.modelVariables if v.causality == "output"}
