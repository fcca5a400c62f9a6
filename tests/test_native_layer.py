"""The shared FMI layer of the native FMUs (components/native/fmi2), against
every FMU in fmus/native/: FMI 2.0's call sequence, variability and
causality rules, value references, NULL arguments, logging, and the FMU state
format (round trip bit for bit; foreign, truncated or altered bytes refused
with the instance unchanged).  The rules and their semantics are the Python
FMUs' (docs/fmi-rules.md): a broken rule is refused (fmi2Error, one line, the
instance unchanged and usable), a block failure is sticky; the catalogue
tests/test_catalogue_fmu.py holds both kinds of FMU to the same cases."""
from __future__ import annotations

import ctypes
import math
import pickle
import struct

import numpy as np
import pytest
from fmi_cases import fnv1a64
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from native_support import NATIVE_DIR, native_fmu, native_models, smooth_inputs

# the source tree's blocks and whatever else fmus/native/ holds
MODELS = sorted(set(native_models()) | {p.stem for p in NATIVE_DIR.glob("*.fmu")})
H = 1e-3


class Instance:
    """One instance through fmpy, with a logger that keeps the raw bytes the FMU passes."""

    def __init__(self, model: str, unzip: str, name: str = "layer", guid: str | None = None):
        path = native_fmu(model)
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=guid or self.md.guid, unzipDirectory=unzip, modelIdentifier=model,
                             instanceName=name)
        self.log: list[tuple[int, bytes | None, bytes | None]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: self.log.append((st, cat, msg)))
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        cb.stepFinished = defaultCallbacks.stepFinished
        cb.componentEnvironment = None
        self._cb = cb
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.c = ctypes.c_void_p(self.fmu.component)
        self.inputs = smooth_inputs(path, 200)

    def text(self) -> str:
        return "\n".join(m.decode() for _, _, m in self.log if m)

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def first(self, *causalities: str, variability: str | None = None):
        """The first Real or Integer variable of the first causality that has one."""
        for causality in causalities:
            for v in self.md.modelVariables:
                if v.causality == causality and (variability is None or v.variability == variability) \
                        and v.type in ("Real", "Integer"):
                    return v
        pytest.skip(f"no {' or '.join(causalities)} variable")

    def set(self, v, value) -> None:
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        else:
            self.fmu.setInteger([v.valueReference], [int(value)])

    def get(self, v):
        return (self.fmu.getReal if v.type == "Real" else self.fmu.getInteger)([v.valueReference])[0]

    def init(self) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, k: int) -> None:
        for name, values in self.inputs.items():
            self.fmu.setReal([self.vr(name)], [values[k % len(values)]])
        self.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)

    def outputs(self) -> list:
        return [self.get(v) for v in self.md.modelVariables if v.causality == "output"]

    def free(self) -> None:
        self.fmu.freeInstance()


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    dirs = {}

    def get(model: str) -> str:
        if model not in dirs:
            dirs[model] = extract(str(native_fmu(model)), str(tmp_path_factory.mktemp(model)))
        return dirs[model]

    return get


@pytest.fixture
def make(unzipped):
    made: list[Instance] = []

    def new(model: str, **kw) -> Instance:
        inst = Instance(model, unzipped(model), **kw)
        made.append(inst)
        return inst

    yield new
    for inst in made:
        inst.free()


def refused(call, *args):
    with pytest.raises(FMICallException) as info:
        call(*args)
    return info.value.status


# -- the interface -------------------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_same_variables_as_the_python_fmu(model):
    """vars.h and the modelDescription come from the Python facade: every attribute matches."""
    from conftest import fmu_file

    py, na = read_model_description(str(fmu_file(model))), read_model_description(str(native_fmu(model)))

    def key(v):
        return (v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.unit,
                v.description)

    # beyond the Python FMU's: only a Model Exchange interface's locals (tests/test_model_exchange.py)
    n = len(py.modelVariables)
    assert [key(v) for v in na.modelVariables[:n]] == [key(v) for v in py.modelVariables]
    assert all(v.causality == "local" for v in na.modelVariables[n:])
    assert (len(na.modelVariables) > n) == (na.modelExchange is not None)
    assert {u.name for u in py.unitDefinitions} <= {u.name for u in na.unitDefinitions}
    assert na.guid != py.guid and na.coSimulation.modelIdentifier == model
    assert na.coSimulation.canGetAndSetFMUstate and na.coSimulation.canSerializeFMUstate


# -- instantiation -----------------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_wrong_guid_gives_null_and_a_log_line(model, unzipped):
    with pytest.raises(Exception, match="Failed to instantiate"):
        Instance(model, unzipped(model), guid="{00000000-0000-0000-0000-000000000000}")


@pytest.mark.parametrize("model", MODELS)
def test_wrong_guid_is_logged(model, unzipped):
    md = read_model_description(str(native_fmu(model)))
    lib = ctypes.CDLL(f"{unzipped(model)}/binaries/linux64/{model}.so")
    seen = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: seen.append((st, cat, msg)))
    cb.allocateMemory = defaultCallbacks.allocateMemory
    cb.freeMemory = defaultCallbacks.freeMemory
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    c = lib.fmi2Instantiate(b"g", 1, b"{not-this-one}", b"", ctypes.byref(cb), 0, 1)
    assert c is None
    ((st, cat, msg),) = seen
    assert st == 3 and cat == b"logStatusError" and b"{not-this-one}" in msg and md.guid.encode() in msg
    me = lib.fmi2Instantiate(b"me", 0, md.guid.encode(), b"", ctypes.byref(cb), 0, 1)  # Model Exchange
    if md.modelExchange is None:
        assert me is None
    else:  # the blocks that declare it (tests/test_model_exchange.py)
        lib.fmi2FreeInstance(ctypes.c_void_p(me))
    assert lib.fmi2Instantiate(b"null", 1, None, None, None, 0, 0) is None  # NULL GUID, no callbacks: no crash


# -- the call sequence ---------------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_call_sequence(model, make):
    a = make(model)
    a.fmu.setupExperiment(startTime=0.0)
    a.fmu.enterInitializationMode()
    assert refused(a.fmu.doStep, 0.0, H) == 3
    assert ("fmi2DoStep: not allowed in initialization mode; allowed only after fmi2ExitInitializationMode"
            in a.text())
    a.fmu.exitInitializationMode()  # a refusal: the instance goes on
    a.step(0)

    b = make(model)  # the ExitInitializationMode without EnterInitializationMode
    assert refused(b.fmu.exitInitializationMode) == 3
    assert "fmi2ExitInitializationMode: not allowed in instantiated; allowed only in initialization mode" in b.text()
    assert refused(b.fmu.terminate) == 3  # nothing to wind up yet
    assert "fmi2Terminate: not allowed in instantiated" in b.text()
    b.init()

    c = make(model)
    c.init()
    c.step(0)
    c.fmu.terminate()
    out = c.outputs()  # fmi2Get* works after fmi2Terminate
    x = c.first("input", "parameter")
    assert refused(c.set, x, 0.0) == 3 and "cannot be set after fmi2Terminate" in c.text()
    assert refused(c.fmu.doStep, H, H) == 3
    assert c.outputs() == out
    c.fmu.reset()  # and fmi2Reset starts over
    c.init()
    c.step(0)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("call", ["fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                                  "fmi2SetupExperiment"])
def test_initialisation_calls_in_step_mode_are_refused(model, make, call):
    a = make(model)
    a.init()
    fn = {"fmi2EnterInitializationMode": a.fmu.enterInitializationMode,
          "fmi2ExitInitializationMode": a.fmu.exitInitializationMode,
          "fmi2SetupExperiment": lambda: a.fmu.setupExperiment(startTime=0.0)}[call]
    before = a.outputs()
    assert refused(fn) == 3
    assert f"{call}: not allowed in step mode" in a.text()
    assert a.outputs() == before
    a.step(0)  # refused, not failed: stepping goes on


@pytest.mark.parametrize("model", MODELS)
def test_terminate_in_initialisation_mode_winds_down(model, make):
    a = make(model)
    a.fmu.setupExperiment(startTime=0.0)
    a.fmu.enterInitializationMode()
    a.fmu.terminate()
    assert refused(a.fmu.terminate) == 3 and "fmi2Terminate: not allowed in terminated" in a.text()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("args, culprit", [
    ((False, 0.0, 0.0, True, -1.0), "stopTime = -1.0 is not a finite time at or after startTime = 0.0"),
    ((True, 0.0, 0.0, False, 0.0), "tolerance = 0.0 is not positive and finite"),
    ((False, 0.0, math.inf, False, 0.0), "startTime = inf is not finite"),
])
def test_setup_experiment_arguments(model, make, args, culprit):
    a = make(model)
    lib = a.fmu.dll
    tol_defined, tol, start, stop_defined, stop = args
    assert lib.fmi2SetupExperiment(a.c, tol_defined, ctypes.c_double(tol), ctypes.c_double(start), stop_defined,
                                   ctypes.c_double(stop)) == 3
    assert culprit in a.text()
    a.init()  # refused, not failed
    a.step(0)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_step_size_must_be_finite_and_positive(model, make, h):
    a = make(model)
    a.init()
    before = a.outputs()
    assert refused(a.fmu.doStep, 0.0, h) == 3
    assert f"fmi2DoStep: communication step size h = {h!r}: it must be positive and finite" in a.text()
    assert a.outputs() == before
    a.step(0)  # a refusal: the instance is unchanged and usable


@pytest.mark.parametrize("model", MODELS)
def test_non_finite_time_is_refused(model, make):
    a = make(model)
    a.init()
    assert refused(a.fmu.doStep, math.nan, H) == 3
    assert "currentCommunicationPoint = nan is not finite" in a.text()
    a.step(0)


@pytest.mark.parametrize("model", MODELS)
def test_a_block_failure_is_sticky_until_reset_or_rollback(model, make):
    """A non-finite input is a failure, not a refusal: FMI's error state."""
    a = make(model)
    u = a.first("input")
    if u.type != "Real":
        pytest.skip("no Real input")
    a.init()
    a.step(0)
    saved = a.fmu.getFMUState()
    out = a.outputs()
    a.fmu.setReal([u.valueReference], [math.nan])
    assert refused(a.fmu.doStep, H, H) == 3
    assert f"input {u.name} = nan is not finite" in a.text()
    n = len(a.log)
    assert refused(a.fmu.doStep, H, H) == 3  # failed: refused without a new line
    assert refused(a.fmu.setReal, [u.valueReference], [0.0]) == 3
    assert refused(a.fmu.exitInitializationMode) == 3
    assert len(a.log) == n
    assert a.outputs() == out  # fmi2Get* still answers
    a.fmu.setFMUState(saved)  # a rollback to before the failure clears it
    a.step(1)
    a.fmu.setReal([u.valueReference], [math.nan])
    assert refused(a.fmu.doStep, 2 * H, H) == 3
    a.fmu.terminate()  # winds a failed instance down
    a.fmu.reset()  # and starts over
    a.init()
    a.step(0)
    a.fmu.freeFMUState(saved)


# -- variability and causality ------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_fixed_parameter_cannot_be_set_after_initialisation(model, make):
    a = make(model)
    p = a.first("parameter", variability="fixed")
    start = a.get(p)
    a.set(p, start)  # allowed before initialisation
    a.init()
    assert refused(a.set, p, start) == 3
    assert (f"{p.name} (value reference {p.valueReference}) is a fixed parameter: settable only before "
            "fmi2ExitInitializationMode, not in step mode") in a.text()
    assert a.get(p) == start
    a.step(0)


@pytest.mark.parametrize("model", MODELS)
def test_output_cannot_be_set(model, make):
    a = make(model)
    y = a.first("output")
    assert refused(a.set, y, 1.0) == 3
    assert f"{y.name} (value reference {y.valueReference}) is an output" in a.text()


@pytest.mark.parametrize("model", MODELS)
def test_a_refused_set_changes_nothing(model, make):
    a = make(model)
    x, y = a.first("input", "parameter"), a.first("output")
    old = a.get(x)
    if x.type != y.type:
        pytest.skip("input and output of different types")
    with pytest.raises(FMICallException):
        (a.fmu.setReal if x.type == "Real" else a.fmu.setInteger)([x.valueReference, y.valueReference], [7, 7])
    assert a.get(x) == old


@pytest.mark.parametrize("model", MODELS)
def test_inputs_may_be_set_while_stepping(model, make):
    a = make(model)
    a.init()
    for k in range(5):
        a.step(k)
    assert all(math.isfinite(v) for v in a.outputs())


# -- value references and NULL arguments --------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_unknown_value_reference(model, make):
    a = make(model)
    bad = len(a.md.modelVariables) + 7
    for call in (a.fmu.getReal, a.fmu.getInteger, a.fmu.getBoolean):
        assert refused(call, [bad]) == 3
    assert f"fmi2GetReal: no Real variable with value reference {bad}" in a.text()
    a.init()
    a.step(0)  # refusals, not failures
    assert refused(a.fmu.setReal, [bad], [0.0]) == 3
    a.step(1)
    y = a.first("output")
    if y.type == "Real":
        assert refused(a.fmu.getInteger, [y.valueReference]) == 3
        assert f"no Integer variable with value reference {y.valueReference} ({y.name} is a Real)" in a.text()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", [b"", b"  "])
def test_blank_instance_name_is_refused(model, unzipped, name):
    md = read_model_description(str(native_fmu(model)))
    lib = ctypes.CDLL(f"{unzipped(model)}/binaries/linux64/{model}.so")
    seen = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: seen.append(msg))
    cb.allocateMemory = defaultCallbacks.allocateMemory
    cb.freeMemory = defaultCallbacks.freeMemory
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    assert lib.fmi2Instantiate(name, 1, md.guid.encode(), b"", ctypes.byref(cb), 0, 1) is None
    assert len(seen) == 1 and b"instanceName is empty" in seen[0]


@pytest.mark.parametrize("model", MODELS)
def test_null_arguments(model, make):
    a = make(model)
    lib = a.fmu.dll
    one = (ctypes.c_uint * 1)(0)
    assert lib.fmi2GetReal(a.c, None, 1, None) == 3
    assert lib.fmi2SetReal(a.c, one, 1, None) == 3
    assert lib.fmi2GetReal(a.c, None, 0, None) == 0  # nothing asked, nothing done
    assert lib.fmi2DoStep(None, ctypes.c_double(0.0), ctypes.c_double(H), 1) == 3
    assert lib.fmi2GetFMUstate(a.c, None) == 3
    assert lib.fmi2SetFMUstate(a.c, None) == 3
    assert lib.fmi2SerializedFMUstateSize(a.c, None, None) == 3
    assert lib.fmi2DeSerializeFMUstate(a.c, None, 0, None) == 3
    assert lib.fmi2FreeFMUstate(a.c, None) == 3
    lib.fmi2FreeInstance(None)
    assert all(cat and msg for _, cat, msg in a.log)
    assert len([1 for st, _, _ in a.log if st == 3]) == 7  # each refusal said why (the NULL instance on stderr)


@pytest.mark.parametrize("model", MODELS)
def test_functions_the_fmu_does_not_provide_are_refused_with_a_line(model, make):
    a = make(model)
    a.init()
    lib = a.fmu.dll
    vr, order, val = (ctypes.c_uint * 1)(0), (ctypes.c_int * 1)(1), (ctypes.c_double * 1)(0.0)
    calls = {"fmi2CancelStep": lambda: lib.fmi2CancelStep(a.c),
             "fmi2SetRealInputDerivatives": lambda: lib.fmi2SetRealInputDerivatives(a.c, vr, 1, order, val),
             "fmi2GetRealOutputDerivatives": lambda: lib.fmi2GetRealOutputDerivatives(a.c, vr, 1, order, val),
             "fmi2GetDirectionalDerivative": lambda: lib.fmi2GetDirectionalDerivative(a.c, vr, 1, vr, 1, val, val)}
    for name, call in calls.items():
        a.log.clear()
        assert call() == 3, name
        ((st, _, msg),) = a.log
        assert st == 3 and f"{name}: not supported".encode() in msg
    a.step(0)  # refusals


@pytest.mark.parametrize("model", MODELS)
def test_log_lines_are_never_null_and_percent_is_doubled(model, make):
    a = make(model, name="odd%s%d")
    with pytest.raises(FMICallException):
        a.fmu.getReal([10_000])
    (st, cat, msg), = a.log
    assert st == 3 and cat == b"logStatusError"
    assert b"'odd%%s%%d'" in msg  # a host that formats the message prints the name as given


# -- the FMU state ---------------------------------------------------------------------------

def _run(a: Instance, k0: int, n: int) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + n):
        a.step(k)
        rows.append(a.outputs())
    return np.array(rows)


@pytest.mark.parametrize("model", MODELS)
def test_state_round_trip_is_bit_identical(model, make):
    a = make(model)
    a.init()
    _run(a, 0, 50)
    s = a.fmu.getFMUState()
    blob = a.fmu.serializeFMUState(s)
    first = _run(a, 50, 50)
    a.fmu.setFMUState(s)
    again = _run(a, 50, 50)
    restored = a.fmu.deSerializeFMUstate(blob)
    a.fmu.setFMUState(restored)
    third = _run(a, 50, 50)
    assert np.array_equal(first, again) and np.array_equal(first, third)
    assert bytes(a.fmu.serializeFMUState(restored)) == bytes(blob)
    b = make(model)  # another instance, same FMU, takes it too
    b.init()
    b.fmu.setFMUState(b.fmu.deSerializeFMUstate(blob))
    assert np.array_equal(_run(b, 50, 50), first)
    a.fmu.freeFMUState(s)
    a.fmu.freeFMUState(restored)


def _reseal(blob: bytes) -> bytes:
    """Recompute the FNV-1a checksum after an edit, as a forger would."""
    body = blob[:-8]
    return body + struct.pack("<Q", fnv1a64(body))


def _bad_states(blob: bytes, model: str, unzipped) -> dict[str, bytes]:
    flip = lambda i: blob[:i] + bytes([blob[i] ^ 0x01]) + blob[i + 1:]  # noqa: E731
    n = len(blob)
    bad = {
        "empty": b"",
        "short": blob[:40],
        "truncated by one": blob[:-1],
        "one byte more": blob + b"\0",
        "magic": flip(0),
        "version": flip(8),
        "guid": flip(20),
        "length": flip(56),
        "payload": flip(64 + 20),
        "last payload byte": flip(n - 9),
        "checksum": flip(n - 1),
        "pickle": pickle.dumps({"vars": {}, "failed": False}),
        "zeros": bytes(n),
        "resealed version": _reseal(blob[:8] + struct.pack("<I", struct.unpack_from("<I", blob, 8)[0] + 1)
                                    + blob[12:]),
        "resealed flags": _reseal(blob[:64] + struct.pack("<I", 5) + blob[68:]),
        "resealed variable count": _reseal(blob[:72] + struct.pack("<I", 999) + blob[76:]),
        "resealed mode": _reseal(blob[:80] + struct.pack("<I", 3) + blob[84:]),
        "resealed guid": _reseal(blob[:17] + b"X" + blob[18:]),
    }
    for other in MODELS:
        if other != model:
            o = Instance(other, unzipped(other))
            try:
                bad[f"state of {other}"] = bytes(o.fmu.serializeFMUState(o.fmu.getFMUState()))
            finally:
                o.free()
    return bad


@pytest.mark.parametrize("model", MODELS)
def test_foreign_truncated_or_altered_state_is_refused(model, make, unzipped):
    a = make(model)
    a.init()
    _run(a, 0, 20)
    blob = bytes(a.fmu.serializeFMUState(a.fmu.getFMUState()))
    reference = make(model)
    reference.init()
    _run(reference, 0, 20)
    for what, bad in _bad_states(blob, model, unzipped).items():
        a.log.clear()
        with pytest.raises(FMICallException):
            a.fmu.deSerializeFMUstate(bad)
        assert len(a.log) == 1 and a.log[0][0] == 3 and b"fmi2DeSerializeFMUstate" in a.log[0][2], what
        # the instance is as it was: not failed, and on the same trajectory
        assert bytes(a.fmu.serializeFMUState(a.fmu.getFMUState())) == blob, what
    assert np.array_equal(_run(a, 20, 20), _run(reference, 20, 20))


@pytest.mark.parametrize("model", MODELS)
def test_a_state_object_of_another_fmu_is_refused(model, make):
    others = [m for m in MODELS if m != model]
    if not others:
        pytest.skip("one native FMU only")
    a, b = make(model), make(others[0])
    a.init()
    b.init()
    foreign = b.fmu.getFMUState()
    with pytest.raises(FMICallException):
        a.fmu.setFMUState(foreign)
    assert "not an FMU state of this FMU" in a.text()
    with pytest.raises(FMICallException):
        a.fmu.serializeFMUState(foreign)
    a.step(0)  # refused, not failed
    b.fmu.freeFMUState(foreign)


@pytest.mark.parametrize("model", MODELS)
def test_a_state_brings_back_the_mode(model, make):
    """As in the Python FMUs: a state taken while stepping, restored after fmi2Terminate, steps again."""
    a = make(model)
    a.init()
    a.step(0)
    s = a.fmu.getFMUState()
    a.step(1)
    a.fmu.terminate()
    assert refused(a.fmu.doStep, 2 * H, H) == 3
    a.fmu.setFMUState(s)
    a.step(1)
    a.fmu.freeFMUState(s)


@pytest.mark.parametrize("model", MODELS)
def test_a_state_of_the_other_phase_is_refused(model, make):
    """A state taken before initialisation does not fit an initialised instance, nor the other way round."""
    a, b = make(model), make(model)
    early = a.fmu.getFMUState()
    b.init()
    late = b.fmu.getFMUState()
    out = b.outputs()
    assert refused(b.fmu.setFMUState, early) == 3 and "a state saved before initialisation" in b.text()
    assert refused(a.fmu.setFMUState, late) == 3 and "a state saved after initialisation" in a.text()
    assert b.outputs() == out
    b.step(0)
    a.init()
    a.fmu.freeFMUState(early)
    b.fmu.freeFMUState(late)


@pytest.mark.parametrize("model", MODELS)
def test_serialisation_buffer_of_exactly_the_size(model, make):
    a = make(model)
    lib = a.fmu.dll
    s = a.fmu.getFMUState()
    n = ctypes.c_size_t()
    assert lib.fmi2SerializedFMUstateSize(a.c, s, ctypes.byref(n)) == 0
    for size in (n.value - 1, n.value + 1):
        buf = (ctypes.c_char * (n.value + 1))()
        assert lib.fmi2SerializeFMUstate(a.c, s, buf, size) == 3
        assert f"a buffer of {size} bytes for a state of {n.value}" in a.text()
    buf = (ctypes.c_char * n.value)()
    assert lib.fmi2SerializeFMUstate(a.c, s, buf, n.value) == 0
    a.fmu.freeFMUState(s)
