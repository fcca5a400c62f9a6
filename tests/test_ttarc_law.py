"""The TTARC control law alone (pure model, no plant): projection, fast gains,
the s-dynamics identity, the sign of the adaptation, state restore."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.forcegate import force_gate
from components.onemode import one_mode
from components.params import Physical
from components.ttarc.model import (
    ID,
    IK_U,
    K_U_FLOOR,
    PARAM_NAMES,
    Gains,
    TTARCModel,
    fast_gains,
    nominal_parameters,
    old_design,
    parameter_bounds,
)

INPUT_NAMES = ("y_r", "dy_r", "ddy_r", "theta", "dtheta", "alpha", "dalpha", "f_e")


# -- Gamma* and the refusal of Gamma outside [0, Gamma*) ---------------------------------
def test_gamma_star_one_mode_closed_form():
    c = TTARCModel(Physical(), Gains())
    assert c.gamma_star == pytest.approx(0.879, abs=5e-4)  # docs/design.md section 11


@pytest.mark.parametrize("gamma", [0.8791, 0.9, 1.0, -0.1])
def test_gamma_outside_range_is_refused_with_both_values(gamma):
    with pytest.raises(ValueError) as err:
        TTARCModel(Physical(), Gains(Gamma=gamma))
    msg = str(err.value)
    assert f"Gamma = {gamma!r}" in msg and "Gamma* = 0.879" in msg


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.878])
def test_gamma_inside_range_is_accepted(gamma):
    TTARCModel(Physical(), Gains(Gamma=gamma))


@pytest.mark.parametrize("name, value", [("k1", 0.0), ("k_r", -1.0), ("eps", 0.0), ("p_fd", 0.0), ("p_fd", 5.0),
                                         ("fast_on", 2), ("adapt_on", -1), ("theta_uncertainty", -0.1),
                                         ("mu_f", -0.3), ("d_max", math.nan)])
def test_bad_parameter_is_named(name, value):
    with pytest.raises(ValueError, match=name):
        TTARCModel(Physical(), Gains(**{name: value}))


def test_negative_rate_is_named():
    rates = list(Gains().rates)
    rates[3] = -1.0
    with pytest.raises(ValueError, match="gamma_c_dalpha"):
        TTARCModel(Physical(), Gains(rates=tuple(rates)))


# -- projection bounds ------------------------------------------------------------------------
@pytest.mark.parametrize("kappa_1", [0.1285, -0.1285])
@pytest.mark.parametrize("rel", [0.0, 0.2, 0.5, 0.95, 3.0])
def test_bounds_ordered_and_K_u_away_from_zero(kappa_1, rel):
    m = one_mode(Physical(kappa_1=kappa_1))
    nom = nominal_parameters(m, 0.5)
    lo, hi = parameter_bounds(m, 0.5, rel, d_max=20.0)
    assert np.all(lo <= nom) and np.all(nom <= hi)
    k = nom[IK_U]
    assert math.copysign(1, k) == math.copysign(1, kappa_1)
    # the whole K_u interval on the nominal side, at least K_U_FLOOR |K_u| from zero
    assert min(abs(lo[IK_U]), abs(hi[IK_U])) >= K_U_FLOOR * abs(k) * (1 - 1e-12)
    assert lo[IK_U] * hi[IK_U] > 0
    if rel < 1 - K_U_FLOOR:
        assert hi[IK_U] - lo[IK_U] == pytest.approx(2 * rel * abs(k))
    assert (lo[ID], hi[ID]) == (-20.0, 20.0)
    # a negative nominal coefficient (c_dtheta, c_fric) still gives lo < hi
    if rel > 0:
        assert np.all(lo < hi)


# -- projection keeps every estimate inside its bounds, whatever s does -------------------------------
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(seq=st.lists(st.tuples(*[finite] * 8), min_size=1, max_size=40),
       rate_scale=st.floats(min_value=0.0, max_value=1e9),
       rel=st.floats(min_value=0.0, max_value=2.0),
       h=st.floats(min_value=1e-5, max_value=0.1))
def test_projection_keeps_estimates_in_bounds(seq, rate_scale, rel, h):
    c = TTARCModel(Physical(), Gains(rates=(rate_scale,) * 7, theta_uncertainty=rel, d_max=5.0))
    for inputs in seq:
        o = c.step(h, *inputs)
        for est in (c.theta_hat, o.estimates):
            assert np.all(np.isfinite(est))
            assert np.all(c.lo <= est) and np.all(est <= c.hi)
        assert abs(o.u) <= c.p.u_max


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(st.lists(finite, min_size=7, max_size=7), finite), min_size=1, max_size=50))
def test_projection_of_raw_updates(steps):
    """The update itself, with adversarial regressors and s (no control law in between)."""
    c = TTARCModel(Physical(kappa_1=-0.1285), Gains(rates=(1e4,) * 7))
    for phi, s in steps:
        c.adapt(1e-3, np.array(phi), s)
        assert np.all(c.lo <= c.theta_hat) and np.all(c.theta_hat <= c.hi)
        assert c.theta_hat[IK_U] <= -K_U_FLOOR * abs(c.nominal[IK_U])


def test_projection_stops_at_a_bound_and_leaves_it_inward():
    """Paper eq. (10): no motion past a bound, free motion back inside."""
    c = TTARCModel(Physical(), Gains(rates=(0, 0, 0, 0, 0, 0, 1.0)))
    phi = np.zeros(7)
    phi[ID] = 1.0
    c.adapt(1.0, phi, 1e3)
    assert c.theta_hat[ID] == c.hi[ID]
    c.adapt(1.0, phi, 1e3)
    assert c.theta_hat[ID] == c.hi[ID]
    c.adapt(1.0, phi, -1.0)
    assert c.theta_hat[ID] == c.hi[ID] - 1.0


def test_contact_slows_the_free_arm_model_but_not_the_offset():
    """f_adapt: at |f_e| = f_adapt every estimate but d moves at half its rate, d at its full
    rate; with f_adapt = 0 the weight is exactly 1 (the old law)."""
    g = Gains()
    phi = np.array([0.5, 0.01, 0.1, 0.2, 0.3, 0.2, 1.0])
    a, b = TTARCModel(Physical(), g), TTARCModel(Physical(), g)
    assert a.contact_weight(0.0) == 1.0 and a.contact_weight(g.f_adapt) == 0.5
    assert TTARCModel(Physical(), Gains(f_adapt=0.0)).contact_weight(0.3) == 1.0
    a.adapt(1e-3, phi, 0.01)
    b.adapt(1e-3, phi, 0.01, b.contact_weight(-g.f_adapt))
    moved = (a.theta_hat - a.nominal) != 0
    ratio = (b.theta_hat - b.nominal)[moved] / (a.theta_hat - a.nominal)[moved]
    names = [n for n, m in zip(PARAM_NAMES, moved) if m]
    assert ratio == pytest.approx([1.0 if n == "d" else 0.5 for n in names])
    assert "d" in names and "K_u" in names


def _numpy_adapt(c: TTARCModel, h: float, phi: np.ndarray, s: float, weight: float) -> np.ndarray:
    """The update as the array expression it was written as before it went to floats."""
    rates = c.rates * weight
    rates[ID] = c.rates[ID]
    return (c.theta_hat + (h * rates) * phi * s).clip(c.lo, c.hi)


_edge = st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e300, -1e300, math.inf, -math.inf, math.nan, 5e-324])


@settings(max_examples=300, deadline=None)
@given(start=st.lists(st.floats(allow_nan=True) | _edge, min_size=7, max_size=7),
       phi=st.lists(st.floats(allow_nan=True) | _edge, min_size=7, max_size=7),
       s=st.floats(allow_nan=True) | _edge, weight=st.floats(min_value=0.0, max_value=1.0) | st.just(1.0),
       h=st.floats(min_value=1e-6, max_value=1.0), on_bound=st.lists(st.integers(0, 2), min_size=7, max_size=7))
def test_float_adaptation_is_the_array_expression_to_the_bit(start, phi, s, weight, h, on_bound):
    """adapt works on floats element by element; it must give numpy's bits, the clip's
    included: ties with a bound (signed zeros too), infinities, a NaN kept."""
    c = TTARCModel(Physical(), Gains(d_max=0.0))  # d's bounds are -0.0 and 0.0
    # some starts exactly on a bound, so the update can land on it
    start = [c.lo[i] if b == 1 else c.hi[i] if b == 2 else x for i, (x, b) in enumerate(zip(start, on_bound))]
    c.theta_hat = np.array(start)
    with np.errstate(all="ignore"):
        want = _numpy_adapt(c, h, np.array(phi), s, weight)
    c.adapt(h, phi, s, weight)

    def bits(a):  # which NaN comes out of NaN + NaN (its sign bit) is the adder's choice
        return np.where(np.isnan(a), np.nan, a).tobytes()
    assert bits(c.theta_hat) == bits(want)


def test_adapt_off_freezes_estimates():
    c = TTARCModel(Physical(), Gains(adapt_on=0, rates=(1e6,) * 7))
    for _k in range(20):
        c.step(1e-3, 0.1, 0.0, 0.0, 0.0, 0.3, 0.01, -0.2, 0.0)
    assert np.array_equal(c.theta_hat, c.nominal)


# -- the law: s' = u_s + u_f on the nominal one-mode model ------------------------------------------
@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.8])
@pytest.mark.parametrize("design", ["old", "new", "new, friction on y_r'"])
def test_sliding_dynamics_identity_on_nominal_model(gamma, design):
    """With exact estimates, substituting u into the one-mode model (eq. 4)
    gives s' = y_G'' - x2eq' = u_s + u_f (eq. 13 without parameter error).
    New design: s is taken about y_r + z (u_f = 0, the fast loop is in z''); with
    the friction compensated on y_r', s' = u_s + c_fric (tanh(l theta') - tanh(l y_r')); with the
    force gated in the compensation (the default), s' also keeps c_fe (f_e - f_q)."""
    p = Physical(u_max=1e3)  # no clipping for these random states
    g = (old_design(Gamma=gamma) if design == "old" else
         Gains(Gamma=gamma, friction_on_reference=int(design.endswith("y_r'"))))
    c = TTARCModel(p, g)
    th = c.nominal
    w = -g.p_w
    rng = np.random.default_rng(1)
    for _ in range(50):
        y_r, dy_r, ddy_r, ddy_d = rng.normal(0, [0.3, 1.0, 3.0, 3.0])
        theta, dtheta, alpha, dalpha, f_e = rng.normal(0, [0.3, 1.0, 0.02, 0.5, 0.3])
        c.z, c.v = rng.normal(0, [0.01, 0.1])
        o, _ = c.evaluate(y_r, dy_r, ddy_r, theta, dtheta, alpha, dalpha, f_e, ddy_d)
        assert not o.saturated
        ddth, ddal = c.m.accelerations(o.u, alpha, dtheta, dalpha, f_e)
        if design == "old":
            dref, ddref, mismatch = dy_r, ddy_r, 0.0
            u_f = o.u_fast * c.theta_hat[IK_U]
        else:
            cc = g.mu_f * c.fast_gains()[1]
            dref = dy_r + c.v - o.q_f
            ddref = ddy_r - 2 * w * c.v + 2 * w * o.q_f - w * w * c.z - cc * dalpha
            mismatch = th[4] * (math.tanh(p.lambda_v * dtheta) - math.tanh(p.lambda_v * dy_r)) * g.friction_on_reference
            # the compensation takes the gated force: what the gate holds back stays in s'
            mismatch += th[5] * (f_e - force_gate(f_e, g.f_dead)) * g.f_gate_feedforward
            u_f = 0.0
        de = dtheta + gamma * dalpha - dref
        s_dot = ddth + gamma * ddal - (ddref - g.k1 * de)
        u_s = -g.k_r * o.s - g.h_s * max(-1.0, min(1.0, o.s / g.eps))
        assert s_dot == pytest.approx(u_s + u_f + mismatch, rel=1e-9, abs=1e-9)


def test_u_is_sum_of_slow_and_fast_and_clipped():
    c = TTARCModel(Physical(), Gains())
    o, _ = c.evaluate(0.01, 0, 0, 0, 0, 0.01, 0.1, 0)
    assert o.u == pytest.approx(o.u_slow + o.u_fast)
    o, _ = c.evaluate(5.0, 0, 0, 0, 0, 0, 0, 0)
    assert o.saturated and o.u == c.p.u_max and o.u_slow > c.p.u_max


# -- fast gains ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gamma", [0.0, 0.3, 0.5, 0.8])
@pytest.mark.parametrize("p_fd", [-5.0, -30.0, -120.0])
@pytest.mark.parametrize("k_u_scale", [1.0, 0.6, 1.4])
def test_fast_gains_place_double_pole(gamma, p_fd, k_u_scale):
    m = one_mode(Physical())
    k_u = m.K_u(gamma) * k_u_scale
    K_cl = m.K_cl(gamma)
    kf1, kf2, n2 = fast_gains(float(m.zeta[5]), k_u, K_cl, p_fd)
    a = np.array([[0.0, 1.0], [K_cl - n2 * kf1, -n2 * kf2]])
    # characteristic polynomial s^2 - 2 p s + p^2, and the (defective) double eigenvalue
    assert np.trace(a) == pytest.approx(2 * p_fd, rel=1e-12)
    assert np.linalg.det(a) == pytest.approx(p_fd**2, rel=1e-9)
    ev = np.linalg.eigvals(a)
    assert np.allclose(ev, p_fd, rtol=1e-6, atol=1e-6)


def test_fast_gains_equal_paper_eta_scaled_form():
    """Paper (18)-(22) in the time zeta = t/mu with eta1 = alpha/mu^2, eta2 = alpha'/mu
    and pole p_bar = mu p_fd give the same u_f as the unscaled gains."""
    m = one_mode(Physical())
    gamma, p_fd = 0.5, -30.0
    K_cl = m.K_cl(gamma)
    mu = 1.0 / math.sqrt(abs(K_cl))
    K_clf = mu**2 * K_cl
    kf1, kf2, n2 = fast_gains(float(m.zeta[5]), m.K_u(gamma), K_cl, p_fd)
    p_bar = mu * p_fd
    kb1, kb2 = (p_bar**2 + K_clf) / n2, -2 * p_bar / n2
    alpha, dalpha = 0.013, -0.21
    assert kb1 * alpha / mu**2 + kb2 * dalpha / mu == pytest.approx(kf1 * alpha + kf2 * dalpha, rel=1e-12)


def test_fast_off_gives_no_fast_part():
    c = TTARCModel(Physical(), Gains(fast_on=0))
    o, _ = c.evaluate(0, 0, 0, 0, 0, 0.02, 0.3, 0)
    assert o.u_fast == 0.0


# -- the sign of the adaptation: d^ must converge to the true offset ---------------------------------------
@pytest.mark.parametrize("d_true", [3.0, -2.0])
def test_offset_adaptation_converges_to_true_offset(d_true):
    """Rigid plant (alpha = 0) exactly as the controller models it plus a
    constant offset: with th^' = +G phi s the estimate converges to d_true and
    the error vanishes; the opposite sign would drive d^ to a bound."""
    p = Physical()
    c = TTARCModel(p, Gains(Gamma=0.5, rates=(0, 0, 0, 0, 0, 0, 2000.0), fast_on=0))
    th = c.nominal
    h, sub = 1e-3, 10
    theta = dtheta = 0.0
    errs = []
    for _k in range(3000):
        o = c.step(h, 0.1, 0.0, 0.0, theta, dtheta, 0.0, 0.0, 0.0)
        for _ in range(sub):
            dd = th[IK_U] * o.u + th[2] * dtheta + th[4] * math.tanh(p.lambda_v * dtheta) + d_true
            dtheta += dd * h / sub
            theta += dtheta * h / sub
        errs.append(o.e)
    assert c.theta_hat[ID] == pytest.approx(d_true, rel=0.02)
    assert abs(errs[-1]) < 1e-5


# -- FMU state: bit-identical restore -----------------------------------------------------------------------
def test_state_restore_is_bit_identical():
    c = TTARCModel(Physical(), Gains())
    rng = np.random.default_rng(7)
    inputs = rng.normal(0, 0.1, size=(60, 8))
    for x in inputs[:20]:
        c.step(1e-3, *x)
    saved = c.get_state()
    first = [c.step(1e-3, *x).u for x in inputs[20:]]
    est_first = c.theta_hat.copy()
    c.set_state(saved)
    second = [c.step(1e-3, *x).u for x in inputs[20:]]
    assert first == second
    assert np.array_equal(est_first, c.theta_hat)


def test_param_names_match_regressor():
    assert PARAM_NAMES == ("K_u", "c_alpha", "c_dtheta", "c_dalpha", "c_fric", "c_fe", "d")
    c = TTARCModel(Physical(), old_design())
    _, phi = c.evaluate(0, 0, 0, 0, 0.5, 0.01, 0.2, 0.3)
    assert phi[1:].tolist() == [0.01, 0.5, 0.2, math.tanh(100 * 0.5), 0.3, 1.0]
    # the new design's friction regressor is that of the reference velocity
    _, phi = TTARCModel(Physical(), Gains(friction_on_reference=1)).evaluate(0, 0.004, 0, 0, 0.5, 0.01, 0.2, 0.3)
    assert phi[4] == math.tanh(100 * 0.004)
