"""The Gamma study's numbers: the zeros of u -> y_G and the critical Gamma."""
import numpy as np
import pytest

from components.beam import modal_model
from components.onemode import one_mode
from components.params import Physical
from orchestrator.analysis.gamma import gamma_star, input_gain, max_zero_real_part, zeros


def test_one_mode_gamma_star_matches_the_closed_form():
    p = Physical()
    assert gamma_star(p, 1) == pytest.approx(one_mode(p).gamma_star, rel=1e-8)
    assert one_mode(p).gamma_star == pytest.approx(0.879, abs=1e-3)  # docs/design.md section 11


def test_at_gamma_zero_the_zeros_are_the_clamped_frequencies():
    # u -> theta has antiresonances at the clamped-free natural frequencies
    p = Physical()
    z = zeros(0.0, p, 3)
    im = np.sort(np.abs(z.imag))[::2]
    assert im == pytest.approx(modal_model(p, 3).omega, rel=2e-3)


def test_n_mode_gamma_star_is_below_the_one_mode_value_and_bounds_stability():
    p = Physical()
    g3 = gamma_star(p, 3)
    assert 0.3 < g3 < one_mode(p).gamma_star
    assert max_zero_real_part(g3 - 0.01, p, 3) < 0 < max_zero_real_part(g3 + 0.01, p, 3)


def test_input_gain_shrinks_as_gamma_grows():
    p = Physical()
    gains = [input_gain(g, p, 3) for g in (0.0, 0.3, 0.5, 0.7)]
    assert all(a > b > 0 for a, b in zip(gains, gains[1:]))
    assert input_gain(0.0, p, 1) == pytest.approx(one_mode(p).K_u(0.0), rel=1e-9)


def test_ttarc_warns_beyond_the_n_mode_limit_and_reports_it(driver):
    from conftest import fmu_file

    path = fmu_file("TTARC")
    ok = driver(path, instance="g05", Gamma=0.5)
    assert ok.get("Gamma_star_N") == pytest.approx(gamma_star(Physical(), 3), abs=1e-8)
    assert not any(status == 1 for status, _ in ok.log)
    risky = driver(path, instance="g08", Gamma=0.8)  # accepted: below the one-mode 0.879
    warnings = [m for status, m in risky.log if status == 1]
    assert warnings and "0.7228" in warnings[0] and "Gamma = 0.8" in warnings[0]
    off = driver(path, instance="g08off", Gamma=0.8, n_modes_check=0)
    assert off.get("Gamma_star_N") == 0.0 and not off.log
