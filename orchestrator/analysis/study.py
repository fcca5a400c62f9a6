"""The Gamma study and the ablations (issue 6, items 5 and 6).

    from orchestrator.analysis.study import main
    main(Path("results/study"))        # or: slfm study

``gamma_study`` writes ``gamma_study.md`` and ``gamma.png``: Gamma* of the
linearised N-mode plant (N = 1..5) against the one-mode closed form, the zeros
of ``u -> y_G`` and the input gain against Gamma, and closed-loop runs of
``paper_soft`` at several Gamma.  ``ablations`` writes ``ablations.md``: fast
control on/off, adaptation on/off on an off-nominal plant, and the EKF's
environment estimators against ideal force sensing.

The cheap parts (``gamma_table``, ``zero_curves``, ``gamma_figure``) need no
simulation; the closed-loop parts run about 16 scenarios of 14 s each.  Runs
write no files; each result is kept in memory only while its metrics are taken
(``_run`` caches the metrics, so the Gamma = 0.5 EKF run serves both studies).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from components.onemode import one_mode  # noqa: E402
from components.params import Physical  # noqa: E402

from . import gamma as G  # noqa: E402
from .metrics import col, contact_metrics, contact_windows, free_motion_metrics  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
DEG = 180.0 / math.pi

PAPER_RANGE = (0.3, 0.7)
N_MODES = (1, 2, 3, 4, 5)
PLANT_MODES = 3                       # the scenarios' plant.n_modes
# Closed-loop Gammas: 0 (no redefinition), the paper's range, just below the
# 3-mode plant's Gamma* (0.7228) and just below the one-mode Gamma* (0.879) that
# TTARC accepts; 0.9 is past it (TTARC refuses it at set-up).
LOOP_GAMMAS = (0.0, 0.3, 0.5, 0.7, 0.715, 0.87, 0.9)
RELEASE = 0.5                          # s after a contact window left out of the free-motion tip error

# off-nominal plant of the adaptation ablation: a 20 g payload and a link 25 %
# stiffer than the controller's nominal EI (which is then 20 % low)
OFF_NOMINAL = {"plant.m_p": 0.02, "plant.EI": 0.1036 / 0.8}


# ---------------------------------------------------------------------------
# cheap parts: linear analysis and the figure
# ---------------------------------------------------------------------------

@dataclass
class GammaRow:
    n_modes: int
    gamma_star: float           # first Gamma with a zero of u -> y_G in the right half plane
    omega_cross: float          # |imag| of the zero pair that crosses [rad/s] (inf: through infinity)
    K_u_05: float               # N-mode input gain c A b at Gamma = 0.5 [rad/(s2 V)]


def gamma_table(p: Physical = Physical(), n_modes=N_MODES) -> tuple[float, list[GammaRow]]:
    """One-mode closed form ``l/(a1 phi_1e)`` and one row per N of the linearised N-mode plant."""
    rows = []
    for n in n_modes:
        gs = G.gamma_star(p, n)
        z = G.zeros(gs, p, n)
        # one mode: the pair leaves through infinity (K_u = 0 at Gamma*), no finite crossing
        omega = math.inf if n == 1 else float(abs(z[np.argmin(np.abs(z.real))].imag))
        rows.append(GammaRow(n_modes=n, gamma_star=gs, omega_cross=omega,
                             K_u_05=G.input_gain(0.5, p, n)))
    return G.gamma_star_one_mode(p), rows


def zero_curves(gammas, p: Physical = Physical(), n_modes: int = PLANT_MODES, n_pairs: int = 2) -> dict:
    """Zeros of u -> y_G on a Gamma grid, the ``n_pairs`` lowest (by |imag|, upper half plane
    first) as arrays ``real``/``imag`` of shape (len(gammas), n_pairs); also the one-mode
    zero and the input gains (N-mode ``c A b``, one-mode ``zeta1 + Gamma zeta5``)."""
    gammas = np.asarray(gammas, dtype=float)
    om = one_mode(p)
    re = np.full((gammas.size, n_pairs), np.nan)
    im = np.full_like(re, np.nan)
    re1 = np.full(gammas.size, np.nan)
    im1 = np.full_like(re1, np.nan)
    for i, g in enumerate(gammas):
        z = G.zeros(g, p, n_modes)
        z = z[z.imag >= -1e-9 * (1 + abs(z))]   # one of each pair, and the real zeros
        z = z[np.argsort(np.abs(z.imag) + 1e-6 * np.abs(z.real))]
        k = min(n_pairs, z.size)
        re[i, :k], im[i, :k] = z.real[:k], np.abs(z.imag[:k])
        z1 = G.zeros(g, p, 1)
        if z1.size:
            j = int(np.argmax(z1.real))
            re1[i], im1[i] = z1.real[j], abs(z1.imag[j])
    return {"gamma": gammas, "real": re, "imag": im, "real_1": re1, "imag_1": im1,
            "K_u": np.array([G.input_gain(g, p, n_modes) for g in gammas]),
            "K_u_1": np.array([om.K_u(g) for g in gammas])}


def gamma_figure(path: Path, gammas=None, p: Physical = Physical(), n_modes: int = PLANT_MODES) -> Path:
    """Real part and frequency of the lowest zeros of u -> y_G, and 1/K_u, against Gamma."""
    if gammas is None:
        gammas = np.linspace(0.0, 0.95, 381)
    c = zero_curves(gammas, p, n_modes)
    gs1 = G.gamma_star_one_mode(p)
    gsn = G.gamma_star(p, n_modes)
    g = c["gamma"]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8.5), sharex=True, constrained_layout=True)
    styles = ("C0", "C2")
    past = g >= gs1   # the one-mode pair leaves through infinity at its Gamma*: nothing to draw after it
    c["real_1"][past], c["imag_1"][past], c["K_u_1"][past] = np.nan, np.nan, np.nan
    for i, ax in enumerate(axes):
        ax.axvspan(*PAPER_RANGE, color="0.9", zorder=0, lw=0, label=f"paper's range {PAPER_RANGE}" if i == 2 else None)
        ax.axvline(gsn, color="C3", ls="--", lw=1, label=f"Gamma* = {gsn:.4f} ({n_modes} modes)" if i == 2 else None)
        ax.axvline(gs1, color="C1", ls=":", lw=1.2, label=f"Gamma* = {gs1:.4f} (one mode)" if i == 2 else None)
        ax.grid(alpha=0.3)
    ax = axes[0]
    for k in range(c["real"].shape[1]):
        ax.plot(g, c["real"][:, k], styles[k % 2], lw=1.3, label=f"{n_modes}-mode, zero pair {k + 1}")
    ax.plot(g, c["real_1"], "C1", lw=1.3, label="one-mode model")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylabel("real part of zero [1/s]")
    ax.legend(fontsize=8, loc="lower left")
    fig.suptitle(r"zeros of $u \to y_G = \theta + \Gamma\alpha$ (linearised plant, no Coulomb friction) "
                 "and the input gain", fontsize=10)
    ax = axes[1]
    for k in range(c["imag"].shape[1]):
        ax.plot(g, c["imag"][:, k], styles[k % 2], lw=1.3, label=f"{n_modes}-mode, zero pair {k + 1}")
    finite1 = np.isfinite(c["imag_1"])
    ax.plot(g[finite1], c["imag_1"][finite1], "C1", lw=1.3, label="one-mode model")
    ax.set_ylabel("|imag| of zero [rad/s]")
    ax.set_ylim(0, 200)
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[2]
    with np.errstate(divide="ignore"):
        inv, inv1 = 1.0 / c["K_u"], 1.0 / c["K_u_1"]
    inv[c["K_u"] <= 0], inv1[c["K_u_1"] <= 0] = np.nan, np.nan
    ax.plot(g, inv, "C0", lw=1.3, label=f"{n_modes}-mode (c A b)")
    ax.plot(g, inv1, "C1", lw=1.3, label=r"one-mode ($\zeta_1 + \Gamma\zeta_5$)")
    ax.set_ylim(0, 0.4)
    ax.set_ylabel(r"1/K_u [V s$^2$/rad]")
    ax.set_xlabel(r"$\Gamma$ [1]")
    ax.legend(fontsize=8, loc="upper left")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------
# closed-loop runs
# ---------------------------------------------------------------------------

@dataclass
class RunMetrics:
    label: str
    status: str
    error: str | None
    t_end: float                          # last time simulated [s]
    wall: float
    tracking_rms: float = math.nan        # RMS ttarc.e_r [rad]
    tip_free_rms: float = math.nan        # RMS y - y_d outside contact (and RELEASE s after) [rad]
    residual_vibration: float = math.nan  # RMS alpha 0.1-1.0 s after free moves [rad]
    max_u: float = math.nan               # max |ttarc.u| [V]
    max_alpha: float = math.nan           # max |alpha| [rad]
    contacts: list = field(default_factory=list)   # per window: dict, see _contacts


_CACHE: dict = {}


def _tip_free_rms(data: np.ndarray) -> float:
    t = col(data, "time")
    free = col(data, "plant.f_e") <= 0
    for t0, t1 in contact_windows(data):
        free &= ~((t >= t0) & (t <= t1 + RELEASE))
    e = col(data, "plant.y")[free] - col(data, "traj.y_d")[free]
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def _contacts(data: np.ndarray, K_d: float, gamma: float, p: Physical) -> list[dict]:
    t = col(data, "time")
    out = []
    for m in contact_metrics(data, K_d=K_d, gamma=gamma, p=p, n_modes=PLANT_MODES):
        k = max(int(np.searchsorted(t, m.steady[1])) - 1, 0)   # the last sample of the steady part
        out.append({"window": m.window, "K_e": m.K_e, "y_e": m.y_e, "f": m.steady_force,
                    "analytic": m.analytic_force, "error_pct": m.error_pct,
                    "K_e_hat": float(col(data, "obs.K_e_hat")[k]), "y_e_hat": float(col(data, "obs.y_e_hat")[k]),
                    "contact_flag": float(col(data, "obs.contact")[k])})
    return out


def _run(scenario: str, param: dict | None = None, ideal: bool = False, label: str = "",
         K_d: float | None = None, p_plant: Physical = Physical(), quiet: bool = True) -> RunMetrics:
    """One closed-loop run, reduced to its metrics (cached by scenario, overrides and variant)."""
    from orchestrator.api import ScenarioError, load_scenario, run_scenario

    from .variants import with_ideal_force

    param = dict(param or {})
    key = (scenario, tuple(sorted(param.items())), ideal)
    if key in _CACHE:
        m = _CACHE[key]
        return RunMetrics(**{**m.__dict__, "label": label or m.label})
    path = SCENARIOS / f"{scenario}.toml"
    sc = load_scenario(path)
    if ideal:
        sc = with_ideal_force(sc)
    t0 = time.perf_counter()
    try:
        r = run_scenario(sc, param=param, quiet=quiet)
    except ScenarioError as exc:   # e.g. a parameter an FMU refuses at set-up
        m = RunMetrics(label, "refused", str(exc).strip().splitlines()[-1], 0.0, time.perf_counter() - t0)
        _CACHE[key] = m
        return m
    wall = time.perf_counter() - t0
    data = r.data
    t_end = float(data["time"][-1]) if data.size else 0.0
    m = RunMetrics(label, r.status, r.error, t_end, wall)
    if data.size > 10:
        fm = free_motion_metrics(data)
        m.tracking_rms, m.residual_vibration = fm.tracking_rms, fm.residual_vibration
        m.tip_free_rms = _tip_free_rms(data)
        m.max_u = float(np.max(np.abs(col(data, "ttarc.u"))))
        m.max_alpha = float(np.max(np.abs(col(data, "plant.alpha"))))
        if K_d is not None and r.status == "ok":
            gamma = float(param.get("ttarc.Gamma", r.meta["components"]["ttarc"]["parameters"].get("Gamma", 0.5)))
            m.contacts = _contacts(data, K_d, gamma, p_plant)
    _CACHE[key] = m
    if not quiet:
        print(f"  {scenario} {label}: {m.status} to t = {m.t_end:.3f} s ({wall:.1f} s wall)", flush=True)
    return m


def _f(x: float, fmt: str = ".3e") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _force_cells(m: RunMetrics, n: int = 2) -> list[str]:
    cells = [f"{c['f']:.4f} ({c['error_pct']:+.2f} %)" for c in m.contacts[:n]]
    return cells + ["-"] * (n - len(cells))


# ---------------------------------------------------------------------------
# item 5: the Gamma study
# ---------------------------------------------------------------------------

K_D = {"paper_soft": 5.0, "paper_stiff": 2.0}


def gamma_loop_rows(gammas=LOOP_GAMMAS, quiet: bool = True) -> list[tuple[float, RunMetrics]]:
    return [(g, _run("paper_soft", {"ttarc.Gamma": g}, label=f"Gamma={g:g}", K_d=K_D["paper_soft"], quiet=quiet))
            for g in gammas]


def _gamma_markdown(gs1: float, rows: list[GammaRow], loop, png: Path) -> list[str]:
    p = Physical()
    lines = ["# The Gamma study", "",
             "Plant: the nominal physical parameters (components/params.py), linearised about rest "
             "without Coulomb friction (orchestrator/analysis/gamma.py).", "",
             "## Gamma* of the linearised N-mode plant", "",
             f"One-mode closed form l/(a1 phi_1e) = **{gs1:.4f}** (the bound TTARC enforces, from its "
             "one-mode control model).", "",
             "| N modes | Gamma* (N-mode) | Gamma* - one-mode | |imag| of the crossing zero pair [rad/s] | "
             "K_u at Gamma = 0.5 [rad/(s2 V)] |",
             "|---|---|---|---|---|"]
    for r in rows:
        w = f"{r.omega_cross:.1f}" if math.isfinite(r.omega_cross) else "through infinity (K_u = 0)"
        lines.append(f"| {r.n_modes} | {r.gamma_star:.4f} | {r.gamma_star - gs1:+.4f} | {w} | "
                     f"{r.K_u_05:.2f} |")
    om = one_mode(p)
    lines += ["", f"One-mode K_u at Gamma = 0.5: {om.K_u(0.5):.2f} rad/(s2 V) "
              f"(zeta1 + Gamma zeta5 = {om.zeta[1]:.2f} {om.zeta[5]:+.2f} Gamma, zero at Gamma = {gs1:.4f}).", "",
              f"Figure: `{png.name}` (real part and frequency of the two lowest zero pairs of u -> y_G for the "
              f"{PLANT_MODES}-mode plant and of the one-mode model's pair; 1/K_u; Gamma* marked, the paper's "
              f"range {PAPER_RANGE} shaded).", "",
              "## Closed loop: paper_soft at several Gamma", "",
              "EKF force estimate in the loop (the scenario as it is), 3-mode plant, 1 ms step, 14 s. "
              "Tracking: RMS of ttarc.e_r = y_G - y_r over the run; tip: RMS of y - y_d outside the contact "
              f"windows (and {RELEASE} s after each); residual vibration: RMS alpha 0.1-1.0 s after each move "
              "that ends clear of a contact window (metrics.free_motion_metrics); force: steady f_e [N] "
              "(error vs the analytic steady force for that Gamma).", "",
              "| Gamma | status | RMS e_r [rad] | RMS tip y-y_d free [rad] | residual vib. [rad] | max abs alpha [rad] | "
              "max abs u [V] | f_e 5.5-7.4 s [N] | f_e 9.4-11.4 s [N] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for g, m in loop:
        st = m.status if m.status == "ok" else f"**{m.status}** at t = {m.t_end:.3f} s"
        lines.append(f"| {g:g} | {st} | {_f(m.tracking_rms)} | {_f(m.tip_free_rms)} | {_f(m.residual_vibration)} | "
                     f"{_f(m.max_alpha)} | {_f(m.max_u, '.2f')} | " + " | ".join(_force_cells(m)) + " |")
    notes = [f"- Gamma = {g:g}: {m.error}" for g, m in loop if m.status != "ok" and m.error]
    if notes:
        lines += ["", *notes]
    return lines


def _verdict(gs1: float, rows: list[GammaRow], loop) -> list[str]:
    gsn = {r.n_modes: r.gamma_star for r in rows}[PLANT_MODES]
    by = {g: m for g, m in loop}
    ok = [g for g, m in loop if m.status == "ok" and math.isfinite(m.residual_vibration)]
    inside = [g for g in ok if PAPER_RANGE[0] <= g <= PAPER_RANGE[1]]
    txt = []
    if ok:
        best_rv = min(ok, key=lambda g: by[g].residual_vibration)
        best_tr = min(ok, key=lambda g: by[g].tracking_rms)
        best_tip = min(ok, key=lambda g: by[g].tip_free_rms)
        txt.append(f"Among the stable runs, residual vibration is smallest at Gamma = {best_rv:g} "
                   f"({by[best_rv].residual_vibration:.2e} rad against {by[ok[0]].residual_vibration:.2e} rad "
                   f"at Gamma = {ok[0]:g}), the y_G tracking error at Gamma = {best_tr:g} and the tip error in "
                   f"free motion at Gamma = {best_tip:g}.")
    if inside:
        txt.append("Inside the paper's range: " + "; ".join(
            f"Gamma = {g:g}: residual {by[g].residual_vibration:.2e} rad, tip {by[g].tip_free_rms:.2e} rad, "
            f"max abs u {by[g].max_u:.2f} V" for g in inside) + ".")
    near = [g for g, _ in loop if gsn - 0.02 < g < gs1]
    for g in near:
        m = by[g]
        side = "below" if g < gsn else "above"
        txt.append(f"At Gamma = {g:g} ({side} the {PLANT_MODES}-mode Gamma* {gsn:.4f}) the run is "
                   f"{m.status}" + (f" (stopped at t = {m.t_end:.3f} s)" if m.status != "ok" else "") +
                   f", max abs alpha {m.max_alpha:.3g} rad, max abs u {m.max_u:.3g} V.")
    return txt


def gamma_study(out_dir: Path, quiet: bool = True, gammas=LOOP_GAMMAS) -> str:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gs1, rows = gamma_table()
    png = gamma_figure(out_dir / "gamma.png")
    loop = gamma_loop_rows(gammas, quiet=quiet)
    lines = _gamma_markdown(gs1, rows, loop, png)
    lines += ["", "## What the numbers say about Gamma in [0.3, 0.7]", "", " ".join(_verdict(gs1, rows, loop)),
              "", PARAGRAPH_GAMMA.format(gs1=gs1, gsn={r.n_modes: r.gamma_star for r in rows}[PLANT_MODES])]
    text = "\n".join(lines) + "\n"
    (out_dir / "gamma_study.md").write_text(text)
    return text


# The interpretation, written against the numbers of the run recorded in the
# final report of issue 6; the sentences above it are generated from the run.
PARAGRAPH_GAMMA = (
    "Reading: the linear analysis puts the limit of the output redefinition at Gamma* = {gsn:.4f} for the "
    "3-mode plant (and about 0.72 for any N >= 2), well below the one-mode closed form {gs1:.4f} that the "
    "controller design (and TTARC's own parameter check) rests on: the second zero pair of u -> y_G, "
    "near the second mode, is the one that crosses, which a one-mode model cannot show. The paper's upper end "
    "0.7 is therefore only about 3 % below the true limit, and its range [0.3, 0.7] is the part of [0, Gamma*) "
    "where y_G is minimum phase with some margin, the input gain is still at least a quarter of its Gamma = 0 value, "
    "and the closed loop keeps the residual vibration low. Beyond about 0.7 the lightly damped crossing zero pair "
    "(real part above -0.6 1/s at 0.7) becomes what the controller's zero dynamics ring with, so nothing is "
    "gained by going closer to Gamma*; see the table for what our loop does just below and past it."
)


# ---------------------------------------------------------------------------
# item 6: ablations
# ---------------------------------------------------------------------------

def ablations(out_dir: Path, quiet: bool = True) -> str:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    p_off = Physical(m_p=OFF_NOMINAL["plant.m_p"], EI=OFF_NOMINAL["plant.EI"])
    gs_off = G.gamma_star(p_off, PLANT_MODES)
    fm = "free_motion"
    runs = {
        "fast on": _run(fm, {"ttarc.fast_on": 1}, label="fast on", quiet=quiet),
        "fast off": _run(fm, {"ttarc.fast_on": 0}, label="fast off", quiet=quiet),
        "adapt off nominal": _run(fm, {"ttarc.adapt_on": 0}, label="adapt off, nominal plant", quiet=quiet),
        "adapt on off-nominal": _run(fm, {**OFF_NOMINAL, "ttarc.adapt_on": 1}, label="adapt on, off-nominal",
                                     quiet=quiet),
        "adapt off off-nominal": _run(fm, {**OFF_NOMINAL, "ttarc.adapt_on": 0}, label="adapt off, off-nominal",
                                      quiet=quiet),
    }
    est = []
    for sc in ("paper_soft", "paper_stiff"):
        for name, par, ideal in (("EKF + snapshot (env_estimator=0)", {"obs.env_estimator": 0}, False),
                                 ("EKF + RLSE (env_estimator=1)", {"obs.env_estimator": 1}, False),
                                 ("ideal force sensing", {}, True)):
            par = {"ttarc.Gamma": 0.5, **par} if not ideal else {"ttarc.Gamma": 0.5}
            est.append((sc, name, ideal, _run(sc, par, ideal=ideal, label=name, K_d=K_D[sc], quiet=quiet)))
    L = ["# Ablations", "",
         "Gamma = 0.5 throughout, 3-mode plant, 1 ms step, 14 s runs. Definitions as in gamma_study.md.", "",
         "## Fast control and adaptation (free_motion.toml, no environment)", "",
         f"Off-nominal plant: plant.m_p = {OFF_NOMINAL['plant.m_p']} kg and plant.EI = {OFF_NOMINAL['plant.EI']:.4f} "
         "N m2 (the controller's and the observer's nominal EI 0.1036 is 20 % low, their m_p = 0). "
         f"Its linearised {PLANT_MODES}-mode Gamma* is {gs_off:.4f}.", "",
         "| variant | plant | status | RMS e_r [rad] | RMS tip y-y_d [rad] | residual vib. [rad] | max abs alpha [rad] | "
         "max abs u [V] |",
         "|---|---|---|---|---|---|---|---|"]
    for key, m in runs.items():
        plant = "off-nominal" if "off-nominal" in key else "nominal"
        var = {"fast on": "fast on, adapt on (baseline)", "fast off": "fast off (ttarc.fast_on=0)",
               "adapt off nominal": "adapt off (ttarc.adapt_on=0)",
               "adapt on off-nominal": "adapt on", "adapt off off-nominal": "adapt off (ttarc.adapt_on=0)"}[key]
        st = m.status if m.status == "ok" else f"**{m.status}** at t = {m.t_end:.3f} s"
        L.append(f"| {var} | {plant} | {st} | {_f(m.tracking_rms)} | {_f(m.tip_free_rms)} | "
                 f"{_f(m.residual_vibration)} | {_f(m.max_alpha)} | {_f(m.max_u, '.2f')} |")
    L += ["", "## Environment estimation and force sensing (paper scenarios)", "",
          "Steady f_e [N] (error vs the analytic steady force, DESIGN.md section 11); the environment "
          "estimates are read at the last sample of each steady window.", "",
          "| scenario | force in the loop / estimator | status | window [s] | steady f_e [N] | analytic [N] | error | "
          "K_e_hat [N/m] (true) | K_e_hat error | y_e_hat error [deg] |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for sc, name, ideal, m in est:
        if m.status != "ok" or not m.contacts:
            L.append(f"| {sc} | {name} | **{m.status}** at t = {m.t_end:.3f} s | - | - | - | - | - | - | - |")
            continue
        for c in m.contacts:
            ke = f"{c['K_e_hat']:.3f} ({c['K_e']:g})"
            ke_err = f"{100 * (c['K_e_hat'] - c['K_e']) / c['K_e']:+.1f} %"
            ye_err = f"{(c['y_e_hat'] - c['y_e']) * DEG:+.3f}"
            if ideal:  # the observer runs, unread: its estimates are shown for completeness only
                ke, ke_err, ye_err = f"({ke})", f"({ke_err})", f"({ye_err})"
            L.append(f"| {sc} | {name} | {m.status} | {c['window'][0]:.3f}-{c['window'][1]:.3f} | {c['f']:.4f} | "
                     f"{c['analytic']:.4f} | {c['error_pct']:+.2f} % | {ke} | {ke_err} | {ye_err} |")
    L += ["", NOTE_ESTIMATORS]
    text = "\n".join(L) + "\n"
    (out_dir / "ablations.md").write_text(text)
    return text


NOTE_ESTIMATORS = (
    "Note: in this scheme the environment estimator (K_e_hat, y_e_hat) is an output of the observer "
    "only; nothing in the loop reads it (the controllers take f_e_hat, which the EKF computes before and "
    "independently of the estimator). Snapshot and RLSE runs are therefore the same closed loop and give the "
    "same contact force; only ideal force sensing (the true f_e wired into Impedance and TTARC, "
    "variants.with_ideal_force) changes the force error. With ideal sensing the observer still runs, unread; "
    "its estimates are shown in parentheses."
)


def main(out_dir: Path | None = None, quiet: bool = True) -> int:
    out_dir = Path(out_dir) if out_dir is not None else ROOT / "results" / "study"
    t0 = time.perf_counter()
    text_g = gamma_study(out_dir, quiet=quiet)
    print(text_g)
    text_a = ablations(out_dir, quiet=quiet)
    print(text_a)
    print(f"study: wrote {out_dir / 'gamma_study.md'}, {out_dir / 'gamma.png'}, {out_dir / 'ablations.md'} "
          f"in {time.perf_counter() - t0:.0f} s")
    return 0   # a run that fails or goes unstable is a result of the study, not an error


if __name__ == "__main__":
    import sys

    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else None, quiet=False))
