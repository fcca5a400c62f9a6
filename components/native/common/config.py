"""What the shared C numerics (components/native/common) take from the Python
modules at build time: the quadrature order of the beam's modal integrals
(components/beam.py), so that both compute the mass matrix from the same nodes.
:func:`friction_slopes` renders the Lawson scheme's friction shares
(components/lawson.py) for the blocks that integrate with it."""
from __future__ import annotations

from components import beam, lawson


def defines() -> dict[str, str]:
    return {"BEAM_GAUSS_N": str(beam.GAUSS_ORDER)}


def friction_slopes() -> tuple[int, str]:
    """How many shares there are and their C initialiser; the C code bisects their midpoints
    as Python does, so they must be strictly decreasing."""
    slopes = [float(c) for c in lawson.FRICTION_SLOPES]
    if slopes != sorted(slopes, reverse=True) or len(set(slopes)) != len(slopes):
        raise ValueError(f"FRICTION_SLOPES = {slopes} must be strictly decreasing (components/lawson.py)")
    return len(slopes), "{" + ", ".join(repr(c) for c in slopes) + "}"
