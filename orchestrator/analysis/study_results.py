"""The Gamma study and the ablations, computed (issue 6, items 5 and 6): typed results that
study_report.py turns into Markdown and study.py writes.

``compute_gamma_study`` gives a :class:`GammaStudy`: Gamma* of the linearised N-mode plant
(N = 1..5) against the one-mode closed form, the zeros of ``u -> y_G`` and the input gain
against Gamma (and ``gamma.png``), closed-loop runs of ``paper_soft`` at several Gamma and
the sensitivity of ``free_motion`` to the reference.  ``compute_ablations`` gives
:class:`Ablations`: fast control on/off, the TTARC before issue 16, adaptation on/off on an
off-nominal plant, and the
EKF's environment estimators against ideal force sensing.  Each run says what it changed (a
Gamma and a :class:`Variant` of TTARC's switches, an estimator), never a label to look up;
what a run has without an override comes from the scenario or the FMU (:func:`scenario_value`).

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

import matplotlib.pyplot as plt
import numpy as np

from components.onemode import one_mode
from components.params import Physical
from components.ttarc.model import OLD_DESIGN

from . import gamma as G
from .metrics import col, contact_metrics
from .summary import paper_summary, saturated

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
DEG = 180.0 / math.pi
NOMINAL = Physical()

PAPER_RANGE = (0.3, 0.7)
N_MODES = (1, 2, 3, 4, 5)
PLANT_MODES = 3                       # the scenarios' plant.n_modes


@dataclass(frozen=True)
class Variant:
    """What a closed-loop run switches off in TTARC, beyond its Gamma; ``old_design``: the TTARC
    before issue 16 (components.ttarc.model.OLD_DESIGN, docs/settling.md)."""

    fast_on: bool = True
    adapt_on: bool = True
    old_design: bool = False

    @property
    def plain(self) -> bool:
        return self.fast_on and self.adapt_on and not self.old_design

    def overrides(self) -> dict:
        old = {f"ttarc.{k}": v for k, v in OLD_DESIGN.items()} if self.old_design else {}
        return old | {f"ttarc.{name}": 0 for name in ("fast_on", "adapt_on") if not getattr(self, name)}

    def label(self, gamma: float) -> str:
        return f"{gamma:g}" + "".join(f" ({k.removeprefix('ttarc.')}={v})" for k, v in self.overrides().items())


PLAIN = Variant()
FAST_OFF = Variant(fast_on=False)
ADAPT_OFF = Variant(adapt_on=False)
OLD = Variant(old_design=True)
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
    rest_alpha_p2p: float = math.nan      # largest alpha p2p at rest between free moves [rad]
    rest_u_p2p: float = math.nan          # largest u p2p at rest between free moves [V]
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
        m.rest_alpha_p2p, m.rest_u_p2p = s["rest_alpha_p2p"], s["rest_u_p2p"]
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






def _unstable(m: RunMetrics) -> bool:
    return m.status != "ok" or (math.isfinite(m.sat_frac) and m.sat_frac >= UNSTABLE_SAT)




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
                (OLD, False): "old design (" + ", ".join(f"ttarc.{k}={v:g}" for k, v in OLD_DESIGN.items()) + ")",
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














