"""EKF force observer and environment estimator (docs/design.md section 7, paper eq. 36).

State ``v = [theta', theta, alpha', alpha, f_e]``.  The transition is the
one-mode control model of docs/design.md section 4 (``onemode.one_mode``) with
``f_e`` a random walk: ``v' = A v + b u + g tanh(lambda_v theta')``, linear but
for the tanh friction, which acts along the fixed direction ``g`` and depends on
the one coordinate ``theta'``.  It is integrated over the communication step (in
substeps of at most ``max_substep``) with the exponential (Lawson) RK4 scheme of
components/lawson.py, which the plant uses too: the linear part and the held voltage exactly, from matrix exponentials
computed once per step size, and only the scalar friction by RK4.  Near zero hub
speed the friction is a stiff damper (slope ``A_f lambda_v / D`` ~ 460 1/s at the
defaults, half the inverse step); so a share ``c`` of its slope, the value of
``FRICTION_SLOPES`` nearest ``sech^2(lambda_v theta')`` at the substep's start, is
moved into the exact linear part and the RK4 sees the remainder
``tanh(lambda_v theta') - c lambda_v theta'`` (slope below 0.2 lambda_v).  Every
RK4 stage is then one scalar (the stage's ``theta'``), and ``F``, the exact
Jacobian of the discrete map (chain rule through the stages), is ``E`` plus three
rank-one terms along ``E g``, ``E_{1/2} g`` and ``g``: the covariance sees the same
linearisation as the state.

Measurements are ``theta`` and ``alpha`` (``H`` constant, selecting entries 1 and
3).  The filter is a ``filterpy.kalman.ExtendedKalmanFilter``: it holds ``x``,
``P``, ``Q``, ``R``, ``F`` and the record of the last update (``K``, ``y``, ``S``,
``SI``, ``z``, priors and posteriors) exactly as its own ``predict``/``update``
leave them.  The algebra of one step goes a fast path by default (``reference =
False``): filterpy's ``update`` alone costs about 18 us per call (a general
``scipy.linalg.inv`` for the 2x2 ``S``, a ``deepcopy`` of ``z``, the Joseph form
as four 5x5 products, the callables for ``H`` and ``h(x)``), which is the whole
step budget of the closed loop.  The fast path exploits the constant ``H``:
``P H^T`` and ``H P H^T`` are slices of ``P``, ``S`` is inverted in closed form,
and the covariance update is ``P - K (P H^T)^T``, symmetrised (the Joseph form's
value for the optimal gain, which ``K`` is).  ``reference = True`` runs
filterpy's own ``predict`` and ``update`` on the same transition; the tests check
that the two agree to rounding over a paper-window run.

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

from ..lawson import FRICTION_SLOPES, NO_SLOPE, blocks, held_input_exponential, nearest_slope, substeps
from ..onemode import OneMode, one_mode
from ..params import Physical
from .filterpy_ekf import extended_kalman_filter

ExtendedKalmanFilter = extended_kalman_filter()  # without scipy.stats: see filterpy_ekf.py

# measurement matrix: theta and alpha (the fast path uses it as the slice [1::2])
H = np.array([[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0]])
_HALVES_5x5 = np.full((5, 5), 0.5)  # never written: the symmetrisation's factor
_THETA_ALPHA = np.array([1, 3])  # never written: the entries H selects, for P H^T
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


class _Lawson:
    """One Lawson-RK4 substep of length ``h`` with the share ``c`` of the friction
    slope in the linear part: everything that does not depend on the state, precomputed.

    With ``E = exp(A_c h)``, ``E2 = exp(A_c h/2)``, ``G``, ``G2`` their responses to a
    held unit voltage and ``rho(s) = tanh(lambda s) - c lambda s`` the friction
    remainder, the stages are the scalars (``theta'`` at the stage points)::

        s1 = v_0
        s2 = (E2 v + G2 u)_0 + h/2 (E2 g)_0 rho(s1)
        s3 = (E2 v + G2 u)_0 + h/2 g_0 rho(s2)
        s4 = (E v + G u)_0 + h (E2 g)_0 rho(s3)
        v+ = E v + G u + h/6 (rho(s1) E g + 2 (rho(s2) + rho(s3)) E2 g + rho(s4) g)
    """

    def __init__(self, A: np.ndarray, b: np.ndarray, g: np.ndarray, lam: float, c: float, h: float):
        Ac = A.copy()
        Ac[:, 0] += c * lam * g
        # exact response to the held voltage too; the full step as two half steps
        half = held_input_exponential(Ac, b, h / 2)
        (E, G), (E2, G2) = blocks(np.dot(half, half)), blocks(half)
        Eg, E2g = E @ g, E2 @ g
        self.h, self.lam, self.cl = h, lam, c * lam
        # rows giving the stage speeds: theta' of E2 v + G2 u and of E v + G u
        self.p = tuple(float(a) for a in E2[0]) + (float(G2[0]),)
        self.q = tuple(float(a) for a in E[0]) + (float(G[0]),)
        self.beta, self.gamma = float(E2g[0]), float(g[0])
        # the stages' step factors, made once per step size (the same products as in the stages)
        self.hb, hg = h * self.beta, h * self.gamma
        self.half_hb, self.half_hg = 0.5 * self.hb, 0.5 * hg
        self.h6, self.h3 = h / 6.0, h / 3.0
        # One product gives both v+ and F: with
        #   w = [v, u, h/6 rho1, h/3 (rho2 + rho3), h/6 rho4,  coef_1..coef_6, 1]
        # v+ = [E, G, E g, E2 g, g] @ w[:9] and F = E + sum_k coef_k (col_k row_k^T)
        # (flattened), so [v+, F.ravel()] = w @ T.
        e0 = np.eye(5)[0]
        pairs = ((Eg, e0), (E2g, e0), (E2g, E2[0]), (g, e0), (g, E2[0]), (g, E[0]))
        T = np.zeros((16, 30))
        T[:9, :5] = np.column_stack([E, G, Eg, E2g, g]).T
        T[9:15, 5:] = [np.outer(col, row).ravel() for col, row in pairs]
        T[15, 5:] = E.ravel()  # F's constant part, times w[15] = 1
        self.T = T

    def __call__(self, v: list[float], u: float) -> tuple[np.ndarray, np.ndarray]:
        """``(v+, F)`` from the state as 5 floats; ``v+`` as a (5, 1) column, the filter's shape."""
        tanh, lam, cl = math.tanh, self.lam, self.cl
        hb, half_hb, half_hg, h6, h3 = self.hb, self.half_hb, self.half_hg, self.h6, self.h3
        v0, v1, v2, v3, v4 = v
        p, q = self.p, self.q
        a = p[0] * v0 + p[1] * v1 + p[2] * v2 + p[3] * v3 + p[4] * v4 + p[5] * u
        b = q[0] * v0 + q[1] * v1 + q[2] * v2 + q[3] * v3 + q[4] * v4 + q[5] * u
        t = tanh(lam * v0)
        r1, d1 = t - cl * v0, lam * (1.0 - t * t) - cl      # rho and rho' of each stage
        s = a + half_hb * r1
        t = tanh(lam * s)
        r2, d2 = t - cl * s, lam * (1.0 - t * t) - cl
        s = a + half_hg * r2
        t = tanh(lam * s)
        r3, d3 = t - cl * s, lam * (1.0 - t * t) - cl
        s = b + hb * r3
        t = tanh(lam * s)
        r4, d4 = t - cl * s, lam * (1.0 - t * t) - cl
        # d s_k / d v as combinations of e0, E2[0], E[0]:
        #   ds2 = a2 e0 + E2[0],  ds3 = a3 e0 + b3 E2[0],  ds4 = m a3 e0 + m b3 E2[0] + E[0]
        a2 = half_hb * d1
        k = half_hg * d2
        a3, b3 = k * a2, 1.0 + k
        m = hb * d3
        w4 = h6 * d4
        # (the dtype given: numpy skips finding it, an eighth of the build)
        r = np.array([v0, v1, v2, v3, v4, u, h6 * r1, h3 * (r2 + r3), h6 * r4, h6 * d1,
                      h3 * (d2 * a2 + d3 * a3), h3 * (d2 + d3 * b3), w4 * m * a3, w4 * m * b3, w4, 1.0],
                     float).dot(self.T)
        return r[:5, None], r[5:].reshape(5, 5)  # r[:5, None]: one indexing call, not two


class _Plan:
    """What a step of length ``h`` needs: the substeps (one scheme per friction share) and Q."""

    def __init__(self, n: int, schemes: list[_Lawson], Q: np.ndarray):
        self.n, self.schemes, self.Q = n, schemes, Q


class _Deferred:
    """An attribute of the filter that may hold a tuple of floats, the array of ``shape`` they
    make built when it is first read (the same values; every later read gives that same
    array). Whatever else is assigned is kept as it is."""

    def __init__(self, shape: tuple[int, int]):
        self.shape = shape

    def __set_name__(self, owner, name: str):
        self.slot = "_" + name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        value = getattr(obj, self.slot)
        if type(value) is tuple:
            value = np.array(value).reshape(self.shape)
            setattr(obj, self.slot, value)
        return value

    def __set__(self, obj, value) -> None:
        setattr(obj, self.slot, value)


class _OneModeEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the prediction replaced by our Lawson map (``reference`` path).

    ``transition(v, u, h)`` returns ``(v_next, F)``; ``predict`` is called with
    ``u = (voltage, h)`` because filterpy hands only ``u`` on to ``predict_x``."""

    def __init__(self, transition, dim_x: int, dim_z: int):
        super().__init__(dim_x=dim_x, dim_z=dim_z)
        self.transition = transition

    def predict_x(self, u=(0.0, 0.0)):
        x, F = self.transition(self.x[:, 0], *u)
        self.x = x.reshape(-1, 1)
        self.F = F  # filterpy propagates P with self.F right after predict_x

    # ``S`` and ``z`` are only the record of the last update: no step reads them. The fast path
    # stores their floats as a tuple, and the array is built when first read (_Deferred): two
    # small arrays built per step were 11k of the observer's 158k instructions.
    S = _Deferred((2, 2))
    z = _Deferred((2, 1))


@dataclasses.dataclass(frozen=True)
class ObserverDefaults:
    """Defaults of the observer's parameters beyond the nominal physical ones (components/params.py):
    the model's and the FMU's start values (fmu.py reads them here; the FMU's ``theta_0`` and
    ``alpha_0`` are its first readings instead)."""

    static_correction: bool = True
    q_f: float = 0.1
    sigma_ddtheta: float = 0.3
    sigma_ddalpha: float = 3.0
    r_theta: float = 4.5e-4
    r_alpha: float = 4e-4
    f_threshold: float = 0.07
    f_threshold_off: float = 0.035
    env_estimator: int = 0
    forgetting: float = 0.999
    max_substep: float = 1e-3
    theta_0: float = 0.0
    alpha_0: float = 0.0
    leave_speed: float = 0.05
    t_release: float = 0.05
    rls_lag: float = 0.005


DEFAULTS = ObserverDefaults()


class ObserverModel:
    def __init__(self, p: Physical, static_correction: bool = DEFAULTS.static_correction,
                 q_f: float = DEFAULTS.q_f, sigma_ddtheta: float = DEFAULTS.sigma_ddtheta,
                 sigma_ddalpha: float = DEFAULTS.sigma_ddalpha, r_theta: float = DEFAULTS.r_theta,
                 r_alpha: float = DEFAULTS.r_alpha, f_threshold: float = DEFAULTS.f_threshold,
                 f_threshold_off: float = DEFAULTS.f_threshold_off, env_estimator: int = DEFAULTS.env_estimator,
                 forgetting: float = DEFAULTS.forgetting, max_substep: float = DEFAULTS.max_substep,
                 theta_0: float = DEFAULTS.theta_0, alpha_0: float = DEFAULTS.alpha_0,
                 leave_speed: float = DEFAULTS.leave_speed, t_release: float = DEFAULTS.t_release,
                 rls_lag: float = DEFAULTS.rls_lag, reference: bool = False):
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
        self.l = float(p.l)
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
        self.lam = float(p.lambda_v)
        self._has_friction = bool(np.any(self.g != 0.0)) and self.lam != 0.0
        self.q = (float(sigma_ddtheta), float(sigma_ddalpha), float(q_f))
        self.max_substep = float(max_substep)
        self.f_on, self.f_off = float(f_threshold), float(f_threshold_off)
        self.env_estimator = int(env_estimator)
        self.forgetting = float(forgetting)
        self._plans: dict[float, _Plan] = {}
        self._substeps: dict[float, list[_Lawson]] = {}
        self.leave_speed = float(leave_speed)
        self.t_release = float(t_release)
        self.rls_lag = float(rls_lag)
        self.reference = bool(reference)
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
        # RLS parameters [K_e, K_e (y_e - y_on)] and their covariance (p00, p01, p11), as floats
        self.rls_theta = (0.0, 0.0)
        # an RLS restart forgets what it knew: wide prior on K_e [N/m] and on K_e (y_e - y_on) [N/m rad]
        self.rls_P0 = (100.0**2, 0.0, 10.0**2)
        self.rls_P = (1.0, 0.0, 1.0)
        self._x_of, self._x_list = None, []  # estimate(): ekf.x as floats, and the array they are of
        self._R_of, self._R_list = None, []  # the fast path's ekf.R as floats, and the array they are of

    # -- transition -------------------------------------------------------------
    def _rhs(self, v: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
        """``v'`` and its Jacobian (the continuous model; the discrete map is ``transition``)."""
        th = math.tanh(self.lam * v[0])
        dv = self.A @ v + self.b * u + self.g * th
        J = self.A.copy()
        J[:, 0] += self.g * (self.lam * (1.0 - th * th))
        return dv, J

    def _schemes(self, hs: float) -> list[_Lawson]:
        s = self._substeps.get(hs)
        if s is None:
            if len(self._substeps) > 16:
                self._substeps.clear()
            s = self._substeps[hs] = [_Lawson(self.A, self.b, self.g, self.lam, c, hs) for c in FRICTION_SLOPES]
        return s

    def _plan(self, h: float) -> _Plan:
        plan = self._plans.get(h)
        if plan is None:
            n = substeps(h, self.max_substep)
            if len(self._plans) > 16:
                self._plans.clear()
            plan = self._plans[h] = _Plan(n, self._schemes(h / n), self._process_noise(h))
        return plan

    def _propagate(self, v: list[float], u: float, plan: _Plan) -> tuple[np.ndarray, np.ndarray]:
        F = None
        for i in range(plan.n):
            if self._has_friction:  # the share nearest sech^2(lambda_v theta')
                t = math.tanh(self.lam * v[0])
                scheme = plan.schemes[nearest_slope(t * t - 1.0)]
            else:
                scheme = plan.schemes[NO_SLOPE]
            x, Fs = scheme(v, u)
            F = Fs if F is None else Fs.dot(F)
            if i + 1 < plan.n:
                v = x.ravel().tolist()
        return x, F

    def transition(self, v: np.ndarray, u: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """The discrete map over ``h`` and its Jacobian ``F``."""
        x, F = self._propagate([float(a) for a in v], float(u), self._plan(h))
        return x[:, 0], F

    def _process_noise(self, h: float) -> np.ndarray:
        s_th, s_al, q_f = self.q
        # the accelerations get a random value held over each step (the
        # "discrete white noise acceleration" model): effect on [rate, angle]
        gam = np.array([h, 0.5 * h * h])
        pair = np.outer(gam, gam)
        Q = np.zeros((5, 5))
        Q[0:2, 0:2] = s_th**2 * pair
        Q[2:4, 2:4] = s_al**2 * pair
        Q[4, 4] = q_f * h  # continuous random walk of the force
        return Q

    # -- one step ---------------------------------------------------------------
    def step(self, h: float, u: float, theta_meas: float, alpha_meas: float) -> None:
        if not h > 0:
            raise ValueError(f"step size h = {h!r} must be > 0")
        plan = self._plans.get(h) or self._plan(h)
        ekf = self.ekf
        ekf.Q = plan.Q
        if self.reference:
            ekf.predict(u=(float(u), h))
            ekf.update(np.array([[theta_meas], [alpha_meas]]), HJacobian=lambda _x: H, Hx=lambda x: H @ x)
        else:
            self._fast_predict_update(plan, float(u), float(theta_meas), float(alpha_meas))
        self._environment(h, self.estimate())

    def _fast_predict_update(self, plan: _Plan, u: float, z0: float, z1: float) -> None:
        """filterpy's ``predict()`` then ``update(z, H)`` for our constant ``H``, leaving the
        filter's attributes as those would (module doc: why, and what differs)."""
        # ndarray.dot: the BLAS calls of @ and np.dot, with the least call overhead
        ekf, array = self.ekf, np.array
        x, F = self._propagate(self.estimate(), u, plan)
        P = F.dot(ekf.P).dot(F.T) + plan.Q
        ekf.F, ekf.x_prior, ekf.P_prior = F, x, P
        # H P H^T + R and z - H x with H selecting entries 1 and 3, as floats (small arrays are
        # built flat and reshaped: a nested list costs numpy three times as much)
        R = ekf.R
        if R is not self._R_of:  # R as floats, converted when the filter holds another array
            self._R_of, self._R_list = R, R.ravel().tolist()
        r00, r01, r10, r11 = self._R_list
        s00, s01 = P.item(6) + r00, P.item(8) + r01
        s10, s11 = P.item(16) + r10, P.item(18) + r11
        det = s00 * s11 - s01 * s10
        SI = array([s11 / det, -s01 / det, -s10 / det, s00 / det]).reshape(2, 2)
        # P H^T, contiguous: both products below would each copy the strided slice (the
        # same BLAS calls on the same values, checked bit for bit on 300 000 random cases);
        # take() makes the same contiguous copy as P[:, 1::2].copy() in one call (3.2k against 4.7k)
        PHT = P.take(_THETA_ALPHA, 1)
        K = PHT.dot(SI)
        y = array([z0 - x.item(1), z1 - x.item(3)]).reshape(2, 1)
        x = x + K.dot(y)
        P = P - K.dot(PHT.T)               # (I - K H) P: the Joseph form's value for the optimal K
        # that form leaves rounding's antisymmetric part undamped (it grew to the size of P
        # within seconds in a test run): symmetrise
        # (the same elementwise operations as 0.5 * (P + P.T), at two thirds of the instructions:
        # numpy adds a contiguous copy of the transpose faster than the strided view, and a
        # product with an array of halves skips the Python scalar's conversion)
        P = _HALVES_5x5 * (P + P.T.copy())
        # filterpy stores copies; here x_post is x, P_post is P, and F and x_prior are views of
        # one product's result: no code of ours or filterpy's writes into these arrays (each
        # step rebinds), and get_state copies each one
        # S and z as floats, made arrays when read (_OneModeEKF)
        ekf._S, ekf.SI, ekf.K, ekf.y, ekf._z = (s00, s01, s10, s11), SI, K, y, (z0, z1)
        ekf.x = ekf.x_post = x
        ekf.P = ekf.P_post = P
        ekf._log_likelihood = ekf._likelihood = ekf._mahalanobis = None

    def _environment(self, h: float, x: list[float]) -> None:
        f = x[4]
        y = x[1] + x[3]
        dy = x[0] + x[2]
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
        l = self.l
        if not was:  # onset
            if self.env_estimator == 0:
                self.y_e_hat = y
            self.y_on = y
            self.rls_theta = (0.0, 0.0)
            self.rls_P = self.rls_P0
        # Samples the estimators do not use (see the module doc): the tip pulling out of the
        # wall, where the lagging force estimate reads high for the current y, and a force
        # at noise level while the release timer runs.
        if (f * dy > 0.0 and abs(dy) > self.leave_speed) or abs(f) < self.f_off:
            return
        if self.env_estimator == 0:
            d = y - self.y_e_hat
            # the quotient is noise until the tip is clearly past the snapshot, and a
            # spring that pulls (K_e < 0) is not what the model describes
            if abs(d) > 1e-3 and -f / (l * d) > 0.0:
                self.K_e_hat = -f / (l * d)
            return
        # f_e_hat trails f_e by about rls_lag: f_e_hat(t) ~ K_e l (y_e - y(t - rls_lag)).
        # Two parameters: the RLS in floats (numpy's call overhead would dominate).
        ph0, ph1 = -l * (y - self.rls_lag * dy - self.y_on), l
        p00, p01, p11 = self.rls_P
        t0, t1 = self.rls_theta
        lam = self.forgetting
        Pp0, Pp1 = p00 * ph0 + p01 * ph1, p01 * ph0 + p11 * ph1    # P phi
        den = lam + ph0 * Pp0 + ph1 * Pp1
        g0, g1 = Pp0 / den, Pp1 / den
        e = f - (ph0 * t0 + ph1 * t1)
        t0, t1 = t0 + g0 * e, t1 + g1 * e
        # P <- (P - gain (P phi)^T) / lambda, symmetrised
        n00 = (p00 - g0 * Pp0) / lam
        n01 = 0.5 * ((p01 - g0 * Pp1) + (p01 - g1 * Pp0)) / lam
        n11 = (p11 - g1 * Pp1) / lam
        # without excitation (tip at rest in the wall) forgetting inflates P without
        # bound; capping its trace at the restart prior's keeps the next transient sane
        tr, tr0 = n00 + n11, self.rls_P0[0] + self.rls_P0[2]
        if tr > tr0:
            s = tr0 / tr
            n00, n01, n11 = n00 * s, n01 * s, n11 * s
        self.rls_theta, self.rls_P = (t0, t1), (n00, n01, n11)
        if t0 > 1e-6:
            self.K_e_hat = t0
            self.y_e_hat = self.y_on + t1 / t0

    # -- outputs ------------------------------------------------------------------
    def estimate(self) -> list[float]:
        """``ekf.x`` as five floats, converted once per estimate: a step reads them three
        times (its start, the environment estimator, the facade). Every step rebinds
        ``ekf.x`` (nothing writes into it), so the array's identity says when to convert."""
        x = self.ekf.x
        if x is not self._x_of:
            self._x_of, self._x_list = x, x.ravel().tolist()
        return self._x_list

    @property
    def x(self) -> np.ndarray:
        return self.ekf.x[:, 0]

    @property
    def f_e_hat(self) -> float:
        return float(self.ekf.x[4, 0])

    @property
    def f_e_std(self) -> float:
        p = self.ekf.P.item(24)
        return math.sqrt(p) if p > 0.0 else 0.0  # max(0.0, p) without its call (also 0.0 for NaN)

    @property
    def dy_hat(self) -> float:
        return float(self.ekf.x[0, 0] + self.ekf.x[2, 0])

    @property
    def y_hat(self) -> float:
        return float(self.ekf.x[1, 0] + self.ekf.x[3, 0])

    # -- FMU state ------------------------------------------------------------------
    def get_state(self) -> dict:
        ekf = {k: _copy(getattr(self.ekf, k)) for k in _EKF_STATE}
        return {"ekf": ekf, "contact": self.contact, "y_e_hat": self.y_e_hat, "K_e_hat": self.K_e_hat,
                "y_on": self.y_on, "rls_theta": self.rls_theta, "rls_P": self.rls_P,
                "t_below": self.t_below}

    def set_state(self, st: dict) -> None:
        for k in _EKF_STATE:
            setattr(self.ekf, k, _copy(st["ekf"][k]))
        self.contact = bool(st["contact"])
        self.y_e_hat, self.K_e_hat, self.y_on = float(st["y_e_hat"]), float(st["K_e_hat"]), float(st["y_on"])
        self.t_below = float(st["t_below"])
        self.rls_theta = tuple(float(a) for a in st["rls_theta"])
        self.rls_P = tuple(float(a) for a in st["rls_P"])


def _copy(a):
    # before the first update filterpy keeps None, or an array of None (z), in
    # some of these: a placeholder the update overwrites, kept as None
    return None if a is None or np.asarray(a).dtype == object else np.copy(a)
