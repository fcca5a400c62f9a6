"""EKF force observer and environment estimator (DESIGN.md section 7, paper eq. 36).

State ``v = [theta', theta, alpha', alpha, f_e]``.  The transition is the
one-mode control model of DESIGN.md section 4 (``onemode.one_mode``) with
``f_e`` a random walk, integrated with classical RK4 over the communication
step (in substeps of at most ``max_substep``: the tanh friction has a slope
near ``A_f lambda_v / D`` ~ 460 1/s at the defaults, which bounds the RK4
step).  ``F`` is the exact Jacobian of that discrete map (chain rule through
the RK4 stages), so the covariance sees the same linearisation as the state.
Measurements are ``theta`` and ``alpha``; the filter is
``filterpy.kalman.ExtendedKalmanFilter`` with its predict step overridden.

Timing convention of one ``step(h, u, theta_meas, alpha_meas)``: ``u`` is the
voltage actually applied over the step (the plant's ``u_applied``) and the
measurements are taken at its end, so the posterior belongs to ``t + h``.  A
master that steps the plant before the observer (Gauss-Seidel order) gives
exactly that; a Jacobi master makes the estimates one step late.

Static correction
-----------------
A one-mode model with the first clamped-free mode has static tip compliance
``phi_1e^2/omega_1^2``, 2.9 % below the Euler-Bernoulli cantilever's
``l^3/(3 EI)`` (the modes 2..N that the plant has carry the rest).  In steady
contact the strain reading ``alpha`` is what pins the force down, so an
uncorrected observer converts the measured deflection into a force that is
about 3 % too large.  With ``static_correction`` on, the model's modal
stiffness ``omega_1^2`` (in zeta_2 and zeta_6) is scaled by
``(phi_1e^2/omega_1^2) / (l^3/(3 EI))`` so that the one-mode static tip
compliance equals the beam's; the modal damping coefficient ``2 xi omega_1``
is left as it is.  The price is a first-mode frequency about 1.5 % low, well
inside what the random-walk force and the process noise absorb.

Environment estimators
----------------------
Contact switches on when ``|f_e_hat|`` exceeds ``f_threshold`` and off when it
has stayed below ``f_threshold_off`` for ``t_release``.

0, snapshot (the paper's rule): at the switch-on instant ``y_e_hat = y_hat``;
  while in contact ``K_e_hat = -f_e_hat / (l (y_hat - y_e_hat))`` once the tip
  has moved far enough past the snapshot to make the quotient meaningful.  The snapshot is
  taken after the estimated force crossed the threshold, so ``y_e_hat`` lies
  inside the wall by about ``f_threshold/(K_e l)`` plus the observer's lag,
  and ``K_e_hat`` inherits that error.
1, recursive least squares with exponential forgetting on
  ``f_e_hat = K_e l (y_e - y)``, run only while in contact and restarted at
  each contact onset (a new contact may be a new environment).  It regresses
  on ``[-l (y - y_on), l]`` with parameters ``[K_e, K_e (y_e - y_on)]``, the
  brief's ``[-l y, l]`` / ``[K_e, K_e y_e]`` shifted by the tip angle ``y_on``
  at onset: the same model, better conditioned, and its zero prior mean says
  "the wall is about where contact was detected".

Both skip samples where ``|f_e_hat| < f_threshold_off`` (the release timer is
running: the force is at noise level) and where the tip moves out of the wall
(``f_e_hat y_hat' > 0``) faster than ``leave_speed``: the force estimate lags
the tip, so while leaving it reads high for the current ``y``.  For the RLS the slope came out low (during
contact ringing that half of each cycle biased ``K_e`` by -7 to -10 %); for the
snapshot the quotient blew up as the tip, on its way out, neared the too-deep
snapshot.  Entering, the same lag makes the force read low for the current
``y``, which put the RLS wall 0.4-0.7 deg too deep; the RLS therefore regresses
on ``y - rls_lag y'``, the tip angle ``rls_lag`` earlier (5 ms at the default
tuning, from runs of the paper's windows: 3-6 ms all gave < 0.3 deg).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..onemode import OneMode, one_mode
from ..params import Physical

# measurement matrix: theta and alpha
H = np.array([[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0]])
# attributes of filterpy's EKF that together are its whole state
_EKF_STATE = ("x", "P", "F", "Q", "R", "K", "y", "S", "SI", "z", "x_prior", "P_prior", "x_post", "P_post")


def corrected_model(p: Physical, static_correction: bool) -> tuple[OneMode, float]:
    """The one-mode model, optionally with its stiffness scaled to the beam's
    static tip compliance; returns the model and the scale factor applied."""
    m = one_mode(p)
    if not static_correction:
        return m, 1.0
    scale = (m.phi1e**2 / m.omega1**2) / (p.l**3 / (3.0 * p.EI))
    zeta = m.zeta.copy()
    zeta[2] *= scale
    zeta[6] *= scale
    # zeta_4 and zeta_8 hold the damping 2 xi omega_1, which stays as it is;
    # omega1 itself is updated for consumers of K_cl and the like
    return dataclasses.replace(m, zeta=zeta, omega1=m.omega1 * math.sqrt(scale)), scale


class _OneModeEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the prediction replaced by our RK4 map.

    ``transition(v, u, h)`` returns ``(v_next, F)``; ``predict`` is called with
    ``u = (voltage, h)`` because filterpy hands only ``u`` on to ``predict_x``."""

    def __init__(self, transition, dim_x: int, dim_z: int):
        super().__init__(dim_x=dim_x, dim_z=dim_z)
        self.transition = transition

    def predict_x(self, u=(0.0, 0.0)):
        x, F = self.transition(self.x[:, 0], *u)
        self.x = x.reshape(-1, 1)
        self.F = F  # filterpy propagates P with self.F right after predict_x


class ObserverModel:
    def __init__(self, p: Physical, static_correction: bool = True,
                 q_f: float = 0.1, sigma_ddtheta: float = 0.3, sigma_ddalpha: float = 3.0,
                 r_theta: float = 4.5e-4, r_alpha: float = 4e-4,
                 f_threshold: float = 0.07, f_threshold_off: float = 0.035,
                 env_estimator: int = 0, forgetting: float = 0.999, max_substep: float = 1e-3,
                 theta_0: float = 0.0, alpha_0: float = 0.0, leave_speed: float = 0.05,
                 t_release: float = 0.05, rls_lag: float = 0.005):
        p.check()
        for name, v in (("q_f", q_f), ("sigma_ddtheta", sigma_ddtheta), ("sigma_ddalpha", sigma_ddalpha),
                        ("r_theta", r_theta), ("r_alpha", r_alpha), ("f_threshold", f_threshold),
                        ("f_threshold_off", f_threshold_off), ("forgetting", forgetting),
                        ("max_substep", max_substep), ("theta_0", theta_0), ("alpha_0", alpha_0),
                        ("leave_speed", leave_speed), ("t_release", t_release), ("rls_lag", rls_lag)):
            if not math.isfinite(v):
                raise ValueError(f"parameter {name} = {v!r} is not finite")
        for name, v in (("q_f", q_f), ("sigma_ddtheta", sigma_ddtheta), ("sigma_ddalpha", sigma_ddalpha),
                        ("leave_speed", leave_speed), ("t_release", t_release), ("rls_lag", rls_lag)):
            if v < 0:
                raise ValueError(f"parameter {name} = {v!r} must be >= 0")
        for name, v in (("r_theta", r_theta), ("r_alpha", r_alpha), ("f_threshold", f_threshold),
                        ("max_substep", max_substep)):
            if v <= 0:
                raise ValueError(f"parameter {name} = {v!r} must be > 0")
        if not 0 <= f_threshold_off <= f_threshold:
            raise ValueError(f"parameter f_threshold_off = {f_threshold_off!r} N must be in "
                             f"[0, f_threshold = {f_threshold!r} N] (hysteresis)")
        if env_estimator not in (0, 1):
            raise ValueError(f"parameter env_estimator = {env_estimator!r} must be 0 (snapshot) or 1 (RLS)")
        if not 0 < forgetting <= 1:
            raise ValueError(f"parameter forgetting = {forgetting!r} must be in (0, 1]")
        self.p = p
        self.model, self.stiffness_scale = corrected_model(p, bool(static_correction))
        z = self.model.zeta
        # v' = A v + b u + g tanh(lambda_v theta'), v = [theta', theta, alpha', alpha, f_e]
        A = np.zeros((5, 5))
        A[0] = [z[3], 0.0, z[4], z[2], z[11]]
        A[1, 0] = 1.0
        A[2] = [z[7], 0.0, z[8], z[6], z[12]]
        A[3, 2] = 1.0
        self.A = A
        self.b = np.array([z[1], 0.0, z[5], 0.0, 0.0])
        self.g = np.array([z[9], 0.0, z[10], 0.0, 0.0])
        self.lam = p.lambda_v
        self.q = (float(sigma_ddtheta), float(sigma_ddalpha), float(q_f))
        self.max_substep = float(max_substep)
        self.f_on, self.f_off = float(f_threshold), float(f_threshold_off)
        self.env_estimator = int(env_estimator)
        self.forgetting = float(forgetting)
        self._Q: dict[float, np.ndarray] = {}
        self.leave_speed = float(leave_speed)
        self.t_release = float(t_release)
        self.rls_lag = float(rls_lag)
        self.t_below = 0.0

        ekf = _OneModeEKF(self.transition, dim_x=5, dim_z=2)
        ekf.x = np.array([[0.0], [theta_0], [0.0], [alpha_0], [0.0]])
        # initial uncertainty: at rest, near the first reading, no force known
        ekf.P = np.diag([0.1**2, r_theta**2, 0.1**2, r_alpha**2, 0.05**2])
        ekf.R = np.diag([r_theta**2, r_alpha**2])
        self.ekf = ekf
        # environment estimate
        self.contact = False
        self.y_e_hat = 0.0
        self.K_e_hat = 0.0
        self.y_on = 0.0
        self.rls_theta = np.zeros(2)
        self.rls_P = np.eye(2)
        # an RLS restart forgets what it knew: wide prior on K_e [N/m] and on K_e (y_e - y_on) [N/m rad]
        self.rls_P0 = np.diag([100.0**2, 10.0**2])

    # -- transition -------------------------------------------------------------
    def _rhs(self, v: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
        """``v'`` and its Jacobian."""
        th = math.tanh(self.lam * v[0])
        dv = self.A @ v + self.b * u + self.g * th
        J = self.A.copy()
        J[:, 0] += self.g * (self.lam * (1.0 - th * th))
        return dv, J

    def _rk4(self, v: np.ndarray, u: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        I = np.eye(5)
        k1, J1 = self._rhs(v, u)
        k2, J2 = self._rhs(v + 0.5 * h * k1, u)
        D2 = J2 @ (I + 0.5 * h * J1)
        k3, J3 = self._rhs(v + 0.5 * h * k2, u)
        D3 = J3 @ (I + 0.5 * h * D2)
        k4, J4 = self._rhs(v + h * k3, u)
        D4 = J4 @ (I + h * D3)
        w = h / 6.0
        return v + w * (k1 + 2.0 * k2 + 2.0 * k3 + k4), I + w * (J1 + 2.0 * D2 + 2.0 * D3 + D4)

    def transition(self, v: np.ndarray, u: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        n = max(1, math.ceil(h / self.max_substep - 1e-9))
        hs = h / n
        F = None
        for _ in range(n):
            v, Fs = self._rk4(v, u, hs)
            F = Fs if F is None else Fs @ F
        return v, F

    def _process_noise(self, h: float) -> np.ndarray:
        Q = self._Q.get(h)
        if Q is None:
            s_th, s_al, q_f = self.q
            # the accelerations get a random value held over each step (the
            # "discrete white noise acceleration" model): effect on [rate, angle]
            gam = np.array([h, 0.5 * h * h])
            pair = np.outer(gam, gam)
            Q = np.zeros((5, 5))
            Q[0:2, 0:2] = s_th**2 * pair
            Q[2:4, 2:4] = s_al**2 * pair
            Q[4, 4] = q_f * h  # continuous random walk of the force
            if len(self._Q) > 16:
                self._Q.clear()
            self._Q[h] = Q
        return Q

    # -- one step ---------------------------------------------------------------
    def step(self, h: float, u: float, theta_meas: float, alpha_meas: float) -> None:
        if not h > 0:
            raise ValueError(f"step size h = {h!r} must be > 0")
        ekf = self.ekf
        ekf.Q = self._process_noise(h)
        ekf.predict(u=(float(u), h))
        ekf.update(np.array([[theta_meas], [alpha_meas]]), HJacobian=lambda _x: H, Hx=lambda x: H @ x)
        self._environment(h)

    def _environment(self, h: float) -> None:
        f = self.f_e_hat
        y = self.y_hat
        was = self.contact
        if not was and abs(f) > self.f_on:
            self.contact = True
            self.t_below = 0.0
        elif was:
            # a sudden force step makes the estimate ring for a few tens of ms, briefly below
            # f_threshold_off: contact ends only after t_release below it without a break
            self.t_below = self.t_below + h if abs(f) < self.f_off else 0.0
            if self.t_below >= self.t_release - 1e-12:
                self.contact = False
        if not self.contact:
            return
        l = self.p.l
        if not was:  # onset
            if self.env_estimator == 0:
                self.y_e_hat = y
            self.y_on = y
            self.rls_theta = np.zeros(2)
            self.rls_P = self.rls_P0.copy()
        # Samples the estimators do not use (see the module doc): the tip pulling out of the
        # wall, where the lagging force estimate reads high for the current y, and a force
        # at noise level while the release timer runs.
        if (f * self.dy_hat > 0.0 and abs(self.dy_hat) > self.leave_speed) or abs(f) < self.f_off:
            return
        if self.env_estimator == 0:
            dy = y - self.y_e_hat
            # the quotient is noise until the tip is clearly past the snapshot, and a
            # spring that pulls (K_e < 0) is not what the model describes
            if abs(dy) > 1e-3 and -f / (l * dy) > 0.0:
                self.K_e_hat = -f / (l * dy)
            return
        # f_e_hat trails f_e by about rls_lag: f_e_hat(t) ~ K_e l (y_e - y(t - rls_lag))
        phi = np.array([-l * (y - self.rls_lag * self.dy_hat - self.y_on), l])
        P = self.rls_P
        Pphi = P @ phi
        gain = Pphi / (self.forgetting + phi @ Pphi)
        self.rls_theta = self.rls_theta + gain * (f - phi @ self.rls_theta)
        P = (P - np.outer(gain, Pphi)) / self.forgetting
        # without excitation (tip at rest in the wall) forgetting inflates P without
        # bound; capping it at the restart prior keeps the next transient sane
        tr, tr0 = np.trace(P), np.trace(self.rls_P0)
        if tr > tr0:
            P *= tr0 / tr
        self.rls_P = 0.5 * (P + P.T)
        K = float(self.rls_theta[0])
        if K > 1e-6:
            self.K_e_hat = K
            self.y_e_hat = self.y_on + float(self.rls_theta[1]) / K

    # -- outputs ------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        return self.ekf.x[:, 0]

    @property
    def f_e_hat(self) -> float:
        return float(self.ekf.x[4, 0])

    @property
    def f_e_std(self) -> float:
        return math.sqrt(max(0.0, float(self.ekf.P[4, 4])))

    @property
    def dy_hat(self) -> float:
        return float(self.ekf.x[0, 0] + self.ekf.x[2, 0])

    @property
    def y_hat(self) -> float:
        return float(self.ekf.x[1, 0] + self.ekf.x[3, 0])

    # -- FMU state ------------------------------------------------------------------
    def get_state(self) -> dict:
        ekf = {k: np.copy(getattr(self.ekf, k)) for k in _EKF_STATE}
        return {"ekf": ekf, "contact": self.contact, "y_e_hat": self.y_e_hat, "K_e_hat": self.K_e_hat,
                "y_on": self.y_on, "rls_theta": self.rls_theta.copy(), "rls_P": self.rls_P.copy(),
                "t_below": self.t_below}

    def set_state(self, st: dict) -> None:
        for k in _EKF_STATE:
            setattr(self.ekf, k, np.copy(st["ekf"][k]))
        self.contact = bool(st["contact"])
        self.y_e_hat, self.K_e_hat, self.y_on = float(st["y_e_hat"]), float(st["K_e_hat"]), float(st["y_on"])
        self.t_below = float(st["t_below"])
        self.rls_theta = np.array(st["rls_theta"], dtype=float)
        self.rls_P = np.array(st["rls_P"], dtype=float)
