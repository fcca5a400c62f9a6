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


# The native FMUs' envelope (components/native/fmi2/state_format.h): a 64-byte
# header (magic, u32 version, u32 header length 64, the GUID NUL-padded to 40
# bytes, u64 payload length), the payload, FNV-1a 64 of all before it.
NATIVE_HEADER = 64


def is_native_state(b: bytes) -> bool:
    return len(b) >= NATIVE_HEADER + 8 and b[:8] == b"SLFMSTAT" and struct.unpack_from("<I", b, 12)[0] == NATIVE_HEADER


def fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for byte in data:
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def wrap_native(guid: str, payload: bytes, version: int) -> bytes:
    """``payload`` in the native envelope, checksum valid: what a forger would write."""
    body = (struct.pack("<8sII", b"SLFMSTAT", version, NATIVE_HEADER) + guid.encode().ljust(40, b"\0")[:40]
            + struct.pack("<Q", len(payload)) + payload)
    return body + struct.pack("<Q", fnv1a64(body))


def wrap_like(own: bytes, guid: str, payload: bytes, version: int | None = None) -> bytes:
    """``payload`` in the envelope of the FMU whose own state bytes are ``own``."""
    if is_native_state(own):
        return wrap_native(guid, payload, struct.unpack_from("<I", own, 8)[0] if version is None else version)
    return wrap(guid, payload, 1 if version is None else version)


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


def _envelope_payload(b: bytes) -> bytes:
    """The payload of an FMU's own state bytes, in either envelope."""
    if is_native_state(b):
        return b[NATIVE_HEADER:-8]
    glen = struct.unpack_from("<H", b, 10)[0]
    return b[12 + glen + 8:-32]


def _version(b: bytes) -> int:
    return struct.unpack_from("<I" if is_native_state(b) else "<H", b, 8)[0]


def _flip_last_payload_byte(i, x):
    b = bytearray(i.state_bytes())
    b[-33] ^= 0x01
    return i.deserialize(bytes(b))


def _other_version(i, x):
    """A well-formed envelope of the next format version around the FMU's own payload."""
    b = i.state_bytes()
    return i.deserialize(wrap_like(b, x.md.guid, _envelope_payload(b), version=_version(b) + 1))


def _other_fmu(i, x):
    b = i.state_bytes()
    return i.deserialize(wrap_like(b, WRONG_GUID, _envelope_payload(b)))


def _edited(mutate, mutate_native):
    """Our own state bytes with the payload edited (``mutate`` on the Python FMUs'
    JSON tree, ``mutate_native`` on the native FMUs' binary payload) and the
    envelope (checksum included) made valid again: plain data, but not this
    FMU's state."""
    def action(i, x):
        b = i.state_bytes()
        payload = _envelope_payload(b)
        if is_native_state(b):
            return i.deserialize(wrap_like(b, x.md.guid, mutate_native(payload)))
        tree = json.loads(payload)
        mutate(tree)
        return i.deserialize(wrap_like(b, x.md.guid, json.dumps(tree).encode()))
    return action


# the native payload (components/native/fmi2/fmu_layer.c): failed, have_model,
# the number of variables, the block state's size, the mode (u32 each), the
# Reals (f64 each), the Integers and Booleans (i32), the block's state bytes
_NATIVE_HEAD = 20


def _drop_a_variable(tree):
    tree["vars"].pop(next(iter(tree["vars"])))


def _drop_a_native_variable(p: bytes) -> bytes:
    nv = struct.unpack_from("<I", p, 8)[0]
    return p[:8] + struct.pack("<I", nv - 1) + p[12:_NATIVE_HEAD] + p[_NATIVE_HEAD + 8:]


def _retype_a_variable(tree):
    tree["vars"][next(iter(tree["vars"]))] = "a string"


def _retype_the_native_failed_flag(p: bytes) -> bytes:
    return struct.pack("<I", 7) + p[4:]  # a flag that is no boolean


def _add_to_the_block_state(tree):
    tree["extra"]["injected"] = [1, 2, 3]


def _add_to_the_native_block_state(p: bytes) -> bytes:
    size = struct.unpack_from("<I", p, 12)[0]
    return p[:12] + struct.pack("<I", size + 3) + p[16:] + b"\1\2\3"


def _small_buffer(i, x):
    st = c_void_p()
    i.ok(i.dll.fmi2GetFMUstate(i.c, byref(st)), "get state")
    n = c_size_t()
    i.ok(i.dll.fmi2SerializedFMUstateSize(i.c, st, byref(n)), "state size")
    buf = (c_char * max(1, n.value // 2))()
    s = i.dll.fmi2SerializeFMUstate(i.c, st, buf, n.value // 2)
    i.dll.fmi2FreeFMUstate(i.c, byref(st))
    return s


def _state_of_the_other_phase(i, x):
    """A state taken before initialisation, by another instance, put into one that steps."""
    j = Instance(i.fmu, i.md, i.uri, i.log)
    if not j.instantiate(name=b"other"):
        raise RuntimeError("a valid fmi2Instantiate failed")
    try:
        st = c_void_p()
        j.ok(j.dll.fmi2GetFMUstate(j.c, byref(st)), "get state")
        s = i.dll.fmi2SetFMUstate(i.c, st)
        j.dll.fmi2FreeFMUstate(j.c, byref(st))
        return s
    finally:
        j.free()


def _nan_parameter_at_exit_init(i, x):
    i.ok(i.set("Real", x.par_vr, math.nan), "set a parameter in initialization mode")
    return i.dll.fmi2ExitInitializationMode(i.c)


def _failed_as_documented(inst: Instance) -> bool:
    """FMI's error state (docs/fmi-rules.md): fmi2DoStep and the mode changes refused
    without a further line, fmi2Get* answered, fmi2Terminate and fmi2Reset accepted,
    and after the reset a valid run again."""
    n = len(inst.log)
    refused = inst.step() == 3 and inst.dll.fmi2EnterInitializationMode(inst.c) == 3
    silent = not [m for s, m in inst.log[n:] if s >= 3]
    readable = inst.reals() is not None
    wound_down = inst.dll.fmi2Terminate(inst.c) <= 1 and inst.dll.fmi2Reset(inst.c) <= 1
    again = (inst.dll.fmi2SetupExperiment(inst.c, 0, 0.0, 0.0, 0, 0.0) <= 1
             and inst.dll.fmi2EnterInitializationMode(inst.c) <= 1
             and inst.dll.fmi2ExitInitializationMode(inst.c) <= 1 and inst.step() <= 1)
    return refused and silent and readable and wound_down and again


_BAD_H = ("h =", "step size", "communicationStepSize", "stepSize")
_STATE = ("DeSerializeFMUstate", "SetFMUstate", "serialized", "serialised", "state")
_VR = (str(UNKNOWN_VR),)
_STEP_OK = "step"

# (name, mode, action(inst, ctx) -> status, culprit: words of which one must be in a
# logged line (or ctx -> words), after: the valid call that must then succeed, None
# when the instance need not be usable, "failed" for a failure, not a refusal: the
# instance must then be in FMI's error state, _failed_as_documented)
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
     lambda i, x: i.deserialize(wrap_like(i.state_bytes(), x.md.guid, crafted_pickle(x.marker_dir / "wrapped"))),
     _STATE, _STEP_OK),
    ("deserialize_missing_variable", "step", _edited(_drop_a_variable, _drop_a_native_variable), _STATE, _STEP_OK),
    ("deserialize_mistyped_variable", "step", _edited(_retype_a_variable, _retype_the_native_failed_flag), _STATE,
     _STEP_OK),
    ("deserialize_other_block_state", "step", _edited(_add_to_the_block_state, _add_to_the_native_block_state),
     _STATE, _STEP_OK),
    ("serialize_into_a_small_buffer", "step", _small_buffer, ("SerializeFMUstate", "buffer", "size"), _STEP_OK),
    ("set_fmu_state_null", "step", lambda i, x: i.dll.fmi2SetFMUstate(i.c, None), ("NULL", "null", "state"),
     _STEP_OK),
    ("set_fmu_state_of_the_other_phase", "step", _state_of_the_other_phase, ("before initialisation",), _STEP_OK),
    # a failure: the block cannot do what a valid call asked
    ("exit_init_with_a_nan_parameter", "init", _nan_parameter_at_exit_init, lambda x: (f"{x.par} = nan",),
     "failed"),
]
CASE_NAMES = [c[0] for c in CASES]
FAILURES = [c[0] for c in CASES if c[4] == "failed"]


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
        elif after == "failed":
            unchanged, usable = None, _failed_as_documented(inst)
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

