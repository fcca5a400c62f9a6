"""The exponential (Lawson) RK4 integrator that the plant and the observer share.

Both integrate ``x' = A x + b u + N(x)`` over a step ``h`` with ``u`` held: the
linear part and the held input exactly, through the exponential of the augmented
matrix ``[[A, b], [0, 0]]`` (:func:`held_input_exponential`; ``E = exp(A h)`` and
``G``, the response to a unit held input, are its blocks, :func:`blocks`), and the
nonlinear remainder ``N`` by the fourth-order integrating-factor Runge-Kutta
scheme.  With ``E2``, ``G2`` those of ``h/2`` and ``n_k = N(x_k)``::

    x_1 = x
    x_2 = E2 x + G2 u + h/2 E2 n_1
    x_3 = E2 x + G2 u + h/2 n_2
    x_4 = E x + G u + h E2 n_3
    x+  = E x + G u + h/6 (E n_1 + 2 E2 (n_2 + n_3) + n_4)

In both blocks ``N`` is the hub's Coulomb friction ``tanh(lambda_v theta')``
(the plant adds the contact force) acting along fixed directions, so each stage
needs a few linear functionals of ``x_k`` only; each block evaluates the stages on
those floats in its own model (plant: three functionals and two nonlinearities;
observer: one functional and the exact Jacobian of the map, for the EKF), the
arithmetic the native twins follow operation for operation.

Near zero hub speed the tanh friction is a stiff damper (slope ``A_f lambda_v``
over the hub inertia, about 480 1/s at the defaults).  Treated explicitly it costs
the scheme its order; so a share ``c`` of its slope, the value of
``FRICTION_SLOPES`` closest to the local ``sech^2(lambda_v theta')``
(:func:`nearest_slope`), is moved into the exactly integrated linear part and the
RK4 sees only the rest.  A block builds one scheme per step length and share.
"""
from __future__ import annotations

import bisect
import functools
import itertools
import math

import numpy as np

from .linalg import expm_taylor

# shares of the friction slope lambda_v sech^2 moved into the exact linear part, decreasing
FRICTION_SLOPES = (1.0, 0.6, 0.3, 0.1, 0.0)
# FRICTION_SLOPES is decreasing; bisecting its negated midpoints finds the closest share
_SLOPE_MIDPOINTS = [-(a + b) / 2 for a, b in itertools.pairwise(FRICTION_SLOPES)]
NO_SLOPE = len(FRICTION_SLOPES) - 1  # the index of share 0: all of the friction in the RK4


# nearest_slope(-sech^2): index in FRICTION_SLOPES of the share closest to sech^2, given as
# -sech^2 (each block computes it its own way: -1/cosh^2 or tanh^2 - 1).  A partial, not a
# function: the bisection is called several times a step, and this adds no Python frame.
nearest_slope = functools.partial(bisect.bisect_left, _SLOPE_MIDPOINTS)


def substeps(h: float, max_substep: float) -> int:
    """How many equal substeps of at most ``max_substep`` make a step ``h`` (a step that is a
    whole multiple up to rounding is not split once more)."""
    return max(1, math.ceil(h / max_substep - 1e-9))


def held_input_exponential(A: np.ndarray, b: np.ndarray, h: float) -> np.ndarray:
    """``exp([[A, b], [0, 0]] h)``: the exact map of ``x' = A x + b u`` over ``h`` with ``u``
    held, as one matrix acting on ``[x, u]`` (:func:`blocks` splits it)."""
    dim = A.shape[0]
    aug = np.zeros((dim + 1, dim + 1))
    aug[:dim, :dim] = A
    aug[:dim, dim] = b
    return expm_taylor(aug * h)


def blocks(exp_aug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(E, G)`` of a :func:`held_input_exponential` result: ``x+ = E x + G u``."""
    dim = exp_aug.shape[0] - 1
    return exp_aug[:dim, :dim], exp_aug[:dim, dim]
