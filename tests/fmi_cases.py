"""The FMU-interface part of the bad-input catalogue (issue 12), run against one FMU.

    python tests/fmi_cases.py FMU MARKER_DIR [FIRST_CASE]

Each case drives a fresh instance to a mode through fmpy's low-level entry
points (the ctypes functions of the FMU's binary), makes one call that breaks
an FMI 2.0 rule, and prints one JSON line: the status it got, the error lines
the FMU logged during that call, whether the instance was unchanged and still
usable afterwards.  A case that crashes the process prints nothing, so
tests/test_catalogue_fmu.py runs this in a subprocess and starts it again
after the case that killed it.
"""
from __future__ import annotations

import hashlib
import json
import math
import pickle
import shutil
import struct
import sys
from ctypes import byref, c_char, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

UNKNOWN_VR = 4242
WRONG_GUID = "{00000000-1111-2222-3333-444444444444}"


class Marker:
    """Unpickling this creates ``path``: proof that a state decoder ran pickle."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def crafted_pickle(marker: Path) -> bytes:
    return pickle.dumps(Marker(str(marker)))


def wrap(guid: str, payload: bytes, version: int = 1) -> bytes:
    """``payload`` in the envelope of components/fmi/state_format.py, checksum valid."""
    g = guid.encode()
    body = struct.pack("<8sHH", b"SLFMSTAT", version, len(g)) + g + struct.pack("<Q", len(payload)) + payload
    return body + hashlib.sha256(body).digest()


class Instance:
    """One instance of the FMU, driven call by call; statuses returned, never raised."""

    def __init__(self, fmu: FMU2Slave, md, uri: str, log: list):
        self.fmu, self.md, self.uri, self.log = fmu, md, uri, log
        self.dll = fmu.dll
        self.c = None

    def instantiate(self, name=b"cat", typ=1, guid: str | None = "", uri: str | None = "") -> bool:
        guid = self.md.guid if guid == "" else guid
        uri = self.uri if uri == "" else uri
        f = self.dll.fmi2Instantiate
        f.restype = c_void_p
        self.c = f(name, typ, guid.encode() if guid is not None else None,
                   uri.encode() if uri is not None else None, byref(CALLBACKS), 0, 0)
        return bool(self.c)

    def to(self, mode: str) -> None:
        """instantiated, init, step or terminated; raises if the FMU refuses a valid call."""
        steps = ["instantiated", "init", "step", "terminated"]
        if not self.instantiate():
            raise RuntimeError("a valid fmi2Instantiate failed")
        for m in steps[1:steps.index(mode) + 1]:
            if m == "init":
                self.ok(self.dll.fmi2SetupExperiment(self.c, 0, 0.0, 0.0, 0, 0.0), "setup")
                self.ok(self.dll.fmi2EnterInitializationMode(self.c), "enter")
            elif m == "step":
                self.ok(self.dll.fmi2ExitInitializationMode(self.c), "exit")
            else:
                self.ok(self.dll.fmi2Terminate(self.c), "terminate")

    @staticmethod
    def ok(status: int, what: str) -> None:
        if status > 1:
            raise RuntimeError(f"valid call {what} returned {status}")

    def reals(self):
        """Every Real variable's value (None if the FMU will not say)."""
        vrs = [v.valueReference for v in self.md.modelVariables if v.type == "Real"]
        buf = (c_double * len(vrs))()
        s = self.dll.fmi2GetReal(self.c, (c_uint * len(vrs))(*vrs), len(vrs), buf)
        return [x if math.isfinite(x) else repr(x) for x in buf] if s <= 1 else None

    def step(self, t: float = 0.0, h: float | None = None) -> int:
        return self.dll.fmi2DoStep(self.c, t, h if h is not None else STEP, 1)

    def get(self, typ: str, vr: int) -> int:
        ctype = c_double if typ == "Real" else c_int
        return getattr(self.dll, f"fmi2Get{typ}")(self.c, (c_uint * 1)(vr), 1, (ctype * 1)())

    def set(self, typ: str, vr: int, value=1.0) -> int:
        ctype = c_double if typ == "Real" else c_int
        return getattr(self.dll, f"fmi2Set{typ}")(self.c, (c_uint * 1)(vr), 1, (ctype * 1)(value))

    def state_bytes(self) -> bytes:
        st = c_void_p()
        self.ok(self.dll.fmi2GetFMUstate(self.c, byref(st)), "get state")
        n = c_size_t()
        self.ok(self.dll.fmi2SerializedFMUstateSize(self.c, st, byref(n)), "state size")
        buf = (c_char * n.value)()
        self.ok(self.dll.fmi2SerializeFMUstate(self.c, st, buf, n.value), "serialize")
        self.dll.fmi2FreeFMUstate(self.c, byref(st))
        return bytes(buf)

    def deserialize(self, data: bytes) -> int:
        st = c_void_p()
        s = self.dll.fmi2DeSerializeFMUstate(self.c, (c_char * len(data)).from_buffer_copy(data), len(data),
                                              byref(st))
        if st.value:  # an FMU that accepted the bytes: put the state in, as a host would
            s = max(s, self.dll.fmi2SetFMUstate(self.c, st))
            self.dll.fmi2FreeFMUstate(self.c, byref(st))
        return s

    def free(self) -> None:
        if self.c:
            self.dll.fmi2FreeInstance(self.c)
            self.c = None


class Context:
    """What the cases need to know about the FMU under test."""

    def __init__(self, md, marker_dir: Path):
        self.md, self.marker_dir = md, marker_dir
        self.par_vr, self.par = self._first("parameter")
        self.out_vr, self.out = self._first("output")

    def _first(self, causality: str) -> tuple[int, str]:
        v = next(v for v in self.md.modelVariables if v.causality == causality and v.type == "Real")
        return v.valueReference, v.name


def _envelope_payload(b: bytes) -> bytes | None:
    """The payload of our own state bytes (components/fmi/state_format.py), else None."""
    if b[:8] != b"SLFMSTAT":
        return None
    glen = struct.unpack_from("<H", b, 10)[0]
    return b[12 + glen + 8:-32]


def _flip_last_payload_byte(i, x):
    b = bytearray(i.state_bytes())
    b[-33] ^= 0x01
    return i.deserialize(bytes(b))


def _other_version(i, x):
    b = i.state_bytes()
    payload = _envelope_payload(b)
    if payload is not None:  # a well-formed envelope of format version 2
        return i.deserialize(wrap(x.md.guid, payload, version=2))
    return i.deserialize(b[:8] + bytes([b[8] ^ 0xFF]) + b[9:])


def _other_fmu(i, x):
    payload = _envelope_payload(i.state_bytes())
    return i.deserialize(wrap(WRONG_GUID, payload if payload is not None else b'{"vars":{}}'))


def _edited(mutate):
    """Our own state bytes with the payload edited by ``mutate`` and the envelope
    (checksum included) made valid again: plain data, but not this FMU's state."""
    def action(i, x):
        payload = _envelope_payload(i.state_bytes())
        if payload is None:  # another format: our envelope is foreign to it anyway
            return i.deserialize(wrap(x.md.guid, b'{"vars":{}}'))
        tree = json.loads(payload)
        mutate(tree)
        return i.deserialize(wrap(x.md.guid, json.dumps(tree).encode()))
    return action


def _drop_a_variable(tree):
    tree["vars"].pop(next(iter(tree["vars"])))


def _retype_a_variable(tree):
    tree["vars"][next(iter(tree["vars"]))] = "a string"


def _add_to_the_block_state(tree):
    tree["extra"]["injected"] = [1, 2, 3]


def _small_buffer(i, x):
    st = c_void_p()
    i.ok(i.dll.fmi2GetFMUstate(i.c, byref(st)), "get state")
    n = c_size_t()
    i.ok(i.dll.fmi2SerializedFMUstateSize(i.c, st, byref(n)), "state size")
    buf = (c_char * max(1, n.value // 2))()
    s = i.dll.fmi2SerializeFMUstate(i.c, st, buf, n.value // 2)
    i.dll.fmi2FreeFMUstate(i.c, byref(st))
    return s


_BAD_H = ("h =", "step size", "communicationStepSize", "stepSize")
_STATE = ("DeSerializeFMUstate", "SetFMUstate", "serialized", "serialised", "state")
_VR = (str(UNKNOWN_VR),)
_STEP_OK = "step"

# (name, mode, action(inst, ctx) -> status, culprit: words of which one must be in a
# logged line (or ctx -> words), after: the valid call that must then succeed, None
# when the instance need not be usable)
CASES = [
    # fmi2Instantiate: NULL and a log line
    ("instantiate_wrong_guid", None, lambda i, x: i.instantiate(guid=WRONG_GUID), ("00000000-1111",),
     "instantiate"),
    ("instantiate_null_guid", None, lambda i, x: i.instantiate(guid=None), ("GUID", "guid"), "instantiate"),
    ("instantiate_model_exchange", None, lambda i, x: i.instantiate(typ=0),
     ("fmuType", "ModelExchange", "Model Exchange", "model exchange", "co-simulation"), "instantiate"),
    ("instantiate_empty_name", None, lambda i, x: i.instantiate(name=b""), ("instanceName", "instance name"),
     "instantiate"),
    # value references and types
    ("get_real_unknown_vr", "step", lambda i, x: i.get("Real", UNKNOWN_VR), _VR, _STEP_OK),
    ("set_real_unknown_vr", "step", lambda i, x: i.set("Real", UNKNOWN_VR), _VR, _STEP_OK),
    ("get_integer_unknown_vr", "step", lambda i, x: i.get("Integer", UNKNOWN_VR), _VR, _STEP_OK),
    ("set_integer_unknown_vr", "init", lambda i, x: i.set("Integer", UNKNOWN_VR, 1), _VR, "init"),
    ("get_boolean_unknown_vr", "step", lambda i, x: i.get("Boolean", UNKNOWN_VR), _VR, _STEP_OK),
    ("set_boolean_unknown_vr", "init", lambda i, x: i.set("Boolean", UNKNOWN_VR, 1), _VR, "init"),
    ("get_integer_of_a_real", "step", lambda i, x: i.get("Integer", x.out_vr),
     lambda x: (f"reference {x.out_vr}", x.out), _STEP_OK),
    ("get_real_null_array", "step", lambda i, x: i.dll.fmi2GetReal(i.c, None, 1, (c_double * 1)()),
     ("NULL", "null"), _STEP_OK),
    # fmi2DoStep's arguments
    ("do_step_zero_h", "step", lambda i, x: i.step(h=0.0), _BAD_H, _STEP_OK),
    ("do_step_negative_h", "step", lambda i, x: i.step(h=-STEP), _BAD_H, _STEP_OK),
    ("do_step_nan_h", "step", lambda i, x: i.step(h=math.nan), _BAD_H, _STEP_OK),
    ("do_step_infinite_h", "step", lambda i, x: i.step(h=math.inf), _BAD_H, _STEP_OK),
    ("do_step_nan_time", "step", lambda i, x: i.step(t=math.nan), ("nan",), _STEP_OK),
    # the co-simulation state machine
    ("do_step_before_enter_init", "instantiated", lambda i, x: i.step(), ("DoStep",), "init"),
    ("do_step_in_init_mode", "init", lambda i, x: i.step(), ("DoStep",), "init"),
    ("do_step_after_terminate", "terminated", lambda i, x: i.step(), ("DoStep",), None),
    ("exit_init_twice", "step", lambda i, x: i.dll.fmi2ExitInitializationMode(i.c), ("ExitInitializationMode",),
     _STEP_OK),
    ("enter_init_twice", "init", lambda i, x: i.dll.fmi2EnterInitializationMode(i.c),
     ("EnterInitializationMode",), "init"),
    ("setup_experiment_in_step_mode", "step", lambda i, x: i.dll.fmi2SetupExperiment(i.c, 0, 0.0, 0.0, 0, 0.0),
     ("SetupExperiment",), _STEP_OK),
    ("terminate_before_init", "instantiated", lambda i, x: i.dll.fmi2Terminate(i.c), ("Terminate",), "init"),
    # variability and causality
    ("set_fixed_parameter_in_step_mode", "step", lambda i, x: i.set("Real", x.par_vr, 0.5), lambda x: (x.par,),
     _STEP_OK),
    ("set_output_in_init_mode", "init", lambda i, x: i.set("Real", x.out_vr, 0.5), lambda x: (x.out,), "init"),
    ("set_output_in_step_mode", "step", lambda i, x: i.set("Real", x.out_vr, 0.5), lambda x: (x.out,), _STEP_OK),
    ("set_parameter_after_terminate", "terminated", lambda i, x: i.set("Real", x.par_vr, 0.5),
     lambda x: (x.par,), None),
    # FMU state
    ("deserialize_garbage", "step", lambda i, x: i.deserialize(b"not a state of any FMU " * 8), _STATE, _STEP_OK),
    ("deserialize_empty", "step", lambda i, x: i.deserialize(b""), _STATE, _STEP_OK),
    ("deserialize_truncated", "step", lambda i, x: i.deserialize(i.state_bytes()[:-1]), _STATE, _STEP_OK),
    ("deserialize_corrupted", "step", _flip_last_payload_byte, _STATE, _STEP_OK),
    ("deserialize_other_version", "step", _other_version, _STATE, _STEP_OK),
    ("deserialize_other_fmu", "step", _other_fmu, _STATE, _STEP_OK),
    ("deserialize_raw_pickle", "step", lambda i, x: i.deserialize(crafted_pickle(x.marker_dir / "raw")), _STATE,
     _STEP_OK),
    ("deserialize_wrapped_pickle", "step",
     lambda i, x: i.deserialize(wrap(x.md.guid, crafted_pickle(x.marker_dir / "wrapped"))), _STATE, _STEP_OK),
    ("deserialize_missing_variable", "step", _edited(_drop_a_variable), _STATE, _STEP_OK),
    ("deserialize_mistyped_variable", "step", _edited(_retype_a_variable), _STATE, _STEP_OK),
    ("deserialize_other_block_state", "step", _edited(_add_to_the_block_state), _STATE, _STEP_OK),
    ("serialize_into_a_small_buffer", "step", _small_buffer, ("SerializeFMUstate", "buffer", "size"), _STEP_OK),
    ("set_fmu_state_null", "step", lambda i, x: i.dll.fmi2SetFMUstate(i.c, None), ("NULL", "null", "state"),
     _STEP_OK),
]
CASE_NAMES = [c[0] for c in CASES]


def _logger(env, instance, status, category, message):
    LOG.append((int(status), message.decode("utf-8", "replace") if message else ""))


LOG: list[tuple[int, str]] = []
CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_logger)
CALLBACKS.allocateMemory = defaultCallbacks.allocateMemory
CALLBACKS.freeMemory = defaultCallbacks.freeMemory
STEP = 1e-3


def run_case(fmu, ctx: Context, uri, case) -> dict:
    name, mode, action, culprit, after = case
    md = ctx.md
    culprit = culprit(ctx) if callable(culprit) else culprit
    inst = Instance(fmu, md, uri, LOG)
    try:
        if mode is not None:
            inst.to(mode)
        before = inst.reals() if mode in ("init", "step") else None
        n = len(LOG)
        got = action(inst, ctx)
        status = (0 if got else "null") if mode is None else int(got)
        lines = [m for s, m in LOG[n:] if s >= 3]
        unchanged = inst.reals() == before if before is not None else None
        usable = None
        if after == "instantiate":
            inst.free()
            usable = inst.instantiate()
        elif after == "init":
            usable = inst.dll.fmi2SetupExperiment(inst.c, 0, 0.0, 0.0, 0, 0.0) <= 1 if mode == "instantiated" else True
            usable = usable and (mode != "instantiated" or inst.dll.fmi2EnterInitializationMode(inst.c) <= 1)
            usable = usable and inst.dll.fmi2ExitInitializationMode(inst.c) <= 1
        elif after == "step":
            usable = inst.step() <= 1
        return {"case": name, "status": status, "lines": lines, "culprit": list(culprit), "unchanged": unchanged,
                "usable": usable}
    finally:
        inst.free()


def main(argv: list[str]) -> int:
    path, marker_dir = argv[0], Path(argv[1])
    first = int(argv[2]) if len(argv) > 2 else 0
    md = read_model_description(path)
    unzip = extract(path)
    try:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="cat")
        uri = Path(unzip, "resources").as_uri()
        global STEP
        if md.defaultExperiment is not None and md.defaultExperiment.stepSize:
            STEP = float(md.defaultExperiment.stepSize)
        ctx = Context(md, marker_dir)
        for k, case in enumerate(CASES[first:], start=first):
            print(json.dumps({"start": k, "case": case[0]}), flush=True)
            try:
                result = run_case(fmu, ctx, uri, case)
            except Exception as exc:  # noqa: BLE001 - a valid call refused: the case reports it
                result = {"case": case[0], "setup_error": f"{type(exc).__name__}: {exc}"}
            print(json.dumps(result), flush=True)
        print(json.dumps({"done": len(CASES)}), flush=True)
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

