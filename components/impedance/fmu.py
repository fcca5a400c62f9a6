"""FMU facade of the impedance filter: y_d and f_e in, ImpedanceModel, y_r out at t + h."""
from __future__ import annotations

from ..fmi.base import SlfmSlave, inp, out, param, require_finite
from .model import DEFAULTS, ImpedanceModel


class Impedance(SlfmSlave):
    model_description = ("Cartesian impedance outer loop M_d l e'' + B_d l e' + K_d l e = f_e on the deviation "
                         "e = y_r - y_d, exact zero-order-hold discretisation")
    variables = [
        param("M_d", DEFAULTS.M_d, "kg", "desired impedance inertia"),
        param("B_d", DEFAULTS.B_d, "N.s/m", "desired impedance damping (1.0 is critical for the default M_d, K_d)"),
        param("K_d", DEFAULTS.K_d, "N/m", "desired impedance stiffness"),
        param("l", DEFAULTS.l, "m", "link length (x = l y)"),
        param("f_gate", DEFAULTS.f_gate, "N", "the filter takes the force through the gate f^3/(f^2 + f_gate^2) (0: f_e itself)"),
        inp("y_d", 0.0, "rad", "desired tip angle (at the end of the step)"),
        inp("dy_d", 0.0, "rad/s", "desired tip angular velocity (at the end of the step)"),
        inp("ddy_d", 0.0, "rad/s2", "desired tip angular acceleration (at the end of the step)"),
        inp("f_e", 0.0, "N", "contact force on the tip, positive toward increasing y (held over the step)"),
        out("y_r", "rad", "reference tip angle for the inner loop"),
        out("dy_r", "rad/s", "reference tip angular velocity"),
        out("ddy_r", "rad/s2", "reference tip angular acceleration"),
        out("e_imp", "rad", "impedance deviation y_r - y_d"),
    ]

    def setup(self) -> None:
        self.model = ImpedanceModel(self.M_d, self.B_d, self.K_d, self.l, self.f_gate)
        require_finite(f_e=self.f_e)
        self.model.hold(self.f_e)  # so ddy_r at the start time obeys the ODE too
        self._publish()

    def step(self, t: float, h: float) -> None:
        self.model.step(h, self.f_e)
        self._publish()

    def _publish(self) -> None:
        self.y_r, self.dy_r, self.ddy_r, self.e_imp = self.model.outputs(self.y_d, self.dy_d, self.ddy_d)
