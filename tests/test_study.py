"""The cheap parts of the Gamma study (orchestrator/analysis/study_results.py, study_report.py): the linear
analysis, the figure and the tables' formatting.  The closed-loop runs are not
run here (about 16 runs of 14 s: `slfm study` runs them)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import fmu_file

from components.trajectory.model import DEFAULTS as TRAJ
from components.trajectory.model import TrajectoryModel
from components.ttarc.model import OLD_DESIGN
from orchestrator.analysis import study_report as T
from orchestrator.analysis import study_results as S
from orchestrator.analysis.gamma import gamma_star
from orchestrator.analysis.study_results import Variant


@pytest.fixture(scope="module")
def table():
    return S.gamma_table()


def test_gamma_table_has_one_row_per_n_modes(table):
    gs1, rows = table
    assert [r.n_modes for r in rows] == list(S.N_MODES)
    assert gs1 == pytest.approx(0.879, abs=1e-3)


def test_one_mode_row_is_the_closed_form(table):
    gs1, rows = table
    assert rows[0].gamma_star == pytest.approx(gs1, abs=1e-6)
    assert math.isinf(rows[0].omega_cross)


def test_n_mode_gamma_star_lies_below_the_one_mode_bound(table):
    gs1, rows = table
    three = {r.n_modes: r for r in rows}[3]
    assert three.gamma_star == pytest.approx(0.7228, abs=1e-3)
    for r in rows[1:]:
        assert 0.70 < r.gamma_star < gs1
        assert 50.0 < r.omega_cross < 150.0   # the second pair, near the second mode, crosses
    # the limit has converged in N: the paper's 0.7 is below it for every N
    assert max(r.gamma_star for r in rows[1:]) - min(r.gamma_star for r in rows[1:]) < 5e-3


def test_zero_curves_stable_below_gamma_star_and_not_beyond():
    gsn = gamma_star(n_modes=3)
    c = S.zero_curves([0.0, 0.5, gsn - 0.01, gsn + 0.01], n_modes=3)
    assert c["real"].shape == (4, 2)
    assert np.all(c["real"][:3] < 0)
    assert np.max(c["real"][3]) > 0
    # input gain: the one-mode model's falls to zero at its Gamma*, faster than the N-mode one
    assert c["K_u"][0] == pytest.approx(c["K_u_1"][0], rel=0.1)
    assert np.all(np.diff(c["K_u"]) < 0) and np.all(np.diff(c["K_u_1"]) < 0)


def test_figure_is_written_on_a_small_grid(tmp_path):
    path = S.gamma_figure(tmp_path / "sub" / "gamma.png", gammas=np.linspace(0.0, 0.9, 10))
    assert path.exists() and path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _fake(label, status="ok", contacts=(), sat_frac=0.0):
    return S.RunMetrics(label=label, status=status, error=None if status == "ok" else "boom", t_end=14.0, wall=1.0,
                        tracking_rms=1e-3, tip_free_rms=2e-3, residual_vibration=3e-4, max_u=4.0, max_alpha=0.01,
                        sat_frac=sat_frac, t_first_sat=0.5 if sat_frac else None, contacts=list(contacts))


CONTACT = {"window": (5.5, 7.4), "K_e": 2.0, "y_e": -0.436, "f": 0.19, "analytic": 0.2, "error_pct": -5.0,
           "K_e_hat": 2.1, "y_e_hat": -0.43, "contact_flag": 1.0, "penetration_0": 0.03}


def test_result_column_tells_unstable_from_failed_and_refused():
    assert T._result(_fake("a")) == "stable"
    assert "unstable" in T._result(_fake("a", sat_frac=0.9))
    assert "limit 1.0 %" in T._result(_fake("a", sat_frac=0.01))
    refused = _fake("a", status="failed")
    refused.t_end = 0.0
    assert "refused" in T._result(refused)
    assert "failed" in T._result(_fake("a", status="failed"))


def test_gamma_markdown_and_reading_list_every_loop_run(table, tmp_path):
    gs1, rows = table
    loop = [S.LoopRun(0.0, S.PLAIN, _fake("0", contacts=[CONTACT], sat_frac=0.5)),
            S.LoopRun(0.0, S.FAST_OFF, _fake("0f", contacts=[CONTACT])),
            S.LoopRun(0.3, S.PLAIN, _fake("a", contacts=[CONTACT, CONTACT])),
            S.LoopRun(0.7, S.PLAIN, _fake("b", contacts=[CONTACT, CONTACT])),
            S.LoopRun(0.87, S.PLAIN, _fake("c", sat_frac=0.99)),
            S.LoopRun(0.9, S.PLAIN, _fake("d", status="failed"))]
    lines = T._gamma_markdown(gs1, rows, loop, tmp_path / "gamma.png")
    text = "\n".join(lines)
    assert sum(1 for ln in lines if ln.startswith("| ") and ln[2].isdigit()) == len(rows) + len(loop)
    assert "0.1900 (-5.00 %)" in text and "**failed** at t = 14.000 s" in text and "boom" in text
    assert "| 0 (fast_on=0) |" in text
    traj = TrajectoryModel()
    st = S.GammaStudy(gs1, rows, loop, [], tmp_path / "gamma.png",
                      S.zero_curves([0.0, *S.PAPER_RANGE]), traj)
    reading = " ".join(T._reading(st))
    assert "0.7228" in reading and "Every Gamma of the paper's range gives a stable loop" in reading
    assert "At Gamma = 0.87" in reading and "unstable" in reading


def test_sensitivity_table_and_reading():
    def fm(rv, tip):
        m = _fake("x")
        m.residual_vibration, m.tip_free_rms = rv, tip
        return m

    sens = [S.SensitivityRun(0.0, S.FAST_OFF, {240.0: fm(1e-3, 1e-2), 300.0: fm(1e-2, 2e-2)}),
            S.SensitivityRun(0.3, S.PLAIN, {240.0: fm(5e-3, 8e-3), 300.0: fm(2e-3, 8e-3)}),
            S.SensitivityRun(0.7, S.PLAIN, {240.0: fm(3e-3, 3e-3), 300.0: fm(5e-3, 4e-3)})]
    lines = T._sensitivity_markdown(sens, TrajectoryModel().profile.v_peak)
    assert sum(1 for ln in lines if ln.startswith("| 0")) == 3
    assert "t_a = 0.333 s" in lines[4]
    text = T._sensitivity_reading(sens)
    assert "does not fall" in text and "depends on the timing" in text


def test_ablation_reading_formats():
    control = [S.ControlRun(v, off, _fake(name)) for (v, off), name in S.CONTROL_ROWS.items()]
    ab = S.Ablations(0.7, control, [S.EstimatorRun(sc, e, ideal, _fake("x", contacts=[CONTACT, CONTACT]))
                                    for sc in ("paper_soft", "paper_stiff") for e, ideal in ((0, False), (1, False),
                                                                                             (0, True))])
    ab.control_run(S.FAST_OFF, False).residual_vibration = 9e-4
    old = ab.control_run(S.OLD, False)
    old.rest_alpha_p2p, old.rest_u_p2p = math.radians(0.8), 0.35
    base = ab.control_run(S.PLAIN, False)
    base.rest_alpha_p2p, base.rest_u_p2p = math.radians(0.12), 0.25
    text = T._ablation_reading(ab)
    assert "x3.0" in text and "identical with the RLSE run" in text and "within 0.00 percentage points" in text
    assert "at most 0.120 deg peak to peak and u by 0.250 V, against 0.800 deg and 0.350 V with the old" in text
    table = T.render_ablations(ab)
    old_row = next(ln for ln in table.splitlines() if ln.startswith("| old design ("))
    assert old_row.endswith("| 0.800 | 0.350 |") and "ttarc.fast_in_reference=0" in old_row


def test_variant_names_its_overrides():
    assert S.PLAIN.plain and S.PLAIN.overrides() == {} and S.PLAIN.label(0.715) == "0.715"
    assert S.FAST_OFF.overrides() == {"ttarc.fast_on": 0} and S.FAST_OFF.label(0.0) == "0 (fast_on=0)"
    assert not S.ADAPT_OFF.plain and S.ADAPT_OFF.label(0.5) == "0.5 (adapt_on=0)"
    # the TTARC before issue 16: every parameter of OLD_DESIGN, and nothing else
    assert not S.OLD.plain and S.OLD.overrides() == {f"ttarc.{k}": v for k, v in OLD_DESIGN.items()}
    assert Variant(fast_on=False, old_design=True).overrides()["ttarc.fast_on"] == 0
    loop = [S.LoopRun(0.0, v, _fake(v.label(0.0))) for v in (S.PLAIN, S.FAST_OFF, S.ADAPT_OFF)]
    assert S.find(loop, 0.0, S.FAST_OFF) is loop[1] and S.find(loop, 0.3) is None


def test_scenario_values_come_from_the_scenario_then_the_fmu():
    for model in ("TTARC", "Trajectory", "Impedance"):
        fmu_file(model)
    soft, stiff = S._scenario("paper_soft"), S._scenario("paper_stiff")
    assert S.scenario_value(soft, "imp.K_d") == 5.0 and S.scenario_value(stiff, "imp.K_d") == 2.0
    # not in the scenario: the FMU's start value, which is the block's default
    a_max = S.scenario_value(soft, "traj.a_max")
    assert isinstance(a_max, float) and a_max == pytest.approx(TRAJ.a_max, rel=1e-15)
    # an override equal to the default is no change, at the precision the FMU writes its start
    assert S._unchanged(soft, "traj.a_max", TRAJ.a_max) and not S._unchanged(soft, "traj.a_max", 1.01 * TRAJ.a_max)
    assert S._unchanged(soft, "ttarc.Gamma", 0.5) and not S._unchanged(soft, "ttarc.Gamma", 0.3)
    assert not S._unchanged(soft, "ttarc.fast_on", 0)
    fast_on = S.scenario_value(soft, "ttarc.fast_on")
    assert isinstance(fast_on, int) and fast_on == 1
    faster = S.trajectory(soft, {"traj.a_max": math.radians(300.0)})
    assert faster.profile.t_a == pytest.approx(TRAJ.v_max / math.radians(300.0))
    assert S.trajectory(soft).profile.t_a == pytest.approx(TRAJ.v_max / TRAJ.a_max)


def test_the_linear_analysis_is_of_the_simulated_plant(monkeypatch):
    for model in ("FlexibleLinkPlant",):
        fmu_file(model)
    S._check_plant_modes("paper_soft", "paper_stiff", "free_motion")
    monkeypatch.setattr(S, "PLANT_MODES", 4)
    with pytest.raises(ValueError, match=r"paper_soft.toml: plant.n_modes = 3"):
        S._check_plant_modes("paper_soft")
