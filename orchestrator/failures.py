"""A failed run's one-line message, from what the algorithm saw (where the
loop stopped, the status, the FMU's last message) and what the bus holds
(the values at the failure)."""
from __future__ import annotations

import numpy as np

from .algorithm import Failure
from .connections import Bus
from .interface import Wiring
from .signals import grid_time


def explain(bus: Bus, wiring: Wiring, f: Failure) -> str:
    exp = wiring.scenario.experiment
    t_k = grid_time(exp.start, exp.step, f.k)
    t_k1 = grid_time(exp.start, exp.step, f.k + 1)
    vals = bus.out[:bus.n_real_out]
    bad = np.flatnonzero(~np.isfinite(vals))
    if bad.size:
        # a non-finite output is the root cause even if a downstream FMU then refused it
        name = bus.names[bad[0]]
        comp, var = name.split(".", 1)
        stepped = f.index < 0 or wiring.order.index(comp) < f.index
        when = t_k1 if (f.index < 0 or stepped) else t_k
        msg = (f"FMU {comp} ({wiring.comps[comp].info.path.name}): output {var} = {float(vals[bad[0]])!r} "
               f"at t = {when!r} s")
        if bad.size > 1:
            msg += f" (also non-finite: {', '.join(bus.names[j] for j in bad[1:4])})"
        if f.index >= 0:
            msg += f"; then {bus.ports[f.index].name}: {f.call} failed"
        return msg
    name = bus.ports[f.index].name
    return (f"FMU {name} ({wiring.comps[name].info.path.name}): {f.call} returned {f.label} "
            f"in the step from t = {t_k!r} s to {t_k1!r} s" + (f": {f.detail}" if f.detail else ""))
