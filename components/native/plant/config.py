"""What the native plant takes from the Python plant at build time.

components/fmi/build.py writes these into the FMU's generated config.h, so the
two plants integrate with the same friction slopes and refinement depth.
"""
from __future__ import annotations

from components.plant import model


def defines() -> dict[str, str]:
    slopes = [float(c) for c in model.FRICTION_SLOPES]
    if slopes != sorted(slopes, reverse=True) or len(set(slopes)) != len(slopes):
        raise ValueError("FRICTION_SLOPES must be strictly decreasing (both plants bisect its midpoints)")
    return {
        "PM_N_SLOPES": str(len(slopes)),
        "PM_MAX_REFINE": str(int(model.MAX_REFINE)),
        "PM_FRICTION_SLOPES": "{" + ", ".join(repr(c) for c in slopes) + "}",
    }
