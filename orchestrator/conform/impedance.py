"""The impedance filter's contract (docs/conformance.md): y_r is y_d without a
force, the steady offset f_e/(K_d l) under a constant force, and the step
response of M_d l e'' + B_d l e' + K_d l e = f_e."""
from __future__ import annotations

import math

import numpy as np

from .contract import Dut, Interface, Panel, check, column, not_checked, run_failed, table

INTERFACE = Interface(inputs={"y_d": "rad", "dy_d": "rad/s", "ddy_d": "rad/s2", "f_e": "N"},
                      outputs={"y_r": "rad", "dy_r": "rad/s", "ddy_r": "rad/s2"})
PARAMS = {"M_d": "kg", "B_d": "N.s/m", "K_d": "N/m", "l": "m"}

FORCE, T_FORCE, STOP = 0.1, 0.5, 2.0      # N from 0.5 s on
Y_D = math.radians(-20.0)                 # the reference the force acts around (held from T_FORCE)
FREE_TOL = 1e-12                          # rad: y_r - y_d with no force
OFFSET_TOL = 0.01                         # relative: steady offset
STEP_TOL = 0.02                           # relative to the offset: step response, every grid point
STEADY = 0.2                              # s at the end averaged


def step_response(t: np.ndarray, M: float, B: float, K: float, l: float, f: float) -> np.ndarray:
    """e(t) of M l e'' + B l e' + K l e = f from rest (closed form, any damping)."""
    wn2, two_zw = K / M, B / M
    e_ss = f / (K * l)
    disc = two_zw**2 - 4 * wn2
    r = np.sqrt(complex(disc))
    p1, p2 = (-two_zw + r) / 2, (-two_zw - r) / 2
    if abs(p1 - p2) < 1e-9 * abs(p1):
        return e_ss * (1 - np.exp(p1.real * t) * (1 - p1.real * t))
    return (e_ss * (1 + (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2))).real


def run_contract(dut: Dut) -> tuple[list, list[Panel]]:
    what_free = "no force: y_r, dy_r, ddy_r equal y_d and its derivatives while y_d moves (max deviation)"
    what_off = f"steady offset y_r - y_d under f_e = {FORCE:g} N against f_e/(K_d l) (error)"
    what_step = "step response y_r - y_d against the closed form (max error relative to the offset)"
    # before the force y_d moves (a parabola, its derivatives consistent), then holds
    times = list(np.linspace(0.0, T_FORCE, 11))
    acc = 2 * Y_D / T_FORCE**2
    sources = {"impedance.y_d": table(times, [0.5 * acc * t * t for t in times[:-1]] + [Y_D]),
               "impedance.dy_d": table(times, [acc * t for t in times[:-1]] + [0.0]),
               "impedance.ddy_d": table(times, [acc] * (len(times) - 1) + [0.0]),
               "impedance.f_e": {"type": "step", "time": T_FORCE, "before": 0.0, "after": FORCE}}
    res = dut.run("force_step", stop=STOP, sources=sources,
                  record=["impedance.y_d", "impedance.dy_d", "impedance.ddy_d", "impedance.f_e"])
    if res.status != "ok":
        return [run_failed(p, w, res) for p, w in (("free_passthrough", what_free), ("steady_offset", what_off),
                                                   ("step_response", what_step))], []
    # an output at t_k+1 answers the inputs held over [t_k, t_k+1]: the source values at t_k
    t = column(res, "time")[1:]
    e = column(res, "impedance.y_r")[1:] - column(res, "impedance.y_d")[:-1]
    free = t < T_FORCE - 1e-12
    dev = max(float(np.max(np.abs(column(res, f"impedance.{a}r")[1:] - column(res, f"impedance.{a}d")[:-1])[free]))
              for a in ("y_", "dy_", "ddy_"))
    out = [check("free_passthrough", what_free, dev, dev <= FREE_TOL, f"<= {FREE_TOL:g}", "rad, rad/s, rad/s2")]
    vals, miss = dut.values(PARAMS)
    panel = Panel(f"impedance: f_e = {FORCE:g} N from {T_FORCE:g} s", "rad", [("y_r - y_d", t, e)])

    def needs(names):
        lack = [n for n in names if n in miss]
        return f"needs {', '.join(lack)}, which the FMU does not declare (give --param NAME=VALUE)" if lack else None

    why = needs(("K_d", "l"))
    out.append(not_checked("steady_offset", what_off, why) if why else _offset(vals, t, e, what_off))
    why = needs(PARAMS)
    if why:
        out.append(not_checked("step_response", what_step, why))
        return out, [panel]
    exact = step_response(np.clip(t - T_FORCE, 0.0, None), vals["M_d"], vals["B_d"], vals["K_d"], vals["l"], FORCE)
    e_ss = FORCE / (vals["K_d"] * vals["l"])
    err = float(np.max(np.abs(e - exact)) / e_ss)
    panel.curves.append(("closed form", t, exact))
    panel.hlines.append(("f_e/(K_d l)", e_ss))
    out.append(check("step_response", what_step, 100 * err, err <= STEP_TOL, f"<= {100 * STEP_TOL:g} %", "%"))
    return out, [panel]


def _offset(vals, t, e, what):
    e_ss = FORCE / (vals["K_d"] * vals["l"])
    got = float(e[t >= t[-1] - STEADY - 1e-12].mean())
    err = (got - e_ss) / e_ss
    return check("steady_offset", what, 100 * err, abs(err) <= OFFSET_TOL, f"|.| <= {100 * OFFSET_TOL:g} %", "%",
                 why=f"{got:.6g} rad vs {e_ss:.6g} rad")
