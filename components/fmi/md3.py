"""The FMI 3.0 modelDescription of a native block, from its FMI 2.0 one.

The FMI 3.0 FMU of a native block (components/native/fmi3) has the same
variables as its FMI 2.0 twin, with the same value references, so one
vars.h serves both; FMI 3.0 names the types by width (Real is Float64,
Integer Int32) and needs one independent variable, ``time``, which gets the
first free value reference.  A Float64's unit is given through a type named
after the unit (``declaredType="rad"``), as the Reference-FMUs do.  See docs/interop.md.
"""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from .units import unit_definition

TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
# FMI 2.0 attributes of a variable's type element that FMI 3.0 keeps on the variable
_TYPE_ATTRS = ("declaredType", "quantity", "unit", "displayUnit", "relativeQuantity", "min", "max", "nominal",
               "unbounded", "start", "derivative", "reinit")
_ROOT_ATTRS = ("modelName", "description", "author", "version", "copyright", "license", "generationTool",
               "generationDateAndTime", "variableNamingConvention")
TIME_NAME = "time"


class ModelDescriptionError(ValueError):
    pass


def _variables(md2: Element) -> list[Element]:
    return list(md2.find("ModelVariables"))


def time_reference(md2: Element) -> int:
    """The value reference of ``time``: the first one the FMI 2.0 variables leave free."""
    return max(int(sv.get("valueReference")) for sv in _variables(md2)) + 1


def to_fmi3(md2: Element, token: str, *, cosimulation: bool = True, model_exchange: dict | None = None,
            event_indicators: tuple[int, ...] = ()) -> Element:
    """The FMI 3.0 modelDescription for the FMI 2.0 one ``md2`` (an FMI 2.0
    <fmiModelDescription> element), with instantiation token ``token``.
    ``model_exchange``: the ModelExchange element's attributes, or None;
    ``event_indicators``: their value references."""
    root = Element("fmiModelDescription", fmiVersion="3.0")
    for a in _ROOT_ATTRS:
        if md2.get(a) is not None:
            root.set(a, md2.get(a))
    root.set("instantiationToken", token)
    cs2 = md2.find("CoSimulation")
    ident = cs2.get("modelIdentifier")
    if model_exchange is not None:
        SubElement(root, "ModelExchange", modelIdentifier=ident, **model_exchange)
    if cosimulation:
        SubElement(root, "CoSimulation", modelIdentifier=ident, needsExecutionTool="false",
                   canBeInstantiatedOnlyOncePerProcess="false", canGetAndSetFMUState="true",
                   canSerializeFMUState="true", canHandleVariableCommunicationStepSize="true",
                   hasEventMode="false", providesIntermediateUpdate="false")
    for section in ("UnitDefinitions", "LogCategories", "DefaultExperiment"):
        el = md2.find(section)
        if el is not None:
            root.append(_copy(el))
        if section == "UnitDefinitions":  # time is in s, which a block may not use
            units = root.find("UnitDefinitions")
            if units is None:
                units = SubElement(root, "UnitDefinitions")
            if "s" not in {u.get("name") for u in units}:
                units.append(unit_definition("s"))
                units[:] = sorted(units, key=lambda u: u.get("name"))
            for u in units:
                base = u.find("BaseUnit")
                if base is not None and "A" in base.attrib:
                    # fmi-sim 0.7's FMI 3.0 reader refuses the ampere exponent that the schema allows; a
                    # Unit without BaseUnit is valid FMI 3.0, and hosts match units by name (docs/interop.md)
                    u.remove(base)
    mv = SubElement(root, "ModelVariables")
    vr_of_index: dict[int, str] = {}
    names = set()
    for index, sv in enumerate(_variables(md2), start=1):
        typ = sv[0]
        if typ.tag not in TYPE3:
            raise ModelDescriptionError(f"variable {sv.get('name')}: type {typ.tag} has no FMI 3.0 counterpart here")
        v = SubElement(mv, TYPE3[typ.tag])
        for a in ("name", "valueReference", "description", "causality", "variability", "initial"):
            if sv.get(a) is not None:
                v.set(a, sv.get(a))
        for a in _TYPE_ATTRS:
            if typ.get(a) is not None:
                v.set(a, typ.get(a))
        if v.get("unit") is not None:  # through a type, as the Reference-FMUs do (some hosts read no other way)
            if v.get("declaredType") is not None:
                raise ModelDescriptionError(f"variable {sv.get('name')}: both a unit and a declared type")
            v.set("declaredType", v.attrib.pop("unit"))
        if v.get("derivative") is not None:  # FMI 2.0: an index; FMI 3.0: a value reference
            v.set("derivative", _variables(md2)[int(v.get("derivative")) - 1].get("valueReference"))
        vr_of_index[index] = sv.get("valueReference")
        names.add(sv.get("name"))
    if TIME_NAME in names:
        raise ModelDescriptionError(f"a variable is named {TIME_NAME!r}, the name of FMI 3.0's independent variable")
    SubElement(mv, "Float64", name=TIME_NAME, valueReference=str(time_reference(md2)), causality="independent",
               variability="continuous", description="simulation time", declaredType="s")
    _type_definitions(root, mv)
    ms = SubElement(root, "ModelStructure")
    ms2 = md2.find("ModelStructure")
    for section, tag in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                         ("InitialUnknowns", "InitialUnknown")):
        sec = ms2.find(section) if ms2 is not None else None
        for u in (sec if sec is not None else []):
            e = SubElement(ms, tag, valueReference=vr_of_index[int(u.get("index"))])
            deps = u.get("dependencies")
            if deps is not None:
                e.set("dependencies", " ".join(vr_of_index[int(i)] for i in deps.split()))
    for vr in event_indicators:
        SubElement(ms, "EventIndicator", valueReference=str(vr))
    return root


def _copy(el: Element) -> Element:
    out = Element(el.tag, dict(el.attrib))
    out.text, out.tail = el.text, None
    for child in el:
        out.append(_copy(child))
    return out


def _type_definitions(root: Element, mv: Element) -> None:
    """One Float64Type per unit the variables use, named by the unit, before LogCategories."""
    units = sorted({v.get("declaredType") for v in mv if v.tag == "Float64" and v.get("declaredType")})
    if not units:
        return
    td = Element("TypeDefinitions")
    for u in units:
        SubElement(td, "Float64Type", name=u, unit=u)
    after = root.find("UnitDefinitions")
    root.insert(list(root).index(after) + 1 if after is not None else list(root).index(mv), td)
