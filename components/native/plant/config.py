"""What the native plant takes from the Python plant at build time.

components/fmi/build.py writes these into the FMU's generated config.h, so the
two plants integrate with the same friction slopes and refinement depth.
``model_exchange()`` declares the plant's Model Exchange interface (states,
event indicators) for the build; see docs/interop.md.
"""
from __future__ import annotations

from components.lawson import FRICTION_SLOPES
from components.native.common.config import friction_slopes
from components.plant import model

# the Python plant accepts 1..5 modes (PlantModel); the C one, BEAM_MAX_MODES = 5
MAX_MODES = 5
# the state: theta, q_1..q_N and their rates; a Model Exchange FMU declares a
# fixed number of states, so it declares the most, and those beyond
# 2 (n_modes + 1) stay 0
N_STATES = 2 * (MAX_MODES + 1)
EVENT_INDICATORS = ("contact: penetration env_dir (y - env_y_e), 1 while env_K_e = 0",
                    "friction: (lambda_v dtheta)^2 - 1, between the steep and the saturated part of tanh")


def defines() -> dict[str, str]:
    n, slopes = friction_slopes()
    if FRICTION_SLOPES[-1] != 0.0:
        raise ValueError("FRICTION_SLOPES must end with 0.0 (the Model Exchange right-hand side uses it)")
    return {"PM_N_SLOPES": str(n), "PM_MAX_REFINE": str(int(model.MAX_REFINE)), "PM_FRICTION_SLOPES": slopes}


def model_exchange() -> dict:
    """The Model Exchange interface: state names (x_1..x_N: theta, q_1..q_5,
    dtheta, dq_1..dq_5) with units, and the event indicators."""
    coords = [("theta", "rad", "hub angle")] + [(f"q_{i}", "1", f"modal coordinate {i}")
                                               for i in range(1, MAX_MODES + 1)]
    states = [(f"x_{k + 1}", unit, desc) for k, (_, unit, desc) in enumerate(coords)]
    states += [(f"x_{len(coords) + k + 1}", "rad/s" if unit == "rad" else "1/s", f"rate of the {desc}")
               for k, (_, unit, desc) in enumerate(coords)]
    return {"states": states, "event_indicators": list(EVENT_INDICATORS)}
