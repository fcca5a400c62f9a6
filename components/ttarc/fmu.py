"""FMU facade of the TTARC inner controller: variables in, TTARCModel, variables out.

Timing: at ``fmi2DoStep(t, h)`` the law is evaluated on the inputs as they are
at that call (in the Gauss-Seidel order Trajectory -> Impedance -> TTARC ->
Plant these are the plant's states at t), ``u`` is published for the plant to
hold over [t, t+h], and the estimates then advance by one Euler step.
"""
from __future__ import annotations

from pythonfmu.enums import Fmi2Status

from ..fmi.base import SlfmSlave, inp, out, param, physical_params
from ..params import Physical
from ..zeros import gamma_star
from .model import PARAM_NAMES, Gains, TTARCModel

_G = Gains()

# name in PARAM_NAMES: (unit of the estimate, unit of its rate, description)
ESTIMATES = {
    "K_u": ("rad/(s2.V)", "1/(s2.V2)", "input gain zeta1 + Gamma zeta5 of y_G''"),
    "c_alpha": ("1/s2", "1/(s2.rad2)", "coefficient zeta2 + Gamma zeta6 of alpha in y_G''"),
    "c_dtheta": ("1/s", "1/rad2", "coefficient zeta3 + Gamma zeta7 of theta' in y_G''"),
    "c_dalpha": ("1/s", "1/rad2", "coefficient zeta4 + Gamma zeta8 of alpha' in y_G''"),
    "c_fric": ("rad/s2", "1/s2", "coefficient zeta9 + Gamma zeta10 of tanh(lambda_v theta') in y_G''"),
    "c_fe": ("rad/(s2.N)", "1/(s2.N2)", "coefficient zeta11 + Gamma zeta12 of f_e in y_G''"),
    "d": ("rad/s2", "1/s2", "lumped offset d_n of y_G''"),
}
assert tuple(ESTIMATES) == PARAM_NAMES


class TTARC(SlfmSlave):
    model_description = ("Two-time-scale adaptive robust inner controller (paper 3.1-3.3): redefined output "
                         "y_G = theta + Gamma alpha, projected parameter adaptation, smooth robust term, "
                         "fast vibration feedback on alpha")
    variables = [
        *physical_params(lambda desc: f"nominal {desc} (controller model)"),
        param("Gamma", _G.Gamma, "1", "output redefinition weight, 0 <= Gamma < Gamma*"),
        param("k1", _G.k1, "1/s", "slope of the sliding surface s = e' + k1 e"),
        param("k_r", _G.k_r, "1/s", "linear robust gain of u_s = -k_r s - h_s sat(s/eps)"),
        param("h_s", _G.h_s, "rad/s2", "switching gain of the smooth robust term"),
        param("eps", _G.eps, "rad/s", "boundary layer of sat(s/eps)"),
        param("mu_f", _G.mu_f, "1", "scaling of the fast (vibration) feedback"),
        param("p_fd", _G.p_fd, "1/s", "desired double pole of the one-mode fast subsystem (< 0)"),
        param("fast_on", _G.fast_on, None, "1: fast feedback u_f on, 0: off", type=int),
        param("adapt_on", _G.adapt_on, None, "1: parameter adaptation on, 0: estimates frozen at nominal",
              type=int),
        param("adapt_ignore_fast", _G.adapt_ignore_fast, None,
              "1: adaptation driven by s minus the modelled response of s to u_f", type=int),
        param("fast_in_reference", _G.fast_in_reference, None,
              "1: the fast loop's damping enters through the slow loop's reference (docs/settling.md), "
              "0: u_f added to u beside the slow law (the paper's form)", type=int),
        param("p_w", _G.p_w, "1/s", "double pole of the washout of the reference correction z (< 0)"),
        param("f_dead", _G.f_dead, "N", "width of the force gate (or dead zone) of f_e in the fast loop's "
              "quasi-static deflection and the model compensation"),
        param("friction_on_reference", _G.friction_on_reference, None,
              "1: friction compensation on the reference velocity, 0: on the measured hub velocity", type=int),
        param("f_gate_smooth", _G.f_gate_smooth, None,
              "1: the force in the quasi-static deflection through the smooth gate f^3/(f^2 + f_dead^2), "
              "0: through the dead zone f_dead", type=int),
        param("f_gate_feedforward", _G.f_gate_feedforward, None,
              "1: the model compensation c_fe f_e takes the gated force f^3/(f^2 + f_dead^2), 0: f_e itself",
              type=int),
        param("f_adapt", _G.f_adapt, "N",
              "the estimates but d adapt at f_adapt^2/(f_e^2 + f_adapt^2) of their rates (0: full rate always)"),
        param("theta_uncertainty", _G.theta_uncertainty, "1",
              "relative uncertainty of each nominal zeta_k, sets the projection bounds"),
        param("d_max", _G.d_max, "rad/s2", "projection bound of |d_hat|"),
        param("n_modes_check", 3, None,
              "modes of the nominal beam whose zeros of u -> y_G are checked against Gamma (0: no check)",
              type=int),
        *[param(f"gamma_{name}", rate, unit_rate, f"adaptation rate of {name}_hat (0: frozen)")
          for (name, (_, unit_rate, _d)), rate in zip(ESTIMATES.items(), _G.rates)],
        inp("y_r", 0.0, "rad", "reference of y_G"),
        inp("dy_r", 0.0, "rad/s", "first derivative of y_r"),
        inp("ddy_r", 0.0, "rad/s2", "second derivative of y_r"),
        inp("ddy_d", 0.0, "rad/s2", "desired acceleration before the impedance filter (the trajectory's ddy_d); "
            "sets the quasi-static deflection of the fast loop with fast_in_reference = 1"),
        inp("theta", 0.0, "rad", "hub angle"),
        inp("dtheta", 0.0, "rad/s", "hub angular velocity"),
        inp("alpha", 0.0, "rad", "tip deflection angle"),
        inp("dalpha", 0.0, "rad/s", "rate of the tip deflection angle"),
        inp("f_e", 0.0, "N", "contact force on the tip (estimate), positive toward increasing y"),
        out("u", "V", "motor voltage for the next interval, clipped to +-u_max"),
        out("e_r", "rad", "tracking error y_G - y_r"),
        out("s_r", "rad/s", "sliding variable e' + k1 e"),
        out("u_slow", "V", "slow part: model compensation and robust term"),
        out("u_fast", "V", "fast part: vibration feedback"),
        out("y_G", "rad", "redefined output theta + Gamma alpha"),
        out("s_adapt", "rad/s", "signal driving the adaptation"),
        out("z_f", "rad", "the fast loop's correction of the slow loop's reference (0 with fast_in_reference = 0)"),
        *[out(f"{name}_hat", unit, f"estimate of the {desc}")
          for name, (unit, _r, desc) in ESTIMATES.items()],
        out("Gamma_star", "1", "critical Gamma l/(a1 phi_1e) of the nominal one-mode model"),
        out("Gamma_star_N", "1", "critical Gamma of the nominal n_modes_check-mode beam (0 when not checked)"),
        out("K_f1", "1/s2", "fast feedback gain on alpha (before mu_f)"),
        out("K_f2", "1/s", "fast feedback gain on alpha' (before mu_f)"),
        out("saturated", None, "1 when the requested voltage exceeded u_max", start=0, type=int),
    ]

    def setup(self) -> None:
        phys = Physical.from_object(self)
        gains = Gains(Gamma=self.Gamma, k1=self.k1, k_r=self.k_r, h_s=self.h_s, eps=self.eps, mu_f=self.mu_f,
                      p_fd=self.p_fd, fast_on=self.fast_on, adapt_on=self.adapt_on,
                      adapt_ignore_fast=self.adapt_ignore_fast, fast_in_reference=self.fast_in_reference,
                      p_w=self.p_w, f_dead=self.f_dead, friction_on_reference=self.friction_on_reference,
                      f_gate_smooth=self.f_gate_smooth, f_gate_feedforward=self.f_gate_feedforward, f_adapt=self.f_adapt,
                      theta_uncertainty=self.theta_uncertainty,
                      d_max=self.d_max, rates=tuple(float(getattr(self, f"gamma_{n}")) for n in PARAM_NAMES))
        self.model = TTARCModel(phys, gains)
        self.Gamma_star = self.model.gamma_star
        self._check_n_mode_zeros(phys)
        # u at the start, from the initial inputs; the estimates do not move yet
        self._publish(self.model.evaluate(*self._read())[0])

    def _check_n_mode_zeros(self, phys: Physical) -> None:
        """The one-mode Gamma* overstates the limit: with the beam's second
        mode a zero pair of u -> y_G crosses into the right half plane
        earlier (0.72 against 0.88 for the default link).  A Gamma between
        the two is accepted, as the paper's model allows it, with a warning."""
        n = int(self.n_modes_check)
        if n < 0 or n > 5:
            raise ValueError(f"parameter n_modes_check = {n!r} must be in 0..5 (0: no check)")
        if n == 0:
            self.Gamma_star_N = 0.0
            return
        self.Gamma_star_N = gamma_star(phys, n, hi=1.2 * self.Gamma_star, points=49)
        if self.Gamma >= self.Gamma_star_N:
            self.log(f"TTARC '{self.instance_name}': Gamma = {self.Gamma!r} is at or beyond the critical value "
                     f"{self.Gamma_star_N:.4f} of the nominal {n}-mode beam (one-mode Gamma* = "
                     f"{self.Gamma_star:.4f}): a zero of u -> y_G is in the right half plane, the zero "
                     "dynamics are unstable", Fmi2Status.warning)

    def _read(self):
        return (self.y_r, self.dy_r, self.ddy_r, self.theta, self.dtheta, self.alpha, self.dalpha, self.f_e,
                self.ddy_d)

    def step(self, t: float, h: float) -> None:
        self._publish(self.model.step(h, *self._read()))

    def _publish(self, o) -> None:
        self.u, self.e_r, self.s_r = o.u, o.e, o.s
        self.u_slow, self.u_fast, self.y_G = o.u_slow, o.u_fast, o.y_G
        self.s_adapt = o.s_adapt
        self.z_f = o.z_f
        self.saturated = o.saturated  # an int already (TTARCModel._law)
        estimates = o.estimates  # floats (TTARCModel._law)
        # the "<name>_hat" outputs in PARAM_NAMES order, one attribute store each: 5k instructions
        # a step less than a dict.update (docs/paper.md); tests/test_ttarc_closed_loop.py reads
        # them back by name
        (self.K_u_hat, self.c_alpha_hat, self.c_dtheta_hat, self.c_dalpha_hat, self.c_fric_hat, self.c_fe_hat,
         self.d_hat) = estimates
        self.K_f1, self.K_f2, _ = self.model.fast_gains(estimates[0])
