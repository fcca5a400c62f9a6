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
simulation; the closed-loop parts run 26 scenarios of 14 s each (one is refused
at set-up), about 2 minutes.  Runs
write no files; each result is kept in memory only while its metrics are taken
(``_run`` caches the metrics, so the Gamma = 0.5 EKF run serves both studies).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import itertools

import matplotlib.pyplot as plt
import numpy as np

from components.onemode import one_mode
from components.params import Physical
from components.ttarc.model import Gains

from . import gamma as G
from .metrics import col, contact_metrics
from .summary import RELEASE, paper_summary, saturated

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
DEG = 180.0 / math.pi
NOMINAL = Physical()

PAPER_RANGE = (0.3, 0.7)
N_MODES = (1, 2, 3, 4, 5)
PLANT_MODES = 3                       # the scenarios' plant.n_modes


@dataclass(frozen=True)
class Variant:
    """What a closed-loop run switches off in TTARC, beyond its Gamma."""

    fast_on: bool = True
    adapt_on: bool = True

    @property
    def plain(self) -> bool:
        return self.fast_on and self.adapt_on

    def overrides(self) -> dict:
        return {f"ttarc.{name}": 0 for name in ("fast_on", "adapt_on") if not getattr(self, name)}

    def label(self, gamma: float) -> str:
        return f"{gamma:g}" + "".join(f" ({k.removeprefix('ttarc.')}={v})" for k, v in self.overrides().items())


PLAIN = Variant()
FAST_OFF = Variant(fast_on=False)
ADAPT_OFF = Variant(adapt_on=False)
# Closed-loop Gammas: 0 (no redefinition), the paper's range, just below the
# 3-mode plant's Gamma* (0.7228) and just below the one-mode Gamma* (0.879) that
# TTARC accepts; 0.9 is past it (TTARC refuses it at set-up).
LOOP_GAMMAS = (0.0, 0.3, 0.5, 0.7, 0.715, 0.87, 0.9)
# ... and Gamma = 0 without the fast loop, the rigid-hub controller (the fast loop
# at Gamma = 0, where the zero dynamics are slowest, is the case to compare with)
LOOP_EXTRA = ((0.0, FAST_OFF), (0.0, ADAPT_OFF))
# sensitivity to the reference: free_motion at the paper's a_max and a faster one (a different
# acceleration time t_a = v_max/a_max, see the reading on Gamma = 0)
REF_A_MAX_DEG = (240.0, 300.0)
SENS_RUNS = ((0.0, FAST_OFF), (0.3, PLAIN), (0.5, PLAIN), (0.7, PLAIN))
UNSTABLE_SAT = 0.2   # u saturated this fraction of the run or more: a saturated limit cycle, not control

# off-nominal plant of the adaptation ablation: a 20 g payload and a link 25 %
# stiffer than the controller's nominal EI (which is then 20 % low)
OFF_NOMINAL = {"plant.m_p": 0.02, "plant.EI": NOMINAL.EI / 0.8}


# ---------------------------------------------------------------------------
# cheap parts: linear analysis and the figure
# ---------------------------------------------------------------------------

@dataclass
class GammaRow:
    n_modes: int
    gamma_star: float           # first Gamma with a zero of u -> y_G in the right half plane
    omega_cross: float          # |imag| of the zero pair that crosses [rad/s] (inf: through infinity)
    K_u_05: float               # N-mode input gain c A b at Gamma = 0.5 [rad/(s2 V)]


def gamma_table(p: Physical = NOMINAL, n_modes=N_MODES) -> tuple[float, list[GammaRow]]:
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


def zero_curves(gammas, p: Physical = NOMINAL, n_modes: int = PLANT_MODES, n_pairs: int = 2) -> dict:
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


def gamma_figure(path: Path, gammas=None, p: Physical = NOMINAL, n_modes: int = PLANT_MODES) -> Path:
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
    max_alpha: float = math.nan           # max |alpha| outside contact (and RELEASE s after) [rad]
    sat_frac: float = math.nan            # fraction of steps with |u| at u_max
    t_first_sat: float | None = None      # first time |u| reached u_max [s]
    contacts: list = field(default_factory=list)   # per window: dict, see _contacts


_CACHE: dict = {}
_SCENARIOS: dict = {}
_START_TYPES = {"Real": float, "Integer": int, "Boolean": bool}


def _scenario(name: str):
    from orchestrator.api import load_scenario

    if name not in _SCENARIOS:
        _SCENARIOS[name] = load_scenario(SCENARIOS / f"{name}.toml")
    return _SCENARIOS[name]


def scenario_value(sc, key: str):
    """``comp.var`` of a run of scenario ``sc`` without overrides: the scenario's value, else the
    start value in the component's FMU (its block's default)."""
    from orchestrator.interface import read_fmu

    comp, var = key.split(".", 1)
    c = sc.components[comp]
    if var in c.parameters:
        return c.parameters[var].value
    v = read_fmu(c.fmu).vars[var]
    return _START_TYPES.get(v.type, str)(v.start)


def _unchanged(sc, key: str, value) -> bool:
    """Whether overriding ``key`` with ``value`` leaves a run of ``sc`` as it is.  An FMU's start
    value is only as precise as its modelDescription writes it (pythonfmu: 16 significant
    digits), so a float is compared at that precision where the FMU's start decides."""
    comp, var = key.split(".", 1)
    was = scenario_value(sc, key)
    if var in sc.components[comp].parameters or not isinstance(was, float):
        return was == value
    return float(f"{float(value):.16g}") == was


def trajectory(sc, param: dict | None = None):
    """The scenario's reference (components.traj) as a model, with the run's overrides."""
    from components.trajectory.model import TrajectoryDefaults, TrajectoryModel

    param = param or {}
    names = [f.name for f in dataclasses.fields(TrajectoryDefaults)]
    return TrajectoryModel(**{n: param.get(f"traj.{n}", scenario_value(sc, f"traj.{n}")) for n in names})


def _contacts(data: np.ndarray, K_d: float, gamma: float, p: Physical) -> list[dict]:
    t = col(data, "time")
    out = []
    for m in contact_metrics(data, K_d=K_d, gamma=gamma, p=p, n_modes=PLANT_MODES):
        k = max(int(np.searchsorted(t, m.steady[1])) - 1, 0)   # the last sample of the steady part
        out.append({"window": m.window, "K_e": m.K_e, "y_e": m.y_e, "f": m.steady_force,
                    "analytic": m.analytic_force, "error_pct": m.error_pct,
                    "K_e_hat": float(col(data, "obs.K_e_hat")[k]), "y_e_hat": float(col(data, "obs.y_e_hat")[k]),
                    "contact_flag": float(col(data, "obs.contact")[k]),
                    # the wall appears under the moving arm: how far past it the tip already is
                    "penetration_0": float(m.y_e - col(data, "plant.y")[int(np.searchsorted(t, m.window[0]))])})
    return out


_NATIVE = [False]  # main(native=...) for every run of the study


def _run(scenario: str, param: dict | None = None, ideal: bool = False, label: str = "",
         contacts: bool = False, p_plant: Physical = NOMINAL, quiet: bool = True) -> RunMetrics:
    """One closed-loop run, reduced to its metrics (cached by scenario, overrides and variant);
    ``contacts``: also the steady contact metrics, against the scenario's impedance K_d."""
    from orchestrator.api import ScenarioError, run_scenario
    from orchestrator.native import native_fmus

    from .variants import with_ideal_force

    param = dict(param or {})
    sc = _scenario(scenario)
    # overrides equal to what the run has without them do not change it: one cache entry for both
    key = (scenario, tuple(sorted((k, v) for k, v in param.items() if not _unchanged(sc, k, v))), ideal,
           contacts, _NATIVE[0])
    if key in _CACHE:
        m = _CACHE[key]
        return RunMetrics(**{**m.__dict__, "label": label or m.label})
    if ideal:
        sc = with_ideal_force(sc)
    t0 = time.perf_counter()
    try:
        r = run_scenario(sc, param=param, quiet=quiet, fmu=native_fmus(sc) if _NATIVE[0] else None)
    except ScenarioError as exc:   # e.g. a parameter an FMU refuses at set-up
        m = RunMetrics(label, "refused", str(exc).strip().splitlines()[-1], 0.0, time.perf_counter() - t0)
        _CACHE[key] = m
        return m
    wall = time.perf_counter() - t0
    data = r.data
    t_end = float(data["time"][-1]) if data.size else 0.0
    m = RunMetrics(label, r.status, r.error, t_end, wall)
    if data.size > 10:
        s = paper_summary(r, n_windows=0)   # the per-run metrics a sweep tabulates
        m.tracking_rms, m.residual_vibration, m.tip_free_rms = s["tracking_rms"], s["residual_vibration"], s["tip_free_rms"]
        m.max_u, m.sat_frac, m.max_alpha = s["max_u"], s["sat_frac"], s["max_alpha_free"]
        sat = saturated(r)
        m.t_first_sat = float(data["time"][np.argmax(sat)]) if sat.any() else None
        if contacts and r.status == "ok":
            K_d = float(param.get("imp.K_d", scenario_value(sc, "imp.K_d")))
            gamma = float(param.get("ttarc.Gamma", scenario_value(sc, "ttarc.Gamma")))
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


def _unstable(m: RunMetrics) -> bool:
    return m.status != "ok" or (math.isfinite(m.sat_frac) and m.sat_frac >= UNSTABLE_SAT)


def _result(m: RunMetrics) -> str:
    """Status column: the simulation's status and, for a run that completes, whether it is control."""
    if m.status == "failed" and m.t_end == 0.0:
        return "**refused** at set-up"
    if m.status != "ok":
        return f"**{m.status}** at t = {m.t_end:.3f} s"
    if _unstable(m):
        return f"**unstable**: u at its limit {100 * m.sat_frac:.0f} % of the run from t = {m.t_first_sat:.3f} s"
    if m.t_first_sat is not None:
        return f"stable (u at its limit {100 * m.sat_frac:.1f} %, first at t = {m.t_first_sat:.3f} s)"
    return "stable"


# ---------------------------------------------------------------------------
# item 5: the Gamma study
# ---------------------------------------------------------------------------

@dataclass
class LoopRun:
    """A closed-loop run at one Gamma: ``label`` is what the tables show."""

    gamma: float
    variant: Variant
    m: RunMetrics

    @property
    def label(self) -> str:
        return self.variant.label(self.gamma)


def find(runs: list, gamma: float, variant: Variant = PLAIN):
    """The run of ``runs`` (LoopRun or SensitivityRun) at ``gamma`` and ``variant``, or None."""
    return next((r for r in runs if r.gamma == gamma and r.variant == variant), None)


def gamma_loop_rows(gammas=LOOP_GAMMAS, extra=LOOP_EXTRA, quiet: bool = True) -> list[LoopRun]:
    runs = [(g, PLAIN) for g in gammas] + list(extra)
    runs.sort(key=lambda r: (r[0], not r[1].plain))
    out = []
    for g, variant in runs:
        param = {"ttarc.Gamma": g, **variant.overrides()}
        out.append(LoopRun(g, variant, _run("paper_soft", param, label=f"Gamma={variant.label(g)}", contacts=True,
                                            quiet=quiet)))
    return out


def _gamma_markdown(gs1: float, rows: list[GammaRow], loop: list[LoopRun], png: Path) -> list[str]:
    p = NOMINAL
    lines = ["# The Gamma study", "",
             ("Plant: the nominal physical parameters (components/params.py), linearised about rest "
             "without Coulomb friction (orchestrator/analysis/gamma.py)."), "",
             "## Gamma* of the linearised N-mode plant", "",
             (f"One-mode closed form l/(a1 phi_1e) = **{gs1:.4f}** (the bound TTARC enforces, from its "
             "one-mode control model)."), "",
             ("| N modes | Gamma* (N-mode) | Gamma* - one-mode | abs imag of the crossing zero pair [rad/s] | "
             "K_u at Gamma = 0.5 [rad/(s2 V)] |"),
             "|---|---|---|---|---|"]
    for r in rows:
        w = f"{r.omega_cross:.1f}" if math.isfinite(r.omega_cross) else "through infinity (K_u = 0)"
        lines.append(f"| {r.n_modes} | {r.gamma_star:.4f} | {r.gamma_star - gs1:+.4f} | {w} | {r.K_u_05:.2f} |")
    om = one_mode(p)
    lines += ["", (f"One-mode K_u at Gamma = 0.5: {om.K_u(0.5):.2f} rad/(s2 V) "
              f"(zeta1 + Gamma zeta5 = {om.zeta[1]:.2f} {om.zeta[5]:+.2f} Gamma, zero at Gamma = {gs1:.4f})."), "",
              (f"Figure: `{png.name}` (real part and frequency of the two lowest zero pairs of u -> y_G for the "
              f"{PLANT_MODES}-mode plant and of the one-mode model's pair; 1/K_u; Gamma* marked, the paper's "
              f"range {PAPER_RANGE} shaded)."), "",
              "## Closed loop: paper_soft at several Gamma", "",
              ("The scenario as it is (EKF force estimate in the loop, 3-mode plant, 1 ms step, 14 s), "
              "only ttarc.Gamma changed (and, in two rows, ttarc.fast_on or ttarc.adapt_on). "
              "RMS e_r: of ttarc.e_r = y_G - y_r over the run; tip: RMS of y - y_d in free motion (outside the "
              f"contact windows and {RELEASE} s after each, no contact force); residual vibration: RMS alpha "
              "0.1-1.0 s after each move that ends clear of a contact window (metrics.free_motion_metrics); "
              "max abs alpha: in free motion; u at limit: share of the steps with abs u = u_max (10 V) "
              f"(a run at the limit {100 * UNSTABLE_SAT:.0f} % of the time or more is called unstable: it "
              "completes, bounded by the saturation, but is a limit cycle, not control); force: steady f_e [N] "
              "(error vs the analytic steady force for that Gamma)."), "",
              ("| Gamma | result | RMS e_r [rad] | RMS tip y-y_d free [rad] | residual vib. [rad] | "
              "max abs alpha free [rad] | max abs u [V] | f_e 5.5-7.4 s [N] | f_e 9.4-11.4 s [N] |"),
              "|---|---|---|---|---|---|---|---|---|"]
    for r in loop:
        m = r.m
        lines.append(f"| {r.label} | {_result(m)} | {_f(m.tracking_rms)} | {_f(m.tip_free_rms)} | "
                     f"{_f(m.residual_vibration)} | {_f(m.max_alpha)} | {_f(m.max_u, '.2f')} | "
                     + " | ".join(_force_cells(m)) + " |")
    notes = [f"- Gamma = {r.label}: {r.m.error}" for r in loop if r.m.status != "ok" and r.m.error]
    if notes:
        lines += ["", *notes]
    return lines


def _reading(st: GammaStudy, p: Physical = NOMINAL) -> list[str]:
    """The paragraph (d), its numbers and its wording's yes/no taken from this run."""
    gs1, rows, loop, traj, c = st.gamma_star_one_mode, st.rows, st.loop, st.trajectory, st.range_curves
    gsn = {r.n_modes: r.gamma_star for r in rows}[PLANT_MODES]
    multi = [r.gamma_star for r in rows if r.n_modes >= 2]
    cross = {r.n_modes: r.omega_cross for r in rows}[PLANT_MODES]
    lo, hi = PAPER_RANGE
    k = int(np.argmax(c["real"][2]))                 # the pair that crosses later
    om = one_mode(p)
    out = [(f"**Linear analysis.** The linearised plant puts the limit at Gamma* = {gsn:.4f} for {PLANT_MODES} modes "
           f"({min(multi):.4f}-{max(multi):.4f} for N = 2..{max(r.n_modes for r in rows)}), not at the one-mode "
           f"{gs1:.4f}: the zero pair that crosses is the second one ({c['imag'][0, k]:.0f} rad/s at Gamma = 0, "
           f"{cross:.0f} rad/s at the crossing), which a one-mode model does not have. The paper's upper end {hi} "
           f"lies {100 * (gsn - hi) / gsn:.1f} % below Gamma*; there that pair's real part is {c['real'][2, k]:.2f} 1/s "
           f"(against {c['real'][0, k]:.2f} 1/s at Gamma = 0). Over [{lo}, {hi}] the {PLANT_MODES}-mode input gain "
           f"K_u falls from {c['K_u'][1]:.1f} to {c['K_u'][2]:.1f} rad/(s2 V) ({c['K_u'][0]:.1f} at Gamma = 0; "
           f"the one-mode model's from {om.K_u(lo):.1f} to {om.K_u(hi):.1f}).")]
    inside = [r for r in loop if lo <= r.gamma <= hi and r.variant.plain]
    txt = "**Closed loop.** "
    if inside and not any(_unstable(r.m) for r in inside):
        a, b = inside[0].m, inside[-1].m
        better = b.tip_free_rms < a.tip_free_rms and b.residual_vibration < a.residual_vibration
        txt += (f"Every Gamma of the paper's range gives a stable loop. From Gamma = {inside[0].label} to "
                f"{inside[-1].label} the free-motion tip error goes from {a.tip_free_rms:.2e} to {b.tip_free_rms:.2e} "
                f"rad and the residual vibration from {a.residual_vibration:.2e} to {b.residual_vibration:.2e} rad "
                f"({'both better towards the upper end' if better else 'not both better towards the upper end'}), "
                f"the steady force error from {a.contacts[0]['error_pct']:+.1f} to {b.contacts[0]['error_pct']:+.1f} % "
                f"(first contact), and the peak voltage from {a.max_u:.2f} to {b.max_u:.2f} V, as the falling K_u "
                "predicts. ")
    else:
        txt += "Not every Gamma of the paper's range gives a stable loop: " + ", ".join(
            f"{r.label}: {_result(r.m)}" for r in inside) + ". "
    g0, g0_off, g0_frozen = (getattr(find(loop, 0.0, v), "m", None) for v in (PLAIN, FAST_OFF, ADAPT_OFF))
    if g0 is not None:
        w1 = om.omega1
        if _unstable(g0):
            txt += (f"Without output redefinition (Gamma = 0) the fast loop destabilises the controller (u at its "
                    f"limit {100 * g0.sat_frac:.0f} % of the run, from t = {g0.t_first_sat:.2f} s)" +
                    (", with or without adaptation" if g0_frozen is not None and _unstable(g0_frozen) else "") + "; consistent with the two-time-scale design, whose fast subsystem (the zero dynamics, "
                    f"{w1:.1f} rad/s at Gamma = 0) is then no faster than the slow loop (k1 = {Gains().k1:g} 1/s)")
        else:
            txt += (f"At Gamma = 0 the loop is stable, with residual vibration {g0.residual_vibration:.2e} rad")
        if g0_off is not None:
            txt += (f"; with the fast loop off the same Gamma = 0 loop is "
                    f"{'unstable' if _unstable(g0_off) else 'stable'} (residual vibration "
                    f"{g0_off.residual_vibration:.2e} rad, tip {g0_off.tip_free_rms:.2e} rad)")
        txt += ". "
    for r in loop:
        if not r.variant.plain or not (hi < r.gamma < gs1):
            continue
        m = r.m
        where = f"just below the {PLANT_MODES}-mode Gamma*" if r.gamma < gsn else \
            f"past the {PLANT_MODES}-mode Gamma* but below the one-mode bound that TTARC checks"
        if _unstable(m):
            txt += (f"At Gamma = {r.label} ({where}) the loop is {_result(m).replace('**', '')}, "
                    f"abs alpha up to {m.max_alpha:.2f} rad in free motion. ")
        else:
            ref = getattr(find(loop, hi), "m", None)
            cmp = (f" (against {ref.residual_vibration:.2e} rad at {hi:g})" if ref is not None else "")
            txt += (f"At Gamma = {r.label} ({where}) the loop is still stable, residual vibration "
                    f"{m.residual_vibration:.2e} rad{cmp}. ")
    beyond = [r for r in loop if r.gamma >= gs1]
    for r in beyond:
        txt += f"Gamma = {r.label} is {_result(r.m).replace('**', '')} by TTARC (one-mode Gamma* {gs1:.4f}). "
    out.append(txt.strip())
    out.append(_conclusion(gs1, gsn, c, loop, inside, traj))
    return out


def _and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1] if items else ""


def _conclusion(gs1: float, gsn: float, c: dict, loop: list[LoopRun], inside: list, traj) -> str:
    lo, hi = PAPER_RANGE
    txt = ["**Reading.**"]
    if inside and not any(_unstable(r.m) for r in inside):
        a, b = inside[0].m, inside[-1].m
        better = [name for name, x, y in (("tip tracking", a.tip_free_rms, b.tip_free_rms),
                                          ("residual vibration", a.residual_vibration, b.residual_vibration),
                                          ("the steady force", abs(a.contacts[0]["error_pct"]),
                                           abs(b.contacts[0]["error_pct"]))) if y < x]
        txt.append(f"Within [{lo}, {hi}] the loop is stable, and " + (_and(better) or "nothing") +
                   f" get{'s' if len(better) == 1 else ''} better as Gamma grows (with the paper's reference; "
                   "see the sensitivity below), at the cost of a smaller input gain "
                   f"(peak voltage x{b.max_u / a.max_u:.1f} from {lo} to {hi}).")
    txt.append(f"{hi} is about as far as the output redefinition can go on the multi-mode link: its Gamma* "
               f"({gsn:.3f}) is {gs1 - gsn:.2f} below the one-mode bound {gs1:.3f} that the one-mode analysis (and "
               "TTARC's parameter check) gives.")
    plain = [r for r in loop if r.variant.plain]
    past = [r.m for r in plain if gsn < r.gamma < gs1]
    if past and all(_unstable(m) for m in past):
        txt.append("The one-mode bound is not a safe limit: a Gamma TTARC accepts is unstable on the "
                   f"{PLANT_MODES}-mode plant.")
    near = [(r.gamma, r.m) for r in plain if hi < r.gamma < gsn and not _unstable(r.m)]
    ref = getattr(find(loop, hi), "m", None)
    for g, m in near:
        if ref is not None:
            txt.append(f"Between {hi} and Gamma* (at {g:g}) the loop is no better than at {hi}: tip error "
                       f"{100 * (m.tip_free_rms / ref.tip_free_rms - 1):+.0f} %, residual vibration "
                       f"{100 * (m.residual_vibration / ref.residual_vibration - 1):+.0f} %, RMS e_r "
                       f"{100 * (m.tracking_rms / ref.tracking_rms - 1):+.0f} % against {hi}, with the crossing "
                       "zero pair nearly undamped there: the paper loses nothing by stopping at 0.7.")
            break
    g0, g0_off = (getattr(find(loop, 0.0, v), "m", None) for v in (PLAIN, FAST_OFF))
    if g0_off is not None and not _unstable(g0_off) and ref is not None:
        t_a = traj.profile.t_a
        w0 = float(np.min(c["imag"][0]))           # the slowest zero pair at Gamma = 0
        period = 2 * math.pi / w0
        txt.append((f"Gamma = 0 {'works only with the fast loop off' if g0 is not None and _unstable(g0) else 'works'}"
                    f"; then its tip error in free motion is x{g0_off.tip_free_rms / ref.tip_free_rms:.1f} "
                    f"that at {hi} ({g0_off.tip_free_rms:.2e} rad), its residual vibration "
                    f"{g0_off.residual_vibration:.2e} rad ") +
                   ("the lowest of all. That is the reference's doing: the paper's trajectory accelerates for "
                    f"t_a = v_max/a_max = {t_a:.4f} s, one period of the Gamma = 0 zero dynamics (2 pi/{w0:.2f} = "
                    f"{period:.4f} s), so the deflection excited at the start of each acceleration phase is cancelled "
                    "at its end -- an input shaping that holds at Gamma = 0 only (the zero pair moves with Gamma)."
                    if g0_off.residual_vibration < min(r.m.residual_vibration for r in inside) and
                    abs(t_a - period) < 0.02 * period else "."))
    if len(inside) > 1:
        measures = {"RMS e_r": lambda m: m.tracking_rms, "tip error": lambda m: m.tip_free_rms,
                    "residual vibration": lambda m: m.residual_vibration, "max abs alpha": lambda m: m.max_alpha,
                    "steady force error": lambda m: abs(m.contacts[0]["error_pct"])}
        worst = [k for k, f in measures.items() if f(inside[0].m) >= max(f(r.m) for r in inside)]
        rest = [k for k in measures if k not in worst]
        txt.append(f"The lower end {lo} is stable but the weakest Gamma of the range in " + (", ".join(worst) or "nothing")
                   + (f" (not in {', '.join(rest)})" if rest else "") + "; only its voltage is lower.")
    return " ".join(txt)


@dataclass
class SensitivityRun:
    """free_motion at one Gamma for each reference acceleration: ``by_a[a_max_deg]``."""

    gamma: float
    variant: Variant
    by_a: dict[float, RunMetrics]

    @property
    def label(self) -> str:
        return self.variant.label(self.gamma)


def reference_sensitivity(runs=SENS_RUNS, a_max_deg=REF_A_MAX_DEG, quiet: bool = True) -> list[SensitivityRun]:
    out = []
    for g, variant in runs:
        by_a = {}
        for a in a_max_deg:
            param = {"ttarc.Gamma": g, **variant.overrides(), "traj.a_max": math.radians(a)}
            by_a[a] = _run("free_motion", param, label=f"Gamma={variant.label(g)}, a_max={a:g}", quiet=quiet)
        out.append(SensitivityRun(g, variant, by_a))
    return out


def _sensitivity_markdown(sens: list[SensitivityRun], v_max: float) -> list[str]:
    """``v_max``: the peak speed of the scenario's moves [rad/s]."""
    heads = [f"a_max = {a:g} deg/s2 (t_a = {v_max / math.radians(a):.3f} s)" for a in sens[0].by_a]
    lines = ["## Sensitivity to the reference (free_motion.toml)", "",
             ("The same residual vibration and free-motion tip error with the paper's trajectory and with a faster "
             "acceleration (traj.a_max), v_max = 80 deg/s both."), "",
             "| Gamma | " + " | ".join(f"residual vib. [rad], {h} | RMS tip y-y_d [rad], {h}" for h in heads) + " |",
             "|---|" + "---|---|" * len(heads)]
    for r in sens:
        lines.append(f"| {r.label} | " + " | ".join(
            f"{_f(m.residual_vibration)} | {_f(m.tip_free_rms)}" if not _unstable(m) else f"{_result(m)} | -"
            for m in r.by_a.values()) + " |")
    return lines


def _sensitivity_reading(sens: list[SensitivityRun]) -> str:
    inside = [(r.label, r.by_a) for r in sens if PAPER_RANGE[0] <= r.gamma <= PAPER_RANGE[1] and r.variant.plain]
    if len(inside) < 2:
        return ""
    txt = []
    for a in sens[0].by_a:
        rv = [by_a[a].residual_vibration for _l, by_a in inside]
        tip = [by_a[a].tip_free_rms for _l, by_a in inside]
        mono_rv = all(x > y for x, y in itertools.pairwise(rv))
        mono_tip = all(x > y for x, y in itertools.pairwise(tip))
        txt.append(f"at a_max = {a:g} deg/s2 the residual vibration {'falls' if mono_rv else 'does not fall'} "
                   f"monotonically with Gamma over " + "/".join(label for label, _ in inside) + " ("
                   + ", ".join(f"{x:.2e}" for x in rv) + " rad) and the tip error "
                   + ("falls" if mono_tip else "does not fall") + " (" + ", ".join(f"{x:.2e}" for x in tip) + " rad)")
    flags_rv, flags_tip = [], []
    for a in sens[0].by_a:
        rv = [by_a[a].residual_vibration for _l, by_a in inside]
        tip = [by_a[a].tip_free_rms for _l, by_a in inside]
        flags_rv.append(all(x > y for x, y in itertools.pairwise(rv)))
        flags_tip.append(all(x > y for x, y in itertools.pairwise(tip)))
    end = "."
    if not all(flags_rv) and all(flags_tip):
        end = (". So the residual-vibration ranking within the range depends on the timing of the reference and "
               "is no argument for a large Gamma on its own; the tip-error ranking (what y_G is for) holds for both.")
    elif all(flags_rv) and all(flags_tip):
        end = ". Both rankings hold for both references."
    return "**Sensitivity to the reference.** " + "; ".join(txt).capitalize()[:1] + "; ".join(txt)[1:] + end


@dataclass
class GammaStudy:
    """What gamma_study.md reports, computed (render_gamma_study only formats it)."""

    gamma_star_one_mode: float
    rows: list[GammaRow]
    loop: list[LoopRun]
    sensitivity: list[SensitivityRun]
    figure: Path
    range_curves: dict             # zero_curves at Gamma = 0 and the ends of PAPER_RANGE
    trajectory: object             # the scenarios' reference (components.trajectory.model.TrajectoryModel)


def _check_plant_modes(*scenarios: str) -> None:
    """The linear analysis is of the plant the runs simulate: PLANT_MODES modes."""
    for name in scenarios:
        n = scenario_value(_scenario(name), "plant.n_modes")
        if n != PLANT_MODES:
            raise ValueError(f"{SCENARIOS / (name + '.toml')}: plant.n_modes = {n!r}, but the study's linear "
                             f"analysis is of the {PLANT_MODES}-mode plant (study.PLANT_MODES)")


def compute_gamma_study(out_dir: Path, quiet: bool = True, gammas=LOOP_GAMMAS) -> GammaStudy:
    _check_plant_modes("paper_soft", "free_motion")
    gs1, rows = gamma_table()
    png = gamma_figure(Path(out_dir) / "gamma.png")
    loop = gamma_loop_rows(gammas, quiet=quiet)
    sens = reference_sensitivity(quiet=quiet)
    return GammaStudy(gs1, rows, loop, sens, png, zero_curves([0.0, *PAPER_RANGE], NOMINAL, PLANT_MODES),
                      trajectory(_scenario("free_motion")))


def render_gamma_study(st: GammaStudy) -> str:
    lines = _gamma_markdown(st.gamma_star_one_mode, st.rows, st.loop, st.figure)
    lines += ["", *_sensitivity_markdown(st.sensitivity, st.trajectory.profile.v_peak)]
    lines += ["", "## What the numbers say about Gamma in [0.3, 0.7]", ""]
    for para in [*_reading(st), _sensitivity_reading(st.sensitivity)]:
        if para:
            lines += [para, ""]
    return "\n".join(lines)


def gamma_study(out_dir: Path, quiet: bool = True, gammas=LOOP_GAMMAS) -> str:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = render_gamma_study(compute_gamma_study(out_dir, quiet, gammas))
    (out_dir / "gamma_study.md").write_text(text)
    return text


# ---------------------------------------------------------------------------
# item 6: ablations
# ---------------------------------------------------------------------------

@dataclass
class ControlRun:
    """free_motion with fast control or adaptation off, on the nominal or the off-nominal plant."""

    variant: Variant
    off_nominal: bool
    m: RunMetrics


@dataclass
class EstimatorRun:
    """A paper scenario at Gamma = 0.5 with one force in the loop: the EKF's estimate with the
    environment estimator ``estimator`` (obs.env_estimator), or with ``ideal`` the true force."""

    scenario: str
    estimator: int
    ideal: bool
    m: RunMetrics

    @property
    def name(self) -> str:
        return force_name(self.estimator, self.ideal)


ESTIMATOR_NAMES = {0: "snapshot", 1: "RLSE"}


def force_name(estimator: int, ideal: bool) -> str:
    """How the tables name the force in the loop."""
    return "ideal force sensing" if ideal else f"EKF + {ESTIMATOR_NAMES[estimator]} (env_estimator={estimator})"
# the rows of the control table, in order, and how the table names them
CONTROL_ROWS = {(PLAIN, False): "fast on, adapt on (baseline)", (FAST_OFF, False): "fast off (ttarc.fast_on=0)",
                (ADAPT_OFF, False): "adapt off (ttarc.adapt_on=0)", (PLAIN, True): "adapt on",
                (ADAPT_OFF, True): "adapt off (ttarc.adapt_on=0)"}


@dataclass
class Ablations:
    """What ablations.md reports, computed (render_ablations only formats it)."""

    gamma_star_off_nominal: float  # linearised PLANT_MODES-mode Gamma* of the off-nominal plant
    control: list[ControlRun]
    estimators: list[EstimatorRun]

    def control_run(self, variant: Variant, off_nominal: bool) -> RunMetrics:
        return next(r.m for r in self.control if r.variant == variant and r.off_nominal == off_nominal)


def compute_ablations(quiet: bool = True) -> Ablations:
    _check_plant_modes("free_motion", "paper_soft", "paper_stiff")
    p_off = Physical(m_p=OFF_NOMINAL["plant.m_p"], EI=OFF_NOMINAL["plant.EI"])
    control = []
    for variant, off in CONTROL_ROWS:
        param = {**(OFF_NOMINAL if off else {}), **variant.overrides()}
        label = f"{CONTROL_ROWS[variant, off]}, {'off-nominal' if off else 'nominal'} plant"
        control.append(ControlRun(variant, off, _run("free_motion", param, label=label, quiet=quiet)))
    est = []
    for sc in ("paper_soft", "paper_stiff"):
        for estimator, ideal in ((0, False), (1, False), (0, True)):
            m = _run(sc, {"ttarc.Gamma": 0.5, "obs.env_estimator": estimator}, ideal=ideal,
                     label=force_name(estimator, ideal), contacts=True, quiet=quiet)
            est.append(EstimatorRun(sc, estimator, ideal, m))
    return Ablations(G.gamma_star(p_off, PLANT_MODES), control, est)


def render_ablations(ab: Ablations) -> str:
    L = ["# Ablations", "",
         "Gamma = 0.5 throughout, 3-mode plant, 1 ms step, 14 s runs. Definitions as in gamma_study.md.", "",
         "## Fast control and adaptation (free_motion.toml, no environment)", "",
         (f"Off-nominal plant: plant.m_p = {OFF_NOMINAL['plant.m_p']} kg and plant.EI = {OFF_NOMINAL['plant.EI']:.4f} "
         f"N m2 (the controller's and the observer's nominal EI {NOMINAL.EI:g} is 20 % low, their m_p = 0). "
         f"Its linearised {PLANT_MODES}-mode Gamma* is {ab.gamma_star_off_nominal:.4f}."), "",
         ("| variant | plant | result | RMS e_r [rad] | RMS tip y-y_d [rad] | residual vib. [rad] | max abs alpha [rad] | "
         "max abs u [V] |"),
         "|---|---|---|---|---|---|---|---|"]
    for r in ab.control:
        m = r.m
        L.append(f"| {CONTROL_ROWS[r.variant, r.off_nominal]} | {'off-nominal' if r.off_nominal else 'nominal'} | "
                 f"{_result(m)} | {_f(m.tracking_rms)} | {_f(m.tip_free_rms)} | "
                 f"{_f(m.residual_vibration)} | {_f(m.max_alpha)} | {_f(m.max_u, '.2f')} |")
    L += ["", "## Environment estimation and force sensing (paper scenarios)", "",
          ("Steady f_e [N] (error vs the analytic steady force, DESIGN.md section 11); the environment "
          "estimates are read at the last sample of each steady window."), "",
          ("| scenario | force in the loop / estimator | result | window [s] | y_e - y when the wall appears [deg] | "
          "steady f_e [N] | analytic [N] | error | K_e_hat [N/m] (true) | K_e_hat error | y_e_hat error [deg] |"),
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in ab.estimators:
        sc, name, m = r.scenario, r.name, r.m
        if m.status != "ok" or not m.contacts:
            L.append(f"| {sc} | {name} | {_result(m)} | - | - | - | - | - | - | - | - |")
            continue
        for c in m.contacts:
            ke = f"{c['K_e_hat']:.3f} ({c['K_e']:g})"
            ke_err = f"{100 * (c['K_e_hat'] - c['K_e']) / c['K_e']:+.1f} %"
            ye_err = f"{(c['y_e_hat'] - c['y_e']) * DEG:+.3f}"
            if r.ideal:  # the observer runs, unread: its estimates are shown for completeness only
                ke, ke_err, ye_err = f"({ke})", f"({ke_err})", f"({ye_err})"
            L.append(f"| {sc} | {name} | {_result(m)} | {c['window'][0]:.3f}-{c['window'][1]:.3f} | "
                     f"{c['penetration_0'] * DEG:.2f} | {c['f']:.4f} | "
                     f"{c['analytic']:.4f} | {c['error_pct']:+.2f} % | {ke} | {ke_err} | {ye_err} |")
    L += ["", _ablation_reading(ab), "", NOTE_ESTIMATORS]
    return "\n".join(L) + "\n"


def ablations(out_dir: Path, quiet: bool = True) -> str:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = render_ablations(compute_ablations(quiet))
    (out_dir / "ablations.md").write_text(text)
    return text


def _sensing_clause(ekf: RunMetrics, ideal: RunMetrics) -> str:
    diff = max(abs(a["error_pct"] - b["error_pct"]) for a, b in zip(ekf.contacts, ideal.contacts, strict=False))
    if diff < 0.5:
        return (f" (within {diff:.2f} percentage points: the error left is the loop's and the analytic model's, "
                "not the force estimate's)")
    return f" (up to {diff:.2f} percentage points apart)"


def _ablation_reading(ab: Ablations) -> str:
    on, off = ab.control_run(PLAIN, False), ab.control_run(FAST_OFF, False)
    a_on, a_off = ab.control_run(PLAIN, True), ab.control_run(ADAPT_OFF, True)
    n_on, n_off = on, ab.control_run(ADAPT_OFF, False)
    txt = [(f"Fast control: with it the residual vibration is {on.residual_vibration:.2e} rad against "
           f"{off.residual_vibration:.2e} rad without (x{off.residual_vibration / on.residual_vibration:.1f}), "
           f"free-motion tip error {on.tip_free_rms:.2e} against {off.tip_free_rms:.2e} rad; the y_G tracking error "
           f"e_r is {'larger' if on.tracking_rms > off.tracking_rms else 'smaller'} with it "
           f"({on.tracking_rms:.2e} against {off.tracking_rms:.2e} rad): u_f acts on y_G too, and the slow loop "
           "sees it as a disturbance."),
           (f"Adaptation: on the off-nominal plant RMS e_r is {a_on.tracking_rms:.2e} rad with it and "
           f"{a_off.tracking_rms:.2e} rad without ({100 * (a_off.tracking_rms - a_on.tracking_rms) / a_off.tracking_rms:.0f} "
           f"% of the frozen-estimate error removed), tip error {a_on.tip_free_rms:.2e} against "
           f"{a_off.tip_free_rms:.2e} rad; on the nominal plant {n_on.tracking_rms:.2e} against "
           f"{n_off.tracking_rms:.2e} rad.")]
    for sc in ("paper_soft", "paper_stiff"):
        rows = {(r.estimator, r.ideal): r.m for r in ab.estimators if r.scenario == sc and r.m.contacts}
        if len(rows) == 3:
            ekf, rls, ideal = rows[0, False], rows[1, False], rows[0, True]
            same = all(abs(a["f"] - b["f"]) < 1e-9 for a, b in zip(ekf.contacts, rls.contacts))
            txt.append(f"{sc}: steady force error " + ", ".join(f"{c['error_pct']:+.2f} %" for c in ekf.contacts) +
                       f" with the EKF estimate ({'identical' if same else 'NOT identical'} with the RLSE run), " +
                       ", ".join(f"{c['error_pct']:+.2f} %" for c in ideal.contacts) + " with ideal sensing"
                       + _sensing_clause(ekf, ideal) + ".")
    return " ".join(txt)


NOTE_ESTIMATORS = (
    "Note: in this scheme the environment estimator (K_e_hat, y_e_hat) is an output of the observer "
    "only; nothing in the loop reads it (the controllers take f_e_hat, which the EKF computes before and "
    "independently of the estimator). Snapshot and RLSE runs are therefore the same closed loop and give the "
    "same contact force; only ideal force sensing (the true f_e wired into Impedance and TTARC, "
    "variants.with_ideal_force) changes the force error. With ideal sensing the observer still runs, unread; "
    "its estimates are shown in parentheses. The snapshot estimator takes y_e_hat = y at the detected onset; "
    "in these scenarios the wall appears under the moving arm (column 'y_e - y when the wall appears'), so the "
    "snapshot lies past the wall and K_e_hat = -f/(l (y - y_e_hat)) is far off; the RLSE fits both."
)


def main(out_dir: Path | None = None, quiet: bool = True, native: bool = False) -> int:
    """``native``: every run on the native twins of the FMUs (orchestrator/native.py)."""
    out_dir = Path(out_dir) if out_dir is not None else ROOT / "results" / "study"
    _NATIVE[0] = bool(native)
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
