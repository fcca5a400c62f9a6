"""``report.md`` and figures for one scenario run."""
from __future__ import annotations

import math
from pathlib import Path

from . import figures
from .metrics import SETTLE_DELAY, contact_metrics, free_motion_metrics, settling_metrics

DEG = 180.0 / math.pi
PAPER_FORCE = {"paper_soft": "0.189", "paper_stiff": "about 0.5"}


def _param(meta: dict, comp: str, name: str, default=None):
    """A parameter value the run actually used (read back from the FMU)."""
    return meta.get("components", {}).get(comp, {}).get("parameters", {}).get(name, default)


def contact_table(name: str, result) -> list[str]:
    meta = result.meta
    K_d = _param(meta, "imp", "K_d")
    gamma = _param(meta, "ttarc", "Gamma")
    n_modes = int(_param(meta, "plant", "n_modes", 3))
    from components.params import PHYSICAL, Physical

    p = Physical(**{k: float(_param(meta, "plant", k, v[0])) for k, v in PHYSICAL.items()})
    rows = contact_metrics(result.data, K_d=K_d, gamma=gamma, p=p, n_modes=n_modes)
    lines = ["| window [s] | y_e [deg] | K_e [N/m] | steady f_e [N] | analytic [N] | error | paper [N] | "
             "penetration y_e-y [deg] | peak [N] | overshoot | onset true / detected [s] | RMS f_e_hat-f_e [N] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for m in rows:
        onset = (f"{m.true_onset:.3f} / {m.detected_onset:.3f}" if m.true_onset is not None and
                 m.detected_onset is not None else f"{m.true_onset} / {m.detected_onset}")
        lines.append(
            f"| {m.window[0]:.3f}-{m.window[1]:.3f} | {m.y_e * DEG:.1f} | {m.K_e:g} | {m.steady_force:.4f} | "
            f"{m.analytic_force:.4f} | {m.error_pct:+.2f} % | {PAPER_FORCE.get(name, '-')} | "
            f"{m.penetration * DEG:.3f} | {m.peak_force:.4f} | {m.overshoot_pct:.1f} % | {onset} | "
            f"{m.force_estimate_rms if m.force_estimate_rms is None else format(m.force_estimate_rms, '.4f')} |")
        notes.append(f"window {m.window[0]:.3f}-{m.window[1]:.3f} s: steady force averaged over "
                     f"{m.steady[0]:.3f}-{m.steady[1]:.3f} s")
    return lines + [""] + [f"- {n}" for n in notes]


def write(name: str, result, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    data = result.data
    written = []
    if "traj.y_d" not in data.dtype.names:  # the plant-only demo
        written.append(figures.plant_pulse(data, out / f"{name}.png"))
        return written
    written.append(figures.fig4(data, out / f"{name}.png", f"{name}: compliance control of the SLFM"))
    lines = [f"# {name}", "", f"Scenario `scenarios/{name}.toml`, status **{result.status}**, "
             f"wall time {result.meta.get('wall_time_s', float('nan')):.2f} s.", "", "## Contact", ""]
    lines += contact_table(name, result)
    fm = free_motion_metrics(data)
    lines += ["", "## Motion", "",
              f"- tracking RMS of y_G - y_r over the run: {fm.tracking_rms:.3e} rad",
              f"- tip RMS of y - y_d over the run: {fm.tip_rms:.3e} rad",
              "- |y - y_d| 0.5 s after each transition: " + ", ".join(f"{e:.2e}" for e in fm.steady_errors) + " rad",
              f"- residual vibration (RMS alpha 0.1-1.0 s after each move): {fm.residual_vibration:.3e} rad"]
    st = settling_metrics(data)
    lines += [f"- at rest ({SETTLE_DELAY:.1f} s after each free move until the next): "
              "alpha p2p " + ", ".join(f"{math.degrees(a):.3f}" for a in st.alpha_p2p) + " deg, u p2p "
              + ", ".join(f"{x:.3f}" for x in st.u_p2p) + " V" if st.windows else "- at rest: no free rest window", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    written.append(path)
    return written
