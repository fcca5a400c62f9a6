"""Each native block against its Python FMU, on the inputs the block was given in
the all-Python paper runs (tests/native_support.py): every output within 1e-10
in SI units over the whole run (printed with -s), and the same refusal, in the
same words, of a bad parameter."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import fmu_file
from fmu_driver import init_refused_log
from native_support import drive, native_fmu, native_models, recorded_inputs

TOL = 1e-10
# component of the paper scenarios -> model; the plant, TTARC and the observer have
# their own files (tests/test_native_plant.py, test_native_ttarc.py, test_native_observer.py)
PAPER_COMPONENTS = {"traj": "Trajectory", "imp": "Impedance"}
CASES = [(sc, comp) for sc in ("paper_soft", "paper_stiff") for comp, model in PAPER_COMPONENTS.items()
         if model in native_models()]


@pytest.mark.parametrize("scenario, component", CASES)
def test_native_block_matches_python_on_recorded_inputs(scenario, component):
    rec = recorded_inputs(scenario, component)
    python = drive(fmu_file(rec.model), rec.params, rec.inputs, steps=rec.steps)
    native = drive(native_fmu(rec.model), rec.params, rec.inputs, steps=rec.steps)
    err = {k: float(np.max(np.abs(python[k] - native[k]))) for k in python}
    print(f"{scenario} {component} ({rec.model}, {rec.steps} steps) max |python - native|: "
          + ", ".join(f"{k} {v:.3g}" for k, v in err.items()))
    assert set(native) == set(python)
    assert all(v <= TOL for v in err.values()), err
    assert any(np.ptp(v) > 0 for v in python.values())  # the run exercised the block


@pytest.mark.skipif("Impedance" not in native_models(), reason="no native Impedance in this tree")
def test_native_impedance_force_gate_matches_python():
    """The force gate of the impedance filter (off by default): the same filter in C."""
    rec = recorded_inputs("paper_soft", "imp")
    params = {**rec.params, "f_gate": 0.02}
    python = drive(fmu_file(rec.model), params, rec.inputs, steps=rec.steps)
    native = drive(native_fmu(rec.model), params, rec.inputs, steps=rec.steps)
    ungated = drive(fmu_file(rec.model), rec.params, rec.inputs, steps=rec.steps)
    assert all(float(np.max(np.abs(python[k] - native[k]))) <= TOL for k in python)
    assert np.max(np.abs(python["ddy_r"] - ungated["ddy_r"])) > 0.1  # the gate acted


BAD = {
    "Trajectory": [{"v_max": 0.0}, {"a_max": -1.0}, {"half_period": 0.0}, {"y_high": math.nan},
                   {"t_first": math.inf}, {"half_period": 0.5}],
    "Impedance": [{"M_d": 0.0}, {"B_d": -1.0}, {"K_d": 0.0}, {"l": -0.2}, {"K_d": math.nan}, {"f_e": math.nan},
                  {"f_gate": -0.01}, {"f_gate": math.inf}],
}


@pytest.mark.parametrize("model, params", [(m, p) for m, ps in BAD.items() if m in native_models() for p in ps])
def test_bad_parameter_refused_in_the_python_words(model, params):
    python = init_refused_log(fmu_file(model), **params)
    native = init_refused_log(native_fmu(model), **params)
    line = native.strip().splitlines()[-1]
    assert line.startswith(f"{model} 'bad' at fmi2ExitInitializationMode: "), line
    assert line in python, (line, python)
