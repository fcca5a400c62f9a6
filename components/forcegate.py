"""The smooth force gate of the controllers (docs/settling.md, "The force gate").

In free motion the observer's force estimate is noise (std about 0.008 N); at a
real contact it is 0.1-0.3 N.  ``f^3/(f^2 + f_0^2)`` passes a real force almost
exactly (relative error ``f_0^2/f^2``, a bias that falls off with the force,
where a dead zone takes ``f_0`` off every force) and scales the noise near 0 by
about ``(f/f_0)^2``.  It is odd, smooth and monotonic, so it adds no switching of
its own.
"""
from __future__ import annotations


def force_gate(f: float, f_0: float) -> float:
    """``f^3/(f^2 + f_0^2)``; ``f`` itself when ``f_0`` is 0."""
    if f_0 == 0.0:
        return f
    f2 = f * f
    return f * f2 / (f2 + f_0 * f_0)
