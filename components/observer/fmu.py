"""FMU facade of the force observer: u and the two sensor readings in, ObserverModel, estimates out at t + h."""
from __future__ import annotations

from ..fmi.base import SlfmSlave, inp, out, param, physical_params, require_finite
from ..params import Physical
from .model import DEFAULTS, ObserverModel


class ForceObserver(SlfmSlave):
    model_description = ("EKF on [theta', theta, alpha', alpha, f_e] with the one-mode model (random-walk force), "
                         "contact detection with hysteresis and an environment (K_e, y_e) estimator")
    variables = [
        *physical_params(lambda desc: f"nominal {desc}"),
        param("static_correction", int(DEFAULTS.static_correction), None,
              "1: scale the modal stiffness so the one-mode static tip compliance is l^3/(3 EI); 0: off", type=int),
        param("q_f", DEFAULTS.q_f, "N2/s", "intensity of the random walk of the contact force"),
        param("sigma_ddtheta", DEFAULTS.sigma_ddtheta, "rad/s2", "std of the unmodelled hub acceleration, held over each step"),
        param("sigma_ddalpha", DEFAULTS.sigma_ddalpha, "rad/s2", "std of the unmodelled deflection acceleration, held over each step"),
        param("r_theta", DEFAULTS.r_theta, "rad", "std of the theta_meas error (encoder quantum/sqrt(12))"),
        param("r_alpha", DEFAULTS.r_alpha, "rad", "std of the alpha_meas error: twice the gauge noise, for the unmodelled modes"),
        param("f_threshold", DEFAULTS.f_threshold, "N", "contact switches on when |f_e_hat| exceeds this"),
        param("f_threshold_off", DEFAULTS.f_threshold_off, "N", "contact switches off when |f_e_hat| falls below this"),
        param("env_estimator", DEFAULTS.env_estimator, None, "0: snapshot of y at contact onset (paper); 1: recursive least squares",
              type=int),
        param("forgetting", DEFAULTS.forgetting, "1", "forgetting factor of the RLS estimator, per step"),
        param("leave_speed", DEFAULTS.leave_speed, "rad/s",
              "the environment estimators skip samples where the tip leaves the wall faster than this"),
        param("rls_lag", DEFAULTS.rls_lag, "s", "lag of f_e_hat behind the tip, compensated in the RLS regressor"),
        param("t_release", DEFAULTS.t_release, "s", "contact ends after |f_e_hat| stayed below f_threshold_off this long"),
        param("max_substep", DEFAULTS.max_substep, "s", "longest substep of the prediction (Lawson RK4)"),
        inp("u", 0.0, "V", "motor voltage applied over the step (the plant's u_applied)"),
        inp("theta_meas", 0.0, "rad", "encoder reading of theta at the end of the step"),
        inp("alpha_meas", 0.0, "rad", "strain-gauge reading of alpha at the end of the step"),
        out("theta_hat", "rad", "estimated hub angle"),
        out("dtheta_hat", "rad/s", "estimated hub angular velocity"),
        out("alpha_hat", "rad", "estimated tip deflection angle"),
        out("dalpha_hat", "rad/s", "estimated rate of the tip deflection angle"),
        out("f_e_hat", "N", "estimated contact force, positive toward increasing y"),
        out("contact", "1", "1 while contact is detected, else 0"),
        out("y_e_hat", "rad", "estimated rest position of the environment (held after contact)"),
        out("K_e_hat", "N/m", "estimated environment stiffness (held after contact; 0 before the first)"),
        out("f_e_std", "N", "standard deviation of f_e_hat from the EKF covariance"),
        out("y_hat", "rad", "estimated tip angle theta_hat + alpha_hat"),
    ]

    def setup(self) -> None:
        if self.static_correction not in (0, 1):
            raise ValueError(f"parameter static_correction = {self.static_correction!r} must be 0 or 1")
        require_finite(theta_meas=self.theta_meas, alpha_meas=self.alpha_meas)
        phys = Physical.from_object(self)
        # the filter starts at rest at the first readings
        self.model = ObserverModel(
            phys, static_correction=bool(self.static_correction), q_f=self.q_f,
            sigma_ddtheta=self.sigma_ddtheta, sigma_ddalpha=self.sigma_ddalpha,
            r_theta=self.r_theta, r_alpha=self.r_alpha, f_threshold=self.f_threshold,
            f_threshold_off=self.f_threshold_off, env_estimator=self.env_estimator,
            forgetting=self.forgetting, leave_speed=self.leave_speed, t_release=self.t_release,
            rls_lag=self.rls_lag, max_substep=self.max_substep,
            theta_0=self.theta_meas, alpha_0=self.alpha_meas)
        self._publish()

    def step(self, t: float, h: float) -> None:
        self.model.step(h, self.u, self.theta_meas, self.alpha_meas)
        self._publish()

    def _publish(self) -> None:
        m = self.model
        self.dtheta_hat, self.theta_hat, self.dalpha_hat, self.alpha_hat, self.f_e_hat = m.estimate()
        self.contact = 1.0 if m.contact else 0.0
        self.y_e_hat, self.K_e_hat = m.y_e_hat, m.K_e_hat
        self.f_e_std = m.f_e_std
        self.y_hat = self.theta_hat + self.alpha_hat
