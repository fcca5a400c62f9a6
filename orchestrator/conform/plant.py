"""The plant's contract (docs/conformance.md): sign conventions, the static wall,
the first coupled frequency against the beam oracle for the FMU's own
parameters, energy without losses, outputs independent of the step size."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from components.beam import modal_model
from components.params import Physical

from .contract import PHYSICAL_UNITS, Dut, Interface, Panel, check, column, not_checked, run_failed, table

INTERFACE = Interface(
    inputs={"u": "V", "env_K_e": "N/m", "env_y_e": "rad"},
    outputs={"theta": "rad", "dtheta": "rad/s", "alpha": "rad", "dalpha": "rad/s", "y": "rad", "f_e": "N",
             "theta_meas": "rad", "alpha_meas": "rad", "u_applied": "V"})
PARAMS = {**PHYSICAL_UNITS, "n_modes": None, "env_dir": None}
LOSSES = ("kappa_2", "b_v", "A_f", "xi")

# the runs
PULSE_U, PULSE_T, PULSE_STOP = 1.0, 0.2, 0.5          # V, s, s
WALL_K, WALL_Y, WALL_U, WALL_RAMP, WALL_STOP = 20.0, math.radians(-3.0), -1.0, 1.0, 2.0
STEADY = 0.3                                          # s at the end of the wall run averaged
FREE_U, FREE_T, FREE_STOP = 1.0, 0.05, 1.55

# tolerances (docs/conformance.md)
TIP_TOL = 1e-9          # rad: y = theta + alpha
GRID_TOL = 1e-5         # rad: same outputs at 1 ms and 2 ms steps
STATIC_TOL = 0.01       # relative: wall force and penetration
FREQ_TOL = 0.005        # relative: first coupled frequency
ENERGY_TOL = 1e-6       # relative drift of the energy without losses
ORACLE_MODES = 5        # modes of the oracle when the FMU declares no n_modes


def _switch_off(dut: Dut, names) -> tuple[dict, list[str]]:
    """Parameters that turn the named terms off: declared ones are set to 0; an
    undeclared one is fine only when its data-sheet value (--param) is 0."""
    params, missing = {}, []
    for n in names:
        if dut.declares(n):
            params[n] = 0.0
        elif dut.sheet.get(n) != 0.0:
            missing.append(n)
    return params, missing


def _why_missing(names, what) -> str:
    return (f"needs {', '.join(names)} {what}, which the FMU does not declare "
            f"(a plant without such a term: --param {names[0]}=0)")


def oracle_frequency(values: dict, n_modes: int) -> float:
    """First non-zero eigenfrequency [rad/s] of the linearised hub + beam, losses off."""
    p = dataclasses.replace(Physical(), **{k: values[k] for k in ("l", "EI", "rho_A", "J_h", "m_p")})
    m = modal_model(p, n_modes)
    K = np.diag(np.concatenate([[0.0], m.omega**2]))
    eig = np.sort(np.linalg.eigvals(np.linalg.solve(m.mass_matrix(), K)).real)
    return math.sqrt(eig[1])


def measured_frequency(t: np.ndarray, x: np.ndarray) -> float:
    """The dominant angular frequency of ``x``: the FFT peak, refined by a least-squares sine fit."""
    from scipy.optimize import minimize_scalar

    if len(x) < 8 or not np.ptp(x) > 0:
        return math.nan  # nothing oscillates
    t = t - t[0]
    dt = t[1] - t[0]
    n = 16 * len(x)
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), n=n))
    w = 2 * math.pi * np.fft.rfftfreq(n, dt)
    w0 = w[int(np.argmax(spec[1:])) + 1]

    def residual(om):
        a = np.column_stack([np.sin(om * t), np.cos(om * t), np.ones_like(t), t])
        c, *_ = np.linalg.lstsq(a, x, rcond=None)
        return float(np.sum((a @ c - x) ** 2))

    return float(minimize_scalar(residual, bounds=(0.9 * w0, 1.1 * w0), method="bounded",
                                 options={"xatol": 1e-9}).x)


def _env_params(dut: Dut) -> dict:
    return {"env_dir": -1} if dut.declares("env_dir") else {}


def run_contract(dut: Dut) -> tuple[list, list[Panel]]:
    out, panels = [], []
    env = _env_params(dut)
    pulse_src = {"plant.u": table([0.0, PULSE_T], [PULSE_U, 0.0]), "plant.env_K_e": 0.0, "plant.env_y_e": 0.0}
    r1 = dut.run("pulse_1ms", stop=PULSE_STOP, step=1e-3, params=env, sources=pulse_src, record=["plant.u"])
    r2 = dut.run("pulse_2ms", stop=PULSE_STOP, step=2e-3, params=env, sources=pulse_src, record=["plant.u"])
    what_sign = f"a +{PULSE_U:g} V pulse turns theta positive: theta at {PULSE_T:g} s"
    what_tip = "tip angle y = theta + alpha (max deviation)"
    what_grid = "outputs on the time grid: theta, alpha at 1 ms vs 2 ms steps (max difference)"
    if r1.status != "ok" or r2.status != "ok":
        bad = r1 if r1.status != "ok" else r2
        out += [run_failed("voltage_sign", what_sign, bad), run_failed("tip_angle", what_tip, bad),
                run_failed("time_grid", what_grid, bad)]
    else:
        t1, th1 = column(r1, "time"), column(r1, "plant.theta")
        k = int(np.argmin(np.abs(t1 - PULSE_T)))
        out.append(check("voltage_sign", what_sign, th1[k], th1[k] > 0, "> 0", "rad"))
        dev = float(np.max(np.abs(column(r1, "plant.y") - th1 - column(r1, "plant.alpha"))))
        out.append(check("tip_angle", what_tip, dev, dev <= TIP_TOL, f"<= {TIP_TOL:g} rad", "rad"))
        diff = max(float(np.max(np.abs(column(r1, f"plant.{v}")[::2] - column(r2, f"plant.{v}"))))
                   for v in ("theta", "alpha"))
        out.append(check("time_grid", what_grid, diff, diff <= GRID_TOL, f"<= {GRID_TOL:g} rad", "rad"))
        panels.append(Panel("voltage pulse: +1 V for 0.2 s", "rad", [
            ("theta, h = 1 ms", t1, th1), ("theta, h = 2 ms", column(r2, "time"), column(r2, "plant.theta")),
            ("alpha x 10, h = 1 ms", t1, 10 * column(r1, "plant.alpha"))]))
    out.append(_saturation(dut, env))
    out += _wall(dut, env, panels)
    out += _lossless(dut, env, panels)
    return out, panels


def _saturation(dut: Dut, env: dict):
    what = "u_applied is u clipped to +-u_max: u = +-1.5 u_max for 5 ms each (max error, relative to u_max)"
    u_max = dut.value("u_max")
    if u_max is None:
        return not_checked("saturation", what, "needs u_max, which the FMU does not declare (give --param u_max=VALUE)")
    res = dut.run("saturation", stop=0.01, params=env, record=["plant.u"],
                  sources={"plant.u": table([0.0, 0.005], [1.5 * u_max, -1.5 * u_max]), "plant.env_K_e": 0.0,
                           "plant.env_y_e": 0.0})
    if res.status != "ok":
        return run_failed("saturation", what, res)
    # the voltage applied over the step that ends at t_k+1 is the request at t_k, clipped
    want = np.clip(column(res, "plant.u")[:-1], -u_max, u_max)
    err = float(np.max(np.abs(column(res, "plant.u_applied")[1:] - want)) / u_max)
    return check("saturation", what, err, err <= 1e-9, "<= 1e-9")


def _wall(dut: Dut, env: dict, panels: list) -> list:
    what_sign = f"force pushes back from a wall below ({WALL_K:g} N/m at {math.degrees(WALL_Y):g} deg): min f_e in contact"
    what_pull = "the wall never pulls: min f_e out of contact"
    what_force = f"static wall force at {WALL_U:g} V against -kappa_1 u / l (error)"
    what_pos = "static tip angle against y_e - f/(K_e l) (error relative to the penetration)"
    off, missing = _switch_off(dut, ("A_f",))
    res = dut.run("wall", stop=WALL_STOP, params={**env, **off},
                  sources={"plant.u": {"type": "table", "times": [0.0, WALL_RAMP], "values": [0.0, WALL_U],
                                       "interpolation": "linear"},
                           "plant.env_K_e": WALL_K, "plant.env_y_e": WALL_Y}, record=["plant.u"])
    if res.status != "ok":
        return [run_failed(p, w, res) for p, w in (("force_sign", what_sign), ("never_pulls", what_pull),
                                                   ("static_force", what_force), ("static_position", what_pos))]
    t, y, f = column(res, "time"), column(res, "plant.y"), column(res, "plant.f_e")
    inside, outside = y < WALL_Y - 1e-4, y > WALL_Y + 1e-4
    out = []
    if inside.any():
        out.append(check("force_sign", what_sign, f[inside].min(), f[inside].min() > 0, "> 0", "N"))
    else:
        out.append(check("force_sign", what_sign, None, False, "> 0", "N",
                         why="the tip never reached the wall: a negative voltage must turn theta negative"))
    pull = float(f[outside].min()) if outside.any() else 0.0
    out.append(check("never_pulls", what_pull, pull, abs(pull) <= 1e-12, "= 0", "N"))
    vals, miss = dut.values(("kappa_1", "l"))
    steady = t >= WALL_STOP - STEADY - 1e-12
    f_ss, y_ss = float(f[steady].mean()), float(y[steady].mean())
    if miss or missing:
        why = (f"needs {', '.join(miss)}, which the FMU does not declare (give --param NAME=VALUE)" if miss
               else _why_missing(missing, "to switch Coulomb friction off"))
        out += [not_checked("static_force", what_force, why), not_checked("static_position", what_pos, why)]
    else:
        f_or = -vals["kappa_1"] * WALL_U / vals["l"]
        y_or = WALL_Y - f_or / (WALL_K * vals["l"])
        ef = (f_ss - f_or) / f_or
        ey = (y_ss - y_or) / (f_or / (WALL_K * vals["l"]))
        out.append(check("static_force", what_force, 100 * ef, abs(ef) <= STATIC_TOL, f"|.| <= {100 * STATIC_TOL:g} %",
                         "%", why=f"{f_ss:.5g} N vs {f_or:.5g} N"))
        out.append(check("static_position", what_pos, 100 * ey, abs(ey) <= STATIC_TOL,
                         f"|.| <= {100 * STATIC_TOL:g} %", "%", why=f"{y_ss:.6g} rad vs {y_or:.6g} rad"))
        panels.append(Panel("wall below: voltage ramp to -1 V", "N", [("f_e", t, f)],
                            [("oracle -kappa_1 u / l", f_or)]))
    return out


def _lossless(dut: Dut, env: dict, panels: list) -> list:
    what_freq = "first coupled frequency without losses against the linearised beam (error)"
    what_energy = "energy without losses and with u = 0 (relative drift)"
    off, missing = _switch_off(dut, LOSSES)
    vals, miss = dut.values(("l", "EI", "rho_A", "J_h", "m_p"))
    if missing:
        why = _why_missing(missing, "to switch the losses off")
        return [not_checked("frequency", what_freq, why), not_checked("energy", what_energy, why)]
    res = dut.run("lossless", stop=FREE_STOP, params={**env, **off},
                  sources={"plant.u": table([0.0, FREE_T], [FREE_U, 0.0]), "plant.env_K_e": 0.0,
                           "plant.env_y_e": 0.0})
    if res.status != "ok":
        return [run_failed("frequency", what_freq, res), run_failed("energy", what_energy, res)]
    t = column(res, "time")
    free = t >= FREE_T + 1e-12
    alpha = column(res, "plant.alpha")
    out = []
    if miss:
        out.append(not_checked("frequency", what_freq,
                               f"needs {', '.join(miss)}, which the FMU does not declare (give --param NAME=VALUE)"))
    else:
        n = dut.value("n_modes")
        n_modes = int(n) if n is not None else ORACLE_MODES
        w_or = oracle_frequency(vals, n_modes)
        w = measured_frequency(t[free], alpha[free])
        e = (w - w_or) / w_or
        out.append(check("frequency", what_freq, 100 * e, abs(e) <= FREQ_TOL, f"|.| <= {100 * FREQ_TOL:g} %", "%",
                         why=f"{w / (2 * math.pi):.4f} Hz vs {w_or / (2 * math.pi):.4f} Hz, {n_modes}-mode oracle"))
    panel = Panel("no losses: +1 V for 50 ms, then free", "rad", [("alpha", t, alpha)])
    if dut.has_output("energy"):
        energy = column(res, "plant.energy")[free]
        drift = float(np.ptp(energy) / max(abs(energy.mean()), 1e-300))
        out.append(check("energy", what_energy, drift, drift <= ENERGY_TOL, f"<= {ENERGY_TOL:g}"))
    else:
        out.append(not_checked("energy", what_energy, "the FMU has no output energy (map it if it has one)"))
    panels.append(panel)
    return out
