"""Two-time-scale adaptive robust controller (TTARC), the inner loop of the
compliance scheme (paper 3.1-3.3 as cleaned in docs/design.md sections 4-5).

The law, in unscaled time, with the one-mode model of :mod:`..onemode`:

    y_G  = theta + Gamma alpha                       (redefined output)
    e    = y_G - y_r,   e' = theta' + Gamma alpha' - y_r'
    s    = e' + k1 e,   x2eq' = y_r'' - k1 e'
    u    = (1/K_u^) (-phi_a^T th_a^ + x2eq' + u_s + u_f)
    u_s  = -k_r s - h_s sat(s/eps)
    u_f  = -mu_f (K_f1 alpha + K_f2 alpha'),  K_f2 = -2 p_fd/N2,  K_f1 = (p_fd^2 + K_cl)/N2,  N2 = zeta5/K_u^

Estimated parameters (``PARAM_NAMES``) and their regressor ``phi``:

    th = [K_u, c_alpha, c_dtheta, c_dalpha, c_fric, c_fe, d]
    phi = [u, alpha, theta', alpha', tanh(lambda_v theta'), f_e, 1]
    y_G'' = phi^T th  (+ what the one-mode model misses)

Sign of the adaptation (derived here because it hinges on the convention for
th~ and is easy to get backwards): writing ``K_u u = K_u^ u - (K_u^ - K_u) u`` and substituting u,

    s' = y_G'' - x2eq' = u_s + u_f - phi^T th~ + d~,     th~ = th^ - th.

With ``V = s^2/2 + th~^T G^-1 th~/2`` and ``th~' = th^'`` (th constant),
``V' = s (u_s + u_f + d~) - th~^T (phi s - G^-1 th^')``, so ``th^' = +G phi s``
removes the parameter error from V' -- the paper's eq. (9) with its own
th~ = th^ - th.  Intuition for the offset: an underestimated d makes s drift
positive, and d^' = g_d s > 0 raises the estimate.

Discrete form: the controller is evaluated once per communication step.
``step`` computes u_k from the inputs of t_k and the estimates th^_k, holds
it over [t_k, t_k + h], and then advances the estimates by explicit Euler,
``th^_{k+1} = clip(th^_k + h G phi_k s_k, lo, hi)``: clipping after the
update is the discrete counterpart of the discontinuous projection (10) and
keeps every estimate inside its bounds at every step, however large h G phi s.

What drives the adaptation: the fast feedback u_f enters s' like a
disturbance (the paper's l_psi), and a gradient law fed with s learns to
cancel it -- d^ then undoes the vibration feedback and K^_u drifts, because
u_f is correlated with s.  With ``adapt_ignore_fast = 1`` the law integrates
``s - s_f`` instead, ``s_f' = -k_s s_f + u_f`` being the response of s to u_f
through the slow loop (``k_s = k_r + h_s/eps``, the small-signal gain of
u_s).  The Lyapunov argument above holds unchanged for ``s - s_f``, which
obeys the same error equation without the u_f term.

The new default design (issue 16, docs/settling.md); ``OLD_DESIGN`` restores the old one:

- ``fast_in_reference``: with y_G held by the slow loop, the zero dynamics
  ``alpha'' = K_cl alpha + N2 y_G''`` cannot be damped by a u_f that the slow loop
  cancels (at 25 rad/s it returns u_f to y_G'' attenuated and turned by ~97 deg, so
  the damping becomes stiffness).  The fast loop therefore shapes the slow loop's
  reference: y_r + z with ``z'' + 2w z' + w^2 z = -c eta'``, ``c = mu_f K_f2``,
  ``w = -p_w``, ``eta = alpha - alpha_s``; above w this is ``y_G'' = y_r'' - c alpha'``
  (a damper on the zero dynamics), below it z returns to 0, and its DC gain is 0, so
  steady contact forces are untouched.  ``alpha_s = -(N2 y_d'' + n_fe f_q)/K_cl`` is
  the quasi-static deflection of the desired motion and of the contact force
  (``f_q``: f_e through the smooth gate ``f^3/(f^2 + f_dead^2)``, ``f_gate_smooth``,
  or outside a dead zone ``f_dead``); with the impedance's y_r'' in its place the loop
  through the observer's force estimate was unstable.  ``f_gate_feedforward``: the
  model compensation ``c_fe f_e`` takes the gated force too.
- ``mu_f`` 0.4, ``p_w`` -9 1/s and ``gamma_K_u`` 100 (old: 0.2, unused and 1000).
- ``f_adapt``: in contact the free arm's model adapts at ``(f_adapt/f_e)^2`` of its rate
  (the offset d at its full rate); 0 keeps the full rate always (old).
- ``friction_on_reference`` (default 0, the paper's form): 1 compensates the friction
  on tanh(lambda_v y_r') (desired compensation), exactly 0 at rest; it left a friction
  limit cycle with the offset adaptation (hunting), and no less voltage noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..forcegate import force_gate
from ..onemode import OneMode, one_mode
from ..params import Physical

PARAM_NAMES = ("K_u", "c_alpha", "c_dtheta", "c_dalpha", "c_fric", "c_fe", "d")
IK_U, ID = 0, 6

# K_u^ must stay on the nominal side of zero and never closer to it than this
# share of the nominal value, whatever theta_uncertainty says: u divides by it.
K_U_FLOOR = 0.1


@dataclass(frozen=True)
class Gains:
    """Controller parameters (defaults: see docs/blocks.md, TTARC section)."""

    Gamma: float = 0.5          # output redefinition weight, 0 <= Gamma < Gamma*
    k1: float = 20.0            # sliding-surface slope [1/s]
    k_r: float = 30.0           # linear robust gain [1/s]
    h_s: float = 0.5            # smooth switching robust gain [rad/s2]
    eps: float = 0.05           # boundary layer of sat(s/eps) [rad/s]
    mu_f: float = 0.4           # scaling of the fast (vibration) feedback (0.2 in the old design)
    p_fd: float = -40.0         # desired double pole of the fast subsystem [1/s]
    fast_on: int = 1
    adapt_on: int = 1
    theta_uncertainty: float = 0.5  # relative half-width of the parameter bounds
    d_max: float = 20.0         # bound of |d^| [rad/s2] (nominal d is 0)
    # adaptation rates, one per PARAM_NAMES entry; 0 freezes that estimate.
    # Units: [estimate] / ([regressor] rad/s).  K_u: 1/(s2 V2); d: 1/s2.
    # (gamma_K_u was 1000 in the old design; docs/settling.md says why 100)
    rates: tuple = (100.0, 0.0, 1000.0, 0.0, 200.0, 0.0, 5000.0)
    # 1: drive the adaptation with s - s_f, s_f the modelled response of s to u_f
    adapt_ignore_fast: int = 1
    # 1: the fast loop's damping shapes the reference of the slow loop, which then
    # cannot cancel it; 0: u_f is added to u beside the slow law (the paper's form)
    fast_in_reference: int = 1
    p_w: float = -9.0           # double pole of the washout that returns z to 0 [1/s]
    f_dead: float = 0.03        # width of the force gate (or dead zone): the observer's free-motion noise [N]
    # 1: friction compensation and its regressor on the reference velocity y_r'
    # (desired compensation); 0: on the measured hub velocity theta' (the paper's form,
    # the default: docs/settling.md says why the other one is not)
    friction_on_reference: int = 0
    # 1: the force in alpha_s through the smooth gate f^3/(f^2 + f_dead^2), exact at real
    # forces; 0: through the dead zone f_dead, which biases every force by f_dead
    f_gate_smooth: int = 1
    # 1: the model compensation c_fe f_e (and its regressor) takes the gated force too,
    # so the observer's free-motion noise stays out of u; 0: f_e itself
    f_gate_feedforward: int = 1
    # the adaptation of the free arm's model (every estimate but the offset d) runs at
    # f_adapt^2/(f_e^2 + f_adapt^2) of its rate: in contact the regressor misses the wall,
    # and K_u^ drifted to its bound within 2 s against the stiff one [N] (0: always full rate)
    f_adapt: float = 0.2

    def check(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if not math.isfinite(x):
                    raise ValueError(f"parameter {f.name} = {v!r} is not finite")
        for name in ("k1", "k_r"):
            if getattr(self, name) <= 0:
                raise ValueError(f"parameter {name} = {getattr(self, name)!r} must be > 0")
        if self.h_s < 0:
            raise ValueError(f"parameter h_s = {self.h_s!r} must be >= 0")
        if self.eps <= 0:
            raise ValueError(f"parameter eps = {self.eps!r} must be > 0")
        if self.mu_f < 0:
            raise ValueError(f"parameter mu_f = {self.mu_f!r} must be >= 0")
        if self.p_fd >= 0:
            raise ValueError(f"parameter p_fd = {self.p_fd!r} must be < 0 (a stable fast pole)")
        if self.f_adapt < 0:
            raise ValueError(f"parameter f_adapt = {self.f_adapt!r} must be >= 0")
        if self.f_dead < 0:
            raise ValueError(f"parameter f_dead = {self.f_dead!r} must be >= 0")
        if self.p_w >= 0:
            raise ValueError(f"parameter p_w = {self.p_w!r} must be < 0 (a stable washout pole)")
        for name in ("fast_on", "adapt_on", "adapt_ignore_fast", "fast_in_reference", "friction_on_reference",
                     "f_gate_smooth", "f_gate_feedforward"):
            if getattr(self, name) not in (0, 1):
                raise ValueError(f"parameter {name} = {getattr(self, name)!r} must be 0 or 1")
        if self.theta_uncertainty < 0:
            raise ValueError(f"parameter theta_uncertainty = {self.theta_uncertainty!r} must be >= 0")
        if self.d_max < 0:
            raise ValueError(f"parameter d_max = {self.d_max!r} must be >= 0")
        if len(self.rates) != len(PARAM_NAMES):
            raise ValueError(f"rates: {len(self.rates)} values for {len(PARAM_NAMES)} parameters")
        for name, r in zip(PARAM_NAMES, self.rates):
            if r < 0:
                raise ValueError(f"parameter gamma_{name} = {r!r} must be >= 0")


# The design before issue 16, as FMU parameter values (docs/settling.md).
OLD_DESIGN = {"fast_in_reference": 0, "friction_on_reference": 0, "mu_f": 0.2, "gamma_K_u": 1000.0,
              "f_gate_smooth": 0, "f_gate_feedforward": 0, "f_adapt": 0.0}
# The first design for issue 16 (the fast loop through the reference, a dead zone on
# the force), before the smooth force gate; docs/settling.md compares the three.
FIRST_DESIGN = {"mu_f": 0.3, "p_w": -5.0, "f_gate_smooth": 0, "f_gate_feedforward": 0, "f_adapt": 0.0}


def old_design(**changes) -> Gains:
    """The Gains of OLD_DESIGN (plus ``changes``)."""
    rates = (OLD_DESIGN["gamma_K_u"],) + Gains().rates[1:]
    kw = {k: v for k, v in OLD_DESIGN.items() if k != "gamma_K_u"}
    return Gains(**{**kw, "rates": rates, **changes})


def first_design(**changes) -> Gains:
    """The Gains of FIRST_DESIGN (plus ``changes``)."""
    return Gains(**{**FIRST_DESIGN, **changes})


def nominal_parameters(m: OneMode, gamma: float) -> np.ndarray:
    """``th`` of the nominal one-mode model for output weight ``gamma``."""
    z = m.zeta
    return np.array([z[1] + gamma * z[5], z[2] + gamma * z[6], z[3] + gamma * z[7], z[4] + gamma * z[8],
                     z[9] + gamma * z[10], z[11] + gamma * z[12], 0.0])


def parameter_bounds(m: OneMode, gamma: float, rel: float, d_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Known bounds of ``th`` (the paper's Omega, eq. 8) from the nominal model.

    Each zeta_k is taken as uncertain by ``rel |zeta_k|``; a combined
    coefficient ``zeta_a + Gamma zeta_b`` then lies within
    ``rel (|zeta_a| + Gamma |zeta_b|)`` of its nominal value.  A bound on the
    coefficient's own magnitude would be wrong here: ``zeta_2 + Gamma zeta_6``
    nearly cancels (12 1/s2 of 440 and -428 at Gamma = 0.5), and a 2 % payload
    moves it eightfold.  K_u = zeta_1 (1 - Gamma a1 pb) is the exception:
    zeta_1 and zeta_5 share the factor kappa_1/D, so K_u is bounded by
    ``rel |K_u|`` directly and kept on its nominal side of zero, at least
    K_U_FLOOR |K_u| away from it, because u divides by K_u^.  The offset d has
    nominal 0 and the bound ``d_max``.  ``lo <= hi`` for either sign."""
    z = np.abs(m.zeta)
    nominal = nominal_parameters(m, gamma)
    half = rel * np.array([abs(nominal[IK_U]), z[2] + gamma * z[6], z[3] + gamma * z[7], z[4] + gamma * z[8],
                           z[9] + gamma * z[10], z[11] + gamma * z[12], 0.0])
    lo, hi = nominal - half, nominal + half
    lo[ID], hi[ID] = -d_max, d_max
    k = nominal[IK_U]
    floor = K_U_FLOOR * abs(k)
    if k > 0:
        lo[IK_U] = max(lo[IK_U], floor)
    else:
        hi[IK_U] = min(hi[IK_U], -floor)
    return lo, hi


def fast_gains(zeta5: float, K_u_hat: float, K_cl: float, p_fd: float) -> tuple[float, float, float]:
    """``(K_f1, K_f2, N2)`` placing both poles of ``alpha'' = K_cl alpha + N2 u_f``
    at ``p_fd`` when ``u_f = -(K_f1 alpha + K_f2 alpha')``."""
    n2 = zeta5 / K_u_hat
    return (p_fd**2 + K_cl) / n2, -2.0 * p_fd / n2, n2


@dataclass
class Output:
    u: float = 0.0          # voltage request, clipped to +-u_max [V]
    e: float = 0.0          # y_G - y_r [rad]
    s: float = 0.0          # sliding variable [rad/s]
    u_slow: float = 0.0     # model compensation + robust part [V]
    u_fast: float = 0.0     # vibration feedback part [V]
    y_G: float = 0.0        # redefined output [rad]
    saturated: int = 0
    s_adapt: float = 0.0    # the signal the adaptation integrates [rad/s]
    z_f: float = 0.0        # the fast loop's correction z of the slow loop's reference [rad]
    q_f: float = 0.0        # c eta, the input of the reference correction [rad/s]
    estimates: tuple = (0.0,) * len(PARAM_NAMES)  # th^ the law used, as floats


class TTARCModel:
    """The controller as a plain object: ``step(h, ...)`` returns u for the next interval."""

    def __init__(self, p: Physical, gains: Gains = Gains()):
        p.check()
        gains.check()
        self.p = p
        self.g = gains
        self.m = one_mode(p)
        self.gamma_star = self.m.gamma_star
        if not (0.0 <= gains.Gamma < self.gamma_star):
            raise ValueError(f"parameter Gamma = {gains.Gamma!r} is outside [0, Gamma*) with "
                             f"Gamma* = {self.gamma_star:.6g} (one-mode l/(a1 phi_1e) of the nominal model): "
                             "the zero dynamics of y_G would be unstable")
        self.nominal = nominal_parameters(self.m, gains.Gamma)
        self.lo, self.hi = parameter_bounds(self.m, gains.Gamma, gains.theta_uncertainty, gains.d_max)
        self.rates = np.array(gains.rates, dtype=float) * gains.adapt_on
        self._rate_list, self._lo, self._hi = self.rates.tolist(), self.lo.tolist(), self.hi.tolist()
        self.zeta5 = float(self.m.zeta[5])
        self.K_cl = self.m.K_cl(gains.Gamma)
        # alpha'' = K_cl alpha + N2 y_G'' + n_fe f_e on the one-mode model with u eliminated
        self.n_fe = float(self.m.zeta[12] - self.zeta5 / self.nominal[IK_U] * self.nominal[5])
        # the estimates as a tuple of floats (see theta_hat)
        self._th: tuple = tuple(self.nominal.tolist())
        self._th_array: tuple = (None, None)  # (the tuple, its array), see theta_hat
        self.s_f = 0.0
        self.z, self.v = 0.0, 0.0  # reference correction of the fast loop, and z' + c eta
        self._ref_map: tuple = (math.nan, ())  # (h, its coefficients), see _reference_map
        # small-signal gain of u_s (inside the boundary layer)
        self.k_s = gains.k_r + gains.h_s / gains.eps
        self.out = Output(estimates=self._th)

    def fast_gains(self, K_u_hat: float | None = None) -> tuple[float, float, float]:
        """``fast_gains`` of the nominal model at ``K_u_hat`` (default: the estimate)."""
        return fast_gains(self.zeta5, self._th[IK_U] if K_u_hat is None else K_u_hat, self.K_cl, self.g.p_fd)

    def evaluate(self, y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e,
                 ddy_d: float | None = None) -> tuple[Output, np.ndarray]:
        """The control law at one instant; returns the output and the regressor, changes nothing.

        ``ddy_d`` is the desired acceleration before the impedance filter (default:
        ``ddy_r``); only the new fast loop uses it (docs/settling.md)."""
        out, phi = self._law(y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e, ddy_d)
        return out, np.array(phi)

    def _law(self, y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e, ddy_d) -> tuple[Output, list[float]]:
        """``evaluate`` with the regressor as floats, which ``adapt`` takes cheaper than an array."""
        g = self.g
        th = self._th
        k_u = th[IK_U]
        fast = g.fast_on and g.mu_f > 0  # tested for truth only
        kf1, kf2, n2 = self.fast_gains(k_u)
        # the smooth gate of the force, once for its two users: alpha_s and the compensation
        f_gated = force_gate(f_e, g.f_dead)
        q_f = 0.0
        if g.fast_in_reference:
            # The slow loop tracks y_r + z, z'' + 2w z' + w^2 z = -c eta', c = mu_f K_f2:
            # above w the fast loop's damping reaches y_G'' instead of being cancelled by
            # the slow loop, and the washout returns z to 0.  eta = alpha - alpha_s, with
            # alpha_s = -N2 y_d''/K_cl the quasi-static deflection of the desired motion
            # (docs/settling.md).  In the state v = z' + c eta no derivative of eta is needed.
            w = -g.p_w
            c = g.mu_f * kf2 if fast else 0.0
            # the force through a gate: in free motion f_e_hat is noise, and
            # feeding it in would let the observer's error reach z
            f_q = f_gated if g.f_gate_smooth else math.copysign(max(0.0, abs(f_e) - g.f_dead), f_e)
            q_f = c * (alpha + (n2 * (ddy_r if ddy_d is None else ddy_d) + self.n_fe * f_q) / self.K_cl)
            dz = self.v - q_f
            ddz = -2.0 * w * self.v + 2.0 * w * q_f - w * w * self.z - c * dalpha
            ref, dref, ddref = y_r + self.z, dy_r + dz, ddy_r + ddz
            u_f = 0.0
        else:
            ddz = 0.0
            ref, dref, ddref = y_r, dy_r, ddy_r
            u_f = -g.mu_f * (kf1 * alpha + kf2 * dalpha) if fast else 0.0
        y_G = theta + g.Gamma * alpha
        e = y_G - ref
        de = dtheta + g.Gamma * dalpha - dref
        s = de + g.k1 * e
        dx2eq = ddref - g.k1 * de
        # friction_on_reference: desired compensation, 0 at rest (docs/settling.md)
        fric = math.tanh(self.p.lambda_v * (dy_r if g.friction_on_reference else dtheta))
        f_c = f_gated if g.f_gate_feedforward else f_e
        comp = th[1] * alpha + th[2] * dtheta + th[3] * dalpha + th[4] * fric + th[5] * f_c + th[6]
        u_s = -g.k_r * s - g.h_s * min(1.0, max(-1.0, s / g.eps))
        u_slow = (-comp + dx2eq - ddz + u_s) / k_u
        u_fast = (u_f + ddz) / k_u
        u_req = u_slow + u_fast
        umax = self.p.u_max
        u = min(umax, max(-umax, u_req))
        s_adapt = s - self.s_f if g.adapt_ignore_fast else s
        # positional, in the field order (u, e, s, u_slow, u_fast, y_G, saturated, s_adapt,
        # z_f, q_f, estimates): the keywords cost 4.8k instructions a step (docs/paper.md)
        out = Output(u, y_G - y_r, s, u_slow, u_fast, y_G, 1 if u != u_req else 0, s_adapt, self.z, q_f,
                     th)
        return out, [u, alpha, dtheta, dalpha, fric, f_c, 1.0]

    def step(self, h: float, y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e,
             ddy_d: float | None = None) -> Output:
        """u for [t, t+h] from the inputs at t, then one Euler step of the projected adaptation."""
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"step size h = {h!r} must be > 0")
        out, phi = self._law(y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e, ddy_d)
        # While the voltage saturates, s grows for want of authority, not from
        # parameter error: adapting then would only wind the estimates up.
        if not out.saturated:
            self.adapt(h, phi, out.s_adapt, self.contact_weight(f_e))
        if self.g.fast_in_reference:
            self._advance_reference(h, out.q_f)
        else:
            # s_f' = -k_s s_f + u_f, exact for u_f held over the step: the part of
            # s the fast loop causes through the slow loop (see module doc).
            k_s = self.k_s
            decay = math.exp(-k_s * h)
            self.s_f = decay * self.s_f + (1.0 - decay) / k_s * out.u_fast * out.estimates[IK_U]
        self.out = out
        return out

    def _advance_reference(self, h: float, q: float) -> None:
        """``z' = v - q``, ``v' = -2w v - w^2 z + 2w q`` over [t, t+h] with q = c eta held:
        exact, from the closed-form exponential of the critically damped pair.

            z+ = E ((1 + wh) z + h v) - i1 q + 2w g1 q
            v+ = E (-w wh z + (1 - wh) v) + w^2 g1 q + 2w h E q

        with E = e^(-wh), g1 = int_0^h tau e^(-w tau) and i1 the first row of
        int e^(A tau) [1, 0] (``_reference_map``)."""
        E, a_z, i1, b_q, c_z, c_v, d_q, e_q = self._reference_map(h)
        z, v = self.z, self.v
        self.z = E * (a_z * z + h * v) - i1 * q + b_q * q
        self.v = E * (c_z * z + c_v * v) + d_q * q + e_q * q

    def _reference_map(self, h: float) -> tuple[float, ...]:
        """The coefficients of ``_advance_reference`` for step size h, made once per size.
        Each is the left-to-right product that starts a term of the written-out map
        (``g1 * 2.0 * w`` of ``g1 * 2.0 * w * q``, ...), so the terms keep their bits."""
        if h != self._ref_map[0]:
            w = -self.g.p_w
            E = math.exp(-w * h)
            wh = w * h
            g1 = (1.0 - E * (1.0 + wh)) / (w * w)   # int_0^h tau e^(-w tau)
            i1 = (1.0 - E) / w + w * g1             # first row of int e^(A tau) [1, 0]
            self._ref_map = (h, (E, 1.0 + wh, i1, g1 * 2.0 * w, -w * wh, 1.0 - wh, w * w * g1, h * E * 2.0 * w))
        return self._ref_map[1]

    def contact_weight(self, f_e: float) -> float:
        """The share of the adaptation rate the free arm's model keeps at force f_e:
        ``f_adapt^2/(f_e^2 + f_adapt^2)``, 1 in free motion, ``(f_adapt/f_e)^2`` in contact."""
        fa = self.g.f_adapt
        if fa == 0.0:
            return 1.0
        fa2 = fa * fa
        return fa2 / (f_e * f_e + fa2)

    def adapt(self, h: float, phi, s: float, weight: float = 1.0) -> None:
        """``th^ <- clip(th^ + (h G) phi s, lo, hi)``, G the rates, times ``weight`` but for d.

        On floats, element by element: on 7-element arrays numpy's per-call cost is
        most of the work.  The operations and their order are those of the array
        expression, and the clip is np.clip's rule (max with lo, then min with hi, a
        NaN kept), so the estimates are the same to the bit."""
        # (h (G weight)) phi s per estimate, the offset d at its full rate (weight 1, exact):
        # it is the integral action that holds a steady force
        weights = [weight] * len(PARAM_NAMES)
        weights[ID] = 1.0
        new = []
        for t, r, c, f, lo, hi in zip(self._th, self._rate_list, weights, phi, self._lo, self._hi):
            x = t + h * (r * c) * f * s
            x = lo if x <= lo else x
            new.append(hi if x >= hi else x)
        self._th = tuple(new)

    @property
    def theta_hat(self) -> np.ndarray:
        """The estimates th^ as a read-only array, made when asked for: the step works on
        floats, and an array a step (4k instructions) would be made only to be read back.
        Set the estimates by assigning a whole array; writing into this one is refused."""
        th, arr = self._th_array
        if th is not self._th:
            arr = np.array(self._th)
            arr.flags.writeable = False
            self._th_array = (self._th, arr)
        return arr

    @theta_hat.setter
    def theta_hat(self, value) -> None:
        self._th = tuple(np.asarray(value, dtype=float).tolist())

    # -- FMU state --------------------------------------------------------------
    def get_state(self) -> dict:
        out = {f.name: getattr(self.out, f.name) for f in fields(Output)}
        out["estimates"] = np.array(self.out.estimates)
        return {"theta_hat": np.array(self._th), "s_f": self.s_f, "z": self.z, "v": self.v, "out": out}

    def set_state(self, st: dict) -> None:
        self.theta_hat = st["theta_hat"]
        self.s_f = float(st["s_f"])
        self.z, self.v = float(st["z"]), float(st["v"])
        out = dict(st["out"])
        out["estimates"] = tuple(np.asarray(out["estimates"], dtype=float).tolist())
        self.out = Output(**out)
