"""Closed loop of the pure TTARC and plant models on the paper's square wave
(no contact, ideal sensing); prints the numbers quoted in docs/blocks.md.

    PYTHONPATH=. .venv/bin/python benchmarks/ttarc_closed_loop.py
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from components.params import Physical  # noqa: E402
from components.plant.model import PlantModel, Sensors  # noqa: E402
from components.ttarc.model import Gains, TTARCModel  # noqa: E402

DEG = math.pi / 180


def move(t, t0, y0, y1, vmax=80 * DEG, amax=240 * DEG):
    """Trapezoidal-velocity move from y0 to y1 starting at t0: (y, y', y'')."""
    dist = abs(y1 - y0)
    sgn = 1.0 if y1 >= y0 else -1.0
    ta = vmax / amax
    if amax * ta * ta >= dist:  # triangular profile
        ta = math.sqrt(dist / amax)
        vmax = amax * ta
    tc = dist / vmax - ta
    tau = t - t0
    if tau <= 0:
        return y0, 0.0, 0.0
    if tau < ta:
        return y0 + sgn * 0.5 * amax * tau**2, sgn * amax * tau, sgn * amax
    if tau < ta + tc:
        return y0 + sgn * (0.5 * amax * ta**2 + vmax * (tau - ta)), sgn * vmax, 0.0
    if tau < 2 * ta + tc:
        r = 2 * ta + tc - tau
        return y1 - sgn * 0.5 * amax * r**2, sgn * amax * r, -sgn * amax
    return y1, 0.0, 0.0


TRANSITIONS = (1.0, 3.0, 5.0, 7.0)
MOVE_TIME = 40 / 80 + 80 / 240  # 0.8333 s


def square_wave(t, starts=TRANSITIONS, low=0.0, high=-40 * DEG):
    y, levels = low, (low, high)
    for k, t0 in enumerate(starts):
        if t < t0:
            break
        y0, y1 = levels[k % 2], levels[(k + 1) % 2]
        if t < t0 + MOVE_TIME:
            return move(t, t0, y0, y1)
        y = y1
    return y, 0.0, 0.0


def run(gains=Gains(), plant_phys=Physical(), ctrl_phys=Physical(), t_end=9.0, h=1e-3, n_modes=3):
    plant = PlantModel(plant_phys, n_modes=n_modes, sensors=Sensors(0, 0, 0))
    ctrl = TTARCModel(ctrl_phys, gains)
    n = int(round(t_end / h))
    log = np.zeros((n + 1, 8 + 7))
    for k in range(n + 1):
        t = k * h
        yr, dyr, ddyr = square_wave(t)
        o = ctrl.step(h, yr, dyr, ddyr, plant.theta, plant.dtheta, plant.alpha, plant.dalpha, plant.f_e)
        log[k, :8] = (t, yr, o.y_G, o.e, plant.alpha, o.u, o.u_fast, plant.y)
        log[k, 8:] = o.estimates
        if k < n:
            plant.step(h, o.u)
    return log, ctrl


def metrics(log, t_skip=0.5):
    t, e, alpha = log[:, 0], log[:, 3], log[:, 4]
    rms = float(np.sqrt(np.mean(e[t >= t_skip] ** 2)))
    steady = [float(abs(e[np.argmin(abs(t - (t0 + MOVE_TIME + 0.5)))])) for t0 in TRANSITIONS]
    ring = []
    for t0 in TRANSITIONS:
        w = (t >= t0 + MOVE_TIME) & (t < t0 + MOVE_TIME + 1.0)
        ring.append(float(np.sqrt(np.mean(alpha[w] ** 2))))
    return rms, steady, ring


if __name__ == "__main__":
    base = dict(rates=(0, 0, 0, 0, 0, 0, 0))
    for label, g in [("no fast", Gains(fast_on=0)), ("fast", Gains())]:
        t0 = time.time()
        log, c = run(g)
        rms, st, ring = metrics(log)
        print(f"{label}: rms {rms:.3e} steady {np.array(st)} ring {np.array(ring)} umax {abs(log[:,5]).max():.2f} ({time.time()-t0:.1f}s)")
