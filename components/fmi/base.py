"""The shared FMU facade over pythonfmu's ``Fmi2Slave``.

A block declares its variables as a list of :class:`Var` and implements
``setup()`` (build the model from the parameters, at
``fmi2ExitInitializationMode``) and ``step(t, h)``.  This base adds what
pythonfmu lacks (docs/design.md section 12):

- a modelDescription that passes ``fmpy.validation.validate_fmu`` with zero
  problems: units and ``UnitDefinitions``, descriptions, ``InitialUnknowns``,
  ``DefaultExperiment``, ``needsExecutionTool="false"``;
- FMU state that covers the whole internal state (``get_state``/``set_state``
  of the block, integrator states, random generators, estimates) and
  serialises to bytes in a data-only, checked format (state_format.py);
- FMI 2.0's rules at the interface, the same for every block: the
  co-simulation state machine, which variables may be set in which mode,
  known value references, a positive finite step (docs/fmi-rules.md);
- errors that never escape into pythonfmu (which would turn them into
  fmi2Fatal and free the instance): they are logged, and the native loader
  returns fmi2Error.  A call that breaks a rule is *refused*: fmi2Error for
  that call, the instance unchanged and usable.  A failure inside the block
  (bad parameters at initialisation, a step that cannot be computed) leaves
  the instance *failed*: every later call but fmi2Get*, fmi2Terminate,
  fmi2Reset, fmi2SetFMUstate and fmi2FreeInstance returns fmi2Error.
- Ctrl-C inside a block's Python code: reported as an interrupt, which the
  loader hands back to a Python host as its own KeyboardInterrupt.
"""
from __future__ import annotations

import copy
import ctypes
import math
import sys
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from ..params import PHYSICAL
from . import state_format
from .units import check_unit, unit_definition

_TYPES = {float: Real, int: Integer, bool: Boolean}
_INF = math.inf


@dataclass(frozen=True)
class Var:
    """One FMU variable.  ``kind`` is "parameter", "input" or "output"."""

    name: str
    kind: str
    start: float | int | bool
    unit: str | None
    description: str
    type: type = float

    def __post_init__(self):
        if self.kind not in ("parameter", "input", "output"):
            raise ValueError(f"{self.name}: kind {self.kind!r}")
        if self.type is float:
            if self.unit is None:
                raise ValueError(f"{self.name}: every Real needs a unit")
            check_unit(self.unit, self.name)
        if not self.description:
            raise ValueError(f"{self.name}: every variable needs a description")


def param(name, start, unit, description, type=float):
    return Var(name, "parameter", start, unit, description, type)


def physical_params(describe=lambda desc: desc) -> list[Var]:
    """Parameters for every name of ``params.PHYSICAL``: the plant's true values, or a
    controller's or observer's nominal model, under one set of names."""
    return [param(name, default, unit, describe(desc)) for name, (default, unit, desc) in PHYSICAL.items()]


def inp(name, start, unit, description):
    return Var(name, "input", start, unit, description)


def out(name, unit, description, start=0.0, type=float):
    return Var(name, "output", start, unit, description, type)


class BlockError(Exception):
    """A bad parameter or input; the message names the variable and value."""


def require_finite(**values: float) -> None:
    for name, v in values.items():
        if not math.isfinite(v):
            raise BlockError(f"{name} = {v!r} is not finite")


# The loader's per-instance flag (components/native/loader.c): bits set here, read
# there after every call.  FAILED stays until a rollback or fmi2Reset; the loader
# clears the other two once it has returned the call's fmi2Error.
FLAG_FAILED, FLAG_REFUSED, FLAG_INTERRUPTED = 1, 2, 4

# FMI 2.0 co-simulation modes (section 4.2.4) as this side sees them; "error" is ``failed``
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = ("instantiated", "initialization mode", "step mode",
                                                  "terminated")
_SETTABLE = {INSTANTIATED: ("parameter", "input"), INITIALIZATION: ("parameter", "input"),
             STEP: ("input",), TERMINATED: ()}
_TYPE_NAME = {Real: "Real", Integer: "Integer", Boolean: "Boolean", String: "String"}
_STATE_KEYS = {"guid", "mode", "vars", "failed", "initialised", "extra"}


class SlfmSlave(Fmi2Slave):
    """Base of every block's FMU facade."""

    variables: ClassVar[list[Var]] = []
    default_experiment_values: ClassVar[tuple[float, float, float]] = (0.0, 14.0, 1e-3)
    model_description: ClassVar[str] = ""
    # the built FMU's GUID, set by its generated slave module (build._slave_source):
    # serialised states carry it, and a state of another FMU is refused
    fmu_guid: ClassVar[str] = ""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.model_description
        self.author = "SLFM compliance-control project"
        self.version = "0.1.0"
        self._error_flag = _claim_error_flag(self.resources, type(self).__name__)
        if self._error_flag is not None:
            _BY_FLAG[_address(self._error_flag)] = weakref.ref(self)
        self.failed = False
        self.experiment_start: float = 0.0
        self.experiment_stop: float | None = None
        self._inputs = [v.name for v in self.variables if v.kind == "input" and v.type is float]
        self._spec = {v.name: v for v in self.variables}
        for v in self.variables:
            setattr(self, v.name, v.type(v.start))
            self.register_variable(self._fmi_variable(v))
        # every variable is a plain instance attribute: the per-step paths read and write
        # the instance dict directly, which a property or class attribute would bypass
        clash = [v.name for v in self.variables if hasattr(type(self), v.name)]
        if clash:
            raise TypeError(f"{type(self).__name__}: variables {clash} are also class attributes")
        # value reference -> name, per FMI type; and what each mode lets a host set
        self._by_vr: dict[str, dict[int, str]] = {t: {} for t in ("Real", "Integer", "Boolean", "String")}
        for vr, sv in self.vars.items():
            self._by_vr[_TYPE_NAME[type(sv)]][vr] = sv.name
        self._real_names = self._by_vr["Real"]  # the hot get path's table, one lookup less
        self._settable = {mode: {t: {vr: n for vr, n in names.items() if self._spec[n].kind in kinds}
                                 for t, names in self._by_vr.items()}
                          for mode, kinds in _SETTABLE.items()}
        self._enter(INSTANTIATED)
        self.model: Any = None
        if self._error_flag is not None:
            # from now on the loader makes the per-step calls straight to this object (loader.c)
            _register_with_loader(self.resources, type(self).__name__, self)

    def _enter(self, mode: str) -> None:
        self._fmi_mode = mode
        # the hot set path looks names up in this; an empty dict refuses everything
        self._set_real = self._settable[mode]["Real"]
        self._stepping = mode == STEP

    # -- variables -----------------------------------------------------------------
    @staticmethod
    def _fmi_variable(v: Var):
        cls = _TYPES[v.type]
        if v.kind == "parameter":
            return cls(v.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                       initial=Fmi2Initial.exact, description=v.description)
        if v.kind == "input":
            return cls(v.name, causality=Fmi2Causality.input, description=v.description,
                       variability=Fmi2Variability.continuous if v.type is float else Fmi2Variability.discrete)
        return cls(v.name, causality=Fmi2Causality.output, initial=Fmi2Initial.calculated,
                   variability=Fmi2Variability.continuous if v.type is float else Fmi2Variability.discrete,
                   description=v.description)

    # -- the block's side ------------------------------------------------------
    def setup(self) -> None:
        """Build ``self.model`` from the parameters; raise BlockError if they are bad."""

    def step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def get_state(self) -> dict:
        """Internal state beyond the FMU variables (override for extra fields)."""
        return {"model": self.model.get_state()} if self.model is not None else {}

    def set_state(self, state: dict) -> None:
        if "model" in state and self.model is not None:
            self.model.set_state(state["model"])

    # -- failures, refusals, interrupts: logged, flagged for the loader ---------------
    def _say(self, where: str, msg: str) -> None:
        self.log(f"{type(self).__name__} '{self.instance_name}' {where}: {msg}", Fmi2Status.error)

    def _flag(self, bits: int) -> None:
        if self._error_flag is not None:
            self._error_flag[0] |= bits

    def _fail(self, where: str, exc: BaseException) -> None:
        """The block could not do what was asked: the instance is failed from now on."""
        self.failed = True
        msg = str(exc)
        if not isinstance(exc, (BlockError, ValueError)):
            msg += f" ({type(exc).__name__})"
        self._say(where, msg)
        self._flag(FLAG_FAILED)

    def _refuse(self, where: str, msg: str) -> None:
        """The call breaks a rule: fmi2Error for it, nothing changed."""
        self._say(where, msg)
        self._flag(FLAG_REFUSED)

    def _interrupted(self, where: str) -> None:
        # the call stopped half-way: failed, and the host hears the Ctrl-C (loader.c)
        self.failed = True
        self._say(where, "interrupted (KeyboardInterrupt)")
        self._flag(FLAG_FAILED | FLAG_INTERRUPTED)

    def _out_of_mode(self, where: str, allowed: str) -> None:
        self._refuse(where, f"not allowed in {self._fmi_mode}" + (" (failed)" if self.failed else "")
                     + f"; allowed {allowed}")

    # -- FMI entry points: never raise into pythonfmu ----------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        where = "fmi2SetupExperiment"
        try:
            if self._fmi_mode != INSTANTIATED:
                return self._out_of_mode(where, "only before fmi2EnterInitializationMode")
            if not math.isfinite(start_time):
                return self._refuse(where, f"startTime = {start_time!r} is not finite")
            if stop_time is not None and not (math.isfinite(stop_time) and stop_time >= start_time):
                return self._refuse(where, f"stopTime = {stop_time!r} is not a finite time at or after "
                                           f"startTime = {start_time!r}")
            if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0.0):
                return self._refuse(where, f"tolerance = {tolerance!r} is not positive and finite")
            self.experiment_start, self.experiment_stop = float(start_time), stop_time
        except KeyboardInterrupt:
            self._interrupted(where)
        except BaseException as exc:  # noqa: BLE001 - reported as fmi2Error, see module doc
            self._fail(f"in {where}", exc)

    def enter_initialization_mode(self):
        where = "fmi2EnterInitializationMode"
        try:
            if self._fmi_mode != INSTANTIATED:
                return self._out_of_mode(where, "once, after fmi2Instantiate")
            self._enter(INITIALIZATION)
        except KeyboardInterrupt:
            self._interrupted(where)

    def exit_initialization_mode(self):
        where = "fmi2ExitInitializationMode"
        try:
            if self.failed:
                return
            if self._fmi_mode != INITIALIZATION:
                return self._out_of_mode(where, "only in initialization mode")
            self.setup()
            self._enter(STEP)
        except KeyboardInterrupt:
            self._interrupted(where)
        except BaseException as exc:  # noqa: BLE001 - reported as fmi2Error, see module doc
            self._fail(f"at {where}", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        # called at every communication step: the finiteness tests are comparisons with
        # infinity (false for NaN, as isfinite is), without a function call each
        try:
            if self.failed:
                return False
            if not self._stepping:
                self._out_of_mode("fmi2DoStep", "only after fmi2ExitInitializationMode")
                return False
            if not 0.0 < step_size < _INF:
                self._refuse("fmi2DoStep", f"communication step size h = {step_size!r}: "
                                           "it must be positive and finite")
                return False
            if not -_INF < current_time < _INF:
                self._refuse("fmi2DoStep", f"currentCommunicationPoint = {current_time!r} is not finite")
                return False
            values = self.__dict__
            for name in self._inputs:
                v = values[name]
                if not -_INF < v < _INF:
                    raise BlockError(f"input {name} = {v!r} is not finite")
            self.step(current_time, step_size)
        except KeyboardInterrupt:
            self._interrupted(f"fmi2DoStep at t = {current_time + step_size:.6g} s")
            return False
        except BaseException as exc:  # noqa: BLE001 - reported as fmi2Error, see module doc
            self._fail(f"at t = {current_time + step_size:.6g} s", exc)
            return False
        return True

    def terminate(self):
        try:
            if self._fmi_mode in (INITIALIZATION, STEP) or self.failed:
                self._enter(TERMINATED)
            else:
                self._out_of_mode("fmi2Terminate", "after fmi2EnterInitializationMode")
        except KeyboardInterrupt:
            self._interrupted("fmi2Terminate")

    # pythonfmu calls these once per FMI call with the whole value-reference
    # list; its own versions go through a type check and a getter lambda per
    # variable.  A name lookup per value reference is several times cheaper,
    # and these run a few times per communication step in every FMU (the values
    # are read from and written to the instance dict: no getattr/setattr call
    # each).  Any miss (an unknown reference, or one not settable now) takes
    # the slow path, which says why and changes nothing.
    def get_real(self, vrs):
        try:
            names, values = self._real_names, self.__dict__
            return [float(values[names[vr]]) for vr in vrs]
        except KeyboardInterrupt:
            self._interrupted("fmi2GetReal")
        except Exception:  # noqa: BLE001
            self._refuse_get("Real", vrs)
        return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        try:
            names = self._set_real
            targets = [names[vr] for vr in vrs]  # every reference checked before anything is set
        except KeyboardInterrupt:
            return self._interrupted("fmi2SetReal")
        except Exception:  # noqa: BLE001
            return self._refuse_set("Real", vrs)
        self.__dict__.update(zip(targets, values))

    def direct_names(self, in_vrs, out_vrs):
        """For a host that calls this object from its own interpreter (orchestrator/slave.py's
        direct path): ``(values, inputs, outputs)``, the instance dict and the names of the
        value references, such that while the instance stays in step mode and is not failed,
        ``values[name] = x`` for an input is what ``set_real`` does and ``float(values[name])``
        for an output what ``get_real`` reads; None when that does not hold (not in step
        mode, failed, a reference not a Real input settable there or not a Real, or
        ``set_real``/``get_real`` replaced by the block), and the host calls the methods."""
        cls, own = type(self), self.__dict__
        if cls.set_real is not SlfmSlave.set_real or cls.get_real is not SlfmSlave.get_real \
                or "set_real" in own or "get_real" in own or not self._stepping or self.failed:
            return None
        settable = self._settable[STEP]["Real"]
        if self._set_real is not settable or any(vr not in settable for vr in in_vrs) \
                or any(vr not in self._real_names for vr in out_vrs):
            return None
        return self.__dict__, [settable[vr] for vr in in_vrs], [self._real_names[vr] for vr in out_vrs]

    def get_integer(self, vrs):
        return self._get_other("Integer", int, vrs, 0)

    def get_boolean(self, vrs):
        return self._get_other("Boolean", bool, vrs, False)

    def get_string(self, vrs):
        return self._get_other("String", str, vrs, "")

    def set_integer(self, vrs, values):
        self._set_other("Integer", vrs, values)

    def set_boolean(self, vrs, values):
        self._set_other("Boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set_other("String", vrs, values)

    def _get_other(self, typ: str, conv, vrs, zero):
        try:
            names = self._by_vr[typ]
            return [conv(getattr(self, names[vr])) for vr in vrs]
        except KeyboardInterrupt:
            self._interrupted(f"fmi2Get{typ}")
        except Exception:  # noqa: BLE001
            self._refuse_get(typ, vrs)
        return [zero] * len(vrs)

    def _set_other(self, typ: str, vrs, values) -> None:
        try:
            names = self._settable[self._fmi_mode][typ]
            pairs = [(names[vr], value) for vr, value in zip(vrs, values)]
        except KeyboardInterrupt:
            return self._interrupted(f"fmi2Set{typ}")
        except Exception:  # noqa: BLE001
            return self._refuse_set(typ, vrs)
        for name, value in pairs:
            setattr(self, name, value)

    def _unknown(self, typ: str, vr) -> str:
        msg = f"no {typ} variable with value reference {vr}"
        for other, names in self._by_vr.items():
            if vr in names:
                return msg + f" ({names[vr]} is {'an' if other == 'Integer' else 'a'} {other})"
        return msg

    def _refuse_get(self, typ: str, vrs) -> None:
        # fmi2Get* is answered in every mode, also before initialisation (the start
        # values, which is how pythonfmu writes them into the modelDescription)
        bad = next((vr for vr in vrs if vr not in self._by_vr[typ]), None)
        self._refuse(f"fmi2Get{typ}", self._unknown(typ, bad) if bad is not None else "a value cannot be read")

    def _refuse_set(self, typ: str, vrs) -> None:
        where = f"fmi2Set{typ}"
        allowed = self._settable[self._fmi_mode][typ]
        vr = next((vr for vr in vrs if vr not in allowed), None)
        name = self._by_vr[typ].get(vr)
        if name is None:
            return self._refuse(where, self._unknown(typ, vr))
        kind = self._spec[name].kind
        if kind == "output":
            why = "is an output: the FMU computes it, a host cannot set it"
        elif self._fmi_mode == TERMINATED:
            why = "cannot be set after fmi2Terminate"
        else:
            why = (f"is a fixed parameter: settable only before fmi2ExitInitializationMode, "
                   f"not in {self._fmi_mode}")
        self._refuse(where, f"{name} (value reference {vr}) {why}")

    # -- FMU state ---------------------------------------------------------------
    def _snapshot(self) -> dict:
        values = {v.name: getattr(self, v.name) for v in self.variables}
        return copy.deepcopy({"guid": self.fmu_guid, "mode": self._fmi_mode, "vars": values,
                              "failed": self.failed, "initialised": self.model is not None,
                              "extra": self.get_state()})

    def _get_fmu_state(self):
        try:
            return self._snapshot()
        except KeyboardInterrupt:
            self._interrupted("fmi2GetFMUstate")
        except BaseException as exc:  # noqa: BLE001
            self._refuse("fmi2GetFMUstate", f"{exc} ({type(exc).__name__})")
        return None

    def _set_fmu_state(self, state):
        where = "fmi2SetFMUstate"
        try:
            why = self._state_problem(state)
            if why:
                return self._refuse(where, why)
            backup = self._snapshot()
            try:
                self._restore(copy.deepcopy(state))
            except Exception as exc:  # noqa: BLE001
                self._restore(backup)
                self._refuse(where, f"the state does not fit this instance: {exc} ({type(exc).__name__})")
        except KeyboardInterrupt:
            self._interrupted(where)
        except BaseException as exc:  # noqa: BLE001
            self._fail(f"in {where}", exc)

    def _restore(self, state: dict) -> None:
        for name, value in state["vars"].items():
            setattr(self, name, value)
        self.failed = state["failed"]
        if self._error_flag is not None:  # the loader's copy of "failed" follows a rollback
            self._error_flag[0] = FLAG_FAILED if self.failed else 0
        self._enter(state["mode"])
        self.set_state(state["extra"])

    def _state_problem(self, state) -> str:
        """Why ``state`` cannot be this instance's state ("" if it can): the bytes of a
        deserialised state passed the format's checks, but not necessarily ours."""
        if not isinstance(state, dict) or set(state) != _STATE_KEYS:
            return "not a state of this FMU (wrong structure)"
        if state["guid"] != self.fmu_guid:
            return f"a state of another FMU (GUID {state['guid']!r}, this FMU is {self.fmu_guid!r})"
        if state["mode"] not in _SETTABLE or not isinstance(state["failed"], bool) \
                or not isinstance(state["initialised"], bool):
            return (f"mode {state['mode']!r}, failed {state['failed']!r} or initialised {state['initialised']!r} "
                    "is not valid")
        # what setup() built from the parameters is not in a state (a block without
        # stepping state could otherwise take a state of the other phase and fail later)
        if state["initialised"] != (self.model is not None):
            return ("a state saved after initialisation, this instance is not initialised" if state["initialised"]
                    else "a state saved before initialisation, this instance is initialised")
        values = state["vars"]
        if not isinstance(values, dict):
            return "its variables are not a table of names"
        if set(values) != set(self._spec):
            missing, unknown = sorted(set(self._spec) - set(values)), sorted(set(values) - set(self._spec))
            return f"not this FMU's variables (missing {missing[:4]}, unknown {unknown[:4]})"
        for name, value in values.items():
            typ = self._spec[name].type
            ok = (isinstance(value, (bool, np.bool_)) if typ is bool else
                  isinstance(value, (int, np.integer)) and not isinstance(value, bool) if typ is int else
                  isinstance(value, (float, int, np.floating)) and not isinstance(value, bool))
            if not ok:
                return f"variable {name} = {value!r} is not a {typ.__name__}"
        return _layout_mismatch(self.get_state(), state["extra"], "state") or ""

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        try:
            return state_format.encode(cls.fmu_guid, state)
        except BaseException as exc:  # noqa: BLE001 - pythonfmu would free the instance
            _caller_refuses(cls, "fmi2SerializeFMUstate", f"{exc} ({type(exc).__name__})")
            return b""

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes):
        # Data only: never pickle, whatever the bytes say (docs/fmi-rules.md)
        try:
            return state_format.decode(cls.fmu_guid, data)
        except state_format.StateFormatError as exc:
            why = str(exc)
        except BaseException as exc:  # noqa: BLE001
            why = f"{exc} ({type(exc).__name__})"
        _caller_refuses(cls, "fmi2DeSerializeFMUstate", f"{len(data)} bytes refused: {why}")
        return None

    # -- modelDescription ----------------------------------------------------------
    def to_xml(self, model_options: dict | None = None) -> Element:
        options = {
            "needsExecutionTool": False,
            "canHandleVariableCommunicationStepSize": True,
            "canGetAndSetFMUstate": True,
            "canSerializeFMUstate": True,
        }
        options.update(model_options or {})
        root = super().to_xml(options)
        for a in ("generationDateAndTime",):
            root.attrib.pop(a, None)
        # Real variables get their unit; the schema wants UnitDefinitions right after CoSimulation
        used: list[str] = []
        by_name = {v.name: v for v in self.variables}
        model_vars = root.find("ModelVariables")
        for sv in model_vars:
            spec = by_name[sv.get("name")]
            real = sv.find("Real")
            if real is not None:
                real.set("unit", spec.unit)
                if spec.unit not in used:
                    used.append(spec.unit)
            if spec.kind == "output":
                typ = sv[0]
                typ.attrib.pop("start", None)
        units = Element("UnitDefinitions")
        for name in sorted(used):
            units.append(unit_definition(name))
        cosim_index = list(root).index(root.find("CoSimulation"))
        root.insert(cosim_index + 1, units)
        start, stop, step = self.default_experiment_values
        old = root.find("DefaultExperiment")
        if old is not None:
            root.remove(old)
        de = Element("DefaultExperiment", startTime=repr(start), stopTime=repr(stop), stepSize=repr(step))
        root.insert(list(root).index(model_vars), de)
        structure = root.find("ModelStructure")
        outputs = [i + 1 for i, v in enumerate(self.vars.values()) if v.causality == Fmi2Causality.output]
        if outputs:
            iu = SubElement(structure, "InitialUnknowns")
            for i in outputs:
                SubElement(iu, "Unknown", index=str(i))
        return root


_HELD: list = []


def hold_reference(obj) -> None:
    """Keep one more reference to ``obj`` for the life of the process (see build._slave_source)."""
    _HELD.append(obj)


# Each loader copy in the process (one per unzipped FMU) -> its slfm_claim_error_flag,
# and each claimed flag's address -> the instance that owns it.  pythonfmu calls the
# state's byte conversions on the class, not on an instance; while they run, the
# loader names the calling instance through that function (loader.c, ``pending``).
_CLAIMS: dict[str, Any] = {}
_BY_FLAG: dict[int, weakref.ref] = {}


def _address(flag) -> int:
    return ctypes.cast(flag, ctypes.c_void_p).value or 0


def _caller_refuses(cls, where: str, msg: str) -> None:
    for claim in _CLAIMS.values():
        flag = claim()
        ref = _BY_FLAG.get(_address(flag)) if flag else None
        inst = ref() if ref is not None else None
        if isinstance(inst, cls):
            inst._refuse(where, msg)
            return
    print(f"{cls.__name__} {where}: {msg}", file=sys.stderr)  # not called through our loader


def _layout_mismatch(old, new, path: str) -> str | None:
    """Where ``new`` differs in structure from ``old`` (keys, lengths, array dtype
    and shape, kind of scalar), or None: a restored state must be the same kind
    of state as the instance's own."""
    if isinstance(old, dict):
        if not isinstance(new, dict) or set(old) != set(new):
            got = sorted(new)[:6] if isinstance(new, dict) else type(new).__name__
            return (f"{path} has {got}, this instance has {sorted(old)[:6]} "
                    "(a state saved before or after initialisation, or of another block?)")
        return next((m for k in old if (m := _layout_mismatch(old[k], new[k], f"{path}.{k}"))), None)
    if isinstance(old, (list, tuple)):
        if type(new) is not type(old) or len(new) != len(old):
            return f"{path} is not a {type(old).__name__} of {len(old)}"
        return next((m for i, (a, b) in enumerate(zip(old, new)) if (m := _layout_mismatch(a, b, f"{path}[{i}]"))),
                    None)
    if isinstance(old, np.ndarray):
        if not isinstance(new, np.ndarray) or new.dtype != old.dtype or new.shape != old.shape:
            return f"{path} is not a {old.dtype} array of shape {old.shape}"
        return None
    if old is None or new is None:
        return None  # an optional value, unset on one side
    if isinstance(old, (bool, int, float, np.number, np.bool_)):
        if isinstance(new, (bool, int, float, np.number, np.bool_)):
            return None
        return f"{path} is not a number"
    return None if type(new) is type(old) else f"{path} is not a {type(old).__name__}"


def _claim_error_flag(resources: str | None, model: str):
    """The native loader's per-instance error flag, or None when this object
    was not created through our loader (a build, a direct Python test)."""
    if not resources:
        return None
    lib_path = Path(resources).parent / "binaries" / _platform() / f"{model}.so"
    if not lib_path.is_file():
        return None
    key = str(lib_path)
    claim = _CLAIMS.get(key)
    if claim is None:
        lib = ctypes.CDLL(key)
        claim = lib.slfm_claim_error_flag
        claim.restype = ctypes.POINTER(ctypes.c_int)
        _CLAIMS[key] = claim
        register = getattr(lib, "slfm_register_instance", None)
        if register is not None:
            register.argtypes = [ctypes.py_object, ctypes.py_object]
            register.restype = None
        _REGISTER[key] = register
    ptr = claim()
    return ptr if ptr else None


_REGISTER: dict[str, Any] = {}


def _register_with_loader(resources: str, model: str, slave: SlfmSlave) -> None:
    """Hand the loader this object and its log queue, borrowed: pythonfmu owns both."""
    register = _REGISTER.get(str(Path(resources).parent / "binaries" / _platform() / f"{model}.so"))
    if register is not None:
        register(slave, slave.log_queue)


def _platform() -> str:
    return "linux64" if sys.platform.startswith("linux") else ("darwin64" if sys.platform == "darwin" else "win64")
