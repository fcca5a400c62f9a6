"""Clamped-free assumed modes of the Euler-Bernoulli link with a tip mass
(docs/design.md section 3).

Everything the plant, the controllers and the observer need from the beam
comes from :func:`modal_model`: natural frequencies, tip mode values and the
rigid/flexible coupling terms of the mass matrix.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .brent import brentq
from .params import Physical

GAUSS_ORDER = 96  # Gauss-Legendre nodes of the modal integrals (the native beam.c uses as many)
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(GAUSS_ORDER)


def _freq_eq_scaled(b: float, mu: float) -> float:
    # The frequency equation divided by cosh(b): same roots, no overflow, and
    # well conditioned for the large b of the higher modes.
    return 1.0 / math.cosh(b) + math.cos(b) + mu * b * (math.cos(b) * math.tanh(b) - math.sin(b))


def frequency_roots(mu: float, n: int) -> np.ndarray:
    """First ``n`` roots ``b_i = beta_i * l`` of
    ``1 + cos b cosh b + mu b (cos b sinh b - sin b cosh b) = 0``."""
    if not (mu >= 0 and math.isfinite(mu)):
        raise ValueError(f"tip mass ratio mu = {mu!r} must be finite and >= 0")
    roots: list[float] = []
    step = 0.01
    lo = 1e-6
    flo = _freq_eq_scaled(lo, mu)
    while len(roots) < n:
        hi = lo + step
        fhi = _freq_eq_scaled(hi, mu)
        if flo == 0.0:
            roots.append(lo)
        elif flo * fhi < 0:
            roots.append(brentq(_freq_eq_scaled, lo, hi, args=(mu,), xtol=1e-15, rtol=4 * np.finfo(float).eps))
        lo, flo = hi, fhi
    return np.array(roots)


def _shape_unscaled(b: float, xi: np.ndarray) -> np.ndarray:
    """``cosh(bx) - cos(bx) - s (sinh(bx) - sin(bx))`` at ``x = xi*l``.

    Written with ``1 - s`` computed directly, because for the higher modes
    ``cosh`` and ``s sinh`` cancel to many digits."""
    z = b * xi
    sb, cb = math.sin(b), math.cos(b)
    den = math.sinh(b) + sb
    s = (math.cosh(b) + cb) / den
    one_minus_s = (-math.exp(-b) + sb - cb) / den
    return 0.5 * (one_minus_s * np.exp(z) + (1.0 + s) * np.exp(-z)) - np.cos(z) + s * np.sin(z)


@dataclass(frozen=True)
class ModalModel:
    """Assumed-mode data of the link; arrays have one entry per mode."""

    b: np.ndarray       # roots beta_i * l
    omega: np.ndarray   # natural frequencies [rad/s]
    phi_e: np.ndarray   # mode values at the tip [m/(kg^0.5 m)]: phi_i(l)
    a: np.ndarray       # rigid/flexible coupling a_i [kg^0.5 m]
    a0: float           # total inertia about the hub [kg m^2]
    l: float

    @property
    def n_modes(self) -> int:
        return len(self.b)

    def mass_matrix(self) -> np.ndarray:
        """Mass matrix of ``[theta, q_1..q_N]``: ``[[a0, a^T], [a, I]]``."""
        n = self.n_modes
        m = np.eye(n + 1)
        m[0, 0] = self.a0
        m[0, 1:] = self.a
        m[1:, 0] = self.a
        return m

    def static_tip_compliance(self) -> float:
        """``sum phi_ie^2 / omega_i^2`` [m/N]; tends to ``l^3/(3 EI)``."""
        return float(np.sum(self.phi_e**2 / self.omega**2))

    def shape(self, i: int, x: np.ndarray, p: Physical) -> np.ndarray:
        """Normalised mode shape ``phi_i(x)`` (0-based ``i``)."""
        return self._scale[i] * _shape_unscaled(float(self.b[i]), np.asarray(x) / p.l)

    _scale: tuple = ()


def modal_model(p: Physical, n_modes: int) -> ModalModel:
    """Modal data for ``n_modes`` clamped-free modes with tip mass ``p.m_p``,
    mass-normalised so that ``int rho_A phi^2 dx + m_p phi(l)^2 = 1``."""
    p.check()
    if not (1 <= int(n_modes) == n_modes):
        raise ValueError(f"n_modes = {n_modes!r} must be a positive integer")
    mu = p.m_p / (p.rho_A * p.l)
    b = frequency_roots(mu, int(n_modes))
    xi = 0.5 * (_GAUSS_X + 1.0)  # quadrature nodes on [0, 1] in x/l
    w = 0.5 * _GAUSS_W
    scale, phi_e, a = [], [], []
    for bi in b:
        f = _shape_unscaled(float(bi), xi)
        f_tip = float(_shape_unscaled(float(bi), np.array([1.0]))[0])
        mass = p.rho_A * p.l * float(np.dot(w, f * f)) + p.m_p * f_tip**2
        c = 1.0 / math.sqrt(mass)
        scale.append(c)
        phi_e.append(c * f_tip)
        a.append(c * (p.rho_A * p.l**2 * float(np.dot(w, xi * f)) + p.m_p * p.l * f_tip))
    omega = b**2 / p.l**2 * math.sqrt(p.EI / p.rho_A)
    a0 = p.J_h + p.m_p * p.l**2 + p.rho_A * p.l**3 / 3.0
    return ModalModel(b=b, omega=omega, phi_e=np.array(phi_e), a=np.array(a), a0=a0, l=p.l, _scale=tuple(scale))
