"""The smooth force gate f^3/(f^2 + f_0^2) of the TTARC and the impedance filter
(docs/settling.md, "The force gate"), and its use in the two blocks."""
from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from components.forcegate import force_gate
from components.impedance.model import ImpedanceModel
from components.params import Physical
from components.ttarc.model import Gains, TTARCModel

forces = st.floats(-10.0, 10.0, allow_nan=False)
widths = st.floats(1e-4, 0.1)


@given(forces, widths)
def test_gate_is_odd_shrinks_and_errs_by_f0_squared_over_f_squared(f, f_0):
    g = force_gate(f, f_0)
    assert force_gate(-f, f_0) == -g
    assert abs(g) <= abs(f) and g * f >= 0
    if f != 0.0:
        # f - g = f f_0^2/(f^2 + f_0^2): relative error below (f_0/f)^2
        assert (f - g) / f == pytest.approx(f_0**2 / (f**2 + f_0**2), rel=1e-9, abs=1e-15)


@given(forces, forces, widths)
def test_gate_is_monotonic(a, b, f_0):
    lo, hi = sorted((a, b))
    assert force_gate(lo, f_0) <= force_gate(hi, f_0)


def test_zero_width_passes_the_force_bit_for_bit():
    for f in (0.0, -0.0, 1e-300, 0.0123, -7.5):
        assert force_gate(f, 0.0) == f and math.copysign(1.0, force_gate(f, 0.0)) == math.copysign(1.0, f)


def test_noise_is_scaled_by_its_square_and_a_contact_passes():
    """Free-motion noise of 0.008 N keeps ~7 % of itself at f_0 = 0.03 N; the paper's soft
    contact (0.13 N) loses 5 %, not the 23 % a dead zone of the same width takes."""
    assert force_gate(0.008, 0.03) / 0.008 == pytest.approx(0.008**2 / (0.008**2 + 0.03**2))
    assert force_gate(0.008, 0.03) / 0.008 < 0.07
    assert 1 - force_gate(0.13, 0.03) / 0.13 < 0.06


def test_impedance_yields_to_the_gated_force():
    """A held force: e settles at f_q/(K_d l), f_q the gated force; f_gate = 0 is f itself."""
    f = 0.1
    for f_gate in (0.0, 0.03):
        m = ImpedanceModel(K_d=5.0, l=0.381, f_gate=f_gate)
        for _ in range(5000):
            m.step(1e-3, f)
        assert m.e == pytest.approx(force_gate(f, f_gate) / (5.0 * 0.381), rel=1e-9)
    with pytest.raises(ValueError, match=r"parameter f_gate = -0.01 N must be >= 0"):
        ImpedanceModel(f_gate=-0.01)
    with pytest.raises(ValueError, match="parameter f_gate = nan is not finite"):
        ImpedanceModel(f_gate=math.nan)


def test_ttarc_gates_the_force_in_the_quasi_static_deflection_and_the_compensation():
    """q_f = c (alpha + n_fe f_q/K_cl) at alpha = 0 and y_d'' = 0 is proportional to the
    force alpha_s takes: gated, dead zone or f_e; u moves with the compensation's force."""
    def q_and_u(f_e, **kw):
        m = TTARCModel(Physical(), Gains(**kw))
        o, phi = m.evaluate(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, f_e, 0.0)
        return o.q_f, o.u, phi[5]
    f, f_0 = 0.05, 0.03
    q_gate, u_gate, phi_gate = q_and_u(f)
    q_dead, _, _ = q_and_u(f, f_gate_smooth=0)
    assert q_dead / q_gate == pytest.approx((f - f_0) / force_gate(f, f_0))
    q_none, u_raw, phi_raw = q_and_u(f, f_dead=0.0, f_gate_feedforward=0)
    assert q_gate / q_none == pytest.approx(force_gate(f, f_0) / f)
    assert phi_gate == force_gate(f, f_0) and phi_raw == f
    _, u_ff_off, _ = q_and_u(f, f_gate_feedforward=0)
    m = TTARCModel(Physical(), Gains())
    # only the compensation differs: -c_fe (f_q - f)/K_u
    assert u_gate - u_ff_off == pytest.approx(-m.nominal[5] * (force_gate(f, f_0) - f) / m.nominal[0])
    with pytest.raises(ValueError, match="parameter f_gate_smooth = 2 must be 0 or 1"):
        Gains(f_gate_smooth=2).check()
