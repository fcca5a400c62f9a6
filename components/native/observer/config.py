"""What the native observer takes from the Python observer at build time:
the friction shares of its Lawson scheme (components/lawson.py)."""
from __future__ import annotations

from components.native.common.config import friction_slopes


def defines() -> dict[str, str]:
    n, slopes = friction_slopes()
    return {"OB_N_SLOPES": str(n), "OB_FRICTION_SLOPES": slopes}
