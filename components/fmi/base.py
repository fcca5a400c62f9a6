"""The shared FMU facade over pythonfmu's ``Fmi2Slave``.

A block declares its variables as a list of :class:`Var` and implements
``setup()`` (build the model from the parameters, at
``fmi2ExitInitializationMode``) and ``step(t, h)``.  This base adds what
pythonfmu lacks (DESIGN.md section 12):

- a modelDescription that passes ``fmpy.validation.validate_fmu`` with zero
  problems: units and ``UnitDefinitions``, descriptions, ``InitialUnknowns``,
  ``DefaultExperiment``, ``needsExecutionTool="false"``;
- FMU state that covers the whole internal state (``get_state``/``set_state``
  of the block, integrator states, random generators, estimates) and
  serialises to bytes;
- errors that never escape into pythonfmu (which would turn them into
  fmi2Fatal and free the instance): they are logged, and the native loader
  returns fmi2Error.
"""
from __future__ import annotations

import copy
import ctypes
import math
import pickle
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from ..params import PHYSICAL
from .units import check_unit, unit_definition

_TYPES = {float: Real, int: Integer, bool: Boolean}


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


class SlfmSlave(Fmi2Slave):
    """Base of every block's FMU facade."""

    variables: ClassVar[list[Var]] = []
    default_experiment_values: ClassVar[tuple[float, float, float]] = (0.0, 14.0, 1e-3)
    model_description: ClassVar[str] = ""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.model_description
        self.author = "SLFM compliance-control project"
        self.version = "0.1.0"
        self._error_flag = _claim_error_flag(self.resources, type(self).__name__)
        self.failed = False
        self._inputs = [v.name for v in self.variables if v.kind == "input" and v.type is float]
        for v in self.variables:
            setattr(self, v.name, v.type(v.start))
            self.register_variable(self._fmi_variable(v))
        self._real_names = {vr: sv.name for vr, sv in self.vars.items() if isinstance(sv, Real)}
        self.model: Any = None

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

    # -- FMI entry points: never raise into pythonfmu ----------------------------
    def _fail(self, where: str, exc: BaseException) -> None:
        self.failed = True
        msg = f"{type(self).__name__} '{self.instance_name}' {where}: {exc}"
        if not isinstance(exc, (BlockError, ValueError)):
            msg += f" ({type(exc).__name__})"
        self.log(msg, Fmi2Status.error)
        if self._error_flag is not None:
            self._error_flag[0] = 1

    def exit_initialization_mode(self):
        if self.failed:
            return
        try:
            self.setup()
        except Exception as exc:  # noqa: BLE001 - reported as fmi2Error, see module doc
            self._fail("at fmi2ExitInitializationMode", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failed:
            return False
        try:
            for name in self._inputs:
                v = getattr(self, name)
                if not math.isfinite(v):
                    raise BlockError(f"input {name} = {v!r} is not finite")
            self.step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - reported as fmi2Error, see module doc
            self._fail(f"at t = {current_time + step_size:.6g} s", exc)
            return False
        return True

    # pythonfmu calls these once per FMI call with the whole value-reference
    # list; its own versions go through a type check and a getter lambda per
    # variable.  A name lookup per value reference is several times cheaper,
    # and these run a few times per communication step in every FMU.
    def get_real(self, vrs):
        try:
            names = self._real_names
            return [float(getattr(self, names[vr])) for vr in vrs]
        except Exception as exc:  # noqa: BLE001
            self._fail("in fmi2GetReal", KeyError(f"no Real variable with value reference {exc}"))
            return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        try:
            names = self._real_names
            for vr, value in zip(vrs, values):
                setattr(self, names[vr], value)
        except Exception as exc:  # noqa: BLE001
            self._fail("in fmi2SetReal", KeyError(f"no Real variable with value reference {exc}"))

    def set_integer(self, vrs, values):
        try:
            super().set_integer(vrs, values)
        except Exception as exc:  # noqa: BLE001
            self._fail("in fmi2SetInteger", exc)

    def set_boolean(self, vrs, values):
        try:
            super().set_boolean(vrs, values)
        except Exception as exc:  # noqa: BLE001
            self._fail("in fmi2SetBoolean", exc)

    # -- FMU state ---------------------------------------------------------------
    def _get_fmu_state(self):
        try:
            values = {v.name: getattr(self, v.name) for v in self.variables}
            return copy.deepcopy({"vars": values, "failed": self.failed, "extra": self.get_state()})
        except Exception as exc:  # noqa: BLE001
            self._fail("in fmi2GetFMUstate", exc)
            return {}

    def _set_fmu_state(self, state):
        try:
            state = copy.deepcopy(state)
            for name, value in state["vars"].items():
                setattr(self, name, value)
            self.failed = state["failed"]
            if self._error_flag is not None:  # the loader's copy of "failed" follows a rollback
                self._error_flag[0] = 1 if self.failed else 0
            self.set_state(state["extra"])
        except Exception as exc:  # noqa: BLE001
            self._fail("in fmi2SetFMUstate", exc)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        # pickle keeps floats and numpy arrays bit for bit; the bytes only ever
        # come back from this FMU's own fmi2SerializeFMUstate.
        return pickle.dumps(state, protocol=5)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return pickle.loads(data)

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


def _claim_error_flag(resources: str | None, model: str):
    """The native loader's per-instance error flag, or None when this object
    was not created through our loader (a build, a direct Python test)."""
    if not resources:
        return None
    lib_path = Path(resources).parent / "binaries" / _platform() / f"{model}.so"
    if not lib_path.is_file():
        return None
    lib = ctypes.CDLL(str(lib_path))
    claim = lib.slfm_claim_error_flag
    claim.restype = ctypes.POINTER(ctypes.c_int)
    ptr = claim()
    return ptr if ptr else None


def _platform() -> str:
    return "linux64" if sys.platform.startswith("linux") else ("darwin64" if sys.platform == "darwin" else "win64")
