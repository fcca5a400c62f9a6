"""Does the arm settle between moves (issue 16, docs/settling.md)?

The paper's free_motion scenario through the built FMUs (observer in the loop,
encoder quantiser and strain-gauge noise on) with the new default TTARC and
with the old design; the settling metric on made-up records; the linearised
sampled loop; the reference correction's discretisation and its zero DC gain.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from components.linalg import expm_taylor
from components.params import Physical
from components.ttarc.analysis import sampled_loop_poles
from components.ttarc.model import FIRST_DESIGN, OLD_DESIGN, Gains, TTARCModel, old_design
from orchestrator.analysis.metrics import SETTLE_DELAY, free_motion_metrics, settling_metrics

ALPHA_MAX = math.radians(0.2)   # the bound on alpha p2p at rest


@pytest.fixture(scope="module")
def free_motion(plant_fmu):
    from conftest import ROOT, fmu_file

    from orchestrator.api import run_scenario

    for m in ("Trajectory", "Impedance", "TTARC", "ForceObserver"):
        fmu_file(m)
    path = ROOT / "scenarios" / "free_motion.toml"
    return {"new": run_scenario(path),
            "old": run_scenario(path, param={f"ttarc.{k}": v for k, v in OLD_DESIGN.items()})}


def settles(result) -> bool:
    st = settling_metrics(result.data)
    return len(st.windows) == 6 and st.alpha_p2p_max <= ALPHA_MAX


def test_arm_settles_between_moves_with_the_defaults(free_motion):
    st = settling_metrics(free_motion["new"].data)
    print(f"\nfree_motion, defaults: alpha p2p at rest {[f'{math.degrees(a):.3f}' for a in st.alpha_p2p]} deg, "
          f"u p2p {[f'{u:.3f}' for u in st.u_p2p]} V")
    assert free_motion["new"].status == "ok"
    assert settles(free_motion["new"])


def test_old_design_does_not_settle(free_motion):
    """The same check on the design before issue 16: it fails (0.65-0.94 deg)."""
    st = settling_metrics(free_motion["old"].data)
    assert not settles(free_motion["old"])
    assert st.alpha_p2p_max > 3 * ALPHA_MAX


def test_tracking_no_worse_than_the_old_design(free_motion):
    new, old = (free_motion_metrics(free_motion[k].data) for k in ("new", "old"))
    print(f"\nRMS e_r new {new.tracking_rms:.3e}, old {old.tracking_rms:.3e} rad; "
          f"residual vibration new {new.residual_vibration:.3e}, old {old.residual_vibration:.3e} rad")
    assert new.tracking_rms <= 1.2 * old.tracking_rms
    assert new.residual_vibration < 0.5 * old.residual_vibration


def test_voltage_chatters_less_at_rest_than_with_the_old_design(free_motion):
    """The hub no longer rings with the tip, so the friction compensation stops
    switching by 2 A_f/kappa_1 = 0.16 V with it; what is left is sensor noise, and the
    ranges overlap (new 0.26-0.32 V, old 0.32-0.40 V, docs/settling.md)."""
    st_new, st_old = (settling_metrics(free_motion[k].data) for k in ("new", "old"))
    assert max(st_new.u_p2p) < max(st_old.u_p2p)
    assert np.median(st_new.u_p2p) < np.median(st_old.u_p2p) - 0.03


@pytest.fixture(scope="module")
def contact_runs():
    """paper_soft and paper_stiff on the native set (the same law as the Python one,
    tests/test_native_set.py), with the defaults and with the old design."""
    from native_support import run_set

    old = tuple((f"ttarc.{k}", v) for k, v in OLD_DESIGN.items())
    return {sc: {"new": run_set(sc, True), "old": run_set(sc, True, old)} for sc in ("paper_soft", "paper_stiff")}


@pytest.mark.parametrize("scenario", ["paper_soft", "paper_stiff"])
def test_contact_tracking_no_more_than_20_percent_worse_than_the_old_design(contact_runs, scenario):
    """The issue's bound on RMS e_r in the contact scenarios.  The first design for issue 16
    (the dead zone on the force in alpha_s, p_w = -5 1/s, mu_f = 0.3) failed it: 41 % and
    53 % worse, from the z transients at contact onset and release (docs/settling.md)."""
    new, old = (free_motion_metrics(contact_runs[scenario][k].data).tracking_rms for k in ("new", "old"))
    print(f"\n{scenario}: RMS e_r new {new:.3e}, old {old:.3e} rad")
    assert new <= 1.2 * old


def test_first_design_fails_the_contact_tracking_bound():
    """The same check on the first design for issue 16 fails (paper_soft, 41 % worse)."""
    from native_support import run_set

    first = tuple((f"ttarc.{k}", v) for k, v in FIRST_DESIGN.items())
    old = tuple((f"ttarc.{k}", v) for k, v in OLD_DESIGN.items())
    f, o = (free_motion_metrics(run_set("paper_soft", True, p).data).tracking_rms for p in (first, old))
    assert f > 1.2 * o


# -- the metric -----------------------------------------------------------------------------
def _record(t_end=10.0, h=1e-3, moves=((1.0, 1.8), (3.0, 3.8), (5.0, 5.8)), env=(3.5, 4.5)):
    t = np.arange(0.0, t_end + h / 2, h)
    dy = np.zeros_like(t)
    for a, b in moves:
        dy[(t >= a) & (t <= b)] = 1.0
    alpha = 1e-3 * np.sin(2 * np.pi * 4 * t) * np.exp(-(t % 2.0))
    rec = np.zeros(t.size, dtype=[(n, float) for n in ("time", "traj.dy_d", "plant.alpha", "ttarc.u", "plant.f_e",
                                                         "plant.env_K_e")])
    rec["time"], rec["traj.dy_d"], rec["plant.alpha"], rec["ttarc.u"] = t, dy, alpha, 2 * alpha
    inside = (t >= env[0]) & (t <= env[1])
    rec["plant.env_K_e"][inside] = 2.0
    return rec


def test_settling_windows_start_after_each_free_move_and_end_at_the_next():
    rec = _record()
    st = settling_metrics(rec)
    # the move ending at 3.8 s is followed by a rest that overlaps the wall (3.5-4.5 s): left out
    assert [round(a, 3) for a, _ in st.windows] == [1.8 + SETTLE_DELAY, 5.8 + SETTLE_DELAY]
    assert [round(b, 3) for _, b in st.windows] == [3.0, 10.0]
    t = rec["time"]
    sel = (t >= st.windows[0][0]) & (t < st.windows[0][1])
    assert st.alpha_p2p[0] == pytest.approx(np.ptp(rec["plant.alpha"][sel]))
    assert st.u_p2p == pytest.approx([2 * a for a in st.alpha_p2p])


def test_settling_window_with_contact_force_is_left_out():
    rec = _record(env=(20.0, 21.0))
    rec["plant.f_e"][(rec["time"] > 2.5) & (rec["time"] < 2.6)] = 0.1
    assert len(settling_metrics(rec).windows) == 2


# -- the mechanism: the linearised sampled loop ------------------------------------------------
def test_new_design_damps_the_zero_dynamics_the_old_one_leaves_ringing():
    """Least damped pair of the loop at 1 ms, hub sliding: old -1.4 +-25j 1/s (ringing
    for seconds), new no pair slower than -4 1/s (-4.9 +-17j: the washout at -9 1/s takes
    some of the damping the first round's -5 1/s left on that pair, -10.7 1/s; docs/settling.md)."""
    def slowest(g):
        lam = sampled_loop_poles(g, Physical())
        return max(x.real for x in lam if x.imag > 1.0)
    assert slowest(old_design()) > -2.0
    assert slowest(Gains()) < -4.0


def test_reference_correction_is_the_exact_discretisation():
    """(z, v) after one step with q held equals expm of z' = v - q, v' = -2w v - w^2 z + 2w q."""
    g = Gains()
    m = TTARCModel(Physical(), g)
    w, h, q = -g.p_w, 1e-3, 0.37
    m.z, m.v = 0.012, -0.3
    A = np.array([[0.0, 1.0, -1.0], [-w * w, -2 * w, 2 * w], [0.0, 0.0, 0.0]])
    want = expm_taylor(A * h) @ np.array([m.z, m.v, q])
    m._advance_reference(h, q)
    assert [m.z, m.v] == pytest.approx(want[:2], rel=1e-12, abs=1e-15)


def test_reference_correction_has_no_static_gain():
    """A constant deflection (steady contact) leaves z at 0 in the end: the fast
    loop cannot move the steady contact force."""
    m = TTARCModel(Physical(), Gains())
    for _ in range(20000):
        o = m.step(1e-3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.05, 0.0, 0.5, 0.0)
    assert abs(o.z_f) < 1e-9 * 0.05
    assert o.q_f != 0.0
