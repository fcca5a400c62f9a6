"""The Impedance FMU alone (docs/design.md section 6): pass-through, exact step response, steady
offset, signs against the steady-contact oracle of section 11, bad parameters, FMU state."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import fmu_file
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_driver import init_refused_log

from components.beam import modal_model
from components.params import Physical

L = 0.381
DEG = math.pi / 180


@pytest.fixture(scope="module")
def path():
    return fmu_file("Impedance")


def run(d, n, h, y_d=lambda t: (0.0, 0.0, 0.0), f_e=lambda t, y_r: 0.0):
    """Step ``n`` times; inputs y_d at the end of each step, f_e from the previous y_r."""
    out = np.zeros((n + 1, 3))
    out[0] = d.get("y_r", "dy_r", "ddy_r")
    for k in range(n):
        d.t = k * h
        yd = y_d((k + 1) * h)
        d.step(h, y_d=yd[0], dy_d=yd[1], ddy_d=yd[2], f_e=f_e(k * h, out[k, 0]))
        out[k + 1] = d.get("y_r", "dy_r", "ddy_r")
    return out


def test_validates_with_zero_problems_and_units_on_every_real(path):
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert all(v.unit for v in md.modelVariables if v.type == "Real")
    names = {v.name: v.causality for v in md.modelVariables}
    assert all(names[n] == "input" for n in ("y_d", "dy_d", "ddy_d", "f_e"))
    assert all(names[n] == "output" for n in ("y_r", "dy_r", "ddy_r"))


def test_passes_y_d_through_bit_for_bit_without_force(driver, path):
    rng = np.random.default_rng(1)
    d = driver(path)
    for k in range(500):
        yd, dyd, ddyd = rng.normal(size=3) * [1.0, 3.0, 30.0]
        d.t = k * 1e-3
        d.step(1e-3, y_d=yd, dy_d=dyd, ddy_d=ddyd, f_e=0.0)
        assert d.get("y_r", "dy_r", "ddy_r") == [yd, dyd, ddyd]
        assert d.get("e_imp") == 0.0


def closed_form(t, F, M, B, K, l):
    """e, e', e'' of M l e'' + B l e' + K l e = F from rest (under- or critically damped)."""
    wn = math.sqrt(K / M)
    z = B / (2 * math.sqrt(K * M))
    e_ss = F / (K * l)
    if abs(z - 1) < 1e-12:
        e = e_ss * (1 - (1 + wn * t) * np.exp(-wn * t))
        de = e_ss * wn**2 * t * np.exp(-wn * t)
    else:
        wd = wn * math.sqrt(1 - z * z)
        ex = np.exp(-z * wn * t)
        e = e_ss * (1 - ex * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t)))
        de = e_ss * wn**2 / wd * ex * np.sin(wd * t)
    dde = (F / l - B * de - K * e) / M
    return e, de, dde


@pytest.mark.parametrize("B_d", [1.0, 0.2])   # critically damped (the default) and zeta = 0.2
@pytest.mark.parametrize("h", [1e-3, 2e-2])   # exact for any step: a 20 ms step too
def test_step_response_matches_the_closed_form(driver, path, B_d, h):
    F, M, K = 0.3, 0.05, 5.0
    d = driver(path, B_d=B_d)
    n = round(1.0 / h)
    # a moving y_d must not change the deviation: the filter acts on e = y_r - y_d only
    def traj(t):
        return (0.2 * math.sin(3 * t), 0.6 * math.cos(3 * t), -1.8 * math.sin(3 * t))
    out = run(d, n, h, y_d=traj, f_e=lambda t, y: F)
    t = np.arange(n + 1) * h
    ref = np.array([traj(tt) for tt in t])
    e, de, dde = closed_form(t, F, M, B_d, K, L)
    scale = F / (K * L)
    assert np.abs(out[1:, 0] - ref[1:, 0] - e[1:]).max() < 1e-12 * scale
    assert np.abs(out[1:, 1] - ref[1:, 1] - de[1:]).max() < 1e-11 * scale * 10
    assert np.abs(out[1:, 2] - ref[1:, 2] - dde[1:]).max() < 1e-10 * scale * 100


def test_constant_force_gives_the_steady_offset_and_the_arm_yields(driver, path):
    d = driver(path, K_d=2.0, B_d=0.8)
    out = run(d, 8000, 1e-3, y_d=lambda t: (-40 * DEG, 0.0, 0.0), f_e=lambda t, y: 0.5)
    # a wall below pushes f_e > 0: y_r moves up by f_e/(K_d l)
    assert out[-1, 0] - (-40 * DEG) == pytest.approx(0.5 / (2.0 * L), rel=1e-9)
    assert abs(out[-1, 1]) < 1e-9 and abs(out[-1, 2]) < 1e-8


@pytest.mark.parametrize("K_e, K_d", [(2.0, 5.0), (20.0, 2.0)])
def test_signs_agree_with_the_steady_contact_oracle(driver, path, K_e, K_d):
    """Impedance FMU in a loop with an exact inner loop (y_G = y_r) and a static beam:
    y = y_r + (1 - Gamma) C f_e / l and f_e = K_e l (y_e - y) while y < y_e, solved together
    (the static loop gain K_e l c is 1.8 for the stiff wall); it must settle on
    f_ss = K_e l (y_e - y_d) / (1 + K_e/K_d + K_e l c) of docs/design.md section 11."""
    gamma, y_e, y_d = 0.5, -25 * DEG, -40 * DEG
    c = (1 - gamma) * modal_model(Physical(), 3).static_tip_compliance() / L
    d = driver(path, K_d=K_d, B_d=2 * math.sqrt(K_d * 0.05))
    state = {"f": 0.0}

    def force(t, y_r):
        state["f"] = max(0.0, K_e * L * (y_e - y_r) / (1 + K_e * L * c))
        return state["f"]

    run(d, 4000, 1e-3, y_d=lambda t: (y_d, 0.0, 0.0), f_e=force)
    f_ss = K_e * L * (y_e - y_d) / (1 + K_e / K_d + K_e * L * c)
    assert state["f"] == pytest.approx(f_ss, rel=1e-6)


def test_fmu_state_restore_is_bit_identical(driver, path):
    d = driver(path, B_d=0.3)
    def force(t, y):
        return 0.2 + 0.1 * math.sin(20 * t)
    run(d, 100, 1e-3, f_e=force)
    s = d.fmu.getFMUstate()
    blob = d.fmu.serializeFMUstate(s)
    t_saved = d.t

    def segment():
        vals = []
        for k in range(100, 200):
            d.t = k * 1e-3
            d.step(1e-3, f_e=force(k * 1e-3, 0.0))
            vals.append(d.get("y_r", "dy_r", "ddy_r"))
        return vals

    first = segment()
    d.fmu.setFMUstate(s)
    d.t = t_saved
    assert segment() == first
    d.fmu.setFMUstate(d.fmu.deSerializeFMUstate(blob))
    assert segment() == first
    d.fmu.freeFMUstate(s)


@pytest.mark.parametrize("name, value", [
    ("M_d", 0.0), ("M_d", -0.05), ("B_d", -0.1), ("K_d", 0.0), ("K_d", -5.0), ("l", 0.0), ("l", -0.381),
    ("B_d", float("nan")),
])
def test_bad_parameters_give_fmi2error_naming_them(path, name, value):
    log = init_refused_log(path, **{name: value})
    assert name in log and repr(value) in log


def test_non_finite_force_is_an_error_at_that_step(driver, path):
    d = driver(path)
    d.step(1e-3, f_e=0.1)
    with pytest.raises(FMICallException) as info:
        d.step(1e-3, f_e=float("nan"))
    assert info.value.status == 3 and "f_e" in d.log_text()


def test_reference_follows_a_restored_state():
    """The filter's float copy of its state is keyed on the state array: a restored
    state (set_state rebinds it) gives the reference it gave when it was saved."""
    from components.impedance.model import ImpedanceModel

    m = ImpedanceModel()
    m.step(1e-3, 0.5)
    saved, ref = m.get_state(), m.reference(0.1, 0.0, 0.0)
    for _ in range(20):
        m.step(1e-3, 0.5)
    assert m.reference(0.1, 0.0, 0.0) != ref
    m.set_state(saved)
    assert m.reference(0.1, 0.0, 0.0) == ref and (m.e, m.de) == tuple(saved["z"].tolist())
