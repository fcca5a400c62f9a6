"""Metrics of a compliance-control run (issue: the paper's experiments).

Column names follow the paper scenarios: ``traj``, ``imp``, ``ttarc``, ``plant``, ``obs``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from components.beam import modal_model
from components.params import Physical

# Steady force: the mean over the last 0.3 s of a contact window -- of its part
# before the reference moves again.  The paper's windows (5.5-7.4 s, 9.415-11.4 s)
# outlast the next transition of the square wave (7 s, 11 s), after which the
# arm is pulled off the wall and nothing is steady.
STEADY_WINDOW = 0.3


def analytic_steady_force(K_e: float, K_d: float, y_e: float, y_d: float, gamma: float,
                          p: Physical = Physical(), n_modes: int = 3) -> float:
    """docs/design.md section 11: wall on the negative side, exact inner loop, f_e_hat = f_e.

    ``c = (1-Gamma) sum(phi_ie^2/omega_i^2)/l`` is the tip compliance seen through y_G.
    """
    m = modal_model(p, n_modes)
    c = (1.0 - gamma) * float(np.sum(m.phi_e**2 / m.omega**2)) / p.l
    return K_e * p.l * (y_e - y_d) / (1.0 + K_e / K_d + K_e * p.l * c)


def col(data: np.ndarray, name: str) -> np.ndarray:
    if name not in data.dtype.names:
        raise KeyError(f"result has no column {name!r}; it has {', '.join(data.dtype.names)}")
    return np.asarray(data[name], dtype=float)


def contact_windows(data: np.ndarray, k_col: str = "plant.env_K_e") -> list[tuple[float, float]]:
    """Intervals where the environment is present (env_K_e > 0), from the recorded input."""
    t = col(data, "time")
    on = col(data, k_col) > 0
    edges = np.flatnonzero(np.diff(on.astype(int)))
    windows, start = [], (t[0] if on[0] else None)
    for i in edges:
        if not on[i]:
            start = t[i + 1]
        else:
            windows.append((start, t[i]))
            start = None
    if start is not None:
        windows.append((start, t[-1]))
    return windows


@dataclass
class ContactMetrics:
    window: tuple[float, float]
    steady: tuple[float, float]   # the interval the steady force is averaged over
    y_e: float
    K_e: float
    steady_force: float
    analytic_force: float | None
    error_pct: float | None
    penetration: float           # y_e - y, mean over the steady window [rad]
    peak_force: float
    overshoot_pct: float
    true_onset: float | None     # first t with f_e > 0 in the window
    detected_onset: float | None  # first rising edge of obs.contact in the window
    force_estimate_rms: float | None  # RMS(f_e_hat - f_e) while f_e > 0


def contact_metrics(data: np.ndarray, K_d: float | None = None, gamma: float | None = None,
                    y_d_hold: float | None = None, p: Physical = Physical(), n_modes: int = 3,
                    observer: str = "obs") -> list[ContactMetrics]:
    t = col(data, "time")
    f = col(data, "plant.f_e")
    y = col(data, "plant.y")
    out = []
    moves = transitions(data) if "traj.dy_d" in data.dtype.names else []
    for (t0, t1) in contact_windows(data):
        inw = (t >= t0) & (t <= t1)
        t_end = min([t1] + [a for a, _ in moves if t0 < a < t1])
        steady = inw & (t >= t_end - STEADY_WINDOW) & (t < t_end)
        K_e = float(np.median(col(data, "plant.env_K_e")[inw]))
        y_e = float(np.median(col(data, "plant.env_y_e")[inw]))
        f_ss = float(np.mean(f[steady]))
        analytic = err = None
        if K_d is not None and gamma is not None:
            yd = float(np.mean(col(data, "traj.y_d")[steady])) if y_d_hold is None else y_d_hold
            analytic = analytic_steady_force(K_e, K_d, y_e, yd, gamma, p, n_modes)
            err = 100.0 * (f_ss - analytic) / analytic
        peak = float(np.max(f[inw]))
        touching = np.flatnonzero(inw & (f > 0))
        true_onset = float(t[touching[0]]) if touching.size else None
        detected = rms = None
        if f"{observer}.contact" in data.dtype.names:
            c = col(data, f"{observer}.contact") > 0.5
            rising = np.flatnonzero(inw[1:] & c[1:] & ~c[:-1]) + 1
            detected = float(t[rising[0]]) if rising.size else None
        if f"{observer}.f_e_hat" in data.dtype.names and touching.size:
            rms = float(np.sqrt(np.mean((col(data, f"{observer}.f_e_hat")[touching] - f[touching]) ** 2)))
        out.append(ContactMetrics(
            window=(float(t0), float(t1)), steady=(float(t_end - STEADY_WINDOW), float(t_end)), y_e=y_e, K_e=K_e, steady_force=f_ss, analytic_force=analytic,
            error_pct=err, penetration=float(np.mean(y_e - y[steady])), peak_force=peak,
            overshoot_pct=100.0 * (peak - f_ss) / f_ss if f_ss > 0 else math.nan,
            true_onset=true_onset, detected_onset=detected, force_estimate_rms=rms))
    return out


def transitions(data: np.ndarray, tol: float = 1e-9) -> list[tuple[float, float]]:
    """(start, end) of each move of the reference, from traj.dy_d."""
    t = col(data, "time")
    moving = np.abs(col(data, "traj.dy_d")) > tol
    edges = np.flatnonzero(np.diff(moving.astype(int)))
    out, start = [], None
    for i in edges:
        if not moving[i]:
            start = t[i + 1]
        elif start is not None:
            out.append((float(start), float(t[i])))
            start = None
    return out


@dataclass
class FreeMotionMetrics:
    tracking_rms: float         # RMS(y_G - y_r) over the run [rad] (ttarc.e_r)
    tip_rms: float              # RMS(y - y_d) over the run [rad]
    steady_errors: list[float]  # |y - y_d| 0.5 s after each transition ends [rad]
    residual_vibration: float   # RMS of alpha over 0.1..1.0 s after each move ends [rad]
    # transitions within reach of a contact window are left out of both


def free_motion_metrics(data: np.ndarray, settle: float = 0.5, window: tuple[float, float] = (0.1, 1.0)
                        ) -> FreeMotionMetrics:
    t = col(data, "time")
    y, yd, alpha = col(data, "plant.y"), col(data, "traj.y_d"), col(data, "plant.alpha")
    e_r = col(data, "ttarc.e_r") if "ttarc.e_r" in data.dtype.names else y - yd
    steady, resid = [], []
    windows = contact_windows(data) if "plant.env_K_e" in data.dtype.names else []
    for start, end in transitions(data):
        if any(w0 < end + window[1] and start < w1 for w0, w1 in windows):
            continue  # the deflection there is the contact's, not residual vibration
        k = int(np.searchsorted(t, end + settle))
        if k < len(t):
            steady.append(float(abs(y[k] - yd[k])))
        sel = (t >= end + window[0]) & (t <= end + window[1])
        if sel.any():
            resid.append(alpha[sel])
    rv = float(np.sqrt(np.mean(np.concatenate(resid) ** 2))) if resid else math.nan
    return FreeMotionMetrics(tracking_rms=float(np.sqrt(np.mean(e_r**2))),
                             tip_rms=float(np.sqrt(np.mean((y - yd) ** 2))),
                             steady_errors=steady, residual_vibration=rv)


# The rest windows of the settling metric start this long after a move ends.
SETTLE_DELAY = 0.2


@dataclass
class SettlingMetrics:
    windows: list[tuple[float, float]]  # rest windows: SETTLE_DELAY after a free move ends -> next move
    alpha_p2p: list[float]              # peak-to-peak of plant.alpha in each window [rad]
    u_p2p: list[float]                  # peak-to-peak of ttarc.u in each window [V]

    @property
    def alpha_p2p_max(self) -> float:
        return max(self.alpha_p2p) if self.alpha_p2p else math.nan

    @property
    def u_p2p_max(self) -> float:
        return max(self.u_p2p) if self.u_p2p else math.nan


def settling_metrics(data: np.ndarray, delay: float = SETTLE_DELAY) -> SettlingMetrics:
    """Does the arm come to rest between moves (issue 16)?  Peak-to-peak of the true
    tip deflection and of the voltage from ``delay`` after each move that ends in free
    motion until the next move starts (or the run ends).  A window that overlaps an
    interval with the environment present, or that has any contact force, is left out."""
    t = col(data, "time")
    alpha, u, f = col(data, "plant.alpha"), col(data, "ttarc.u"), col(data, "plant.f_e")
    env = contact_windows(data) if "plant.env_K_e" in data.dtype.names else []
    moves = transitions(data)
    out = SettlingMetrics([], [], [])
    for i, (_start, end) in enumerate(moves):
        a = end + delay
        b = moves[i + 1][0] if i + 1 < len(moves) else float(t[-1])
        sel = (t >= a) & (t < b) if i + 1 < len(moves) else (t >= a) & (t <= b)
        if sel.sum() < 2 or any(w0 < b and a < w1 for w0, w1 in env) or np.any(f[sel] > 0):
            continue
        out.windows.append((float(a), float(b)))
        out.alpha_p2p.append(float(np.ptp(alpha[sel])))
        out.u_p2p.append(float(np.ptp(u[sel])))
    return out


def free_mask(data: np.ndarray, release: float = 0.5) -> np.ndarray:
    """Samples of free motion: no contact force, outside the contact windows and
    ``release`` s after them (the arm springs back off the wall)."""
    t = col(data, "time")
    free = col(data, "plant.f_e") <= 0
    for t0, t1 in contact_windows(data):
        free &= ~((t >= t0) & (t <= t1 + release))
    return free


def tip_free_rms(data: np.ndarray, release: float = 0.5) -> float:
    """RMS of y - y_d over the free-motion samples [rad]."""
    free = free_mask(data, release)
    e = col(data, "plant.y")[free] - col(data, "traj.y_d")[free]
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def as_dict(obj) -> dict:
    return asdict(obj)
