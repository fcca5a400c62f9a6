"""fmi-sim (crates.io, a pure-Rust FMI simulator) as a third-party, non-Python host.

Every FMU, Python and native, runs in it on the 1 ms grid, its inputs held at
start + 0.5, and gives what fmpy gives; an FMU whose interpreter is missing makes fmi-sim exit
with an error (our message in its log), not die of a signal.  `make test`
installs fmi-sim (`make fmi-sim`, docs/interop.md).
"""
from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import FMU_DIR, fmu_file
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from namespaces import BASE, VENV, moved_python, namespace, needs_namespaces
from test_foreign_host import CLEAN_ENV, TOL

from components.fmi.build import available_models

FMI_SIM = shutil.which("fmi-sim") or str(Path.home() / ".cargo" / "bin" / "fmi-sim")
pytestmark = [pytest.mark.skipif(not Path(FMI_SIM).is_file(), reason="fmi-sim not installed: run `make fmi-sim`"),
              needs_namespaces]
H = 1e-3
STOP = 2.0  # Trajectory's first transition starts before 2 s
ENV = dict(CLEAN_ENV, HOME="/nonexistent", RUST_LOG="warn")


def _fmus() -> list[Path]:
    python = [fmu_file(m) for m in available_models()]
    return python + sorted((FMU_DIR / "native").glob("*.fmu"))


def held_inputs(fmu: Path) -> dict[str, float]:
    """Every Real input held at its start value + 0.5 (so that the blocks move)."""
    md = read_model_description(str(fmu))
    return {v.name: float(v.start or 0.0) + 0.5 for v in md.modelVariables
            if v.causality == "input" and v.type == "Real"}


def run_fmi_sim(fmu: Path, out: Path, inputs: dict[str, float] | None = None, **kw):
    argv = [FMI_SIM, "-q", "--model", str(fmu), "-o", str(out), "co-simulation", "--step", repr(H),
            "-s", "0", "-f", repr(STOP), "-n", "0"]
    if inputs:
        for k, v in inputs.items():
            argv += ["--init-values", f"{k}={v!r}"]
    return namespace(argv, kw.pop("env", ENV), cwd=out.parent, **kw)


def fmpy_rows(fmu: Path, names: list[str], inputs: dict[str, float]) -> np.ndarray:
    """The same run through fmpy: outputs after initialisation and after each step of t_k = k*H."""
    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    get = {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean"}
    d = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="fmpy")
    s.instantiate()
    s.setupExperiment(startTime=0.0, stopTime=STOP)
    s.enterInitializationMode()
    for name, value in inputs.items():
        s.setReal([by_name[name].valueReference], [value])
    s.exitInitializationMode()

    def outputs():
        return [float(getattr(s, get[by_name[n].type])([by_name[n].valueReference])[0]) for n in names]

    rows = [outputs()]
    for k in range(round(STOP / H)):
        s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        rows.append(outputs())
    s.terminate()
    s.freeInstance()
    shutil.rmtree(d, ignore_errors=True)
    return np.array(rows)


def test_every_fmu_runs_in_fmi_sim_as_in_fmpy(tmp_path):
    for fmu in _fmus():
        out = tmp_path / f"{fmu.parent.name}_{fmu.stem}.csv"
        inputs = held_inputs(fmu)
        r = run_fmi_sim(fmu, out, inputs)
        assert r.returncode == 0, f"{fmu}: exit {r.returncode}\n{r.stderr[-3000:]}"
        with open(out, newline="") as f:
            header, *rows = list(csv.reader(f))
        data = np.array(rows, dtype=float)
        n = round(STOP / H)
        assert data.shape == (n + 1, len(header)), (fmu, data.shape)
        assert np.allclose(data[:, 0], np.arange(n + 1) * H, rtol=0, atol=1e-12), fmu  # the 1 ms grid
        want = fmpy_rows(fmu, header[1:], inputs)
        err = float(np.max(np.abs(data[:, 1:] - want))) if header[1:] else 0.0
        moving = int(np.sum(np.ptp(want, axis=0) > 0))
        print(f"fmi-sim {fmu.parent.name}/{fmu.name}: {n} steps, {len(header) - 1} outputs "
              f"({moving} not constant), max |fmi-sim - fmpy| {err:.3g}")
        assert err <= TOL, fmu


def test_missing_interpreter_is_an_error_exit_not_a_signal(tmp_path):
    for hide, what in (([VENV], "site-packages"), ([VENV, BASE], "libpython")):
        out = tmp_path / "refused.csv"
        r = run_fmi_sim(fmu_file("Trajectory"), out, hide=hide)
        assert r.returncode == 1, f"exit {r.returncode} (negative: a signal)\n{r.stderr[-3000:]}"
        assert "no usable Python" in r.stderr and "slfm_python.txt" in r.stderr, r.stderr
        assert f"{what} " in r.stderr and "Fix: set SLFM_PYTHON" in r.stderr, r.stderr


def test_slfm_python_in_fmi_sim(tmp_path):
    """The build's paths hidden, the environment moved: fmi-sim runs the FMU with SLFM_PYTHON."""
    (tmp_path / "other").mkdir()
    moved = moved_python(tmp_path / "other")
    out = tmp_path / "moved.csv"
    r = run_fmi_sim(fmu_file("Trajectory"), out, hide=[VENV, BASE], binds=moved["binds"],
                    env=dict(ENV, SLFM_PYTHON=str(moved["env"])))
    assert r.returncode == 0, r.stderr[-3000:]
    assert len(out.read_text().splitlines()) == round(STOP / H) + 2
