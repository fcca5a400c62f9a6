"""The Model Exchange interface of a native block, added to its modelDescription.

A block that can be integrated by the host's solver declares it in
components/native/<block>/config.py: ``model_exchange()`` returns its
continuous states (name, unit, description) and its event indicators (one
description each).  The build then adds to the FMI 2.0 modelDescription:
the states x_k and their derivatives der_x_k as local variables, one local
variable per event indicator (event_<k>, which FMI 3.0 needs and FMI 2.0
tolerates), the ModelExchange element beside CoSimulation (one binary, one
model identifier), numberOfEventIndicators, and the Derivatives and
InitialUnknowns of the ModelStructure.  The C side gets BLOCK_ME, BLOCK_NX
and BLOCK_NZ in config.h and the value references in vars.h.  See
docs/interop.md.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement

from .units import unit_definition


@dataclass(frozen=True)
class ModelExchange:
    states: list[tuple[str, str, str]]   # (name, unit, description)
    indicators: list[str]                # descriptions

    @property
    def indicator_names(self) -> list[str]:
        return [f"event_{k + 1}" for k in range(len(self.indicators))]

    def defines(self) -> dict[str, str]:
        return {"BLOCK_ME": "1", "BLOCK_NX": str(len(self.states)), "BLOCK_NZ": str(len(self.indicators))}


def declared(block: str, native_dir) -> ModelExchange | None:
    """The block's Model Exchange declaration, or None if it has none."""
    if not (native_dir / block / "config.py").is_file():
        return None
    mod = importlib.import_module(f"components.native.{block}.config")
    if not hasattr(mod, "model_exchange"):
        return None
    d = mod.model_exchange()
    states = [tuple(s) for s in d["states"]]
    if not states or not d["event_indicators"]:
        raise ValueError("model_exchange() needs at least one state and one event indicator")
    return ModelExchange(states, list(d["event_indicators"]))


_PER_SECOND = {"1": "1/s", "1/s": "1/s2", "rad": "rad/s", "rad/s": "rad/s2"}


def derivative_unit(unit: str) -> str:
    if unit not in _PER_SECOND:
        raise ValueError(f"no unit for the time derivative of a state in {unit!r} (components/fmi/me.py)")
    return _PER_SECOND[unit]


def _scalar(mv: Element, name: str, vr: int, desc: str, unit: str, **attrs) -> Element:
    sv = SubElement(mv, "ScalarVariable", name=name, valueReference=str(vr), description=desc,
                    causality="local", variability="continuous", initial="calculated")
    SubElement(sv, "Real", unit=unit, **attrs)
    return sv


def add_to(xml: Element, me: ModelExchange) -> list[int]:
    """Add the Model Exchange interface to an FMI 2.0 modelDescription (in place);
    the value references of the event indicators."""
    mv = xml.find("ModelVariables")
    names = {sv.get("name") for sv in mv}
    vr = max(int(sv.get("valueReference")) for sv in mv) + 1
    first = len(mv) + 1  # 1-based indices of the ScalarVariables added below
    for name, unit, desc in me.states:
        _scalar(mv, name, vr, desc, unit)
        vr += 1
    for k, (name, unit, _) in enumerate(me.states):
        _scalar(mv, f"der_{name}", vr, f"time derivative of {name}", derivative_unit(unit),
                derivative=str(first + k))
        vr += 1
    indicator_vrs = []
    for name, desc in zip(me.indicator_names, me.indicators):
        _scalar(mv, name, vr, f"event indicator: {desc}", "1")
        indicator_vrs.append(vr)
        vr += 1
    clash = names & ({s[0] for s in me.states} | {f"der_{s[0]}" for s in me.states} | set(me.indicator_names))
    if clash:
        raise ValueError(f"Model Exchange variables {', '.join(sorted(clash))} clash with the block's own")
    _units(xml, {u for _, u, _ in me.states} | {derivative_unit(u) for _, u, _ in me.states})
    xml.set("numberOfEventIndicators", str(len(me.indicators)))
    cosim = xml.find("CoSimulation")
    me_el = Element("ModelExchange", modelIdentifier=cosim.get("modelIdentifier"),
                    needsExecutionTool="false", completedIntegratorStepNotNeeded="true",
                    canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                    canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    xml.insert(list(xml).index(cosim), me_el)
    ms = xml.find("ModelStructure")
    n = len(me.states)
    derivs = Element("Derivatives")
    for k in range(n):
        SubElement(derivs, "Unknown", index=str(first + n + k))
    children = list(ms)
    at = next((i for i, c in enumerate(children) if c.tag == "InitialUnknowns"), len(children))
    ms.insert(at, derivs)
    init = ms.find("InitialUnknowns")
    if init is None:
        init = SubElement(ms, "InitialUnknowns")
    # FMI 2.0: states with initial calculated and every derivative, in index order
    for k in range(2 * n):
        SubElement(init, "Unknown", index=str(first + k))
    init[:] = sorted(init, key=lambda u: int(u.get("index")))
    return indicator_vrs


def _units(xml: Element, units: set[str]) -> None:
    defs = xml.find("UnitDefinitions")
    have = {u.get("name") for u in defs}
    for name in sorted(units - have):
        defs.append(unit_definition(name))
    defs[:] = sorted(defs, key=lambda u: u.get("name"))
