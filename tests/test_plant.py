"""The flexible-link plant alone: the pure model where that is faster, the built FMU otherwise."""
from __future__ import annotations

import dataclasses
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from components.beam import frequency_roots, modal_model
from components.params import Physical
from components.plant.model import PlantModel, Sensors

NO_NOISE = dict(theta_resolution=0.0, theta_noise=0.0, alpha_noise=0.0)
LOSSLESS = dict(xi=0.0, kappa_2=0.0, b_v=0.0, A_f=0.0)


def pulse(t: float) -> float:
    return 5.0 if 0.1 <= t < 0.3 else 0.0


# -- modal analysis (docs/design.md section 11) ---------------------------------------------
@pytest.mark.parametrize("mu, expected", [
    (0.0, [1.87510, 4.69409, 7.85476, 10.99554]),
    (1.0, [1.24792, 4.03114, 7.13413]),
])
def test_modal_roots_match_the_oracle(mu, expected):
    roots = frequency_roots(mu, len(expected))
    assert np.allclose(roots, expected, atol=6e-6)


def test_static_tip_compliance_converges_to_euler_bernoulli():
    p = Physical()
    exact = p.l**3 / (3 * p.EI)
    short = [1 - modal_model(p, n).static_tip_compliance() / exact for n in (1, 2, 3, 4, 5)]
    assert 0.0 < short[2] < 0.0016  # "0.14 % short at N = 3"
    assert all(a > b > 0 for a, b in zip(short, short[1:]))  # monotone from below


def test_modes_are_mass_normalised_with_a_tip_mass():
    p = dataclasses.replace(Physical(), m_p=0.05)
    m = modal_model(p, 3)
    x = np.linspace(0, p.l, 20001)
    for i in range(3):
        phi = m.shape(i, x, p)
        mass = p.rho_A * np.trapezoid(phi * phi, x) + p.m_p * phi[-1] ** 2
        assert mass == pytest.approx(1.0, rel=1e-6)
        assert phi[-1] == pytest.approx(m.phi_e[i], rel=1e-9)


# -- integrator ------------------------------------------------------------------------
def test_integrator_matches_solve_ivp_on_a_voltage_pulse():
    """2 s pulse response at a 1 ms step within 1e-6 rad of solve_ivp(rtol=1e-10)."""
    p = Physical()
    h, n = 1e-3, 2000
    model = PlantModel(p, 3, sensors=Sensors(0, 0, 0))
    ours = []
    for k in range(n):
        model.step(h, pulse(k * h))
        ours.append((model.theta, model.alpha))
    ref = PlantModel(p, 3, sensors=Sensors(0, 0, 0))
    grid = np.arange(1, n + 1) * h
    x = ref.x.copy()
    theirs = []
    # piecewise-constant voltage: integrate each constant piece in one call
    for t0, t1, u in ((0.0, 0.1, 0.0), (0.1, 0.3, 5.0), (0.3, 2.0, 0.0)):
        ts = grid[(grid > t0 + 1e-12) & (grid <= t1 + 1e-12)]
        sol = solve_ivp(lambda t, xx, u=u: ref.rhs(xx, u), (t0, t1), x, method="DOP853",
                        rtol=1e-10, atol=1e-13, t_eval=ts)
        for xs in sol.y.T:
            ref.x = xs
            theirs.append((ref.theta, ref.alpha))
        x = sol.y[:, -1]
    err = np.abs(np.array(ours) - np.array(theirs)).max(axis=0)
    print(f"max |error| theta {err[0]:.2e} rad, alpha {err[1]:.2e} rad")
    assert np.ptp(np.array(theirs)[:, 0]) > 1.0  # the pulse really moved the arm
    assert err.max() < 1e-6


def test_lossless_plant_conserves_energy():
    p = dataclasses.replace(Physical(), **LOSSLESS)
    m = PlantModel(p, 3, sensors=Sensors(0, 0, 0))
    h = 1e-3
    for k in range(300):
        m.step(h, pulse(k * h))
    e0 = m.energy()
    energies = []
    for _ in range(2000):
        m.step(h, 0.0)
        energies.append(m.energy())
    assert e0 > 1e-3
    assert np.max(np.abs(np.array(energies) - e0)) / e0 < 1e-9


# -- the FMU ---------------------------------------------------------------------------
@pytest.mark.parametrize("n_modes", [1, 2, 3, 4, 5])
def test_padded_dot_products_are_the_sliced_ones_bit_for_bit(n_modes):
    """tip_z and energy() take their dot products on the whole state with zero-padded
    coefficients (model.py): on random states of many scales they give what the products
    on the slices of the state give, to the bit."""
    m = PlantModel(Physical(), n_modes=n_modes)
    n, pe = m.lin.n, m.modes.phi_e / m.p.l
    w = 0.5 * m.modes.omega**2
    rng = np.random.default_rng(n_modes)
    for x in rng.standard_normal((3000, 2 * n)) * 10.0 ** rng.uniform(-8, 2, (3000, 1)):
        m.x = x
        q, v = x[1:n], x[n:]
        assert m.tip_z() == (float(pe.dot(q)), float(pe.dot(x[n + 1:])))
        assert m.energy() == float((0.5 * v).dot(m._mass).dot(v) + w.dot(q * q))


def test_every_fmu_validates_with_zero_problems(plant_fmu):
    fmus = sorted(Path(plant_fmu).parent.glob("*.fmu"))
    assert fmus
    for f in fmus:
        assert validate_fmu(str(f)) == [], f.name


def test_every_real_has_a_unit_and_every_variable_a_description(plant_fmu):
    from fmpy import read_model_description

    for f in sorted(Path(plant_fmu).parent.glob("*.fmu")):
        md = read_model_description(str(f))
        units = {u.name for u in md.unitDefinitions}
        for v in md.modelVariables:
            assert v.description, f"{f.name}: {v.name}"
            if v.type == "Real":
                assert v.unit in units, f"{f.name}: {v.name}"
        assert md.coSimulation.needsExecutionTool is False
        assert md.defaultExperiment is not None
        with zipfile.ZipFile(f) as z:
            assert "false" in z.read("modelDescription.xml").decode().split("needsExecutionTool=")[1][:7]


def test_free_vibration_frequency_matches_linearised_eigenvalues(plant_fmu, driver):
    params = dict(NO_NOISE, **LOSSLESS, n_modes=3)
    d = driver(plant_fmu, **params)
    h = 1e-3
    alpha = []
    for k in range(8192):
        d.step(h, u=pulse(k * h) if k < 300 else 0.0)
        if k >= 300:
            alpha.append(d.get("alpha"))
    alpha = np.array(alpha)
    spec = np.abs(np.fft.rfft(alpha * np.hanning(len(alpha)), n=8 * len(alpha)))
    freqs = np.fft.rfftfreq(8 * len(alpha), h)
    k = int(np.argmax(spec[1:])) + 1
    a, b, c = np.log(spec[k - 1:k + 2])
    f_peak = freqs[k] + 0.5 * (a - c) / (a - 2 * b + c) * (freqs[1] - freqs[0])
    p = dataclasses.replace(Physical(), **LOSSLESS)
    m = modal_model(p, 3)
    K = np.diag(np.concatenate([[0.0], m.omega**2]))
    eig = np.sort(np.linalg.eigvals(np.linalg.solve(m.mass_matrix(), K)).real)
    f_first = math.sqrt(eig[1]) / (2 * math.pi)  # eig[0] is the rigid-body mode
    print(f"measured {f_peak:.4f} Hz, linearised {f_first:.4f} Hz")
    assert f_peak == pytest.approx(f_first, rel=2e-3)
    assert f_peak > m.omega[0] / (2 * math.pi) * 1.2  # pinned hub: well above the clamped 3 Hz


def test_contact_force_pushes_and_never_pulls(plant_fmu, driver):
    y_e, K_e = -0.3, 20.0
    d = driver(plant_fmu, **NO_NOISE)
    l = d.get("l")
    seen_contact = seen_free_after = False
    for k in range(3000):
        u = -3.0 if k < 1500 else 3.0  # into the wall, then away from it
        d.step(1e-3, u=u, env_K_e=K_e, env_y_e=y_e)
        y, f_e = d.get("y", "f_e")
        assert f_e >= 0.0
        expected = K_e * l * (y_e - y) if y < y_e else 0.0
        assert f_e == pytest.approx(expected, abs=1e-12)
        seen_contact |= f_e > 0.1
        seen_free_after |= k > 1500 and y > y_e and f_e == 0.0
    assert seen_contact and seen_free_after


def test_contact_on_the_positive_side_is_the_mirror_image():
    p = Physical()
    below = PlantModel(p, 3, env_dir=-1, sensors=Sensors(0, 0, 0))
    above = PlantModel(p, 3, env_dir=+1, sensors=Sensors(0, 0, 0))
    for _k in range(1500):
        below.step(1e-3, -3.0, 20.0, -0.3)
        above.step(1e-3, +3.0, 20.0, +0.3)
        assert above.f_e <= 0.0
        assert above.y == pytest.approx(-below.y, abs=1e-12)
        assert above.f_e == pytest.approx(-below.f_e, abs=1e-12)
    assert below.f_e > 0.1


def test_noise_is_reproducible_from_the_seed(plant_fmu, driver):
    def run(seed):
        d = driver(plant_fmu, instance=f"s{seed}", seed=seed, theta_noise=1e-3)
        out = []
        for _ in range(200):
            d.step(1e-3, u=1.0)
            out.append(d.get("theta_meas", "alpha_meas", "theta"))
        return np.array(out)

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, :2], c[:, :2])
    assert np.array_equal(a[:, 2], c[:, 2])  # noise never feeds back into the true state
    res = 2 * math.pi / 4096
    q = a[:, 0] / res
    assert np.allclose(q, np.round(q), atol=1e-9)  # encoder quantisation
    assert 0.5e-4 < np.std(a[:, 1] - run_alpha_true()) < 5e-4


def run_alpha_true():
    m = PlantModel(Physical(), 3, sensors=Sensors(0, 0, 0))
    out = []
    for _ in range(200):
        m.step(1e-3, 1.0)
        out.append(m.alpha)
    return np.array(out)


def test_state_save_and_restore_is_bit_identical(plant_fmu, driver):
    d = driver(plant_fmu, theta_noise=1e-3)
    names = ("theta", "alpha", "dtheta", "theta_meas", "alpha_meas", "f_e")

    def segment():
        out = []
        for k in range(100):
            d.step(1e-3, u=2.0 * math.sin(k / 10), env_K_e=5.0, env_y_e=-0.05)
            out.append(d.get(*names))
        return out

    segment()
    state = d.fmu.getFMUstate()
    t_saved = d.t
    first = segment()
    d.fmu.setFMUstate(state)
    d.t = t_saved
    assert segment() == first
    blob = d.fmu.serializeFMUstate(state)
    d.fmu.freeFMUstate(state)
    segment()
    restored = d.fmu.deSerializeFMUstate(blob)
    d.fmu.setFMUstate(restored)
    d.t = t_saved
    assert segment() == first


@pytest.mark.parametrize("name, value", [
    ("l", 0.0), ("l", -1.0), ("EI", 0.0), ("EI", -0.1), ("rho_A", 0.0), ("rho_A", -2.0),
    ("n_modes", 0), ("n_modes", 6), ("xi", float("nan")),
])
def test_non_physical_parameters_give_fmi2error_naming_them(plant_fmu, driver, name, value):
    from fmu_driver import init_refused_log

    log = init_refused_log(plant_fmu, **{name: value})  # fmi2Error, not fmi2Fatal
    assert name in log and repr(value) in log


@pytest.mark.parametrize("name", ["u", "env_K_e", "env_y_e"])
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_inputs_give_fmi2error_at_that_step(plant_fmu, driver, name, value):
    d = driver(plant_fmu, instance="nan")
    for _ in range(5):
        d.step(1e-3, u=0.5)
    with pytest.raises(FMICallException) as info:
        d.step(1e-3, **{name: value})
    assert info.value.status == 3
    assert name in d.log_text() and "t = 0.006" in d.log_text()
    with pytest.raises(FMICallException):  # stays in error until reset
        d.step(1e-3, **{name: 0.0})


def test_negative_stiffness_input_is_refused(plant_fmu, driver):
    d = driver(plant_fmu, instance="negK")
    with pytest.raises(FMICallException):
        d.step(1e-3, env_K_e=-1.0)
    assert "env_K_e = -1.0" in d.log_text()


def test_outputs_in_one_pass_are_the_properties_and_follow_a_restored_state():
    """PlantModel.outputs() (what the facade publishes) against the properties, in contact,
    and after set_state rebinds the state vector (its tip-deflection cache must follow)."""
    m = PlantModel(Physical(), seed=5)
    touched = False
    for k in range(400):
        m.step(1e-3, -3.0 if k < 300 else 3.0, 50.0, -0.05)  # the wall is below y_e (env_dir -1)
        touched = touched or m.f_e != 0.0
        assert m.outputs() == (m.theta, m.dtheta, m.alpha, m.dalpha, m.y, m.f_e)
    assert touched, "the run reached the wall"
    saved, out = m.get_state(), m.outputs()
    for _ in range(50):
        m.step(1e-3, 1.0, 50.0, -0.05)
    assert m.outputs() != out
    m.set_state(saved)
    assert m.outputs() == out
