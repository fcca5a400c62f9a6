"""Closed loop of the pure TTARC and plant models on the paper's square wave
(no contact, ideal sensing, 3 modes, 1 ms); prints the numbers quoted in the
TTARC section of docs/blocks.md.

    PYTHONPATH=. .venv/bin/python benchmarks/ttarc_closed_loop.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_ttarc_closed_loop import CTRL_MISMATCHED, PLANT_MISMATCHED, T_END, TRAJ, H, Run, closed_loop  # noqa: E402

from components.observer.model import ObserverModel  # noqa: E402
from components.params import Physical  # noqa: E402
from components.plant.model import PlantModel  # noqa: E402
from components.ttarc.model import Gains, TTARCModel  # noqa: E402


def observer_loop(gains: Gains = Gains(), seed: int = 0) -> Run:
    """The plant's default sensors (encoder quantum, 2e-4 rad strain noise) through the
    ForceObserver model; TTARC gets the observer's states and f_e_hat.  Order per step:
    TTARC (estimates of t_k) -> plant -> observer (u_applied, readings of t_k+1)."""
    plant = PlantModel(Physical(), n_modes=3, seed=seed)
    obs = ObserverModel(Physical())
    ctrl = TTARCModel(Physical(), gains)
    n = int(round(T_END / H)) + 1
    e, alpha, u = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        y_r, dy_r, ddy_r = TRAJ.evaluate(k * H)
        dth, th, dal, al, fe = obs.x
        o = ctrl.step(H, y_r, dy_r, ddy_r, th, dth, al, dal, fe)
        e[k] = plant.theta + gains.Gamma * plant.alpha - y_r  # true, not estimated, y_G
        alpha[k], u[k] = plant.alpha, o.u
        plant.step(H, o.u)
        obs.step(H, plant.u_applied, plant.theta_meas, plant.alpha_meas)
    return Run(np.arange(n) * H, e, alpha, u, np.zeros((n, 7)), ctrl)


CASES = [
    ("defaults", {}),
    ("fast_on=0", dict(gains=Gains(fast_on=0))),
    ("adapt_on=0", dict(gains=Gains(adapt_on=0))),
    ("design-notes prototype mu_f=0.3 p_fd=-30", dict(gains=Gains(mu_f=0.3, p_fd=-30.0))),
    ("model error, defaults", dict(plant_phys=PLANT_MISMATCHED, ctrl_phys=CTRL_MISMATCHED)),
    ("model error, adapt_on=0", dict(gains=Gains(adapt_on=0), plant_phys=PLANT_MISMATCHED,
                                      ctrl_phys=CTRL_MISMATCHED)),
    ("model error, fast_on=0", dict(gains=Gains(fast_on=0), plant_phys=PLANT_MISMATCHED,
                                     ctrl_phys=CTRL_MISMATCHED)),
    ("model error, fast_on=0 adapt_on=0", dict(gains=Gains(fast_on=0, adapt_on=0), plant_phys=PLANT_MISMATCHED,
                                                ctrl_phys=CTRL_MISMATCHED)),
    ("plant b_v=0.015, A_f=0.03", dict(plant_phys=Physical(b_v=0.015, A_f=0.03))),
    ("plant b_v=0.015, A_f=0.03, adapt_on=0", dict(gains=Gains(adapt_on=0),
                                                    plant_phys=Physical(b_v=0.015, A_f=0.03))),
    ("reference one step ahead (Gauss-Seidel)", dict(ref_lead=1)),
    ("observer-fed, noisy sensors", dict(observer=Gains())),
    ("observer-fed, noisy sensors, fast_on=0", dict(observer=Gains(fast_on=0))),
    ("observer-fed, noisy sensors, adapt_on=0", dict(observer=Gains(adapt_on=0))),
]

if __name__ == "__main__":
    print(f"{'case':42s} {'RMS e':>9s} {'max steady':>10s} {'ring alpha':>10s} {'max|u|':>6s}  K_u_hat d_hat")
    for label, kw in CASES:
        t0 = time.time()
        r = observer_loop(kw["observer"]) if "observer" in kw else closed_loop(**kw)
        print(f"{label:42s} {r.rms():9.2e} {max(r.steady()):10.2e} {np.mean(r.ringing()):10.2e} "
              f"{np.abs(r.u).max():6.2f}  {r.ctrl.theta_hat[0]:6.2f} {r.ctrl.theta_hat[-1]:6.3f}"
              f"  ({time.time() - t0:.1f} s)", flush=True)
