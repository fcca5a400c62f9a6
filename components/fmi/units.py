"""Units used by our FMU variables, as SI base-unit exponents for the
modelDescription's ``UnitDefinitions`` (FMI 2.0 section 2.2.2)."""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

# name: (exponents {kg, m, s, A, rad}, factor)
UNITS: dict[str, tuple[dict[str, int], float]] = {
    "1": ({}, 1.0),
    "s": ({"s": 1}, 1.0),
    "1/s": ({"s": -1}, 1.0),
    "m": ({"m": 1}, 1.0),
    "kg": ({"kg": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, 3.141592653589793 / 180.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "N/rad": ({"kg": 1, "m": 1, "s": -2, "rad": -1}, 1.0),
    "N.s/m": ({"kg": 1, "s": -1}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N.m2": ({"kg": 1, "m": 3, "s": -2}, 1.0),
    "N.m/V": ({"s": 1, "A": 1}, 1.0),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0),
    "kg/m": ({"kg": 1, "m": -1}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "s/rad": ({"s": 1, "rad": -1}, 1.0),
    "V/rad": ({"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1}, 1.0),
    "V.s/rad": ({"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}, 1.0),
    "rad2": ({"rad": 2}, 1.0),
    "rad2/s2": ({"rad": 2, "s": -2}, 1.0),
    "N2": ({"kg": 2, "m": 2, "s": -4}, 1.0),
    "N2/s": ({"kg": 2, "m": 2, "s": -5}, 1.0),
    "rad2/s3": ({"rad": 2, "s": -3}, 1.0),
    # TTARC's parameter estimates and adaptation rates
    "1/s2": ({"s": -2}, 1.0),
    "rad/(s2.V)": ({"kg": -1, "m": -2, "s": 1, "A": 1, "rad": 1}, 1.0),
    "rad/(s2.N)": ({"kg": -1, "m": -1, "rad": 1}, 1.0),
    "1/(s2.V2)": ({"kg": -2, "m": -4, "s": 4, "A": 2}, 1.0),
    "1/(s2.rad2)": ({"s": -2, "rad": -2}, 1.0),
    "1/rad2": ({"rad": -2}, 1.0),
    "1/(s2.N2)": ({"kg": -2, "m": -2, "s": 2}, 1.0),
}


def check_unit(unit: str, where: str) -> None:
    if unit not in UNITS:
        raise ValueError(f"{where}: unit {unit!r} is not in components/fmi/units.py")


def unit_definition(name: str) -> Element:
    """The <Unit> element of the modelDescription's UnitDefinitions for ``name``."""
    check_unit(name, "UnitDefinitions")
    exps, factor = UNITS[name]
    u = Element("Unit", name=name)
    attrs = {k: str(e) for k, e in exps.items() if e}
    if factor != 1.0:
        attrs["factor"] = repr(factor)
    SubElement(u, "BaseUnit", attrs)
    return u
