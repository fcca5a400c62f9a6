"""The force observer's contract (docs/conformance.md), on data of our reference
plant (its nominal model's parameters, default sensors): no false contact in
free motion, the detection delay at a wall, the steady force accuracy."""
from __future__ import annotations

import math

import numpy as np

from .contract import PHYSICAL_UNITS, Dut, Interface, Panel, check, column, reference, run_failed, table

INTERFACE = Interface(
    inputs={"u": "V", "theta_meas": "rad", "alpha_meas": "rad"},
    outputs={"theta_hat": "rad", "dtheta_hat": "rad/s", "alpha_hat": "rad", "dalpha_hat": "rad/s", "f_e_hat": "N",
             "contact": "1", "y_e_hat": "rad", "K_e_hat": "N/m"},
    discrete=("contact",))
PARAMS = PHYSICAL_UNITS

# the plant's voltage: away from the wall and back (free motion), then into it and held, then away
WALL_K, WALL_Y = 20.0, math.radians(-15.0)
U_TIMES = [0.0, 0.4, 0.8, 1.6, 3.6, 4.0]
U_VALUES = [0.5, -0.5, 0.0, -0.8, 0.8, 0.0]
STOP, SEED = 4.4, 7
PUSH_END = 3.6
DETECT_MAX = 0.1        # s after the true onset
FORCE_TOL = 0.05        # relative: mean f_e_hat against the true mean, steady window
STEADY_AFTER = 0.8      # s after the onset the steady window begins (it ends 0.1 s before PUSH_END)
STATE_RMS = 1e-3        # rad: RMS of theta_hat - theta and of alpha_hat - alpha over the run
LAGS = range(-2, 4)     # steps tried when looking for the lag of theta_hat behind theta


def best_lag(est: np.ndarray, true: np.ndarray) -> int:
    """The shift k (steps) for which est[i] matches true[i - k] best (RMS)."""
    def rms(k):
        e = est[k:] - true[:len(true) - k] if k >= 0 else est[:k] - true[-k:]
        return float(np.sqrt(np.mean(e**2)))

    return min(LAGS, key=rms)


def run_contract(dut: Dut) -> tuple[list, list[Panel]]:
    vals, _ = dut.values(PHYSICAL_UNITS)
    plant = {**vals, "seed": SEED}
    conns = [("ref_plant.u_applied", ["observer.u"]), ("ref_plant.theta_meas", ["observer.theta_meas"]),
             ("ref_plant.alpha_meas", ["observer.alpha_meas"])]
    res = dut.run("wall_data", stop=STOP, others={"ref_plant": (reference("plant"), plant)}, connections=conns,
                  sources={"ref_plant.u": table(U_TIMES, U_VALUES), "ref_plant.env_K_e": WALL_K,
                           "ref_plant.env_y_e": WALL_Y},
                  record=["ref_plant.f_e", "ref_plant.theta", "ref_plant.alpha"], order=["ref_plant", "observer"])
    names = (("no_false_contact", "no contact reported in free motion (samples with contact = 1)"),
             ("detection_delay", f"contact detected within {DETECT_MAX:g} s of the true onset (delay)"),
             ("force_accuracy", "steady force: mean f_e_hat against the true mean f_e (error)"),
             ("state_accuracy", "state estimate: RMS of theta_hat - theta and alpha_hat - alpha (the larger)"),
             ("estimate_timing", "estimates belong to the time they are reported at: lag of theta_hat behind theta"))
    if res.status != "ok":
        return [run_failed(p, w, res) for p, w in names], []
    t = column(res, "time")
    f, f_hat = column(res, "ref_plant.f_e"), column(res, "observer.f_e_hat")
    contact = column(res, "observer.contact") > 0.5
    touching = np.flatnonzero(f > 0)
    out = []
    if not len(touching):
        return [check(p, w, None, False, "", why="the reference plant never touched the wall (its parameters?)")
                for p, w in names], []
    onset = t[touching[0]]
    free = t < onset
    n_false = int(np.count_nonzero(contact[free]))
    out.append(check("no_false_contact", names[0][1], n_false, n_false == 0, "= 0", "samples",
                     why=f"free motion 0 .. {onset:.3f} s, peak |f_e_hat| {np.max(np.abs(f_hat[free])):.3g} N"))
    seen = np.flatnonzero(contact & (t >= onset))
    delay = float(t[seen[0]] - onset) if len(seen) else math.inf
    out.append(check("detection_delay", names[1][1], delay if len(seen) else None, delay <= DETECT_MAX,
                     f"<= {DETECT_MAX:g} s", "s", why="" if len(seen) else "never detected"))
    win = (t >= onset + STEADY_AFTER) & (t <= PUSH_END - 0.1)
    f_true, f_est = float(f[win].mean()), float(f_hat[win].mean())
    err = (f_est - f_true) / f_true
    out.append(check("force_accuracy", names[2][1], 100 * err, abs(err) <= FORCE_TOL, f"|.| <= {100 * FORCE_TOL:g} %",
                     "%", why=f"{f_est:.4g} N vs {f_true:.4g} N over {onset + STEADY_AFTER:.2f} .. {PUSH_END - 0.1:.2f} s"))
    th, al = column(res, "ref_plant.theta"), column(res, "ref_plant.alpha")
    rms = max(float(np.sqrt(np.mean((column(res, f"observer.{v}_hat") - x) ** 2))) for v, x in (("theta", th),
                                                                                            ("alpha", al)))
    out.append(check("state_accuracy", names[3][1], rms, rms <= STATE_RMS, f"<= {STATE_RMS:g} rad", "rad"))
    lag = best_lag(column(res, "observer.theta_hat"), th)
    out.append(check("estimate_timing", names[4][1], lag, lag == 0, "= 0 steps", "steps",
                     why=f"best of {LAGS.start} .. {LAGS.stop - 1} steps"))
    panel = Panel("observer on our plant's data: wall at -15 deg, 20 N/m", "N", [
        ("true f_e", t, f), ("f_e_hat", t, f_hat), ("contact x 0.1", t, 0.1 * contact)])
    return out, [panel]
