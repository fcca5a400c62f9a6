"""Agreement with physics: the paper's scenarios, five FMUs under our master,
against the analytic steady state of docs/design.md section 11."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from native_support import run_set
from session_cache import scenario_run

from orchestrator.analysis.metrics import contact_metrics, contact_windows, free_motion_metrics
from orchestrator.analysis.variants import with_ideal_force
from orchestrator.api import load_scenario, run_scenario

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"


@pytest.fixture(scope="module")
def runs(plant_fmu):
    from conftest import fmu_file

    for m in ("Trajectory", "Impedance", "TTARC", "ForceObserver"):
        fmu_file(m)
    out = {}
    for name in ("paper_soft", "paper_stiff"):
        # the run the native-twin tests replay (every input and output recorded, the
        # scenario's own columns among them), made once per session (session_cache.py)
        out[name] = run_set(name)
        out[name + "_ideal"] = run_scenario(with_ideal_force(load_scenario(SC / f"{name}.toml")))
    out["free_motion"] = scenario_run(SC / "free_motion.toml")
    return out


def _metrics(result, K_d):
    return contact_metrics(result.data, K_d=K_d, gamma=0.5)


# 2 %: issue 16's bound for the default TTARC (measured +0.13..+0.65 %, docs/settling.md)
@pytest.mark.parametrize("name, K_d, tol", [
    ("paper_soft", 5.0, 2.0), ("paper_stiff", 2.0, 2.0),
    ("paper_soft_ideal", 5.0, 2.0), ("paper_stiff_ideal", 2.0, 2.0),
])
def test_steady_contact_force_matches_the_analytic_value(runs, name, K_d, tol):
    r = runs[name]
    assert r.status == "ok", r.error
    ms = _metrics(r, K_d)
    assert len(ms) == 2  # both of the paper's windows
    for m in ms:
        print(f"{name} {m.window}: f_ss {m.steady_force:.4f} N, analytic {m.analytic_force:.4f} N, "
              f"{m.error_pct:+.2f} %")
        assert m.steady_force > 0.05
        assert abs(m.error_pct) < tol


def test_contact_windows_are_the_papers(runs):
    w = contact_windows(runs["paper_soft"].data)
    assert [round(a, 3) for a, _ in w] == [5.5, 9.415]
    assert [round(b, 2) for _, b in w] == [7.4, 11.4]


def test_the_observer_detects_each_contact_soon_after_it_starts(runs):
    for name in ("paper_soft", "paper_stiff"):
        for m in _metrics(runs[name], 5.0):
            assert m.detected_onset is not None
            assert 0.0 <= m.detected_onset - m.true_onset < 0.2


def test_stiffer_environment_penetrates_less(runs):
    soft = _metrics(runs["paper_soft"], 5.0)
    stiff = _metrics(runs["paper_stiff"], 2.0)
    for a, b in zip(soft, stiff):
        assert b.penetration < a.penetration / 3


def test_free_motion_has_no_force_and_no_contact(runs):
    d = runs["free_motion"].data
    assert runs["free_motion"].status == "ok"
    assert np.all(d["plant.f_e"] == 0.0)
    assert np.all(d["obs.contact"] == 0.0)
    fm = free_motion_metrics(d)
    print(f"free motion: tracking RMS {fm.tracking_rms:.2e} rad, residual vibration {fm.residual_vibration:.2e} rad")
    assert fm.tracking_rms < 1e-2
    assert len(fm.steady_errors) == 6


def test_same_scenario_and_seed_give_bit_identical_results(runs):
    """A fresh run in this process against the shared one (made by whichever worker asked first)."""
    again = run_scenario(SC / "paper_soft.toml")
    a, b = runs["paper_soft"].data, again.data
    assert len(b.dtype.names) > 20
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name
