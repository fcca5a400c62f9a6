"""Zeros of ``u -> y_G = theta + Gamma*alpha`` of the linearised N-mode beam
(docs/design.md section 4, last paragraph).

The plant is linearised about rest without Coulomb friction (its tanh is a
damper near zero speed and a constant torque elsewhere: neither moves the
zeros much).  Zeros are the finite generalised eigenvalues of the Rosenbrock
pencil ``[[A, b], [c, 0]] - s [[I, 0], [0, 0]]``.  Used by the TTARC facade
(to warn when Gamma is beyond the N-mode limit that the one-mode closed form
overstates) and by the Gamma study.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import eigvals

from .beam import modal_model
from .brent import brentq
from .params import Physical
from .plant.model import LinearPart


@functools.lru_cache(maxsize=16)
def _linear(p: Physical, n_modes: int) -> LinearPart:
    # a Gamma scan evaluates the zeros dozens of times for one beam
    return LinearPart(p, modal_model(p, n_modes))


def _system(gamma: float, p: Physical, n_modes: int):
    lin = _linear(p, n_modes)
    c = lin.L[0] + gamma * lin.L[1]  # theta + Gamma * (linearised) alpha
    return lin.A, lin.b, c


def zeros(gamma: float, p: Physical = Physical(), n_modes: int = 3) -> np.ndarray:
    A, b, c = _system(gamma, p, n_modes)
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n], M[n, :n] = A, b, c
    E = np.zeros_like(M)
    E[:n, :n] = np.eye(n)
    z = eigvals(M, E)
    return z[np.isfinite(z)]


def input_gain(gamma: float, p: Physical = Physical(), n_modes: int = 3) -> float:
    """K_u of the N-mode model: the first Markov parameter c A b of y_G'' = K_u u + ..."""
    A, b, c = _system(gamma, p, n_modes)
    return float(c @ A @ b)


def max_zero_real_part(gamma: float, p: Physical = Physical(), n_modes: int = 3) -> float:
    z = zeros(gamma, p, n_modes)
    return float(np.max(z.real)) if z.size else -np.inf


def gamma_star(p: Physical = Physical(), n_modes: int = 3, hi: float = 2.0, points: int = 401) -> float:
    """Smallest Gamma at which a zero of u -> y_G enters the right half plane."""
    grid = np.linspace(0.0, hi, points)
    rp = [max_zero_real_part(g, p, n_modes) for g in grid]
    for g0, g1, r0, r1 in zip(grid, grid[1:], rp, rp[1:]):
        if r0 < 0 <= r1:
            return brentq(lambda g: max_zero_real_part(g, p, n_modes), g0, g1, xtol=1e-10)
    raise ValueError(f"no zero crosses into the right half plane for Gamma in [0, {hi}]")
