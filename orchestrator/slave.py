"""One FMU instance: extraction, fmpy's FMU2Slave, its raw C entry points,
and a log that keeps what the FMU said (the reason behind an fmi2Error).

The per-step calls go straight to the ctypes function pointers of the FMU's
library (``fmu.dll.fmi2DoStep`` and friends, the same objects fmpy binds with
argtypes) rather than through fmpy's ``getReal``/``doStep`` wrappers, which
allocate arrays and raise Python exceptions on every call.  The master checks
the returned status itself.
"""
from __future__ import annotations

import atexit
import compileall
import ctypes
import hashlib
import os
import shutil
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import ClassVar

from fmpy import extract
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from .direct_calls import Direct, open_direct
from .files import file_version
from .fmu_log import LIVE, STATUS, to_instance
from .interface import FmuInfo


class FmuCallError(RuntimeError):
    def __init__(self, comp: str, call: str, status: int, detail: str = "", api: str = "fmi2"):
        self.comp, self.call, self.status = comp, call, status
        label = STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"
        super().__init__(f"FMU {comp}: {call} returned {api}{label.capitalize()}" + (f": {detail}" if detail else ""))


def cache_root() -> Path | None:
    """Where unzipped FMUs are kept between processes: ``$SLFM_FMU_CACHE``, else
    ``$XDG_CACHE_HOME/slfm/fmus`` (``~/.cache/slfm/fmus``); None (unzip per
    process) when the variable is empty, or the directory is not ours alone:
    what is in it is loaded and run."""
    env = os.environ.get("SLFM_FMU_CACHE")
    if env is not None:
        if not env:
            return None
        root = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = Path(base) / "slfm" / "fmus"
    try:
        root.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = root.stat()
    except OSError:
        return None
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        return None  # another user could put code there
    return root


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_CACHE_DAYS = 14  # an entry unused this long is removed (a rebuilt FMU is a new entry)


class Extracted:
    """FMUs unzipped once, shared by every instance and every run.

    An FMU is unzipped into the cache (:func:`cache_root`) under the SHA-256
    of its file, once for all processes: a later process skips the unzip, and
    Python finds the compiled bytecode of the FMU's embedded package that the
    unzip compiled there.  A rebuilt FMU has another hash, so a new entry.
    Without a usable cache each process unzips into a temporary directory,
    removed at exit.  Extracting per run would load a fresh copy of the FMU's
    libraries each time (our loader pins itself, so copies accumulate over a
    parameter study), and pythonfmu's embedded package would stay in
    ``sys.modules`` with its ``__path__`` in a deleted directory, so a lazy
    import inside a block would fail from the second run on."""

    _dirs: ClassVar[dict[tuple[str, int, int], str]] = {}
    _temporary: ClassVar[list[str]] = []
    _pruned: ClassVar[bool] = False

    def get(self, path: Path) -> str:
        key = file_version(path)  # a rebuilt FMU is a new FMU
        if key not in Extracted._dirs:
            Extracted._dirs[key] = self._unzip(Path(key[0]))
        return Extracted._dirs[key]

    @staticmethod
    def _unzip(path: Path) -> str:
        root = cache_root()
        if root is None:
            d = extract(str(path))
            Extracted._temporary.append(d)
            return d
        Extracted._prune(root)
        final = root / _sha256(path)
        if not final.is_dir():
            # unzipped beside the entry and renamed: another process sees all or nothing
            tmp = tempfile.mkdtemp(prefix=".unzip-", dir=root)
            try:
                extract(str(path), tmp)
                # bytecode now, whatever PYTHONDONTWRITEBYTECODE says: later processes load it
                compileall.compile_dir(os.path.join(tmp, "resources"), quiet=2)
                os.rename(tmp, final)
            except OSError:
                shutil.rmtree(tmp, ignore_errors=True)
                if not final.is_dir():  # not a concurrent process that renamed first
                    raise
        else:
            os.utime(final)  # in use: kept by the pruning
        return str(final)

    @staticmethod
    def _prune(root: Path) -> None:
        if Extracted._pruned:
            return
        Extracted._pruned = True
        old = time.time() - _CACHE_DAYS * 86400
        for d in root.iterdir():
            try:
                if d.is_dir() and d.stat().st_mtime < old:
                    shutil.rmtree(d, ignore_errors=True)
            except OSError:
                continue

    def cleanup(self) -> None:
        """Kept for the callers' symmetry: the directories outlive a run (see above)."""

    @staticmethod
    def remove_all() -> None:
        """Remove this process's temporary directories (the cache stays)."""
        for d in Extracted._temporary:
            shutil.rmtree(d, ignore_errors=True)
        Extracted._temporary.clear()
        Extracted._dirs.clear()


atexit.register(Extracted.remove_all)


# fmpy's varargs-formatting logger proxy is one global in its C helper: it
# forwards every FMU's messages to the logger registered last.  So there is
# one logger, and it routes each message by the instance name it carries.
def _route(env, instance, status, category, message):
    try:
        name = instance.decode("utf-8", "replace") if instance else ""
        text = message.decode("utf-8", "replace") if message else ""
        to_instance(name, status, text)
    except Exception:  # noqa: BLE001 - a logger must never raise into C
        pass


_LOGGER = fmi2CallbackLoggerTYPE(_route)


def _unconverted(fn, keep_gil: bool = False):
    """``fn`` (an fmi2Status function) callable with ctypes objects only, unchecked.

    ``keep_gil``: called with the GIL held, for an FMU that runs Python in this process and
    takes the GIL itself on every call (our loader's direct path, components/native/
    py_calls.c): ctypes then neither drops the GIL before the call nor waits to retake it
    after, and the loader's ``PyGILState_Ensure`` finds it held. Any other FMU's code runs
    with the GIL released, so a C FMU never blocks the host's Python threads."""
    proto = ctypes.PYFUNCTYPE if keep_gil else ctypes.CFUNCTYPE
    return proto(ctypes.c_int)(ctypes.cast(fn, ctypes.c_void_p).value)


class Slave:
    """A co-simulation instance named after its component (FMI 2.0; FMI 3.0: slave3.Slave3)."""

    api = "fmi2"  # the prefix of the FMI functions this instance calls
    FMU = FMU2Slave

    @staticmethod
    def fmi_name(call: str) -> str:
        """``call`` without prefix (``SetReal``) as this FMI version names it."""
        return "fmi2" + call

    def kernel_call(self, kind: str, i: int, *args: str) -> tuple[str, dict]:
        """The per-step kernel's text for one call (``kind`` "step": args f, c;
        otherwise an array call: f, c, vr, n, buf) and the names it binds.
        The step's time and size are the kernel's shared C doubles ``Tc`` and
        ``Hc`` (algorithm.py), ``ONE`` a C int 1."""
        if kind == "step":
            f, c = args
            return f"{f}({c}, Tc, Hc, ONE)", {}
        f, c, vr, n, buf = args
        return f"{f}({c}, {vr}, {n}, {buf})", {}

    def _lifecycle(self, call: str):
        """Terminate, Reset, FreeInstance: one name in both FMI versions but for the prefix."""
        return getattr(self.fmu.dll, self.api + call)

    def kernel_function(self, call: str):
        """The ctypes function the kernel calls for ``call`` ("SetReal", "GetReal",
        "DoStep"): without ctypes' argument conversion (counts bound as c_size_t)."""
        return {"SetReal": self.setRealRaw, "GetReal": self.getRealRaw, "DoStep": self.doStepRaw}[call]

    def __init__(self, name: str, info: FmuInfo, unzip_dir: str):
        self.name, self.info = name, info
        self.log: deque[str] = deque(maxlen=50)
        self.state = "loaded"
        self.fmu = self.FMU(guid=info.guid, unzipDirectory=unzip_dir, modelIdentifier=info.model_identifier,
                            instanceName=name)
        self.c = None
        self.direct: Direct | None = None  # this run's direct path (direct_calls.py), if any
        self._bind(self.fmu.dll)

    def _bind(self, dll) -> None:
        # the argtypes-bound ctypes functions fmpy prepared; status returned, never raised
        self.setReal, self.getReal = dll.fmi2SetReal, dll.fmi2GetReal
        self.setInteger, self.getInteger = dll.fmi2SetInteger, dll.fmi2GetInteger
        self.setBoolean, self.getBoolean = dll.fmi2SetBoolean, dll.fmi2GetBoolean
        self.doStep = dll.fmi2DoStep
        # the same entry points without ctypes' per-argument conversion (about
        # 0.9 us of a 1.5 us call): for the stepping kernel, which passes only
        # ctypes objects of the C types (the instance, two arrays, a c_size_t)
        # our Python FMUs' loader exports its direct path's entry points (loader.c)
        py = hasattr(dll, "slfm_py_do_step")
        self.setRealRaw, self.getRealRaw = _unconverted(self.setReal, py), _unconverted(self.getReal, py)
        self.doStepRaw = _unconverted(self.doStep, py)  # (instance, c_double, c_double, c_int)

    def instantiate(self) -> None:
        from fmpy import calloc, free

        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))  # formats the C varargs before our logger sees them
        except Exception:  # noqa: BLE001 - without the proxy messages arrive unformatted
            pass
        self._callbacks = cb  # the FMU keeps the pointer: keep the struct alive
        LIVE[self.name] = self
        try:
            self.fmu.instantiate(callbacks=cb, loggingOn=False)
        except Exception as exc:  # noqa: BLE001
            raise FmuCallError(self.name, "fmi2Instantiate", 3, self.last_message() or str(exc)) from None
        self.c = ctypes.c_void_p(self.fmu.component)
        self.state = "instantiated"

    def last_message(self) -> str:
        for m in reversed(self.log):
            if not m.startswith("[ok]"):
                return m.split("] ", 1)[-1]
        return ""

    def call(self, what: str, fn, *args) -> None:
        """A non-stepping FMI call, status checked."""
        s = fn(self.c, *args)
        if s > 1:
            raise FmuCallError(self.name, what, s, self.last_message())

    def setup(self, start: float, stop: float) -> None:
        self.call("fmi2SetupExperiment", self.fmu.dll.fmi2SetupExperiment, 0, 0.0, start, 1, stop)

    def enter_init(self) -> None:
        self.call("fmi2EnterInitializationMode", self.fmu.dll.fmi2EnterInitializationMode)
        self.state = "init"

    def exit_init(self) -> None:
        self.call("fmi2ExitInitializationMode", self.fmu.dll.fmi2ExitInitializationMode)
        self.state = "running"

    def set_values(self, typ: str, vrs: list[int], values: list) -> None:
        if not vrs:
            return
        n = len(vrs)
        vr = (ctypes.c_uint * n)(*vrs)
        if typ == "Real":
            self.call("fmi2SetReal", self.setReal, vr, n, (ctypes.c_double * n)(*values))
        elif typ == "Integer":
            self.call("fmi2SetInteger", self.setInteger, vr, n, (ctypes.c_int * n)(*values))
        elif typ == "Boolean":
            self.call("fmi2SetBoolean", self.setBoolean, vr, n, (ctypes.c_int * n)(*[int(bool(v)) for v in values]))
        elif typ == "String":
            self.call("fmi2SetString", self.fmu.dll.fmi2SetString, vr, n,
                      (ctypes.c_char_p * n)(*[str(v).encode() for v in values]))

    def get_values(self, typ: str, vrs: list[int]) -> list:
        if not vrs:
            return []
        n = len(vrs)
        vr = (ctypes.c_uint * n)(*vrs)
        if typ == "Real":
            buf = (ctypes.c_double * n)()
            self.call("fmi2GetReal", self.getReal, vr, n, buf)
            return list(buf)
        if typ == "Integer":
            buf = (ctypes.c_int * n)()
            self.call("fmi2GetInteger", self.getInteger, vr, n, buf)
            return list(buf)
        if typ == "Boolean":
            buf = (ctypes.c_int * n)()
            self.call("fmi2GetBoolean", self.getBoolean, vr, n, buf)
            return [bool(x) for x in buf]
        buf = (ctypes.c_char_p * n)()
        self.call("fmi2GetString", self.fmu.dll.fmi2GetString, vr, n, buf)
        return [b.decode() if b else "" for b in buf]

    def set_grouped(self, items) -> None:
        """(type, vr, value) items, one FMI call per type."""
        by_type: dict[str, tuple[list, list]] = {}
        for typ, vr, val in items:
            vrs, vals = by_type.setdefault(typ, ([], []))
            vrs.append(vr)
            vals.append(int(val) if typ == "Integer" else (bool(val) if typ == "Boolean" else val))
        for typ, (vrs, vals) in by_type.items():
            self.set_values(typ, vrs, vals)

    def read_into(self, typ: str, vr, n: int, buf) -> None:
        """Real, Integer or Boolean values into the master's prepared buffer."""
        fn = {"Real": self.getReal, "Integer": self.getInteger, "Boolean": self.getBoolean}[typ]
        self.call(f"fmi2Get{typ}", fn, vr, n, buf)

    def reported_parameters(self) -> dict:
        """Every parameter's value as the FMU reports it (None where it will not say)."""
        from .interface import to_contract

        params = [v for v in self.info.vars.values() if v.causality == "parameter"]
        vals = {}
        for typ in ("Real", "Integer", "Boolean", "String"):
            vs = [v for v in params if v.type == typ]
            try:
                got = self.get_values(typ, [v.vr for v in vs])
            except FmuCallError:
                got = [None] * len(vs)
            vals.update({v.name: to_contract(v, g) for v, g in zip(vs, got)})
        return vals

    def kernel_lines(self, p, env: dict, gather_into=None) -> tuple[list[str], list[str], dict[str, str]]:
        """One step's FMI calls for the bus port ``p`` as kernel source, each
        status checked: (the input calls, the step, {type: its output call});
        the ctypes functions and arrays they use are bound in ``env``.  On the direct
        path with ``gather_into`` (the stage's moves, ``Stage.gather_into``) the moves go
        straight into the block and are the input calls."""
        i = p.index
        env[f"c{i}"] = self.c

        def checked(what: str, text: str, bound: dict) -> str:
            env.update(bound)
            return f"if (st := {text}) > 1: raise Fail({i}, {self.fmi_name(what)!r}, k, r, st)"

        def array_call(what: str, fn, vr, n: int, buf, name: str) -> str:
            # the count bound as a c_size_t: kernel_function's entry points convert no argument
            env.update({f"{name}{i}": fn, f"{name}vr{i}": vr, f"{name}b{i}": buf, f"{name}n{i}": ctypes.c_size_t(n)})
            return checked(what, *self.kernel_call("array", i, f"{name}{i}", f"c{i}", f"{name}vr{i}", f"{name}n{i}",
                                                   f"{name}b{i}"))

        self.direct = open_direct(self, i, p.in_vr, p.out_vr, env["Fail"]) if p.in_n or p.out_n else None
        if self.direct is not None:
            sets, step, gets = self._direct_lines(p, env, gather_into)
        else:
            sets, gets = [], {}
            if p.in_n:
                sets.append(array_call("SetReal", self.kernel_function("SetReal"), p.in_vr, p.in_n, p.in_view, "sr"))
            env[f"ds{i}"] = self.kernel_function("DoStep")
            step = [checked("DoStep", *self.kernel_call("step", i, f"ds{i}", f"c{i}"))]
            if p.out_n:
                gets["Real"] = array_call("GetReal", self.kernel_function("GetReal"), p.out_vr, p.out_n, p.out_view,
                                          "gr")
        for typ, spec, fn in (("Integer", p.int_in, self.setInteger), ("Boolean", p.bool_in, self.setBoolean)):
            if spec:
                # the 2.0-shaped call in either FMI version (Booleans are converted, Integers rare)
                env.update({f"s{typ}{i}": fn, f"s{typ}vr{i}": spec[0], f"s{typ}b{i}": spec[1]})
                sets.append(checked(f"Set{typ}", f"s{typ}{i}(c{i}, s{typ}vr{i}, {len(spec[2])}, s{typ}b{i})", {}))
        for typ, spec, fn in (("Integer", p.int_out, self.getInteger), ("Boolean", p.bool_out, self.getBoolean)):
            if spec:
                env.update({f"g{typ}{i}": fn, f"g{typ}vr{i}": spec[0], f"g{typ}b{i}": spec[1]})
                gets[typ] = checked(f"Get{typ}", f"g{typ}{i}(c{i}, g{typ}vr{i}, {len(spec[2])}, g{typ}b{i})", {})
        return sets, step, gets

    def _direct_lines(self, p, env: dict, gather_into=None) -> tuple[list[str], list[str], dict[str, str]]:
        """The Real calls of a step on the direct path (direct_calls.py): the inputs written
        into the block's instance dict, its ``do_step`` called with the step's time ``tk``
        and size ``hs`` (then ``tn = tk + hs`` recorded as the last successful time), the
        outputs read from the dict; what is unusual (a declined, flagged or logging step,
        an escaped exception, an output the fast read cannot take) goes to the handle's
        methods, which do what the loader does.  Every name the FMU supplies is bound in
        ``env``, never written into the source."""
        i, d = p.index, self.direct
        env.update({f"dv{i}": d.values, f"ds{i}": d.obj.do_step, f"dF{i}": d.flag, f"dQ{i}": d.queue,
                    f"dLT{i}": d.last_time, f"dr{i}": d.raised, f"dst{i}": d.stepped, f"drd{i}": d.read, "fl": float})
        sets, gets = [], {}
        env.update({f"dn{i}_{j}": name for j, name in enumerate(d.inputs)})
        if gather_into is not None:
            sets = gather_into(lambda dest: f"dv{i}[dn{i}_{dest - p.in_lo}]")
        elif p.in_n:
            sets.append("; ".join(f"dv{i}[dn{i}_{j}] = I[{p.in_lo + j}]" for j in range(p.in_n)))
        step = [f"try:\n    ok{i} = ds{i}(tk, hs)\nexcept BaseException as exc:\n    dr{i}(exc, 'fmi2DoStep', k, r)",
                f"if not ok{i} or dF{i}[0] or dQ{i}: dst{i}(ok{i}, tk, hs, k, r)",
                f"dLT{i}[0] = tn"]
        if p.out_n:
            env.update({f"do{i}_{j}": name for j, name in enumerate(d.outputs)})
            env[f"dgv{i}"] = p.out_view
            reads = "; ".join(f"O[{p.out_lo + j}] = fl(dv{i}[do{i}_{j}])" for j in range(p.out_n))
            gets["Real"] = f"try:\n    {reads}\nexcept Exception:\n    drd{i}(dgv{i}, k, r)"
        return sets, step, gets

    def recycle(self, how: str = "reset") -> bool:
        """Make the instance ready for another run, keeping its library loaded:
        fmi2Terminate (if initialised), then fmi2Reset (``how="reset"``) or
        fmi2FreeInstance + fmi2Instantiate (``"reinstantiate"``).  False when
        the FMU refuses (the caller then closes it)."""
        fn = self._lifecycle
        self.direct = None  # Reset builds a new Python object; the next run asks again
        try:
            if self.state in ("init", "running", "failed"):
                if fn("Terminate")(self.c) > 1:
                    return False
            if how == "reset":
                # also from "instantiated": a run refused while setting parameters leaves them set
                if fn("Reset")(self.c) > 1:
                    return False
            else:
                fn("FreeInstance")(self.c)
                self.state = "loaded"
                self.instantiate()
        except Exception:  # noqa: BLE001 - whatever went wrong, this instance is not reused
            return False
        self.state = "instantiated"
        self.log.clear()
        return True

    def reclaim(self, info: FmuInfo) -> None:
        """Taken again for another run (a reused instance): its interface as that run
        sees it, and the FMU's messages routed to it again."""
        self.info = info
        LIVE[self.name] = self

    def close(self) -> None:
        """Terminate (if initialised) and free; never raises, safe to call twice."""
        self.direct = None
        if self.state in ("init", "running", "failed"):
            try:
                self._lifecycle("Terminate")(self.c)
            except Exception:  # noqa: BLE001 - an FMU in error state may refuse; free it anyway
                pass
        if self.state != "loaded" and self.state != "freed":
            try:
                self._lifecycle("FreeInstance")(self.c)
            except Exception:  # noqa: BLE001
                pass
        if self.state != "freed":
            try:
                self.fmu.freeLibrary()
            except Exception:  # noqa: BLE001
                pass
        self.state = "freed"
        if LIVE.get(self.name) is self:
            del LIVE[self.name]
