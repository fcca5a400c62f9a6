"""The reference trajectory's contract (docs/conformance.md): its levels, its
speed and acceleration limits, derivatives that belong together, and the
timing of a trapezoidal (or triangular) move."""
from __future__ import annotations

import math

import numpy as np

from .contract import Dut, Interface, Panel, check, column, not_checked, run_failed

INTERFACE = Interface(inputs={}, outputs={"y_d": "rad", "dy_d": "rad/s", "ddy_d": "rad/s2"})
PARAMS = {"y_low": "rad", "y_high": "rad", "v_max": "rad/s", "a_max": "rad/s2", "t_first": "s", "half_period": "s"}

STEP = 1e-3
DEFAULT_STOP = 5.0        # s, when the FMU does not declare its timing
LEVEL_TOL = 1e-6          # rad
LIMIT_TOL = 1e-6          # relative overshoot of v_max, a_max
DERIV_TOL = 1e-2          # y_d against the integral of dy_d, relative to the move; dy_d against ddy_d likewise
TIME_TOL = 2.0            # steps: start and duration of a move


def move_duration(D: float, v: float, a: float) -> float:
    """Shortest move of length D under |v| <= v, |a| <= a (trapezoid, or triangle if v is not reached)."""
    return D / v + v / a if D * a >= v * v else 2.0 * math.sqrt(D / a)


def _integral(t, x):
    return np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])


def run_contract(dut: Dut) -> tuple[list, list[Panel]]:
    vals, miss = dut.values(PARAMS)
    timing = "t_first" in vals and "half_period" in vals
    stop = vals["t_first"] + 2 * vals["half_period"] + 0.5 if timing else DEFAULT_STOP
    stop = max(STEP, round(stop / STEP) * STEP)
    res = dut.run("wave", stop=stop, step=STEP)
    names = ("levels", "v_limit", "a_limit", "derivatives", "timing")
    if res.status != "ok":
        return [run_failed(n, "the run", res) for n in names], []
    t = column(res, "time")
    y, dy, ddy = (column(res, f"trajectory.{v}") for v in ("y_d", "dy_d", "ddy_d"))
    # derivatives first: they need nothing declared
    span = max(float(np.ptp(y)), 1e-12)
    e_y = float(np.max(np.abs(y - y[0] - _integral(t, dy)))) / span
    vspan = max(float(np.ptp(dy)), 1e-12)
    e_v = float(np.max(np.abs(dy - dy[0] - _integral(t, ddy)))) / vspan
    what_d = "y_d - y_d(0) against the integral of dy_d, and dy_d against that of ddy_d (max, relative to the range)"
    out = [check("derivatives", what_d, max(e_y, e_v), max(e_y, e_v) <= DERIV_TOL, f"<= {DERIV_TOL:g}"),
           _levels(t, y, vals)]
    for prop, x, lim, unit in (("v_limit", dy, "v_max", "rad/s"), ("a_limit", ddy, "a_max", "rad/s2")):
        what = f"max |{'dy_d' if prop == 'v_limit' else 'ddy_d'}| within {lim}"
        if lim not in vals:
            out.append(not_checked(prop, what, _lacking(vals, lim)))
            continue
        peak = float(np.max(np.abs(x)))
        out.append(check(prop, what, peak, peak <= vals[lim] * (1 + LIMIT_TOL), f"<= {vals[lim]:.6g} {unit}", unit))
    out.append(_timing(t, dy, vals))
    panel = Panel("reference wave", "rad, rad/s, rad/s2 / 10", [("y_d", t, y), ("dy_d", t, dy), ("ddy_d / 10", t, ddy / 10)])
    return out, [panel]


def _lacking(vals: dict, *need) -> str | None:
    lack = [n for n in need if n not in vals]
    return f"needs {', '.join(lack)}, which the FMU does not declare (give --param NAME=VALUE)" if lack else None


def _levels(t, y, vals: dict):
    what = "levels: y_d = y_low before the first move, y_high after it, y_low after the second (max error)"
    why = _lacking(vals, "y_low", "y_high", "t_first", "half_period")
    if why:
        return not_checked("levels", what, why)
    t1, hp = vals["t_first"], vals["half_period"]
    before = t < t1 - 1e-12
    hold1 = (t > t1 + 0.5 * hp) & (t < t1 + hp - 1e-12)
    hold2 = (t > t1 + 1.5 * hp) & (t < t1 + 2 * hp - 1e-12)
    errs = [np.abs(y[m] - lvl) for m, lvl in ((before, vals["y_low"]), (hold1, vals["y_high"]),
                                              (hold2, vals["y_low"])) if m.any()]
    err = float(max(np.max(e) for e in errs)) if errs else math.inf
    return check("levels", what, err, err <= LEVEL_TOL, f"<= {LEVEL_TOL:g} rad", "rad")


def _timing(t, dy, vals: dict):
    what = ("timing: first move starts at t_first and lasts the shortest time the limits allow "
            "(worst error of start and duration)")
    why = _lacking(vals, *PARAMS)
    if why:
        return not_checked("timing", what, why)
    moving = np.abs(dy) > 1e-9
    D = abs(vals["y_high"] - vals["y_low"])
    first = t < vals["t_first"] + 0.5 * vals["half_period"]
    idx = np.flatnonzero(moving & first)
    if D == 0 or not len(idx):
        return check("timing", what, None, False, f"<= {TIME_TOL:g} steps", "s",
                     why="no move seen in the first half period")
    start, end = t[idx[0]] - STEP, t[idx[-1]] + STEP   # the last samples at rest on either side
    want = move_duration(D, vals["v_max"], vals["a_max"])
    err = max(abs(start - vals["t_first"]), abs((end - start) - want))
    return check("timing", what, err, err <= TIME_TOL * STEP, f"<= {TIME_TOL * STEP:g} s", "s",
                 why=f"start {start:.4f} s, duration {end - start:.4f} s vs {want:.4f} s")
