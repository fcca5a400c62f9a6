"""A "vendor" flexible-link plant for the conformance tests: its own one-mode
model (not our components), its own names and units (degrees, mN, mV, mm,
N/mm), built with pythonfmu's own builder.  ``resources/variant.txt`` selects
a deliberate defect, invisible in the interface:

- ``good``          none
- ``force_sign``    the contact force is reported with the opposite sign
- ``voltage_sign``  the motor turns the other way (-u applied)
- ``delay``         the hub angle is reported one communication step late
- ``unit_factor``   the force is declared in mN but reported in N
"""
from __future__ import annotations

import math
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

import vendor_hold
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial

# pythonfmu re-executes this file on each instantiation and drops one reference to
# its globals too many: keep one per execution (see components/fmi/build.py)
vendor_hold.HELD.append(globals())

DEG = 180.0 / math.pi
# unit: (exponents, factor) for the modelDescription's UnitDefinitions
UNITS = {"deg": ({"rad": 1}, math.pi / 180), "deg/s": ({"rad": 1, "s": -1}, math.pi / 180),
         "mN": ({"kg": 1, "m": 1, "s": -2}, 1e-3), "mV": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1e-3),
         "mm": ({"m": 1}, 1e-3), "N/mm": ({"kg": 1, "s": -2}, 1e3), "N.m2": ({"kg": 1, "m": 3, "s": -2}, 1.0),
         "kg/m": ({"kg": 1, "m": -1}, 1.0), "kg.m2": ({"kg": 1, "m": 2}, 1.0),
         "N.m/V": ({"s": 1, "A": 1}, 1.0), "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0),
         "1": ({}, 1.0), "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0)}
B1 = 1.8751040687119611      # first clamped-free root of 1 + cos b cosh b = 0
SUBSTEP = 1e-4               # s, fixed RK4 step inside every communication step


def first_mode(l, EI, rho_A):
    """Mass-normalised first clamped-free mode: omega, tip value, hub coupling (Simpson's rule)."""
    s = (math.cosh(B1) + math.cos(B1)) / (math.sinh(B1) + math.sin(B1))
    n = 400
    xs = [l * i / n for i in range(n + 1)]

    def shape(x):
        z = B1 * x / l
        return math.cosh(z) - math.cos(z) - s * (math.sinh(z) - math.sin(z))

    w = [1 if i in (0, n) else (4 if i % 2 else 2) for i in range(n + 1)]
    h = l / n / 3
    mass = rho_A * h * sum(wi * shape(x) ** 2 for wi, x in zip(w, xs))
    c = 1 / math.sqrt(mass)
    coupling = rho_A * h * sum(wi * x * shape(x) for wi, x in zip(w, xs)) * c
    return B1**2 / l**2 * math.sqrt(EI / rho_A), c * shape(l), coupling


class VendorPlant(Fmi2Slave):
    description = "Hub and flexible link, one assumed mode (vendor test model)"
    author = "ACME test vendor"

    PARAMS = [("link_len", 381.0, "mm"), ("EI", 0.1036, "N.m2"), ("rho_A", 0.171, "kg/m"),
              ("J_hub", 2.08e-3, "kg.m2"), ("k_t", 0.1285, "N.m/V"), ("k_emf", 0.069, "N.m.s/rad"),
              ("b_hub", 0.004, "N.m.s/rad"), ("zeta", 0.02, "1"), ("V_limit", 10.0, "V")]
    INPUTS = [("V_cmd", "mV"), ("wall_k", "N/mm"), ("wall_pos", "deg")]
    OUTPUTS = [("hub_deg", "deg"), ("hub_rate", "deg/s"), ("defl_deg", "deg"), ("defl_rate", "deg/s"),
               ("tip_deg", "deg"), ("F_tip", "mN"), ("enc_deg", "deg"), ("gauge_deg", "deg"), ("V_applied", "mV")]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.variant = "good"
        if self.resources and (Path(self.resources) / "variant.txt").is_file():
            self.variant = (Path(self.resources) / "variant.txt").read_text().strip()
        self.units = {}
        for name, start, unit in self.PARAMS:
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                        start=start, description=name))
            self.units[name] = unit
        for name, unit in self.INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, start=0.0, description=name))
            self.units[name] = unit
        for name, unit in self.OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                        start=0.0, description=name))
            self.units[name] = unit
        self.x = [0.0, 0.0, 0.0, 0.0]   # theta, q, theta', q'
        self.force = 0.0
        self.prev_theta = 0.0           # for the "delay" variant

    def to_xml(self, model_options=None):
        root = super().to_xml(dict(model_options or {}, needsExecutionTool=False))
        for sv in root.find("ModelVariables"):
            sv.find("Real").set("unit", self.units[sv.get("name")])
        defs = Element("UnitDefinitions")
        for name in sorted(set(self.units.values())):
            exps, factor = UNITS[name]
            u = SubElement(defs, "Unit", name=name)
            attrs = {k: str(e) for k, e in exps.items()}
            if factor != 1.0:
                attrs["factor"] = repr(factor)
            SubElement(u, "BaseUnit", attrs)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)
        return root

    def exit_initialization_mode(self):
        self.l = self.link_len * 1e-3
        self.omega, self.phi_e, self.a1 = first_mode(self.l, self.EI, self.rho_A)
        self.a0 = self.J_hub + self.rho_A * self.l**3 / 3
        self.det = self.a0 - self.a1**2
        self._publish()

    def _tip(self, theta, q):
        return theta + math.atan(self.phi_e * q / self.l)

    def _f(self, x, u, k_e, y_e):
        theta, q, w, dq = x
        y = self._tip(theta, q)
        f = k_e * self.l * (y_e - y) if y < y_e else 0.0
        r0 = self.k_t * u - (self.k_emf + self.b_hub) * w + self.l * f
        r1 = -2 * self.zeta * self.omega * dq - self.omega**2 * q + self.phi_e * f
        # [[a0, a1], [a1, 1]] [theta'', q''] = [r0, r1]
        return [w, dq, (r0 - self.a1 * r1) / self.det, (self.a0 * r1 - self.a1 * r0) / self.det]

    def do_step(self, current_time, step_size):
        u = max(-self.V_limit, min(self.V_limit, self.V_cmd * 1e-3))
        if self.variant == "voltage_sign":
            u = -u
        self.u = u
        k_e, y_e = self.wall_k * 1e3, self.wall_pos / DEG
        n = max(1, math.ceil(step_size / SUBSTEP - 1e-9))
        dt = step_size / n
        x = self.x
        self.prev_theta = x[0]
        for _ in range(n):
            k1 = self._f(x, u, k_e, y_e)
            k2 = self._f([a + 0.5 * dt * b for a, b in zip(x, k1)], u, k_e, y_e)
            k3 = self._f([a + 0.5 * dt * b for a, b in zip(x, k2)], u, k_e, y_e)
            k4 = self._f([a + dt * b for a, b in zip(x, k3)], u, k_e, y_e)
            x = [a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        self.x = x
        y = self._tip(x[0], x[1])
        self.force = k_e * self.l * (y_e - y) if y < y_e else 0.0
        self._publish()
        return True

    def _publish(self):
        theta, q, w, dq = self.x
        alpha = math.atan(self.phi_e * q / self.l)
        dalpha = self.phi_e * dq / self.l / (1 + (self.phi_e * q / self.l) ** 2)
        self.hub_deg = (self.prev_theta if self.variant == "delay" else theta) * DEG
        self.hub_rate, self.defl_deg, self.defl_rate = w * DEG, alpha * DEG, dalpha * DEG
        self.tip_deg = (theta + alpha) * DEG
        f = -self.force if self.variant == "force_sign" else self.force
        self.F_tip = f if self.variant == "unit_factor" else f * 1e3
        self.enc_deg, self.gauge_deg = self.hub_deg, self.defl_deg
        self.V_applied = getattr(self, "u", 0.0) * 1e3
