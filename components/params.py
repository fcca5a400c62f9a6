"""Physical parameters shared by the plant and by the nominal models of the
controllers and the observer (docs/design.md sections 9 and 10).

One name per concept: the same names are FMU parameters of every block that
needs them, so a scenario can give the controller a nominal value that differs
from the plant's true one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

# name: (default, unit, description)
PHYSICAL = {
    "l": (0.381, "m", "link length"),
    "EI": (0.1036, "N.m2", "flexural rigidity of the link"),
    "rho_A": (0.171, "kg/m", "mass per unit length of the link"),
    "J_h": (2.08e-3, "kg.m2", "hub inertia (motor, gears, clamp)"),
    "m_p": (0.0, "kg", "tip payload mass"),
    "kappa_1": (0.1285, "N.m/V", "motor torque per volt"),
    "kappa_2": (0.0690, "N.m.s/rad", "back-EMF damping"),
    "b_v": (0.004, "N.m.s/rad", "viscous friction at the hub"),
    "A_f": (0.01, "N.m", "Coulomb friction level at the hub (assumed)"),
    "lambda_v": (100.0, "s/rad", "slope of the tanh Coulomb friction (assumed)"),
    "xi": (0.02, "1", "modal damping ratio, every mode (assumed)"),
    "u_max": (10.0, "V", "motor voltage saturation"),
}


@dataclass(frozen=True)
class Physical:
    l: float = PHYSICAL["l"][0]
    EI: float = PHYSICAL["EI"][0]
    rho_A: float = PHYSICAL["rho_A"][0]
    J_h: float = PHYSICAL["J_h"][0]
    m_p: float = PHYSICAL["m_p"][0]
    kappa_1: float = PHYSICAL["kappa_1"][0]
    kappa_2: float = PHYSICAL["kappa_2"][0]
    b_v: float = PHYSICAL["b_v"][0]
    A_f: float = PHYSICAL["A_f"][0]
    lambda_v: float = PHYSICAL["lambda_v"][0]
    xi: float = PHYSICAL["xi"][0]
    u_max: float = PHYSICAL["u_max"][0]

    @classmethod
    def from_object(cls, obj) -> Physical:
        """The parameters held as attributes of ``obj`` (an FMU facade declares them all)."""
        return cls(**{name: float(getattr(obj, name)) for name in PHYSICAL})

    def check(self) -> None:
        """Raise ValueError naming the first non-physical parameter."""
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f"parameter {f.name} = {v!r} is not finite")
        for name in ("l", "EI", "rho_A", "u_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"parameter {name} = {getattr(self, name)!r} must be > 0")
        for name in ("J_h", "m_p", "kappa_2", "b_v", "A_f", "lambda_v", "xi"):
            if getattr(self, name) < 0:
                raise ValueError(f"parameter {name} = {getattr(self, name)!r} must be >= 0")
        if self.kappa_1 == 0:
            raise ValueError("parameter kappa_1 = 0.0 must be non-zero (the motor would have no authority)")
