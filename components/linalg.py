"""Small dense linear algebra shared by the blocks."""
from __future__ import annotations

import math

import numpy as np


def expm_taylor(M: np.ndarray) -> np.ndarray:
    """``exp(M)`` by scaling and squaring of the Taylor series, numpy products only.

    Why not ``scipy.linalg.expm``: on this 2-core machine it took 7-24 ms per small
    call (its LAPACK solve waits on OpenBLAS worker threads), so the exponentials
    the plant and the observer need for a new step size cost a tenth of a second or
    more; this takes ~0.05 ms.  (With OPENBLAS_NUM_THREADS=1 scipy is as fast, but an
    FMU cannot choose its host's environment.)  ``M`` is scaled to a norm <= 1/4, where 18 terms leave a truncation
    error below 1e-26 relative; the tests compare it with scipy to rounding."""
    n = M.shape[0]
    norm = float(np.abs(M).sum(axis=1).max())
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    A = M / 2.0**s
    term = np.eye(n)
    out = np.eye(n)
    for k in range(1, 19):
        term = np.dot(term, A) / k
        out = out + term
    for _ in range(s):
        out = np.dot(out, out)
    return out
