"""Variants of a loaded scenario that a parameter override cannot express."""
from __future__ import annotations

import copy

from orchestrator.scenario import Scenario


def with_ideal_force(sc: Scenario, estimate=("obs", "f_e_hat"), truth=("plant", "f_e")) -> Scenario:
    """The same loop with the true contact force wired where the estimate went
    (an ideal force sensor); the observer keeps running, unread by the controllers."""
    out = copy.deepcopy(sc)
    found = False
    for c in out.connections:
        if tuple(c.src) == tuple(estimate):
            c.src = tuple(truth)
            found = True
    if not found:
        raise ValueError(f"{sc.path}: no connection from {'.'.join(estimate)} to rewire")
    return out
