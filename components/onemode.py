"""The one-mode control model (paper eq. 4-5, docs/design.md section 4) shared by
the TTARC controller and the EKF observer.

``zeta[k]`` below is the paper's zeta_k (1-based, index 0 unused), with
docs/design.md's force sign: ``f_e`` positive in the direction of increasing y.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .beam import modal_model
from .params import Physical


@dataclass(frozen=True)
class OneMode:
    zeta: np.ndarray  # zeta[1..12]
    a0: float
    a1: float
    phi1e: float
    omega1: float
    l: float
    lambda_v: float

    @property
    def pb(self) -> float:
        """phi_1e / l, the paper's phi-bar."""
        return self.phi1e / self.l

    @property
    def gamma_star(self) -> float:
        """Critical Gamma of the one-mode model: ``l / (a1 phi_1e)``."""
        return self.l / (self.a1 * self.phi1e)

    def K_u(self, gamma: float) -> float:
        """Input gain of the redefined output, ``zeta1 + Gamma zeta5``."""
        return float(self.zeta[1] + gamma * self.zeta[5])

    def K_cl(self, gamma: float) -> float:
        """Stiffness of the zero dynamics for output y_G: ``-omega1^2/(1 - Gamma a1 pb)``."""
        return -self.omega1**2 / (1.0 - gamma * self.a1 * self.pb)

    def accelerations(self, u, alpha, dtheta, dalpha, f_e):
        """``(theta'', alpha'')`` of eq. (4) without the lumped uncertainties."""
        z = self.zeta
        th = np.tanh(self.lambda_v * dtheta)
        ddtheta = z[1] * u + z[2] * alpha + z[3] * dtheta + z[4] * dalpha + z[9] * th + z[11] * f_e
        ddalpha = z[5] * u + z[6] * alpha + z[7] * dtheta + z[8] * dalpha + z[10] * th + z[12] * f_e
        return ddtheta, ddalpha


def one_mode(p: Physical) -> OneMode:
    m = modal_model(p, 1)
    a0, a1, phi1e, w1 = m.a0, float(m.a[0]), float(m.phi_e[0]), float(m.omega[0])
    l = p.l
    pb = phi1e / l
    D = a0 - a1**2
    kv = p.kappa_2 + p.b_v
    z = np.zeros(13)
    z[1] = p.kappa_1 / D
    z[2] = a1 * w1**2 / (pb * D)
    z[3] = -kv / D
    z[4] = 2 * a1 * p.xi * w1 / (pb * D)
    z[5] = -a1 * p.kappa_1 * pb / D
    z[6] = -a0 * w1**2 / D
    z[7] = a1 * pb * kv / D
    z[8] = -2 * a0 * p.xi * w1 / D
    z[9] = -p.A_f / D
    z[10] = a1 * pb * p.A_f / D
    z[11] = (l - a1 * phi1e) / D
    z[12] = pb * (a0 * phi1e - a1 * l) / D
    return OneMode(zeta=z, a0=a0, a1=a1, phi1e=phi1e, omega1=w1, l=l, lambda_v=p.lambda_v)
