"""What the native plant takes from the Python plant at build time.

components/fmi/build.py writes these into the FMU's generated config.h, so the
two plants integrate with the same friction slopes and refinement depth.
"""
from __future__ import annotations

from components.native.common.config import friction_slopes
from components.plant import model


def defines() -> dict[str, str]:
    n, slopes = friction_slopes()
    return {"PM_N_SLOPES": str(n), "PM_MAX_REFINE": str(int(model.MAX_REFINE)), "PM_FRICTION_SLOPES": slopes}
