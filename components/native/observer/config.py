"""What the native observer takes from the Python observer at build time:
the friction shares of its Lawson scheme (components/observer/model.py)."""
from __future__ import annotations

from components.observer import model


def defines() -> dict[str, str]:
    slopes = [float(c) for c in model.FRICTION_SLOPES]
    if slopes != sorted(slopes, reverse=True) or len(set(slopes)) != len(slopes):
        raise ValueError("FRICTION_SLOPES must be strictly decreasing (both observers bisect its midpoints)")
    return {
        "OB_N_SLOPES": str(len(slopes)),
        "OB_FRICTION_SLOPES": "{" + ", ".join(repr(c) for c in slopes) + "}",
    }
