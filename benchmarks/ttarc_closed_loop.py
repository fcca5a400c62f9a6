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

from components.params import Physical  # noqa: E402
from components.ttarc.model import Gains  # noqa: E402
from test_ttarc_closed_loop import CTRL_MISMATCHED, PLANT_MISMATCHED, closed_loop  # noqa: E402

CASES = [
    ("defaults", {}),
    ("fast_on=0", dict(gains=Gains(fast_on=0))),
    ("adapt_on=0", dict(gains=Gains(adapt_on=0))),
    ("DESIGN prototype mu_f=0.3 p_fd=-30", dict(gains=Gains(mu_f=0.3, p_fd=-30.0))),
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
]

if __name__ == "__main__":
    print(f"{'case':42s} {'RMS e':>9s} {'max steady':>10s} {'ring alpha':>10s} {'max|u|':>6s}  K_u_hat d_hat")
    for label, kw in CASES:
        t0 = time.time()
        r = closed_loop(**kw)
        print(f"{label:42s} {r.rms():9.2e} {max(r.steady()):10.2e} {np.mean(r.ringing()):10.2e} "
              f"{np.abs(r.u).max():6.2f}  {r.ctrl.theta_hat[0]:6.2f} {r.ctrl.theta_hat[-1]:6.3f}"
              f"  ({time.time() - t0:.1f} s)", flush=True)
