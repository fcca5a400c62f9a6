"""Time per communication step of the Trajectory, Impedance and ForceObserver blocks.

Three numbers per block: the plain Python model alone, and the FMU through fmpy, once as
``tests/fmu_driver.py`` drives it (one fmpy call per variable: fmi2SetReal per input,
fmi2DoStep, fmi2GetReal per output) and once batched as a master can (one fmi2SetReal for
all inputs, fmi2DoStep, one fmi2GetReal for all outputs).  The inputs are computed before
the timed loop.  Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/block_steps.py [n_steps] [repeats]

Each run steps a fresh block ``n_steps`` times; the first figure is the best of ``repeats``
runs (wall clock), the second their median, the third the best of the runs' CPU time of the
timing thread (``time.thread_time``: what the scheduler's interruptions do not inflate).  The
machine is shared: runs that the scheduler interrupted (time slices of ~4 ms) are slower, and
the minimum is the least disturbed estimate of the block's own cost.  Short runs with many repeats (``500 30``) get undisturbed runs more often
than long ones; a block's one-off set-up (e.g. the observer's matrix exponentials for a new
step size) happens in the first step and is part of the figure.
"""
from __future__ import annotations

import math
import statistics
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


def clock() -> tuple[float, float]:
    return time.perf_counter(), time.thread_time()


def per_step(t0: tuple[float, float], n: int) -> tuple[float, float]:
    """Wall-clock and this thread's CPU time per step since ``t0``."""
    t1 = clock()
    return (t1[0] - t0[0]) / n, (t1[1] - t0[1]) / n


def input_table(model: str, n: int) -> list[dict[str, float]]:
    return [inputs(k)[model] for k in range(n)]


def time_fmu(model: str, n: int, batched: bool = False, **params) -> tuple[float, float]:
    d = FmuDriver(fmu_file(model), "bench")
    try:
        d.set(**params)
        d.initialize()
        table = input_table(model, n)
        if batched:
            fmu = d.fmu
            in_vr = [d.vars[name].valueReference for name in table[0]]
            values = [list(i.values()) for i in table]
            out_vr = [d.vars[name].valueReference for name in OUT[model]]
            t0 = clock()
            for k in range(n):
                if in_vr:
                    fmu.setReal(in_vr, values[k])
                fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
                fmu.getReal(out_vr)
            return per_step(t0, n)
        names = OUT[model]
        t0 = clock()
        for k in range(n):
            d.t = k * H
            d.step(H, **table[k])
            d.get(*names)
        return per_step(t0, n)
    finally:
        d.close()


def time_models(n: int) -> dict[str, tuple[float, float]]:
    res = {}
    tr = TrajectoryModel()
    t0 = clock()
    for k in range(n):
        tr.evaluate((k + 1) * H)
    res["Trajectory"] = per_step(t0, n)
    im = ImpedanceModel()
    table = [(i["f_e"], i["y_d"], i["dy_d"], i["ddy_d"]) for i in input_table("Impedance", n)]
    t0 = clock()
    for f_e, y_d, dy_d, ddy_d in table:
        im.step(H, f_e)
        im.reference(y_d, dy_d, ddy_d)
    res["Impedance"] = per_step(t0, n)
    table = [(i["u"], i["theta_meas"], i["alpha_meas"]) for i in input_table("ForceObserver", n)]
    for est in (0, 1):
        ob = ObserverModel(Physical(), env_estimator=est, f_threshold=1e-3, f_threshold_off=0.0)
        t0 = clock()
        for u, th, al in table:
            ob.step(H, u, th, al)
        res[f"ForceObserver (env_estimator={est}, in contact)"] = per_step(t0, n)
    return res


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    print(f"{n} steps of {H * 1e3:g} ms, best of {repeats}; microseconds per step")
    print(f"  {'':58s} {'best':>8s} {'median':>8s} {'CPU best':>9s}")

    def row(label: str, t: list[tuple[float, float]]) -> None:
        wall = [w * 1e6 for w, _ in t]
        cpu = min(c for _, c in t) * 1e6
        print(f"  {label:58s} {min(wall):8.1f} {statistics.median(wall):8.1f} {cpu:9.1f}")

    runs = [time_models(n) for _ in range(repeats)]
    for name in runs[0]:
        row(f"model        {name}", [r[name] for r in runs])
    for batched in (False, True):
        for model, params in (("Trajectory", {}), ("Impedance", {}), ("ForceObserver", {}),
                              ("ForceObserver", {"env_estimator": 1, "f_threshold": 1e-3,
                                                 "f_threshold_off": 0.0})):
            label = model + (" (env_estimator=1, in contact)" if params else "")
            row(f"FMU {'batched' if batched else 'per-var'}  {label}",
                [time_fmu(model, n, batched, **params) for _ in range(repeats)])

if __name__ == "__main__":
    main()
