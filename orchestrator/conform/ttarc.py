"""The TTARC's contract (docs/conformance.md): the sign of u against the
tracking error, Gamma outside [0, Gamma*) refused, and the closed loop on our
reference plant (ideal sensing) following our reference trajectory."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from components.onemode import one_mode
from components.params import Physical

from .contract import PHYSICAL_UNITS, Dut, Interface, Panel, check, column, not_checked, reference, run_failed

INTERFACE = Interface(
    inputs={"y_r": "rad", "dy_r": "rad/s", "ddy_r": "rad/s2", "theta": "rad", "dtheta": "rad/s", "alpha": "rad",
            "dalpha": "rad/s", "f_e": "N"},
    outputs={"u": "V", "e_r": "rad", "s_r": "rad/s", "u_slow": "V", "u_fast": "V"})
PARAMS = {**PHYSICAL_UNITS, "Gamma": "1"}
GAMMA_MODEL = ("l", "EI", "rho_A", "J_h", "m_p")

SIGN_ERROR = 0.02              # rad: reference above / below the arm at rest
SIGN_STOP = 0.003
# closed loop: one 0 -> -40 deg move of our Trajectory from 0.2 s, held to the end
LOOP_STOP, LOOP_FIRST, LOOP_HIGH = 2.0, 0.2, math.radians(-40.0)
SETTLE = 0.5                   # s at the end of the loop run
TRACK_RMS = 3e-3               # rad: RMS of y_G - y_d over the run
SETTLED = 2e-3                 # rad: max |y_G - y_d| over the last SETTLE s
GAMMA_ABOVE = 1.001            # Gamma tried, relative to the one-mode Gamma*


def _sign(dut: Dut, name: str, y_r: float):
    sources = {f"ttarc.{v}": 0.0 for v in INTERFACE.inputs if v != "y_r"}
    sources["ttarc.y_r"] = y_r
    return dut.run(name, stop=SIGN_STOP, sources=sources)


def run_contract(dut: Dut) -> tuple[list, list[Panel]]:
    out, panels = [], []
    for name, y_r, want in (("sign_up", SIGN_ERROR, 1), ("sign_down", -SIGN_ERROR, -1)):
        what = (f"u against the tracking error: arm at rest, y_r = {y_r:+g} rad, "
                f"u at the first step must be {'> 0' if want > 0 else '< 0'}")
        res = _sign(dut, name, y_r)
        if res.status != "ok":
            out.append(run_failed(f"u_sign_{'up' if want > 0 else 'down'}", what, res))
            continue
        u = column(res, "ttarc.u")[1]
        out.append(check(f"u_sign_{'up' if want > 0 else 'down'}", what, u, u * want > 0,
                         "> 0" if want > 0 else "< 0", "V"))
    out += _gamma_limits(dut)
    out += _closed_loop(dut, panels)
    return out, panels


def _gamma_limits(dut: Dut) -> list:
    vals, miss = dut.values(GAMMA_MODEL)
    tries = (("gamma_above_refused", "Gamma just above the one-mode Gamma* of its nominal model refused at "
                                     "initialisation"),
             ("gamma_negative_refused", "Gamma = -0.1 refused at initialisation"))
    if not dut.declares("Gamma"):
        return [not_checked(p, w, "the FMU declares no parameter Gamma") for p, w in tries]
    out = []
    for (prop, what), rel in zip(tries, (GAMMA_ABOVE, None)):
        if rel is not None and miss:
            out.append(not_checked(prop, what, f"needs {', '.join(miss)} for Gamma*, which the FMU does not declare"))
            continue
        gamma = -0.1 if rel is None else rel * one_mode(dataclasses.replace(Physical(), **vals)).gamma_star
        sources = {f"ttarc.{v}": 0.0 for v in INTERFACE.inputs}
        res = dut.run(prop, stop=SIGN_STOP, params={"Gamma": gamma}, sources=sources)
        steps = res.meta["experiment"]["steps_done"]
        refused = res.status != "ok" and steps == 0
        out.append(check(prop, what, gamma, refused, "refused (run stops at initialisation)",
                         why=(res.error or "accepted and stepped") if not refused else "refused"))
    return out


def _closed_loop(dut: Dut, panels: list) -> list:
    what_stable = "closed loop on our plant: |u| stays below the plant's u_max (max |u|)"
    what_track = "tracking of one 40 deg move: RMS of y_G - y_r, y_G = theta + Gamma alpha of our plant"
    what_settle = f"settling: max |y_G - y_r| over the last {SETTLE:g} s"
    vals, _ = dut.values(PHYSICAL_UNITS)
    plant_params = {k: v for k, v in vals.items()}   # the plant is the controller's nominal model
    traj = {"t_first": LOOP_FIRST, "half_period": LOOP_STOP, "y_low": 0.0, "y_high": LOOP_HIGH}
    # a TTARC that also takes the desired acceleration before the impedance filter
    # (ours, for its fast loop: docs/settling.md) gets it too; without an impedance it is y_r''
    v = dut.info.vars.get("ddy_d")
    dd = ["ttarc.ddy_r"] + (["ttarc.ddy_d"] if v is not None and v.causality == "input" else [])
    conns = [("ref_traj.y_d", ["ttarc.y_r"]), ("ref_traj.dy_d", ["ttarc.dy_r"]), ("ref_traj.ddy_d", dd),
             *[(f"ref_plant.{v}", [f"ttarc.{v}"]) for v in ("theta", "dtheta", "alpha", "dalpha", "f_e")],
             ("ttarc.u", ["ref_plant.u"])]
    res = dut.run("closed_loop", stop=LOOP_STOP,
                  others={"ref_plant": (reference("plant"), plant_params), "ref_traj": (reference("trajectory"), traj)},
                  connections=conns, sources={"ref_plant.env_K_e": 0.0, "ref_plant.env_y_e": 0.0},
                  record=["ref_plant.theta", "ref_plant.alpha", "ref_plant.u_applied", "ref_traj.y_d"], order=["ttarc", "ref_plant", "ref_traj"])
    if res.status != "ok":
        return [run_failed(p, w, res) for p, w in (("closed_loop_stable", what_stable),
                                                   ("tracking", what_track), ("settling", what_settle))]
    t = column(res, "time")
    u = column(res, "ttarc.u")
    u_max = plant_params.get("u_max", Physical().u_max)
    umax = float(np.max(np.abs(u)))
    out = [check("closed_loop_stable", what_stable, umax, umax < u_max, f"< {u_max:g} V", "V")]
    gamma = dut.value("Gamma")
    curves = [("y_d [rad]", t, column(res, "ref_traj.y_d")), ("u [V] / 10", t, u / 10)]
    if gamma is None:
        why = "needs Gamma (for y_G), which the FMU does not declare (give --param Gamma=VALUE)"
        out += [not_checked("tracking", what_track, why), not_checked("settling", what_settle, why)]
    else:
        err = column(res, "ref_plant.theta") + gamma * column(res, "ref_plant.alpha") - column(res, "ref_traj.y_d")
        rms = float(np.sqrt(np.mean(err**2)))
        late = float(np.max(np.abs(err[t >= LOOP_STOP - SETTLE - 1e-12])))
        curves.insert(0, ("y_G - y_r [rad] x 10", t, 10 * err))
        out += [check("tracking", what_track, rms, rms <= TRACK_RMS, f"<= {TRACK_RMS:g} rad", "rad"),
                check("settling", what_settle, late, late <= SETTLED, f"<= {SETTLED:g} rad", "rad")]
    panels.append(Panel("closed loop on our plant (ideal sensing), one 40 deg move", "rad / V", curves))
    return out
