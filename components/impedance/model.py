"""Cartesian impedance filter (docs/design.md section 6, paper eq. 31).

    M_d (x_r'' - x_d'') + B_d (x_r' - x_d') + K_d (x_r - x_d) = f_e,   x = l y

is a second-order filter on the deviation ``e = y_r - y_d`` alone:

    M_d l e'' + B_d l e' + K_d l e = f_e

so the reference ``y_d`` never passes through a numerical integrator: it is
added back at the output, ``y_r = y_d + e``.  With no force ``e`` stays exactly
0.0 and ``y_r`` is ``y_d`` bit for bit.  The state ``[e, e']`` is propagated
exactly with the matrix exponential of the 2x2 system under a zero-order-hold
``f_e`` (computed once per step size), so the step response is exact for any
communication step and the filter is unconditionally stable.

Sign (docs/design.md section 2): ``f_e > 0`` pushes toward increasing ``y``, so a
wall below the arm (``f_e > 0``) moves ``y_r`` up by ``f_e/(K_d l)`` at steady
state: the arm yields.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..forcegate import force_gate
from ..params import PHYSICAL


@dataclass(frozen=True)
class ImpedanceDefaults:
    """The parameters' defaults: the model's and the FMU's start values (fmu.py reads them here)."""

    M_d: float = 0.05
    B_d: float = 1.0    # critical damping for the default M_d and K_d
    K_d: float = 5.0
    l: float = PHYSICAL["l"][0]
    f_gate: float = 0.0  # 0: the filter takes f_e itself


DEFAULTS = ImpedanceDefaults()


class ImpedanceModel:
    def __init__(self, M_d: float = DEFAULTS.M_d, B_d: float = DEFAULTS.B_d, K_d: float = DEFAULTS.K_d,
                 l: float = DEFAULTS.l, f_gate: float = DEFAULTS.f_gate):
        for name, v in (("M_d", M_d), ("B_d", B_d), ("K_d", K_d), ("l", l), ("f_gate", f_gate)):
            if not math.isfinite(v):
                raise ValueError(f"parameter {name} = {v!r} is not finite")
        if M_d <= 0:
            raise ValueError(f"parameter M_d = {M_d!r} kg must be > 0")
        if B_d < 0:
            raise ValueError(f"parameter B_d = {B_d!r} N.s/m must be >= 0")
        if K_d <= 0:
            raise ValueError(f"parameter K_d = {K_d!r} N/m must be > 0")
        if l <= 0:
            raise ValueError(f"parameter l = {l!r} m must be > 0")
        if f_gate < 0:
            raise ValueError(f"parameter f_gate = {f_gate!r} N must be >= 0")
        # the filter sees f^3/(f^2 + f_gate^2): the observer's free-motion noise is
        # not a force to yield to (docs/settling.md); 0 passes f_e as it is
        self.f_gate = float(f_gate)
        self.M_d, self.B_d, self.K_d, self.l = float(M_d), float(B_d), float(K_d), float(l)
        # z' = A z + b f_e with z = [e, e']
        self.A = np.array([[0.0, 1.0], [-K_d / M_d, -B_d / M_d]])
        self.b = np.array([0.0, 1.0 / (M_d * l)])
        self._disc: dict[float, tuple[np.ndarray, tuple[float, float]]] = {}
        self.z = np.zeros(2)
        self.f_e = 0.0
        self._z_of, self._z_floats = None, (0.0, 0.0)  # see _floats

    def _discrete(self, h: float) -> tuple[np.ndarray, tuple[float, float]]:
        """``(E, g)`` of ``z+ = E z + g f_e`` for step size h (g as floats), made once per size."""
        d = self._disc.get(h)
        if d is None:
            aug = np.zeros((3, 3))
            aug[:2, :2] = self.A
            aug[:2, 2] = self.b
            full = expm(aug * h)
            if len(self._disc) > 16:  # a master with a wildly varying step must not grow this forever
                self._disc.clear()
            d = self._disc[h] = (full[:2, :2].copy(), tuple(full[:2, 2].tolist()))
        return d

    def hold(self, f_e: float) -> None:
        """The force held over the next step (gated), without stepping."""
        self.f_e = force_gate(float(f_e), self.f_gate)

    def step(self, h: float, f_e: float) -> None:
        """Advance ``[e, e']`` by ``h`` with ``f_e`` (gated) held constant."""
        if not h > 0:
            raise ValueError(f"step size h = {h!r} must be > 0")
        self.f_e = force_gate(float(f_e), self.f_gate)
        e, de = self._floats()
        if self.f_e == 0.0 and e == 0.0 and de == 0.0:
            return  # at rest with no force: stays at rest (keeps e exactly 0.0, never -0.0)
        E, g = self._discrete(h)
        # z+ = E z + g f_e: ndarray.dot is the BLAS gemv of @ with less call overhead, and
        # the held force's term is added on floats, the same two products and sums as the
        # array expression's, without its two numpy calls (and z's floats come with it)
        y0, y1 = E.dot(self.z).tolist()
        g0, g1 = g
        f = self.f_e
        floats = (y0 + g0 * f, y1 + g1 * f)
        self.z = np.array(floats)
        self._z_of, self._z_floats = self.z, floats

    def _floats(self) -> tuple[float, float]:
        """``z`` as two floats, converted once per state: every step reads them four times.
        Each step rebinds ``z`` (nothing writes into it), so its identity says when to convert."""
        z = self.z
        if z is not self._z_of:
            self._z_of, self._z_floats = z, tuple(z.tolist())
        return self._z_floats

    @property
    def e(self) -> float:
        return self._floats()[0]

    @property
    def de(self) -> float:
        return self._floats()[1]

    @property
    def dde(self) -> float:
        """``e''`` from the ODE at the current state and the force just applied."""
        return self._dde(*self._floats())

    def _dde(self, e: float, de: float) -> float:
        return (self.f_e / self.l - self.B_d * de - self.K_d * e) / self.M_d

    def reference(self, y_d: float, dy_d: float, ddy_d: float) -> tuple[float, float, float]:
        return self.outputs(y_d, dy_d, ddy_d)[:3]

    def outputs(self, y_d: float, dy_d: float, ddy_d: float) -> tuple[float, float, float, float]:
        """``(y_r, y_r', y_r'', e)``: the reference and the deviation, what the FMU publishes."""
        e, de = self._floats()
        return y_d + e, dy_d + de, ddy_d + self._dde(e, de), e

    def get_state(self) -> dict:
        return {"z": self.z.copy(), "f_e": self.f_e}

    def set_state(self, st: dict) -> None:
        self.z = np.array(st["z"], dtype=float)
        self.f_e = float(st["f_e"])
