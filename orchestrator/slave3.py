"""An FMI 3.0 co-simulation instance behind the interface of :class:`Slave`.

The master moves values and steps through per-slave ctypes functions (see
slave.py); an FMI 3.0 FMU has other signatures: every array call takes an
element count, ``fmi3DoStep`` returns four more results, Booleans are one
byte, and the logger carries no instance name.  This class keeps the master
version-blind: the non-stepping calls take FMI 2.0-shaped arguments, and the
per-step kernel asks :meth:`kernel_call` for the call text of each version.
Messages name the FMI 3.0 functions.
"""
from __future__ import annotations

import ctypes

from fmpy.fmi3 import FMU3Slave

from .fmu_log import line
from .slave import FmuCallError, Slave

# FMI 2.0 call names of the master's messages, as FMI 3.0 names them
FMI3_NAMES = {"SetReal": "SetFloat64", "GetReal": "GetFloat64", "SetInteger": "SetInt32",
              "GetInteger": "GetInt32", "SetupExperiment": "EnterInitializationMode",
              "Instantiate": "InstantiateCoSimulation"}


class Slave3(Slave):
    api = "fmi3"
    FMU = FMU3Slave

    def _bind(self, dll) -> None:
        self._f64_set, self._f64_get = dll.fmi3SetFloat64, dll.fmi3GetFloat64
        self._i32_set, self._i32_get = dll.fmi3SetInt32, dll.fmi3GetInt32
        self._b_set, self._b_get = dll.fmi3SetBoolean, dll.fmi3GetBoolean
        # fmi3DoStep through a prototype that takes its four result pointers as c_void_p
        # objects: ctypes converts those about twice as fast as byref() arguments, and
        # the kernel makes this call once per FMU and step (docs/interop.md, speed)
        step = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
        self.doStep = step(ctypes.cast(dll.fmi3DoStep, ctypes.c_void_p).value)
        self._dll = dll  # the prototype holds an address into it
        # FMI 2.0-shaped callables for the master's non-stepping calls
        self.setReal = lambda c, vr, n, v: self._f64_set(c, vr, n, v, n)
        self.getReal = lambda c, vr, n, v: self._f64_get(c, vr, n, v, n)
        self.setInteger = lambda c, vr, n, v: self._i32_set(c, vr, n, v, n)
        self.getInteger = lambda c, vr, n, v: self._i32_get(c, vr, n, v, n)
        self.setBoolean, self.getBoolean = self._set_bool, self._get_bool
        # fmi3DoStep's results, which a co-simulation without event mode ignores
        self._flags = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
        self._flag_ptrs = tuple(ctypes.c_void_p(ctypes.addressof(x)) for x in self._flags)

    # the master's Boolean buffers hold C ints (connections.py); FMI 3.0 Booleans are bytes
    def _set_bool(self, c, vr, n, v):
        return self._b_set(c, vr, n, (ctypes.c_bool * n)(*[bool(x) for x in v[:n]]), n)

    def _get_bool(self, c, vr, n, v):
        buf = (ctypes.c_bool * n)()
        st = self._b_get(c, vr, n, buf, n)
        for j in range(n):
            v[j] = int(buf[j])
        return st

    @staticmethod
    def fmi_name(call: str) -> str:
        """``call`` without prefix (``SetReal``) as this FMI version names it."""
        return "fmi3" + FMI3_NAMES.get(call, call)

    def kernel_call(self, kind: str, i: int, *args: str) -> tuple[str, dict]:
        """The kernel's text for one call and what it binds (see algorithm._compile)."""
        if kind == "step":
            f, c = args
            names = [f"dsf{i}_{j}" for j in range(4)]
            env = dict(zip(names, self._flag_ptrs))
            return f"{f}({c}, Tc, Hc, True, {', '.join(names)})", env
        f, c, vr, n, buf = args
        return f"{f}({c}, {vr}, {n}, {buf}, {n})", {}

    def kernel_function(self, call: str):
        return {"SetReal": self._f64_set, "GetReal": self._f64_get, "DoStep": self.doStep}[call]

    def _log(self, env, status, category, message):
        try:
            self.log.append(line(status, message.decode("utf-8", "replace") if message else ""))
        except Exception:  # noqa: BLE001 - a logger must never raise into C
            pass

    def instantiate(self) -> None:
        try:
            self.fmu.instantiate(loggingOn=False, logMessage=self._log)
        except Exception as exc:  # noqa: BLE001
            raise FmuCallError(self.name, "fmi3InstantiateCoSimulation", 3,
                               self.last_message() or str(exc)) from None
        self.c = ctypes.c_void_p(self.fmu.component)
        self.state = "instantiated"

    def call(self, what: str, fn, *args) -> None:
        s = fn(self.c, *args)
        if s > 1:
            what = self.fmi_name(what[4:]) if what.startswith("fmi2") else what
            raise FmuCallError(self.name, what, s, self.last_message(), api="fmi3")

    def setup(self, start: float, stop: float) -> None:
        self._experiment = (start, stop)  # FMI 3.0 takes them on entering initialisation

    def enter_init(self) -> None:
        start, stop = self._experiment
        self.call("fmi3EnterInitializationMode", self.fmu.dll.fmi3EnterInitializationMode, False, 0.0, start,
                  True, stop)
        self.state = "init"

    def exit_init(self) -> None:
        self.call("fmi3ExitInitializationMode", self.fmu.dll.fmi3ExitInitializationMode)
        self.state = "running"

    def set_values(self, typ: str, vrs: list[int], values: list) -> None:
        if typ == "String" and vrs:
            n = len(vrs)
            self.call("fmi3SetString", self.fmu.dll.fmi3SetString, (ctypes.c_uint * n)(*vrs), n,
                      (ctypes.c_char_p * n)(*[str(v).encode() for v in values]), n)
            return
        super().set_values(typ, vrs, values)

    def get_values(self, typ: str, vrs: list[int]) -> list:
        if typ == "String" and vrs:
            n = len(vrs)
            buf = (ctypes.c_char_p * n)()
            self.call("fmi3GetString", self.fmu.dll.fmi3GetString, (ctypes.c_uint * n)(*vrs), n, buf, n)
            return [b.decode() if b else "" for b in buf]
        return super().get_values(typ, vrs)
