"""The Gamma study and the ablations as Markdown: the typed results of study_results.py
formatted, and the readings, whose numbers and yes/no come from those results."""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from components.onemode import one_mode
from components.params import Physical
from components.ttarc.model import Gains

from .study_results import (
    ADAPT_OFF,
    CONTROL_ROWS,
    DEG,
    FAST_OFF,
    NOMINAL,
    OFF_NOMINAL,
    OLD,
    PAPER_RANGE,
    PLAIN,
    PLANT_MODES,
    UNSTABLE_SAT,
    Ablations,
    GammaRow,
    GammaStudy,
    LoopRun,
    RunMetrics,
    SensitivityRun,
    _unstable,
    find,
)
from .summary import RELEASE


def _f(x: float, fmt: str = ".3e") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def _force_cells(m: RunMetrics, n: int = 2) -> list[str]:
    cells = [f"{c['f']:.4f} ({c['error_pct']:+.2f} %)" for c in m.contacts[:n]]
    return cells + ["-"] * (n - len(cells))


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
    gsn = {r.n_modes: r.gamma_star for r in st.rows}[PLANT_MODES]
    lo, hi = PAPER_RANGE
    inside = [r for r in st.loop if lo <= r.gamma <= hi and r.variant.plain]
    return [_linear_reading(st, gsn, p), _closed_loop_reading(st, gsn, inside, p),
            _conclusion(st.gamma_star_one_mode, gsn, st.range_curves, st.loop, inside, st.trajectory)]


def _linear_reading(st: GammaStudy, gsn: float, p: Physical) -> str:
    gs1, rows, c = st.gamma_star_one_mode, st.rows, st.range_curves
    multi = [r.gamma_star for r in rows if r.n_modes >= 2]
    cross = {r.n_modes: r.omega_cross for r in rows}[PLANT_MODES]
    lo, hi = PAPER_RANGE
    k = int(np.argmax(c["real"][2]))                 # the pair that crosses later
    om = one_mode(p)
    return (f"**Linear analysis.** The linearised plant puts the limit at Gamma* = {gsn:.4f} for {PLANT_MODES} modes "
           f"({min(multi):.4f}-{max(multi):.4f} for N = 2..{max(r.n_modes for r in rows)}), not at the one-mode "
           f"{gs1:.4f}: the zero pair that crosses is the second one ({c['imag'][0, k]:.0f} rad/s at Gamma = 0, "
           f"{cross:.0f} rad/s at the crossing), which a one-mode model does not have. The paper's upper end {hi} "
           f"lies {100 * (gsn - hi) / gsn:.1f} % below Gamma*; there that pair's real part is {c['real'][2, k]:.2f} 1/s "
           f"(against {c['real'][0, k]:.2f} 1/s at Gamma = 0). Over [{lo}, {hi}] the {PLANT_MODES}-mode input gain "
           f"K_u falls from {c['K_u'][1]:.1f} to {c['K_u'][2]:.1f} rad/(s2 V) ({c['K_u'][0]:.1f} at Gamma = 0; "
           f"the one-mode model's from {om.K_u(lo):.1f} to {om.K_u(hi):.1f}).")


def _closed_loop_reading(st: GammaStudy, gsn: float, inside: list[LoopRun], p: Physical) -> str:
    gs1, loop = st.gamma_star_one_mode, st.loop
    hi = PAPER_RANGE[1]
    om = one_mode(p)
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
    return txt.strip()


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


def render_gamma_study(st: GammaStudy) -> str:
    lines = _gamma_markdown(st.gamma_star_one_mode, st.rows, st.loop, st.figure)
    lines += ["", *_sensitivity_markdown(st.sensitivity, st.trajectory.profile.v_peak)]
    lines += ["", "## What the numbers say about Gamma in [0.3, 0.7]", ""]
    for para in [*_reading(st), _sensitivity_reading(st.sensitivity)]:
        if para:
            lines += [para, ""]
    return "\n".join(lines)


def render_ablations(ab: Ablations) -> str:
    L = ["# Ablations", "",
         "Gamma = 0.5 throughout, 3-mode plant, 1 ms step, 14 s runs. Definitions as in gamma_study.md.", "",
         "## Fast control and adaptation (free_motion.toml, no environment)", "",
         (f"Off-nominal plant: plant.m_p = {OFF_NOMINAL['plant.m_p']} kg and plant.EI = {OFF_NOMINAL['plant.EI']:.4f} "
         f"N m2 (the controller's and the observer's nominal EI {NOMINAL.EI:g} is 20 % low, their m_p = 0). "
         f"Its linearised {PLANT_MODES}-mode Gamma* is {ab.gamma_star_off_nominal:.4f}."), "",
         ("At rest: the largest peak-to-peak of alpha and u from 0.2 s after a free move until the next "
          "(metrics.settling_metrics)."), "",
         ("| variant | plant | result | RMS e_r [rad] | RMS tip y-y_d [rad] | residual vib. [rad] | max abs alpha [rad] | "
         "max abs u [V] | alpha p2p at rest [deg] | u p2p at rest [V] |"),
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in ab.control:
        m = r.m
        L.append(f"| {CONTROL_ROWS[r.variant, r.off_nominal]} | {'off-nominal' if r.off_nominal else 'nominal'} | "
                 f"{_result(m)} | {_f(m.tracking_rms)} | {_f(m.tip_free_rms)} | "
                 f"{_f(m.residual_vibration)} | {_f(m.max_alpha)} | {_f(m.max_u, '.2f')} | "
                 f"{_f(m.rest_alpha_p2p * DEG, '.3f')} | {_f(m.rest_u_p2p, '.3f')} |")
    L += ["", "## Environment estimation and force sensing (paper scenarios)", "",
          ("Steady f_e [N] (error vs the analytic steady force, docs/design.md section 11); the environment "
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
           f"({on.tracking_rms:.2e} against {off.tracking_rms:.2e} rad): to damp the tip the fast loop has to "
           "move y_G (docs/settling.md)."),
           (f"Adaptation: on the off-nominal plant RMS e_r is {a_on.tracking_rms:.2e} rad with it and "
           f"{a_off.tracking_rms:.2e} rad without ({100 * (a_off.tracking_rms - a_on.tracking_rms) / a_off.tracking_rms:.0f} "
           f"% of the frozen-estimate error removed), tip error {a_on.tip_free_rms:.2e} against "
           f"{a_off.tip_free_rms:.2e} rad; on the nominal plant {n_on.tracking_rms:.2e} against "
           f"{n_off.tracking_rms:.2e} rad.")]
    od = ab.control_run(OLD, False)
    txt.append(f"Settling (docs/settling.md): at rest between free moves alpha swings by at most "
               f"{on.rest_alpha_p2p * DEG:.3f} deg peak to peak and u by {on.rest_u_p2p:.3f} V, against "
               f"{od.rest_alpha_p2p * DEG:.3f} deg and {od.rest_u_p2p:.3f} V with the old design; RMS e_r "
               f"{on.tracking_rms:.2e} against {od.tracking_rms:.2e} rad.")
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


