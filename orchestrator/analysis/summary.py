"""A run reduced to one row of numbers: the metrics a sweep tabulates.

Two metric sets, chosen per sweep (``metrics`` in the sweep file):

``paper``  (the compliance-control scenarios: traj, imp, ttarc, plant, obs)
    tracking and tip errors, residual vibration, settling at rest (the largest
    peak-to-peak of alpha and u between moves, metrics.settling_metrics), control effort, and per
    contact window the steady force against the oracle of docs/design.md section 11
    evaluated for the plant the run actually simulated (its physical
    parameters read back from the plant FMU, the K_e and y_e it saw, the
    impedance's K_d and the TTARC's Gamma).
``signals``  (any scenario): final value, RMS and max |x| of each recorded Real.

The columns are fixed before any run (a failed run is a row of blanks), so the
number of contact windows comes from the base scenario's ``plant.env_K_e``
source, not from a run.
"""
from __future__ import annotations

import math

import numpy as np

from components.params import PHYSICAL, Physical

from .metrics import col, contact_metrics, free_mask, free_motion_metrics, settling_metrics, tip_free_rms

PAPER_REQUIRES = ("traj.y_d", "traj.dy_d", "ttarc.u", "ttarc.e_r", "plant.y", "plant.alpha", "plant.f_e",
                  "plant.env_K_e", "plant.env_y_e")
RELEASE = 0.5   # s after a contact window left out of the free-motion figures


def source_windows(sc) -> int:
    """Contact windows the scenario schedules: intervals with env_K_e > 0 in its source."""
    for s in sc.sources:
        if s.target == ("plant", "env_K_e"):
            if s.type == "constant":
                return int(s.value > 0)
            if s.type == "step":
                return int(s.before > 0 or s.after > 0)
            on = [v > 0 for v in s.values]
            return sum(1 for i, x in enumerate(on) if x and (i == 0 or not on[i - 1]))
    return 0


def paper_columns(n_windows: int) -> list[str]:
    cols = ["t_end", "tracking_rms", "tip_rms", "tip_free_rms", "residual_vibration", "max_alpha_free",
            "rest_alpha_p2p", "rest_u_p2p", "max_u", "sat_frac"]
    for w in range(1, n_windows + 1):
        cols += [f"f_ss_{w}", f"f_oracle_{w}", f"f_err_pct_{w}"]
    if n_windows:
        cols.append("f_err_max_pct")
    return cols


def signal_columns(recorded: list[str]) -> list[str]:
    return ["t_end"] + [f"{c}:{stat}" for c in recorded for stat in ("final", "rms", "max_abs")]


def _param(meta: dict, comp: str, name: str, default=None):
    return meta.get("components", {}).get(comp, {}).get("parameters", {}).get(name, default)


def saturated(result) -> np.ndarray:
    """Samples at which |u| is at the TTARC's voltage limit (its u_max as the run read it back)."""
    meta = result.meta
    u_max = float(_param(meta, "ttarc", "u_max", _param(meta, "plant", "u_max", Physical().u_max)))
    return np.abs(col(result.data, "ttarc.u")) >= u_max * (1 - 1e-9)


def paper_summary(result, n_windows: int) -> dict:
    """The ``paper`` metrics of one run; a quantity the run did not reach is NaN."""
    data, meta = result.data, result.meta
    row = dict.fromkeys(paper_columns(n_windows), math.nan)
    if data.size == 0:
        return row
    row["t_end"] = float(data["time"][-1])
    if data.size < 2:
        return row
    fm = free_motion_metrics(data)
    row["tracking_rms"], row["tip_rms"] = fm.tracking_rms, fm.tip_rms
    row["residual_vibration"] = fm.residual_vibration
    row["tip_free_rms"] = tip_free_rms(data, RELEASE)
    st = settling_metrics(data)
    row["rest_alpha_p2p"], row["rest_u_p2p"] = st.alpha_p2p_max, st.u_p2p_max
    free = free_mask(data, RELEASE)
    if free.any():
        row["max_alpha_free"] = float(np.max(np.abs(col(data, "plant.alpha")[free])))
    row["max_u"], row["sat_frac"] = float(np.max(np.abs(col(data, "ttarc.u")))), float(np.mean(saturated(result)))
    if n_windows and result.status == "ok":
        p = Physical(**{k: float(_param(meta, "plant", k, v[0])) for k, v in PHYSICAL.items()})
        K_d, gamma = _param(meta, "imp", "K_d"), _param(meta, "ttarc", "Gamma")
        n_modes = int(_param(meta, "plant", "n_modes", 3))
        contacts = contact_metrics(data, K_d=K_d, gamma=gamma, p=p, n_modes=n_modes)
        errs = []
        for w, m in enumerate(contacts[:n_windows], start=1):
            row[f"f_ss_{w}"], row[f"f_oracle_{w}"], row[f"f_err_pct_{w}"] = m.steady_force, m.analytic_force, m.error_pct
            errs.append(abs(m.error_pct))
        if errs:
            row["f_err_max_pct"] = max(errs)
    return row


def signal_summary(result, recorded: list[str]) -> dict:
    data = result.data
    row = dict.fromkeys(signal_columns(recorded), math.nan)
    if data.size == 0:
        return row
    row["t_end"] = float(data["time"][-1])
    for c in recorded:
        if c in data.dtype.names:
            x = np.asarray(data[c], dtype=float)
            row[f"{c}:final"], row[f"{c}:rms"] = float(x[-1]), float(np.sqrt(np.mean(x**2)))
            row[f"{c}:max_abs"] = float(np.max(np.abs(x)))
    return row


def has_paper_columns(recorded: list[str]) -> bool:
    return all(c in recorded for c in PAPER_REQUIRES)
