"""Units a scenario file may use, converted to SI on read (docs/design.md section 2).

A quantity with a unit is written as a string ``"<number> <unit>"``, e.g.
``"-25 deg"``; a bare number is already SI.  Each unit maps to the SI unit
name our FMUs declare (components/fmi/units.py) and a factor.
"""
from __future__ import annotations

import math
import re

# unit: (SI unit as our FMUs name it, factor to SI)
SCENARIO_UNITS: dict[str, tuple[str, float]] = {
    "1": ("1", 1.0), "%": ("1", 0.01),
    "s": ("s", 1.0), "ms": ("s", 1e-3), "us": ("s", 1e-6),
    "m": ("m", 1.0), "cm": ("m", 1e-2), "mm": ("m", 1e-3),
    "rad": ("rad", 1.0), "mrad": ("rad", 1e-3), "deg": ("rad", math.pi / 180.0),
    "rad/s": ("rad/s", 1.0), "deg/s": ("rad/s", math.pi / 180.0), "rpm": ("rad/s", math.pi / 30.0),
    "rad/s2": ("rad/s2", 1.0), "deg/s2": ("rad/s2", math.pi / 180.0),
    "N": ("N", 1.0), "mN": ("N", 1e-3),
    "N/m": ("N/m", 1.0), "N/mm": ("N/m", 1e3),
    "N.s/m": ("N.s/m", 1.0), "N.m": ("N.m", 1.0),
    "V": ("V", 1.0), "mV": ("V", 1e-3),
    "kg": ("kg", 1.0), "g": ("kg", 1e-3),
    "1/s": ("1/s", 1.0), "Hz": ("1/s", 1.0),
}

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S+)\s*$")


class UnitError(ValueError):
    pass


def parse_quantity(text: str) -> tuple[float, str]:
    """``"-25 deg"`` -> (-0.4363..., "rad"): the SI value and its SI unit."""
    m = _QUANTITY.match(text)
    if not m:
        raise UnitError("not a quantity: expected '<number> <unit>', e.g. '-25 deg'")
    number, unit = float(m.group(1)), m.group(2)
    return to_si(number, unit)


def to_si(number: float, unit: str) -> tuple[float, str]:
    if unit not in SCENARIO_UNITS:
        import difflib

        close = difflib.get_close_matches(unit, SCENARIO_UNITS, n=3)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise UnitError(f"unknown unit {unit!r}{hint} (known: {', '.join(SCENARIO_UNITS)})")
    si, factor = SCENARIO_UNITS[unit]
    return number * factor, si
