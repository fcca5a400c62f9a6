"""The all-native set against the all-Python set, closed loop (issue 17): with the
encoder quantiser off the two runs agree to 1e-8 rad in theta, alpha and y over
the whole of paper_soft, paper_stiff and free_motion; with the defaults (quantiser
on: one rounding difference can flip an encoder count and part the loops slightly)
the steady forces of both contact windows agree to 2.5e-3 relative (1e-3 before
issue 16) and the contact onsets to one step.  Figures printed with -s, recorded in docs/native.md."""
from __future__ import annotations

import numpy as np
import pytest
from native_support import native_models, run_set

from orchestrator.analysis.metrics import contact_metrics

ALL_NATIVE = {"Trajectory", "Impedance", "TTARC", "FlexibleLinkPlant", "ForceObserver"} <= set(native_models())
pytestmark = pytest.mark.skipif(not ALL_NATIVE, reason="not every block has a native twin in this tree")
QUANTISER_OFF = (("plant.theta_resolution", 0.0),)


def _col(result, name):
    return np.asarray(result.data[name], dtype=float)


@pytest.mark.parametrize("scenario", ["paper_soft", "paper_stiff", "free_motion"])
def test_quantiser_off_trajectories_agree(scenario):
    py, na = run_set(scenario, False, QUANTISER_OFF), run_set(scenario, True, QUANTISER_OFF)
    assert {c["fmu"].split("/")[-2] for c in na.meta["components"].values()} == {"native"}
    err = {v: float(np.max(np.abs(_col(py, f"plant.{v}") - _col(na, f"plant.{v}")))) for v in ("theta", "alpha", "y")}
    print(f"{scenario}, quantiser off, max |python - native| [rad]: "
          + ", ".join(f"{k} {v:.3g}" for k, v in err.items()))
    assert all(v <= 1e-8 for v in err.values()), err
    assert np.ptp(_col(py, "plant.y")) > 0.5  # the arm did its moves


def _contacts(result):
    meta = result.meta["components"]
    return contact_metrics(result.data, K_d=meta["imp"]["parameters"]["K_d"],
                           gamma=meta["ttarc"]["parameters"]["Gamma"])


@pytest.mark.parametrize("scenario", ["paper_soft", "paper_stiff"])
def test_defaults_steady_forces_and_onsets_agree(scenario):
    py, na = run_set(scenario), run_set(scenario, True)
    h = py.meta["experiment"]["step"]
    cp, cn = _contacts(py), _contacts(na)
    assert len(cp) == len(cn) == 2
    for w, (a, b) in enumerate(zip(cp, cn), start=1):
        rel = abs(a.steady_force - b.steady_force) / abs(a.steady_force)
        d_true = abs(a.true_onset - b.true_onset)
        d_det = abs(a.detected_onset - b.detected_onset)
        print(f"{scenario} window {w}: steady force {a.steady_force:.6g} / {b.steady_force:.6g} N "
              f"(rel. diff {rel:.2g}), onset diff {d_true:.3g} s (true), {d_det:.3g} s (detected)")
        # 1e-3 before issue 16; with its default TTARC the two runs part further after a flipped
        # encoder count (measured 1.4e-3 on paper_stiff's first window: 2.2e-4 N at K_e = 20 N/m,
        # 2 % of one encoder count, an average over a small contact oscillation; docs/native.md)
        assert a.steady_force > 0 and rel <= 2.5e-3
        assert d_true <= h * (1 + 1e-9) and d_det <= h * (1 + 1e-9)
    th = float(np.max(np.abs(_col(py, "plant.theta") - _col(na, "plant.theta"))))
    print(f"{scenario}, defaults: max |python - native| theta {th:.3g} rad")
