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
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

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
    mu_f: float = 0.2           # scaling of the fast (vibration) feedback
    p_fd: float = -40.0         # desired double pole of the fast subsystem [1/s]
    fast_on: int = 1
    adapt_on: int = 1
    theta_uncertainty: float = 0.5  # relative half-width of the parameter bounds
    d_max: float = 20.0         # bound of |d^| [rad/s2] (nominal d is 0)
    # adaptation rates, one per PARAM_NAMES entry; 0 freezes that estimate.
    # Units: [estimate] / ([regressor] rad/s).  K_u: 1/(s2 V2); d: 1/s2.
    rates: tuple = (1000.0, 0.0, 1000.0, 0.0, 200.0, 0.0, 5000.0)
    # 1: drive the adaptation with s - s_f, s_f the modelled response of s to u_f
    adapt_ignore_fast: int = 1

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
        for name in ("fast_on", "adapt_on", "adapt_ignore_fast"):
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
    estimates: np.ndarray = field(default_factory=lambda: np.zeros(len(PARAM_NAMES)))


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
        self._h_rates = (math.nan, self.rates)  # (h, h * rates) of the last step size
        self.zeta5 = float(self.m.zeta[5])
        self.K_cl = self.m.K_cl(gains.Gamma)
        self.theta_hat = self.nominal.copy()
        self.s_f = 0.0
        # small-signal gain of u_s (inside the boundary layer)
        self.k_s = gains.k_r + gains.h_s / gains.eps
        self.out = Output(estimates=self.theta_hat.copy())

    def fast_gains(self, K_u_hat: float | None = None) -> tuple[float, float, float]:
        k = self.theta_hat[IK_U] if K_u_hat is None else K_u_hat
        return fast_gains(self.zeta5, k, self.K_cl, self.g.p_fd)

    def evaluate(self, y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e) -> tuple[Output, np.ndarray]:
        """The control law at one instant; returns the output and the regressor, changes nothing."""
        g = self.g
        th = self.theta_hat.tolist()  # floats: the same IEEE arithmetic as numpy scalars, cheaper
        y_G = theta + g.Gamma * alpha
        e = y_G - y_r
        de = dtheta + g.Gamma * dalpha - dy_r
        s = de + g.k1 * e
        dx2eq = ddy_r - g.k1 * de
        fric = math.tanh(self.p.lambda_v * dtheta)
        comp = th[1] * alpha + th[2] * dtheta + th[3] * dalpha + th[4] * fric + th[5] * f_e + th[6]
        u_s = -g.k_r * s - g.h_s * min(1.0, max(-1.0, s / g.eps))
        k_u = th[IK_U]
        if g.fast_on and g.mu_f > 0:
            kf1, kf2, _ = fast_gains(self.zeta5, k_u, self.K_cl, g.p_fd)
            u_f = -g.mu_f * (kf1 * alpha + kf2 * dalpha)
        else:
            u_f = 0.0
        u_slow = (-comp + dx2eq + u_s) / k_u
        u_fast = u_f / k_u
        u_req = u_slow + u_fast
        umax = self.p.u_max
        u = min(umax, max(-umax, u_req))
        s_adapt = s - self.s_f if g.adapt_ignore_fast else s
        out = Output(u=u, e=e, s=s, u_slow=u_slow, u_fast=u_fast, y_G=y_G,
                     saturated=int(u != u_req), s_adapt=s_adapt, estimates=self.theta_hat.copy())
        phi = np.array([u, alpha, dtheta, dalpha, fric, f_e, 1.0])
        return out, phi

    def step(self, h: float, y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e) -> Output:
        """u for [t, t+h] from the inputs at t, then one Euler step of the projected adaptation."""
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"step size h = {h!r} must be > 0")
        out, phi = self.evaluate(y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e)
        # While the voltage saturates, s grows for want of authority, not from
        # parameter error: adapting then would only wind the estimates up.
        if not out.saturated:
            self.adapt(h, phi, out.s_adapt)
        # s_f' = -k_s s_f + u_f, exact for u_f held over the step: the part of
        # s the fast loop causes through the slow loop (see module doc).
        k_s = self.k_s
        decay = math.exp(-k_s * h)
        self.s_f = decay * self.s_f + (1.0 - decay) / k_s * out.u_fast * out.estimates[IK_U]
        self.out = out
        return out

    def adapt(self, h: float, phi: np.ndarray, s: float) -> None:
        # h * rates: the same product every step of one size, made once
        if h != self._h_rates[0]:
            self._h_rates = (h, h * self.rates)
        # the method, not np.clip: the same ufunc without two Python wrappers, once a step
        (self.theta_hat + self._h_rates[1] * phi * s).clip(self.lo, self.hi, out=self.theta_hat)

    # -- FMU state --------------------------------------------------------------
    def get_state(self) -> dict:
        out = {f.name: getattr(self.out, f.name) for f in fields(Output)}
        out["estimates"] = self.out.estimates.copy()
        return {"theta_hat": self.theta_hat.copy(), "s_f": self.s_f, "out": out}

    def set_state(self, st: dict) -> None:
        self.theta_hat = np.array(st["theta_hat"], dtype=float)
        self.s_f = float(st["s_f"])
        out = dict(st["out"])
        out["estimates"] = np.array(out["estimates"], dtype=float)
        self.out = Output(**out)
