"""Time per communication step of the Trajectory, Impedance and ForceObserver blocks.

Two numbers per block: the FMU through fmpy (what a master pays: fmi2SetReal, fmi2DoStep,
fmi2GetReal) and the plain Python model alone.  Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/block_steps.py [n_steps] [repeats]

Each figure is the best of ``repeats`` runs: the machine is shared, and the minimum is the
least disturbed estimate of the block's own cost.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from conftest import fmu_file
from fmu_driver import FmuDriver

from components.impedance.model import ImpedanceModel
from components.observer.model import ObserverModel
from components.params import Physical
from components.trajectory.model import TrajectoryModel

H = 1e-3


def inputs(k: int) -> dict[str, dict[str, float]]:
    t = k * H
    s = math.sin(7 * t)
    return {
        "Trajectory": {},
        "Impedance": {"y_d": 0.1 * s, "dy_d": 0.7, "ddy_d": -4.9 * s, "f_e": 0.1 + 0.05 * s},
        "ForceObserver": {"u": 2.0 * s, "theta_meas": 0.01 * s, "alpha_meas": 1e-3 * s},
    }


OUT = {"Trajectory": ("y_d", "dy_d", "ddy_d"), "Impedance": ("y_r", "dy_r", "ddy_r"),
       "ForceObserver": ("theta_hat", "dtheta_hat", "alpha_hat", "dalpha_hat", "f_e_hat", "contact",
                         "y_e_hat", "K_e_hat")}


def time_fmu(model: str, n: int, **params) -> float:
    d = FmuDriver(fmu_file(model), "bench")
    try:
        d.set(**params)
        d.initialize()
        t0 = time.perf_counter()
        for k in range(n):
            d.t = k * H
            d.step(H, **inputs(k)[model])
            d.get(*OUT[model])
        return (time.perf_counter() - t0) / n
    finally:
        d.close()


def time_models(n: int) -> dict[str, float]:
    res = {}
    tr = TrajectoryModel()
    t0 = time.perf_counter()
    for k in range(n):
        tr.evaluate((k + 1) * H)
    res["Trajectory"] = (time.perf_counter() - t0) / n
    im = ImpedanceModel()
    t0 = time.perf_counter()
    for k in range(n):
        i = inputs(k)["Impedance"]
        im.step(H, i["f_e"])
        im.reference(i["y_d"], i["dy_d"], i["ddy_d"])
    res["Impedance"] = (time.perf_counter() - t0) / n
    for est in (0, 1):
        ob = ObserverModel(Physical(), env_estimator=est, f_threshold=1e-3, f_threshold_off=0.0)
        t0 = time.perf_counter()
        for k in range(n):
            i = inputs(k)["ForceObserver"]
            ob.step(H, i["u"], i["theta_meas"], i["alpha_meas"])
        res[f"ForceObserver (env_estimator={est}, in contact)"] = (time.perf_counter() - t0) / n
    return res


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    print(f"{n} steps of {H * 1e3:g} ms, best of {repeats}; microseconds per step")
    runs = [time_models(n) for _ in range(repeats)]
    for name in runs[0]:
        print(f"  model  {name:45s} {min(r[name] for r in runs) * 1e6:8.1f}")
    for model, params in (("Trajectory", {}), ("Impedance", {}), ("ForceObserver", {}),
                          ("ForceObserver", {"env_estimator": 1, "f_threshold": 1e-3, "f_threshold_off": 0.0})):
        label = model + (" (env_estimator=1, in contact)" if params else "")
        best = min(time_fmu(model, n, **params) for _ in range(repeats))
        print(f"  FMU    {label:45s} {best * 1e6:8.1f}")


if __name__ == "__main__":
    main()
