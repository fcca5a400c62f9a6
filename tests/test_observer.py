"""The ForceObserver FMU driven by recorded plant-FMU outputs (docs/design.md section 7).

The plant FMU runs the paper's first contact window: the square wave's move from 0 to -40 deg
starting at 5 s, a wall at y_e = -25 deg present from 5.5 to 7.4 s (the arm is then already
past it, at -26.7 deg), soft (K_e = 2 N/m) or stiff (20 N/m).  The voltage comes from a PD loop
on the hub written here (plus a little tip-rate feedback so that the stiff contact does not ring
for seconds); no controller FMU is involved.  The arm leaves the wall on its own when the wave
turns back at 7 s (it passes -25 deg at 7.35 s).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import fmu_file
from filterpy.kalman import ExtendedKalmanFilter
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_driver import FmuDriver, init_refused_log

from components.beam import modal_model
from components.linalg import expm_taylor
from components.observer.model import ObserverModel, corrected_model
from components.params import Physical
from components.trajectory.model import TrajectoryModel

H = 1e-3
DEG = math.pi / 180
L = 0.381
T0, T1 = 4.0, 7.8
WALL = (5.5, 7.4)
Y_E = -25 * DEG
STEADY = (6.2, 7.0)       # the arm has stopped (5.83 s) and rung down; the wave turns back at 7 s
OUTPUTS = ("theta_hat", "dtheta_hat", "alpha_hat", "dalpha_hat", "f_e_hat", "contact",
           "y_e_hat", "K_e_hat", "f_e_std", "y_hat")
MEASURED: dict[str, float] = {}


def simulate_plant(K_e: float, seed: int = 0, t0: float = T0, t1: float = T1, wall=WALL,
                   y_e: float = Y_E, env_dir: int = -1) -> dict[str, np.ndarray]:
    d = FmuDriver(fmu_file("FlexibleLinkPlant"), f"plant{K_e:g}", t0=t0)
    try:
        d.set(seed=seed, env_dir=env_dir)
        d.initialize()
        traj = TrajectoryModel(y_high=env_dir * 40 * DEG)  # toward the wall
        n = round((t1 - t0) / H)
        names = ("theta", "dtheta", "dalpha", "y", "f_e", "theta_meas", "alpha_meas", "u_applied")
        rec = np.zeros((n + 1, len(names)))
        rec[0] = d.get(*names)
        for k in range(n):
            t = t0 + k * H
            th, dth, dal = rec[k, :3]
            y_d, dy_d, _ = traj.evaluate(t)
            u = 30.0 * (y_d - th) + 1.5 * (dy_d - dth) - 1.0 * dal
            d.t = t
            d.step(H, u=u, env_K_e=K_e if wall[0] <= t < wall[1] else 0.0, env_y_e=y_e)
            rec[k + 1] = d.get(*names)
        out = {name: rec[:, i] for i, name in enumerate(names)}
        out["t"] = t0 + np.arange(n + 1) * H
        return out
    finally:
        d.close()


@pytest.fixture(scope="module")
def plant_runs():
    return {K_e: simulate_plant(K_e) for K_e in (0.0, 2.0, 20.0)}


def observe(rec, n=None, d=None, **params):
    """Observer outputs on the plant's grid; inputs of step k are the voltage applied over it
    and the readings at its end."""
    own = d is None
    t0 = rec["t"][0]
    if own:
        d = FmuDriver(fmu_file("ForceObserver"), "obs", t0=t0)
        d.set(**params)
        d.set(theta_meas=rec["theta_meas"][0], alpha_meas=rec["alpha_meas"][0])
        d.initialize()
    try:
        n = len(rec["t"]) - 1 if n is None else n
        out = np.zeros((n + 1, len(OUTPUTS)))
        out[0] = d.get(*OUTPUTS)
        for k in range(n):
            d.t = t0 + k * H
            d.step(H, u=rec["u_applied"][k + 1], theta_meas=rec["theta_meas"][k + 1],
                   alpha_meas=rec["alpha_meas"][k + 1])
            out[k + 1] = d.get(*OUTPUTS)
        return {name: out[:, i] for i, name in enumerate(OUTPUTS)}
    finally:
        if own:
            d.close()


@pytest.fixture(scope="module")
def estimates(plant_runs):
    return {(K_e, est): observe(plant_runs[K_e], env_estimator=est)
            for K_e in (2.0, 20.0) for est in (0, 1)}


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    if MEASURED:
        print("\nobserver measurements:")
        for k, v in MEASURED.items():
            print(f"  {k}: {v:.4g}")


def window_means(x, t, a, b, w=50):
    i0, i1 = np.searchsorted(t, a), np.searchsorted(t, b)
    m = (i1 - i0) // w
    return x[i0:i0 + m * w].reshape(m, w).mean(axis=1)


# -- the model alone (fast) -----------------------------------------------------------------
def test_transition_is_the_one_mode_model_and_F_its_jacobian():
    ob = ObserverModel(Physical(), static_correction=False)
    m = ob.model
    rng = np.random.default_rng(3)
    for _ in range(20):
        v = rng.normal(size=5) * [0.5, 0.3, 2.0, 0.02, 0.3]
        u = float(rng.normal() * 3)
        dv, _ = ob._rhs(v, u)
        ddth, ddal = m.accelerations(u, v[3], v[0], v[2], v[4])
        assert dv == pytest.approx([ddth, v[0], ddal, v[2], 0.0], rel=1e-12, abs=1e-12)
        # F of the discrete map against central differences
        _, F = ob.transition(v, u, 2.5e-3)  # 3 substeps
        eps = 1e-6
        num = np.column_stack([(ob.transition(v + eps * e, u, 2.5e-3)[0] - ob.transition(v - eps * e, u, 2.5e-3)[0])
                               / (2 * eps) for e in np.eye(5)])
        assert np.abs(F - num).max() < 1e-6


def _rk4(ob, v, u, h, n):
    """Classical RK4 of the continuous one-mode model in n steps (the transition before the
    Lawson scheme; with large n the reference)."""
    hs = h / n
    for _ in range(n):
        k1, _ = ob._rhs(v, u)
        k2, _ = ob._rhs(v + 0.5 * hs * k1, u)
        k3, _ = ob._rhs(v + 0.5 * hs * k2, u)
        k4, _ = ob._rhs(v + hs * k3, u)
        v = v + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return v


def test_transition_is_exact_for_the_linear_part_and_as_good_as_rk4_with_friction():
    rng = np.random.default_rng(5)
    scale = [0.3, 0.3, 1.0, 0.02, 0.3]
    # without friction the map is the matrix exponential of the model (with the held voltage)
    ob = ObserverModel(Physical(A_f=0.0))
    for _ in range(10):
        v, u = rng.normal(size=5) * scale, float(rng.normal() * 3)
        ref = _rk4(ob, v, u, 1e-3, 100)  # RK4 at 10 us: error ~1e-16 here
        assert ob.transition(v, u, 1e-3)[0] == pytest.approx(ref, rel=1e-12, abs=1e-14)
    # with it the single step is limited, as the classical RK4's was, by the tanh knee when
    # theta' crosses zero within the step (errors up to ~1 % of the step's change): about the
    # same (measured: worst 1.10 % vs 1.10 %, median 0.076 % vs 0.071 %, 75th percentile 0.27 % vs 0.28 %)
    ob = ObserverModel(Physical())
    err_lawson, err_rk4, err_fine = [], [], []
    for _ in range(100):
        v = rng.normal(size=5) * scale * [rng.choice([0.01, 0.1, 1.0]), 1, 1, 1, 1]
        u = float(rng.normal() * 3)
        ref = _rk4(ob, v, u, 1e-3, 200)
        d = np.abs(ref - v).max()
        err_lawson.append(np.abs(ob.transition(v, u, 1e-3)[0] - ref).max() / d)
        err_rk4.append(np.abs(_rk4(ob, v, u, 1e-3, 1) - ref).max() / d)
    assert max(err_lawson) < 1.05 * max(err_rk4)
    assert np.median(err_lawson) < 1.2 * np.median(err_rk4)
    # and substeps converge
    fine = ObserverModel(Physical(), max_substep=1e-4)
    rng = np.random.default_rng(5)
    for _ in range(20):
        v, u = rng.normal(size=5) * scale, float(rng.normal() * 3)
        ref = _rk4(ob, v, u, 1e-3, 200)
        err_fine.append(np.abs(fine.transition(v, u, 1e-3)[0] - ref).max() / np.abs(ref - v).max())
    assert max(err_fine) < 1e-4


def test_matrix_exponential_matches_scipy():
    from scipy.linalg import expm
    rng = np.random.default_rng(1)
    ob = ObserverModel(Physical())
    aug = np.zeros((6, 6))
    aug[:5, :5], aug[:5, 5] = ob.A, ob.b
    for M in [aug * h for h in (1e-4, 1e-3, 1e-2, 0.1)] + [rng.normal(size=(6, 6)) * 3 for _ in range(5)]:
        ref = expm(M)
        assert np.abs(expm_taylor(M) - ref).max() < 1e-13 * np.abs(ref).max()


def test_fast_path_is_filterpys_predict_and_update(plant_runs):
    """The default path does filterpy's algebra by hand (module doc); over the stiff contact
    window it gives what filterpy's own predict() and update() give, to rounding, in every
    attribute of the filter, and the same environment estimates."""
    rec = plant_runs[20.0]
    kw = {"env_estimator": 1, "theta_0": rec["theta_meas"][0], "alpha_0": rec["alpha_meas"][0]}
    fast, ref = ObserverModel(Physical(), **kw), ObserverModel(Physical(), reference=True, **kw)
    assert isinstance(fast.ekf, ExtendedKalmanFilter)
    worst = 0.0
    for k in range(1, len(rec["t"]), 3):  # every third sample: 3 ms steps, 3 substeps
        args = (3 * H, rec["u_applied"][k], rec["theta_meas"][k], rec["alpha_meas"][k])
        fast.step(*args)
        ref.step(*args)
        for name in ("x", "P", "F", "Q", "K", "y", "S", "SI", "z", "x_prior", "P_prior", "x_post", "P_post"):
            a, b = getattr(fast.ekf, name), getattr(ref.ekf, name)
            assert a.shape == b.shape, name
            worst = max(worst, np.abs(a - b).max() / np.abs(b).max())
    MEASURED["fast path vs filterpy: largest relative difference"] = worst
    assert worst < 1e-9
    assert fast.K_e_hat == pytest.approx(ref.K_e_hat, rel=1e-9)
    assert fast.y_e_hat == pytest.approx(ref.y_e_hat, rel=1e-9)
    assert np.abs(fast.ekf.P - fast.ekf.P.T).max() == 0.0  # kept symmetric


def test_fast_path_record_arrays_are_built_once_from_the_updates_values():
    """The fast path leaves S and z as floats, made arrays on the first read (_Deferred):
    H P_prior H^T + R and the readings exactly, and the same array at every read."""
    ob = ObserverModel(Physical())
    ob.step(H, 0.5, 0.01, 0.001)
    S, z = ob.ekf.S, ob.ekf.z
    assert S is ob.ekf.S and z is ob.ekf.z
    assert np.array_equal(S, ob.ekf.P_prior[np.ix_([1, 3], [1, 3])] + ob.ekf.R)
    assert np.array_equal(z, [[0.01], [0.001]]) and z.shape == (2, 1)
    other = np.eye(2)
    ob.ekf.S = other  # an array a caller assigns is what it reads back
    assert ob.ekf.S is other


def test_static_correction_matches_the_beam_static_tip_compliance():
    p = Physical()
    m, scale = corrected_model(p, True)
    assert m.phi1e**2 / m.omega1**2 == pytest.approx(p.l**3 / (3 * p.EI), rel=1e-12)
    assert 0.96 < scale < 0.98  # the one-mode model is 2.9 % too stiff at the tip
    # at rest under a tip force, with the motor holding the hub (theta'' = alpha'' = 0), the
    # corrected model deflects by alpha = (l^3/(3 EI)) f / l, as the beam (and the 3-mode plant)
    z = m.zeta
    u, alpha = np.linalg.solve([[z[1], z[2]], [z[5], z[6]]], [-z[11], -z[12]])
    assert alpha == pytest.approx(p.l**2 / (3 * p.EI), rel=1e-9)
    assert u == pytest.approx(-p.l / p.kappa_1, rel=1e-9)  # the motor balances l f
    assert modal_model(p, 3).static_tip_compliance() == pytest.approx(p.l**3 / (3 * p.EI), rel=2e-3)


# -- the FMU ------------------------------------------------------------------------------
def test_validates_with_zero_problems_and_units_on_every_real():
    path = fmu_file("ForceObserver")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert all(v.unit for v in md.modelVariables if v.type == "Real")
    names = {v.name: v.causality for v in md.modelVariables}
    assert all(names[n] == "input" for n in ("u", "theta_meas", "alpha_meas"))
    assert all(names[n] == "output" for n in OUTPUTS)
    # the nominal model takes the plant's physical parameter names
    assert all(names[n] == "parameter" for n in ("l", "EI", "rho_A", "J_h", "m_p", "kappa_1", "xi"))


# -- force ----------------------------------------------------------------------------------
@pytest.mark.parametrize("K_e", [2.0, 20.0])
def test_steady_contact_force_within_5_percent(plant_runs, estimates, K_e):
    rec, est = plant_runs[K_e], estimates[(K_e, 0)]
    m = (rec["t"] >= STEADY[0]) & (rec["t"] < STEADY[1])
    f_true = rec["f_e"][m].mean()
    rel = (est["f_e_hat"][m].mean() - f_true) / f_true
    noise = (est["f_e_hat"][m] - rec["f_e"][m]).std()
    MEASURED[f"K_e={K_e:g}: true steady force [N]"] = f_true
    MEASURED[f"K_e={K_e:g}: steady force error [%]"] = 100 * rel
    MEASURED[f"K_e={K_e:g}: per-sample force error std [N]"] = noise
    assert f_true > 0.1
    assert abs(rel) < 0.05


@pytest.mark.parametrize("K_e", [2.0, 20.0])
def test_force_settles_within_0_2_s_of_contact_onset(plant_runs, estimates, K_e):
    """50 ms means of the estimate are within 5 % of the steady force from 0.2 s after the
    true onset on (the per-sample estimate carries about 10 mN of noise from the strain gauge)."""
    rec, est = plant_runs[K_e], estimates[(K_e, 0)]
    t = rec["t"]
    onset = t[np.argmax(rec["f_e"] > 0)]
    assert onset == pytest.approx(WALL[0], abs=2 * H)
    f_ss = rec["f_e"][(t >= STEADY[0]) & (t < STEADY[1])].mean()
    err = window_means(est["f_e_hat"] - rec["f_e"], t, onset + 0.2, STEADY[1]) / f_ss
    MEASURED[f"K_e={K_e:g}: max 50 ms-mean force error from onset + 0.2 s [%]"] = 100 * np.abs(err).max()
    assert np.abs(err).max() < 0.05
    # and it is a real transient: 0.1 s after onset it has not settled to this yet for
    # the force ramping up inside the soft wall, while the stiff one is quicker
    first = window_means(est["f_e_hat"] - rec["f_e"], t, onset, onset + 0.05) / f_ss
    assert np.abs(first).max() > 0.02


def test_static_correction_removes_most_of_the_high_reading(plant_runs):
    rec = plant_runs[2.0]
    m = (rec["t"] >= STEADY[0]) & (rec["t"] < STEADY[1])
    f_true = rec["f_e"][m].mean()
    off = observe(rec, static_correction=0)["f_e_hat"][m].mean() / f_true - 1
    on = observe(rec, static_correction=1)["f_e_hat"][m].mean() / f_true - 1
    MEASURED["K_e=2: steady force error without static correction [%]"] = 100 * off
    assert off > 0.015          # the one-mode model is 2.9 % too stiff at the tip: it reads high
    assert abs(on) < 0.5 * off


# -- contact detection ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 3])  # 3: the worst of seeds 0..5 in a scan of the model
def test_no_false_contact_in_free_motion(plant_runs, seed):
    rec = plant_runs[0.0] if seed == 0 else simulate_plant(0.0, seed=seed)
    est = observe(rec)
    MEASURED[f"free motion, seed {seed}: peak |f_e_hat| [N]"] = np.abs(est["f_e_hat"]).max()
    assert np.all(rec["f_e"] == 0.0)
    assert np.all(est["contact"] == 0.0)
    assert np.abs(est["f_e_hat"]).max() < 0.07  # below f_threshold, with some room


@pytest.mark.parametrize("K_e", [2.0, 20.0])
def test_contact_is_detected_during_the_contact_only(plant_runs, estimates, K_e):
    rec, est = plant_runs[K_e], estimates[(K_e, 0)]
    t, c = rec["t"], est["contact"] == 1.0
    touching = rec["f_e"] > 0
    on, off = t[np.argmax(touching)], t[len(t) - 1 - np.argmax(touching[::-1])]
    t_on = t[np.argmax(c)]
    t_off = t[len(t) - 1 - np.argmax(c[::-1])]
    MEASURED[f"K_e={K_e:g}: detection delay [ms]"] = 1e3 * (t_on - on)
    MEASURED[f"K_e={K_e:g}: release delay [ms]"] = 1e3 * (t_off - off)
    assert on <= t_on < on + 0.1
    assert np.count_nonzero(np.diff(c.astype(int)) == 1) == 1  # one contact, no chattering
    # it ends when the estimate falls below f_threshold_off, a little before the tip is out
    assert off - 0.1 < t_off <= off + 0.05


# -- environment estimates -------------------------------------------------------------------------
@pytest.mark.parametrize("K_e", [2.0, 20.0])
def test_rls_estimates_the_environment(plant_runs, estimates, K_e):
    est = estimates[(K_e, 1)]
    K_hat, y_hat = est["K_e_hat"][-1], est["y_e_hat"][-1]  # held after the contact ended
    MEASURED[f"K_e={K_e:g}: RLS K_e error [%]"] = 100 * (K_hat / K_e - 1)
    MEASURED[f"K_e={K_e:g}: RLS y_e error [deg]"] = (y_hat - Y_E) / DEG
    assert K_hat == pytest.approx(K_e, rel=0.10)
    assert abs(y_hat - Y_E) < 0.5 * DEG


@pytest.mark.parametrize("K_e", [2.0, 20.0])
def test_snapshot_rule_is_biased_by_the_threshold(plant_runs, estimates, K_e):
    """The paper's rule snapshots y when |f_e_hat| crosses f_threshold, when the tip is
    already about f_threshold/(K_e l) inside the wall (more with the observer's lag), so
    y_e_hat lies inside the wall and K_e_hat = f/(l (y_e_hat - y)) comes out too large."""
    est = estimates[(K_e, 0)]
    t = plant_runs[K_e]["t"]
    at = t <= STEADY[1]
    K_hat, y_hat = est["K_e_hat"][at][-1], est["y_e_hat"][-1]
    depth = 0.07 / (K_e * L)  # default f_threshold
    MEASURED[f"K_e={K_e:g}: snapshot K_e error [%]"] = 100 * (K_hat / K_e - 1)
    MEASURED[f"K_e={K_e:g}: snapshot y_e error [deg]"] = (y_hat - Y_E) / DEG
    MEASURED[f"K_e={K_e:g}: f_threshold/(K_e l) [deg]"] = depth / DEG
    assert -2.5 * depth < y_hat - Y_E < -0.5 * depth
    assert K_hat > 1.2 * K_e


@pytest.mark.parametrize("K_e", [2.0, 20.0])
def test_second_paper_window_sudden_onset_gives_one_contact(K_e):
    """The paper's second window: the wall at -15 deg appears at 9.415 s with the tip already
    5 deg inside it, a force step that makes the estimate ring; the contact must still be one
    detection (the release timer), and the RLS estimate before the wall vanishes (11.4 s,
    with the arm still pressing) within 10 % / 1 deg (measured: soft wall about 0.5 deg
    deep, the step onset's ringing biases the first samples)."""
    y_e = -15 * DEG
    rec = simulate_plant(K_e, t0=8.5, t1=11.5, wall=(9.415, 11.4), y_e=y_e)
    est = observe(rec, env_estimator=1)
    c = est["contact"] == 1.0
    assert np.count_nonzero(np.diff(c.astype(int)) == 1) == 1
    i = np.searchsorted(rec["t"], 11.39)
    MEASURED[f"second window K_e={K_e:g}: RLS K_e error [%]"] = 100 * (est["K_e_hat"][i] / K_e - 1)
    MEASURED[f"second window K_e={K_e:g}: RLS y_e error [deg]"] = (est["y_e_hat"][i] - y_e) / DEG
    assert est["K_e_hat"][i] == pytest.approx(K_e, rel=0.10)
    assert abs(est["y_e_hat"][i] - y_e) < 1.0 * DEG


def test_wall_on_the_positive_side_is_the_mirror_image():
    """env_dir = +1: the wave goes to +40 deg, the wall at +25 deg pulls f_e negative; nothing
    in the observer assumes a side."""
    rec = simulate_plant(20.0, y_e=25 * DEG, env_dir=1)
    est = observe(rec, env_estimator=1)
    t = rec["t"]
    m = (t >= STEADY[0]) & (t < STEADY[1])
    f_true = rec["f_e"][m].mean()
    assert f_true < -0.3
    assert est["f_e_hat"][m].mean() == pytest.approx(f_true, rel=0.05)
    assert est["K_e_hat"][-1] == pytest.approx(20.0, rel=0.10)
    assert abs(est["y_e_hat"][-1] - 25 * DEG) < 0.5 * DEG


# -- FMU state -----------------------------------------------------------------------------------
@pytest.mark.parametrize("env_estimator", [0, 1])
def test_fmu_state_restore_is_bit_identical(plant_runs, env_estimator):
    """Saved mid-contact (EKF, RLS, contact flag and snapshot all live), restored both from
    the handle and from serialised bytes: the next 200 steps repeat bit for bit."""
    rec = plant_runs[20.0]
    d = FmuDriver(fmu_file("ForceObserver"), "state", t0=T0)
    try:
        d.set(env_estimator=env_estimator, theta_meas=rec["theta_meas"][0], alpha_meas=rec["alpha_meas"][0])
        d.initialize()
        k0 = round((5.6 - T0) / H)
        observe(rec, n=k0, d=d)
        assert d.get("contact") == 1.0
        s = d.fmu.getFMUstate()
        blob = d.fmu.serializeFMUstate(s)

        def segment():
            vals = []
            for k in range(k0, k0 + 200):
                d.t = T0 + k * H
                d.step(H, u=rec["u_applied"][k + 1], theta_meas=rec["theta_meas"][k + 1],
                       alpha_meas=rec["alpha_meas"][k + 1])
                vals.append(d.get(*OUTPUTS))
            return vals

        first = segment()
        d.fmu.setFMUstate(s)
        assert segment() == first
        d.fmu.setFMUstate(d.fmu.deSerializeFMUstate(blob))
        assert segment() == first
        d.fmu.freeFMUstate(s)
    finally:
        d.close()


@pytest.mark.parametrize("name, value", [
    ("f_threshold", 0.0), ("f_threshold_off", 0.1), ("env_estimator", 2), ("forgetting", 0.0),
    ("forgetting", 1.5), ("r_alpha", 0.0), ("q_f", -1.0), ("static_correction", 3), ("EI", 0.0),
])
def test_bad_parameters_give_fmi2error_naming_them(name, value):
    log = init_refused_log(fmu_file("ForceObserver"), **{name: value})
    assert name in log and repr(value) in log
