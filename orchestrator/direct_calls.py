"""The master's direct path to our own Python FMUs (docs/orchestrator.md, "Direct calls").

An FMU built by components/fmi/build.py runs its block's Python object in this very
process, and our loader already makes the per-step fmi2SetReal, fmi2DoStep and
fmi2GetReal straight into that object (components/native/py_calls.c).  The kernel
can then skip the C crossing too: it writes the block's inputs into the object's
instance dict, calls its ``do_step`` and reads its outputs, and does itself what
the loader does around those calls, in the same order: the block's queued log
messages to ``Slave.log``, the loader's error flag turned into a status (and its
transient bits cleared), an exception that escapes the block made a failure, the
last successful time and the step refusal recorded where fmi2GetRealStatus and
fmi2GetBooleanStatus answer them.  The same Python code computes the same floats.

Used only when the loader hands the object out (``slfm_py_direct``, loader.c: the
instance is ours, stepped through py_calls.c, neither failed nor lost, the caller
holds the GIL of the interpreter the object lives in) and the object vouches for
its fixed list of value references (``direct_names``, components/fmi/base.py).
Every other FMU, and every FMU with ``SLFM_DIRECT_CALLS=0`` in the environment,
keeps the FMI path.
"""
from __future__ import annotations

import _thread
import ctypes
import operator
import os
import signal
import threading

from .fmu_log import to_instance

SWITCH = "SLFM_DIRECT_CALLS"  # "0": every per-step call through the FMI C API

# the loader's error-flag bits (components/native/loader.c, components/fmi/base.py)
_FAILED, _REFUSED, _INTERRUPTED = 1, 2, 4
_OK, _DISCARD, _ERROR, _FATAL = 0, 2, 3, 4
_WHY_BYTES = 511  # the loader's message buffer (py_calls.c: char why[512])

# called with the GIL held (the loader checks that it is): the object's address, borrowed,
# becomes a reference of ours before the GIL can go.  Not restype py_object: ctypes
# (3.11) crashes on a NULL result of that type (Py_DECREF of NULL).
_PROTO = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                           ctypes.POINTER(ctypes.POINTER(ctypes.c_double)), ctypes.POINTER(ctypes.POINTER(ctypes.c_int)))


def enabled() -> bool:
    return os.environ.get(SWITCH, "1") != "0"


def _host_gil_ensure() -> int:
    """This interpreter's PyGILState_Ensure: the loader hands its object only to the
    interpreter its own calls use."""
    return ctypes.cast(ctypes.pythonapi.PyGILState_Ensure, ctypes.c_void_p).value


def _memory(address: int, ctype, fmt: str) -> memoryview:
    """One C value at ``address`` as a memoryview item (cheaper to read and write than ctypes)."""
    return memoryview((ctype * 1).from_address(address)).cast("B").cast(fmt)


class Direct:
    """One instance on the direct path: its object, the names of its per-step values, and
    what the loader keeps for it (error flag, last successful time, step refusal)."""

    def __init__(self, slave, index: int, obj, values: dict, inputs: list[str], outputs: list[str],
                 out_vr: list[int], last_time, stop_wanted, fail):
        self.slave, self.index, self.obj = slave, index, obj
        self.values, self.inputs, self.outputs, self.out_vr = values, inputs, outputs, out_vr
        self.flag = _memory(ctypes.cast(obj._error_flag, ctypes.c_void_p).value, ctypes.c_int, "i")
        self.last_time = _memory(ctypes.addressof(last_time.contents), ctypes.c_double, "d")
        self.stop_wanted = stop_wanted
        self.queue = obj.log_queue
        self.fail = fail

    # -- what the loader does after a call (loader.c: finish, py_calls.c: drain) --------
    def _log(self, status: int, text: str) -> None:
        # as our logger (slave._route) receives a message: by instance name, label by status
        to_instance(self.slave.name, status, text)

    def drain(self) -> None:
        """The block's queued messages to the log, then the queue emptied, as the loader
        passes them (py_calls.c's drain, loader.c's forward_log): the text as a C string,
        the status as a C int; with the host's debug logging off (the loader hands out no
        object otherwise) only warnings and worse go on."""
        q = self.queue
        n = len(q)
        for m in q[:n]:
            text = _c_string(getattr(m, "msg", None))
            if text is None:
                continue
            status = _c_status(m)
            if status == _FATAL and "KeyboardInterrupt" in text:
                self.flag[0] |= _INTERRUPTED
                status = _ERROR
                text = "interrupted (KeyboardInterrupt) on the way into the block's code; the instance is lost"
            elif status < 1:
                continue
            self._log(status, text)
        del q[:n]

    def finish(self, status: int) -> int:
        """The call's status once the flag is read, the flag's transient bits cleared.  Every
        call of the kernel starts with a clear flag (the handle is refused on a failed
        instance, and any flagged call stops the run), so FAILED is always this call's."""
        e = self.flag[0]
        self.flag[0] = e & _FAILED
        if e & _INTERRUPTED:
            _thread.interrupt_main()  # the loader's PyErr_SetInterrupt
        return _ERROR if e & (_FAILED | _REFUSED | _INTERRUPTED) else status

    def raised(self, exc: BaseException, call: str, k: int, r: int):
        """An exception escaped the block's method: failed, with the loader's message."""
        self.flag[0] |= _FAILED
        try:
            text = repr(exc)
        except Exception:  # noqa: BLE001 - as the loader: no text for it
            text = "an exception"
        why = f"{call}: the block raised {text}".encode("utf-8")[:_WHY_BYTES].decode("utf-8", "replace")
        self._log(_ERROR, why)
        raise self.fail(self.index, call, k, r, self.finish(_ERROR))

    def stepped(self, ok, t: float, h: float, k: int, r: int) -> None:
        """After a ``do_step`` that declined, flagged or logged: what the loader records and returns."""
        if ok:
            self.last_time[0] = t + h
        else:
            self.last_time[0] = t  # what pythonfmu answers after a declined step
            self.stop_wanted[0] = 1
        self.drain()
        status = self.finish(_OK if ok else _DISCARD)
        if status > 1:
            raise self.fail(self.index, "fmi2DoStep", k, r, status)

    def read(self, view, k: int, r: int) -> None:
        """The outputs through ``get_real`` (a value the fast read could not take: the method
        converts it or refuses the call), written as the loader writes them."""
        call = "fmi2GetReal"
        try:
            vals = self.obj.get_real(list(self.out_vr))
        except BaseException as exc:  # noqa: BLE001 - as the loader: the block raised
            self.raised(exc, call, k, r)
        if not isinstance(vals, list) or len(vals) != len(self.out_vr):
            self.flag[0] |= _FAILED
            self._log(_ERROR, f"{call}: get_real did not return a list of {len(self.out_vr)} values")
            raise self.fail(self.index, call, k, r, self.finish(_ERROR))
        for j, x in enumerate(vals):
            try:
                view[j] = x  # PyFloat_AsDouble, as the loader converts
            except BaseException as exc:  # noqa: BLE001 - the base's get_real returns floats: not reached
                self.raised(exc, call, k, r)
        self.drain()
        status = self.finish(_OK)
        if status > 1:
            raise self.fail(self.index, call, k, r, status)


def _c_string(text) -> str | None:
    """``text`` as the loader reads it (PyUnicode_AsUTF8, up to a NUL), None where it cannot."""
    if not isinstance(text, str):
        return None
    try:
        return text.encode("utf-8").split(b"\0", 1)[0].decode("utf-8")
    except UnicodeError:
        return None


def _c_status(m) -> int:
    """A message's status as the loader reads it (PyLong_AsLong, then a C int; 3 without one)."""
    try:
        st = m.status
    except Exception:  # noqa: BLE001
        return _ERROR
    try:
        v = operator.index(st)
    except Exception:  # noqa: BLE001
        return -1
    return ctypes.c_int(v).value if -(1 << 63) <= v < (1 << 63) else -1


def open_direct(slave, index: int, in_vr, out_vr, fail) -> Direct | None:
    """The direct path for ``slave`` (bus port ``index``, its per-step Real inputs and
    outputs), or None: the FMI path."""
    dll = getattr(getattr(slave, "fmu", None), "dll", None)
    entry = getattr(dll, "slfm_py_direct", None) if slave.api == "fmi2" and dll is not None else None
    if entry is None or not enabled():
        return None
    last_time, stop_wanted = ctypes.POINTER(ctypes.c_double)(), ctypes.POINTER(ctypes.c_int)()
    address = _PROTO(ctypes.cast(entry, ctypes.c_void_p).value)(slave.c, _host_gil_ensure(), ctypes.byref(last_time),
                                                                ctypes.byref(stop_wanted))
    if not address:  # not an instance this interpreter may call itself
        return None
    obj = ctypes.cast(address, ctypes.py_object).value
    names = getattr(obj, "direct_names", None)
    if names is None or getattr(obj, "_error_flag", None) is None or not isinstance(getattr(obj, "log_queue", None),
                                                                                    list):
        return None
    in_vr, out_vr = list(in_vr or []), list(out_vr or [])
    try:
        got = names(in_vr, out_vr)
    except Exception:  # noqa: BLE001 - an object that cannot say: the FMI path
        return None
    if got is None or not last_time or not stop_wanted:
        return None
    values, inputs, outputs = got
    return Direct(slave, index, obj, values, inputs, outputs, out_vr, last_time, stop_wanted, fail)


class HeldInterrupts:
    """Ctrl-C held while the kernel runs the blocks' Python code itself, as the loader's
    interrupt guard holds it during an FMI call (components/native/interrupt_guard.c): a
    SIGINT is noted, and the host's handler gets it at the end of the step (the kernel's
    ``if pend: deliver()``) or once the kernel stops, never inside a block.  Only on the
    main thread (where Python runs its signal handlers) with a Python handler in place;
    with SIG_DFL or SIG_IGN a SIGINT does what it would anyway."""

    def __init__(self):
        self.pend: list = []
        self.previous = None

    def deliver(self) -> None:
        signum, frame = self.pend[0]
        self.pend.clear()
        self.previous(signum, frame)

    def _note(self, signum, frame) -> None:
        if not self.pend:
            self.pend.append((signum, frame))

    def __enter__(self):
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            h = signal.getsignal(signal.SIGINT)
            if callable(h):
                self.previous = h
                signal.signal(signal.SIGINT, self._note)
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            if self.pend:
                self.deliver()
        return False
