"""The loader's direct path for fmi2GetReal/fmi2SetReal/fmi2DoStep (components/native/py_calls.c):
the status inquiries it answers itself, a reset instance, and an exception that escapes a block."""
from __future__ import annotations

import ctypes
import gc

import pytest
from conftest import fmu_file
from fmpy import read_model_description

from orchestrator.slave import Extracted, Slave


class _Info:
    def __init__(self, path):
        md = read_model_description(str(path))
        self.guid, self.model_identifier = md.guid, md.coSimulation.modelIdentifier
        self.vr = {v.name: v.valueReference for v in md.modelVariables}


@pytest.fixture
def impedance():
    path = fmu_file("Impedance")
    info = _Info(path)
    s = Slave("fastpath", info, Extracted().get(path))
    s.instantiate()
    s.setup(0.0, 10.0)
    s.enter_init()
    s.exit_init()
    yield s, info.vr
    s.close()


def _real(s, vr, name):
    return s.get_values("Real", [vr[name]])[0]


def _block_object(model: str, instance: str):
    gc.collect()
    return next(o for o in gc.get_objects()
                if type(o).__name__ == model and getattr(o, "instance_name", None) == instance)


def test_the_step_status_inquiries_follow_the_steps(impedance):
    s, vr = impedance
    real, boolean = ctypes.c_double(), ctypes.c_int(7)
    for k in range(3):
        assert s.doStep(s.c, k * 1e-3, 1e-3, 1) == 0
    assert s.fmu.dll.fmi2GetRealStatus(s.c, 2, ctypes.byref(real)) == 0  # fmi2LastSuccessfulTime
    assert real.value == 2e-3 + 1e-3
    assert s.fmu.dll.fmi2GetBooleanStatus(s.c, 3, ctypes.byref(boolean)) == 0  # fmi2Terminated
    assert boolean.value == 0
    s.set_values("Real", [vr["f_e"]], [1.0])
    assert s.doStep(s.c, 3e-3, 1e-3, 1) == 0
    assert _real(s, vr, "y_r") != 0.0, "the input set on this path reached the block"


def test_a_reset_instance_is_the_new_object(impedance):
    s, vr = impedance
    s.set_values("Real", [vr["f_e"]], [1.0])
    for k in range(5):
        assert s.doStep(s.c, k * 1e-3, 1e-3, 1) == 0
    assert _real(s, vr, "y_r") != 0.0
    assert s.fmu.dll.fmi2Reset(s.c) == 0
    assert _real(s, vr, "y_r") == 0.0 and _real(s, vr, "f_e") == 0.0  # start values of the new object
    s.setup(0.0, 10.0)
    s.enter_init()
    s.exit_init()
    s.set_values("Real", [vr["f_e"]], [1.0])  # into the new object, or y_r would stay at 0
    assert s.doStep(s.c, 0.0, 1e-3, 1) == 0
    assert _real(s, vr, "y_r") != 0.0


def test_a_reset_instance_forgets_the_last_runs_step_status(impedance):
    s, vr = impedance
    real, boolean = ctypes.c_double(), ctypes.c_int(7)
    _block_object("Impedance", "fastpath").do_step = lambda t, h: False  # the block declines
    assert s.doStep(s.c, 0.0, 1e-3, 1) == 2  # fmi2Discard
    assert s.fmu.dll.fmi2GetBooleanStatus(s.c, 3, ctypes.byref(boolean)) == 0 and boolean.value == 1
    assert s.fmu.dll.fmi2Reset(s.c) == 0
    assert s.fmu.dll.fmi2GetRealStatus(s.c, 2, ctypes.byref(real)) == 0  # fmi2LastSuccessfulTime
    assert real.value != real.value, "a reset instance has made no step: NaN, as before its first"
    assert s.fmu.dll.fmi2GetBooleanStatus(s.c, 3, ctypes.byref(boolean)) == 0  # fmi2Terminated
    assert boolean.value == 0, "the declined step belongs to the run before the reset"


def test_an_exception_escaping_the_block_fails_the_instance_with_a_reason(impedance):
    s, vr = impedance

    def boom(vrs):
        raise RuntimeError("boom in get_real")

    _block_object("Impedance", "fastpath").get_real = boom  # the base would never let it out
    out = (ctypes.c_double * 1)()
    vrs = (ctypes.c_uint * 1)(vr["y_r"])
    assert s.getReal(s.c, vrs, 1, out) == 3  # fmi2Error, not fmi2Fatal: the instance stays valid
    assert any("fmi2GetReal: the block raised RuntimeError('boom in get_real')" in m for m in s.log)
    assert s.doStep(s.c, 0.0, 1e-3, 1) == 3, "failed: FMI's error state"
