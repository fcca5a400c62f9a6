"""TTARC in closed loop with the plant: no contact, ideal sensing (the plant's
true states wired into the controller), the paper's square wave.

Most runs use the pure models (PlantModel, TTARCModel) stepped in Python;
one runs the built FMUs through fmpy and must agree with the pure loop.

Timing of every loop here: at t_k the controller sees the plant's states at
t_k and the reference at t_k and returns u, which the plant holds over
[t_k, t_k + h] -- the Gauss-Seidel order TTARC -> Plant of the master.
"""
from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass

import numpy as np
import pytest

from components.params import Physical
from components.plant.model import PlantModel, Sensors
from components.trajectory.model import TrajectoryModel
from components.ttarc.model import PARAM_NAMES, Gains, TTARCModel

H = 1e-3
T_END = 9.0
TRANSITIONS = (1.0, 3.0, 5.0, 7.0)
TRAJ = TrajectoryModel()  # the paper's wave: 0 <-> -40 deg, 80 deg/s, 240 deg/s2, t = 1, 3, 5, 7 s
MOVE = TRAJ.move_duration  # 0.833 s

# the declared model error of the adaptation tests: the plant carries a
# 20 g payload the controller does not know of, and the controller's EI is 20 % low
PLANT_MISMATCHED = Physical(m_p=0.02)
CTRL_MISMATCHED = Physical(EI=0.8 * Physical().EI)


@dataclass
class Run:
    t: np.ndarray
    e: np.ndarray          # y_G - y_r
    alpha: np.ndarray
    u: np.ndarray
    estimates: np.ndarray  # (n, 7), the estimates used for u at each step
    ctrl: TTARCModel

    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.e**2)))

    def steady(self) -> list[float]:
        """|e| 0.5 s after each move has ended."""
        return [float(abs(self.e[int(round((t0 + MOVE + 0.5) / H))])) for t0 in TRANSITIONS]

    def ringing(self) -> list[float]:
        """RMS of alpha over the 1 s after each move has ended."""
        out = []
        for t0 in TRANSITIONS:
            k0 = int(round((t0 + MOVE) / H))
            out.append(float(np.sqrt(np.mean(self.alpha[k0:k0 + int(round(1.0 / H))] ** 2))))
        return out


def closed_loop(gains: Gains = Gains(), plant_phys: Physical = Physical(), ctrl_phys: Physical = Physical(),
                t_end: float = T_END, n_modes: int = 3, ref_lead: int = 0) -> Run:
    """``ref_lead = 1``: the controller gets the reference of t_{k+1} with the
    plant's states of t_k, as behind a Trajectory block that steps first in a
    Gauss-Seidel master; ``e`` is then still y_G(t_k) - y_r(t_k)."""
    plant = PlantModel(plant_phys, n_modes=n_modes, sensors=Sensors(0, 0, 0))
    ctrl = TTARCModel(ctrl_phys, gains)
    n = int(round(t_end / H)) + 1
    t = np.arange(n) * H
    e, alpha, u = np.zeros(n), np.zeros(n), np.zeros(n)
    est = np.zeros((n, len(PARAM_NAMES)))
    for k in range(n):
        y_r, dy_r, ddy_r = TRAJ.evaluate((k + ref_lead) * H)
        o = ctrl.step(H, y_r, dy_r, ddy_r, plant.theta, plant.dtheta, plant.alpha, plant.dalpha, plant.f_e)
        e[k] = o.e if not ref_lead else o.y_G - TRAJ.evaluate(t[k])[0]
        alpha[k], u[k], est[k] = plant.alpha, o.u, o.estimates
        plant.step(H, o.u)
    return Run(t, e, alpha, u, est, ctrl)


_RUNS: dict = {}


def cached(key, **kwargs) -> Run:
    if key not in _RUNS:
        _RUNS[key] = closed_loop(**kwargs)
    return _RUNS[key]


def nominal_run() -> Run:
    return cached("nominal")


# -- tracking ------------------------------------------------------------------------------------
def test_tracking_paper_trajectory_three_modes():
    r = nominal_run()
    rms, steady = r.rms(), r.steady()
    print(f"\nTTARC defaults, 3-mode plant, ideal sensing: RMS(y_G - y_r) = {rms:.3e} rad, "
          f"steady |e| 0.5 s after each move = {[f'{x:.2e}' for x in steady]} rad, "
          f"max |u| = {np.abs(r.u).max():.2f} V")
    assert rms < 1.2e-3
    assert max(steady) < 1e-3
    assert np.abs(r.u).max() < r.ctrl.p.u_max  # no saturation on this trajectory


def test_tracking_without_fast_feedback_is_tight():
    """The slow loop alone (the prototype's 1e-4 rad class)."""
    r = cached("nofast", gains=Gains(fast_on=0))
    print(f"\nfast_on = 0: RMS(e) = {r.rms():.3e} rad, steady = {[f'{x:.2e}' for x in r.steady()]} rad")
    assert r.rms() < 2e-4
    assert max(r.steady()) < 2e-4


# -- vibration suppression ------------------------------------------------------------------------
def test_fast_feedback_at_least_halves_residual_vibration():
    on, off = nominal_run().ringing(), cached("nofast", gains=Gains(fast_on=0)).ringing()
    factors = [b / a for a, b in zip(on, off)]
    print(f"\nresidual alpha RMS over 1 s after each move: fast_on=1 {[f'{x:.2e}' for x in on]}, "
          f"fast_on=0 {[f'{x:.2e}' for x in off]} rad; reduction {[f'{f:.1f}' for f in factors]}")
    assert all(f >= 2.0 for f in factors)


# -- adaptation under a declared model error -------------------------------------------------------
def _mismatched(adapt_on: int, fast_on: int) -> Run:
    return cached(("mis", adapt_on, fast_on), gains=Gains(adapt_on=adapt_on, fast_on=fast_on),
                  plant_phys=PLANT_MISMATCHED, ctrl_phys=CTRL_MISMATCHED)


def _assert_in_bounds(r: Run) -> None:
    lo, hi = r.ctrl.lo, r.ctrl.hi
    assert np.all(r.estimates >= lo) and np.all(r.estimates <= hi)
    assert np.all(r.ctrl.theta_hat >= lo) and np.all(r.ctrl.theta_hat <= hi)


def test_adaptation_reduces_tracking_error_under_model_error():
    """Slow subsystem alone (fast_on = 0), where the adaptation law's Lyapunov argument lives."""
    on, off = _mismatched(1, 0), _mismatched(0, 0)
    print(f"\nplant m_p = 0.02 kg (model 0), model EI 20 % low, fast_on=0: RMS(e) adapt on {on.rms():.3e}, "
          f"off {off.rms():.3e} rad (x{off.rms() / on.rms():.1f}); final K_u_hat {on.ctrl.theta_hat[0]:.2f} "
          f"(nominal {on.ctrl.nominal[0]:.2f}), d_hat {on.ctrl.theta_hat[-1]:.3f}")
    assert on.rms() < 0.4 * off.rms()
    _assert_in_bounds(on)
    assert np.array_equal(off.estimates, np.tile(off.ctrl.nominal, (len(off.t), 1)))


def test_adaptation_with_fast_feedback_on():
    on, off = _mismatched(1, 1), _mismatched(0, 1)
    print(f"\nsame model error, fast_on=1: RMS(e) adapt on {on.rms():.3e}, off {off.rms():.3e} rad; "
          f"ringing on {np.mean(on.ringing()):.2e}, off {np.mean(off.ringing()):.2e} rad")
    assert on.rms() < 0.9 * off.rms()
    _assert_in_bounds(on)


def test_estimates_stay_in_bounds_with_fast_adaptation_of_everything():
    """Every estimate adapted at a high rate on the mismatched plant: the
    projection must hold them in their bounds at every step (tracking may suffer)."""
    g = Gains(rates=(1e4, 1e5, 1e3, 1e3, 1e3, 1e3, 2e4), fast_on=0)
    r = closed_loop(gains=g, plant_phys=PLANT_MISMATCHED, ctrl_phys=CTRL_MISMATCHED, t_end=2.5)
    _assert_in_bounds(r)
    assert np.all(np.isfinite(r.e))


# -- linearised robustness of the defaults --------------------------------------------------------
def linear_closed_loop_eigenvalues(gains: Gains, plant_phys: Physical, ctrl_phys: Physical = Physical(),
                                   n_modes: int = 3) -> np.ndarray:
    """Eigenvalues of the continuous-time loop: N-mode plant without Coulomb
    friction (its tanh is compensated by the controller's model), the law
    inside the boundary layer (u_s = -(k_r + h_s/eps) s), and the two linear
    states of the adaptation, d^ and s_f.  The other estimates enter
    bilinearly and are frozen at nominal here."""
    from components.beam import modal_model
    from components.plant.model import LinearPart

    modes = modal_model(plant_phys, n_modes)
    lin = LinearPart(plant_phys, modes, 0.0)
    c = TTARCModel(ctrl_phys, gains)
    n, m = lin.n, 2 * lin.n
    pe = modes.phi_e / plant_phys.l
    th_, al_, dth_, dal_ = (np.zeros(m) for _ in range(4))
    th_[0], dth_[n] = 1.0, 1.0
    al_[1:n], dal_[n + 1:] = pe, pe
    g, k = gains, c.nominal
    s = dth_ + g.Gamma * dal_ + g.k1 * (th_ + g.Gamma * al_)
    k_s = g.k_r + g.h_s / g.eps
    kf1, kf2, _ = c.fast_gains()
    u_f = -g.mu_f * g.fast_on * (kf1 * al_ + kf2 * dal_)
    a = np.zeros((m + 2, m + 2))
    a[:m, :m] = lin.A + np.outer(lin.b, (-(k[1] * al_ + k[2] * dth_ + k[3] * dal_)
                                          - g.k1 * (dth_ + g.Gamma * dal_) - k_s * s + u_f) / k[0])
    a[:m, m] = -lin.b / k[0]
    rate = g.rates[-1] * g.adapt_on
    a[m, :m], a[m, m + 1] = rate * s, -rate * g.adapt_ignore_fast
    a[m + 1, :m], a[m + 1, m + 1] = u_f, -k_s
    return np.linalg.eigvals(a)


def test_defaults_stable_over_payload_and_stiffness_range():
    """Why mu_f = 0.2, p_fd = -40 and not the prototype's 0.3, -30: with the
    offset adaptation on, the prototype's loop has a right-half-plane pair
    for a 30 g payload (the zero dynamics drop into the slow loop's band)."""
    ei = Physical().EI
    worst = {}
    for label, g in (("defaults", Gains()), ("prototype 0.3/-30", Gains(mu_f=0.3, p_fd=-30.0))):
        worst[label] = max(float(linear_closed_loop_eigenvalues(g, Physical(m_p=m_p, EI=ei * f)).real.max())
                           for m_p in (0.0, 0.01, 0.02, 0.03) for f in (0.8, 1.0, 1.25))
    print(f"\nlinearised loop, m_p in [0, 0.03] kg, EI x [0.8, 1.25]: max Re(eig) {worst}")
    assert worst["defaults"] < -0.05
    assert float(linear_closed_loop_eigenvalues(Gains(), PLANT_MISMATCHED, CTRL_MISMATCHED).real.max()) < -0.05


# -- through the built FMUs -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ttarc_fmu():
    from conftest import fmu_file

    return fmu_file("TTARC")


def test_fmu_validates_with_units_on_every_real(ttarc_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(ttarc_fmu)) == []
    with zipfile.ZipFile(ttarc_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    defined = {u.get("name") for u in root.iter("Unit")}
    reals = [(sv.get("name"), sv.find("Real")) for sv in root.iter("ScalarVariable") if sv.find("Real") is not None]
    assert reals
    for name, real in reals:
        assert real.get("unit") in defined, name
    names = {sv.get("name"): sv.get("causality") for sv in root.iter("ScalarVariable")}
    for n in ("y_r", "dy_r", "ddy_r", "theta", "dtheta", "alpha", "dalpha", "f_e"):
        assert names[n] == "input"
    for n in ("u", "e_r", "s_r", "u_slow", "u_fast", "y_G", "K_u_hat", "d_hat", "Gamma_star"):
        assert names[n] == "output"


@pytest.mark.parametrize("gamma", [0.9, -0.1])
def test_fmu_refuses_gamma_outside_range(ttarc_fmu, gamma):
    from fmpy.fmi1 import FMICallException
    from fmu_driver import FmuDriver

    d = FmuDriver(ttarc_fmu, "bad_gamma")
    try:
        d.set(Gamma=gamma)
        with pytest.raises(FMICallException):
            d.initialize()
        text = d.log_text()
        assert f"Gamma = {gamma!r}" in text and "Gamma* = 0.879" in text, text
    finally:
        d.close()


def test_fmu_closed_loop_matches_pure_models(ttarc_fmu, plant_fmu, driver):
    """TTARC and plant FMUs, Gauss-Seidel TTARC -> Plant, over the first move;
    the FMU loop must reproduce the pure-model loop, and an FMU state saved
    mid-move (serialised to bytes and back) must replay bit for bit."""
    t_end = 2.2
    ref = closed_loop(t_end=t_end)
    ctrl = driver(ttarc_fmu, "ttarc")
    plant = driver(plant_fmu, "plant", theta_resolution=0.0, theta_noise=0.0, alpha_noise=0.0)
    assert ctrl.get("Gamma_star") == pytest.approx(0.879, abs=5e-4)
    states = ("theta", "dtheta", "alpha", "dalpha", "f_e")
    outputs = ("u", "e_r", "s_r", "d_hat", "K_u_hat", "u_fast")
    n = int(round(t_end / H)) + 1
    u, e = np.zeros(n), np.zeros(n)
    k_save, n_replay = int(round(1.4 / H)), 5
    blob, replay_in, replay_out = None, [], []
    for k in range(n):
        t = k * H
        y_r, dy_r, ddy_r = TRAJ.evaluate(t)
        inputs = dict(zip(states, plant.get(*states)), y_r=y_r, dy_r=dy_r, ddy_r=ddy_r, ddy_d=ddy_r)
        if k == k_save:
            st = ctrl.fmu.getFMUstate()
            blob = ctrl.fmu.serializeFMUstate(st)
            ctrl.fmu.freeFMUstate(st)
        ctrl.set(**inputs)
        ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        u[k], e[k] = ctrl.get("u", "e_r")
        if k_save <= k < k_save + n_replay:
            replay_in.append(inputs)
            replay_out.append(ctrl.get(*outputs))
        plant.set(u=u[k])
        plant.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
    assert np.max(np.abs(u - ref.u)) < 1e-9
    assert np.max(np.abs(e - ref.e)) < 1e-12
    st = ctrl.fmu.deSerializeFMUstate(blob)
    ctrl.fmu.setFMUstate(st)
    ctrl.fmu.freeFMUstate(st)
    for j, inputs in enumerate(replay_in):
        ctrl.set(**inputs)
        ctrl.fmu.doStep(currentCommunicationPoint=(k_save + j) * H, communicationStepSize=H)
        assert ctrl.get(*outputs) == replay_out[j]


def test_fmu_parameters_reach_the_model(ttarc_fmu, driver):
    """Every parameter of the facade, set to a non-default value, must give the
    pure model's outputs bit for bit on an arbitrary input sequence."""
    phys = dict(EI=0.09, m_p=0.01, kappa_1=0.12, b_v=0.01, A_f=0.02, u_max=6.0)
    gains = Gains(Gamma=0.3, k1=15.0, k_r=25.0, h_s=1.0, eps=0.1, mu_f=0.4, p_fd=-50.0, fast_on=1,
                  adapt_on=1, adapt_ignore_fast=0, theta_uncertainty=0.3, d_max=5.0,
                  rates=(50.0, 300.0, 20.0, 10.0, 5.0, 2.0, 800.0), p_w=-7.0, f_dead=0.01)
    switches = ("fast_in_reference", "friction_on_reference")
    params = dict(phys, Gamma=gains.Gamma, k1=gains.k1, k_r=gains.k_r, h_s=gains.h_s, eps=gains.eps,
                  mu_f=gains.mu_f, p_fd=gains.p_fd, fast_on=gains.fast_on, adapt_on=gains.adapt_on,
                  adapt_ignore_fast=gains.adapt_ignore_fast, theta_uncertainty=gains.theta_uncertainty,
                  d_max=gains.d_max, p_w=gains.p_w, f_dead=gains.f_dead,
                  **{f"gamma_{n}": r for n, r in zip(PARAM_NAMES, gains.rates)})
    names = ("y_r", "dy_r", "ddy_r", "theta", "dtheta", "alpha", "dalpha", "f_e", "ddy_d")
    for label, flags in (("new", (1, 1)), ("old", (0, 0)), ("mixed", (1, 0))):
        g = dataclasses.replace(gains, **dict(zip(switches, flags)))
        d = driver(ttarc_fmu, f"params_{label}", **params, **dict(zip(switches, flags)))
        m = TTARCModel(Physical(**phys), g)
        rng = np.random.default_rng(3)
        x = np.zeros(9)
        for _k in range(300):
            x = 0.97 * x + rng.normal(0, [0.01, 0.05, 0.3, 0.01, 0.05, 0.002, 0.03, 0.02, 0.3])
            d.step(H, **dict(zip(names, x)))
            o = m.step(H, *x)
            got = d.get("u", "e_r", "s_r", "u_slow", "u_fast", "y_G", "s_adapt", "z_f",
                        *[f"{n}_hat" for n in PARAM_NAMES])
            assert got == [o.u, o.e, o.s, o.u_slow, o.u_fast, o.y_G, o.s_adapt, o.z_f, *o.estimates]
        assert (o.z_f != 0.0) == bool(g.fast_in_reference)
    assert d.get("Gamma_star") == m.gamma_star
    assert d.get("K_f1", "K_f2") == list(m.fast_gains(float(o.estimates[0]))[:2])
