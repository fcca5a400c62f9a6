"""The native (C) FlexibleLinkPlant against the Python one.

Both run the same model and integrator, the C one written against the Python
one operation by operation, so they agree to rounding: 1e-9 rad is the
requirement, about 1e-13 rad is what they achieve (printed with -s).
"""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import FMU_DIR, fmu_file
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_driver import FmuDriver

from components.fmi.build import NATIVE_DIR, build_native, native_config_header, native_source_files

H = 1e-3
NO_NOISE = {"theta_resolution": 0.0, "theta_noise": 0.0, "alpha_noise": 0.0}
TOL = 1e-9
COMPARED = ("theta", "alpha", "y", "dtheta", "dalpha", "f_e", "theta_meas", "alpha_meas", "u_applied", "energy")


@pytest.fixture(scope="module")
def python_fmu() -> Path:
    return fmu_file("FlexibleLinkPlant")


@pytest.fixture(scope="module")
def native_fmu(python_fmu) -> Path:
    path = FMU_DIR / "native" / "FlexibleLinkPlant.fmu"
    newest = max(f.stat().st_mtime for f in [*native_source_files("plant"), python_fmu])
    if not path.is_file() or path.stat().st_mtime < newest:
        build_native("plant", path.parent)
    return path


def pulse(t: float) -> float:
    """A voltage pulse out and back: accelerates through the friction's switching region twice."""
    return 2.0 if 0.1 <= t < 0.4 else (-2.0 if 0.6 <= t < 0.9 else 0.0)


def run(path: Path, n: int, u, env=(0.0, 0.0), **params) -> np.ndarray:
    d = FmuDriver(path, "cmp")
    try:
        d.set(**params)
        d.initialize()
        rows = [d.get(*COMPARED)]
        for k in range(n):
            t = k * H
            d.set(u=u(t), env_K_e=env[0], env_y_e=env[1])
            d.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            rows.append(d.get(*COMPARED))
    finally:
        d.close()
    return np.array(rows)


def compare(python_fmu, native_fmu, n, u, env=(0.0, 0.0), **params) -> dict[str, float]:
    a = run(python_fmu, n, u, env, **params)
    b = run(native_fmu, n, u, env, **params)
    err = dict(zip(COMPARED, np.max(np.abs(a - b), axis=0)))
    print("max |python - native|: " + ", ".join(f"{k} {v:.2g}" for k, v in err.items()))
    return err, a


# -- the interface ---------------------------------------------------------------------

def test_validates(native_fmu):
    assert validate_fmu(str(native_fmu)) == []


def test_same_variables_as_the_python_plant(python_fmu, native_fmu):
    py, na = read_model_description(str(python_fmu)), read_model_description(str(native_fmu))
    assert na.coSimulation.modelIdentifier == "FlexibleLinkPlant"
    assert na.guid != py.guid
    assert na.coSimulation.canGetAndSetFMUstate and na.coSimulation.canSerializeFMUstate

    def key(v):
        return (v.name, v.type, v.causality, v.variability, v.initial, v.start, v.unit, v.description)

    # beyond the Python plant's, only the Model Exchange interface's locals (tests/test_model_exchange.py)
    n = len(py.modelVariables)
    assert [key(v) for v in na.modelVariables[:n]] == [key(v) for v in py.modelVariables]
    assert {v.causality for v in na.modelVariables[n:]} == {"local"} and na.modelExchange is not None
    assert {u.name for u in py.unitDefinitions} <= {u.name for u in na.unitDefinitions}


# -- agreement with the Python plant -------------------------------------------------------

def test_voltage_pulse_agrees(python_fmu, native_fmu):
    err, traj = compare(python_fmu, native_fmu, 2000, pulse, **NO_NOISE)
    assert max(err["theta"], err["alpha"], err["y"]) <= TOL
    assert all(e <= TOL for e in err.values())
    assert np.ptp(traj[:, 0]) > 0.1  # the arm did move


def test_contact_agrees(python_fmu, native_fmu):
    """A wall below at y_e = -0.3 rad (env_dir = -1) and a negative voltage pushing into it."""
    err, traj = compare(python_fmu, native_fmu, 2000, lambda t: -1.5 if t >= 0.05 else 0.0, env=(20.0, -0.3),
                        env_dir=-1, **NO_NOISE)
    assert max(err["theta"], err["alpha"], err["y"]) <= TOL
    assert all(e <= TOL for e in err.values())
    f_e = traj[:, COMPARED.index("f_e")]
    assert f_e.max() > 0.1 and np.all(f_e >= 0)  # real, sustained contact: the wall pushes back


def test_noisy_measurements_agree(python_fmu, native_fmu):
    """Same generator (components/plant/noise.py) in both: the same noise from the same seed."""
    err, _ = compare(python_fmu, native_fmu, 1000, pulse, seed=12345, theta_noise=1e-3, alpha_noise=2e-4)
    assert err["theta_meas"] <= TOL and err["alpha_meas"] <= TOL


@pytest.mark.parametrize("n_modes, m_p", [(1, 0.0), (5, 0.0), (2, 0.05)])
def test_other_mode_counts_and_payload_agree(python_fmu, native_fmu, n_modes, m_p):
    err, _ = compare(python_fmu, native_fmu, 500, pulse, n_modes=n_modes, m_p=m_p, **NO_NOISE)
    assert max(err["theta"], err["alpha"], err["y"]) <= TOL


def test_long_steps_are_substepped_alike(python_fmu, native_fmu):
    """A 10 ms communication step with max_substep 1 ms, through the friction switch."""
    def run10(path):
        d = FmuDriver(path, "long")
        d.set(**NO_NOISE)
        d.initialize()
        out = []
        for k in range(100):
            d.set(u=pulse(k * 0.01))
            d.fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
            out.append(d.get("theta", "alpha"))
        d.close()
        return np.array(out)

    assert np.max(np.abs(run10(python_fmu) - run10(native_fmu))) <= TOL


# -- errors ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name, value", [
    ("l", 0.0), ("l", -1.0), ("EI", 0.0), ("EI", -0.1), ("rho_A", 0.0), ("rho_A", -2.0),
    ("n_modes", 0), ("n_modes", 6), ("xi", float("nan")),
])
def test_non_physical_parameters_give_fmi2error(native_fmu, name, value):
    d = FmuDriver(native_fmu, "bad")
    try:
        d.set(**{name: value})
        with pytest.raises(FMICallException) as info:
            d.initialize()
        assert info.value.status == 3
        assert f"parameter {name} = {value!r}" in d.log_text()
        with pytest.raises(FMICallException):  # no model, no step
            d.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    finally:
        d.close()


@pytest.mark.parametrize("name", ["u", "env_K_e", "env_y_e"])
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_inputs_give_fmi2error_until_reset(native_fmu, name, value):
    d = FmuDriver(native_fmu, "nan")
    try:
        d.initialize()
        for _ in range(5):
            d.step(H, u=0.5)
        with pytest.raises(FMICallException) as info:
            d.step(H, **{name: value})
        assert info.value.status == 3
        assert f"input {name} = {value!r} is not finite" in d.log_text() and "t = 0.006" in d.log_text()
        with pytest.raises(FMICallException):
            d.step(H, **{name: 0.0})
        d.fmu.reset()
        d.fmu.setupExperiment(startTime=0.0)
        d.fmu.enterInitializationMode()
        d.fmu.exitInitializationMode()
        d.t = 0.0
        d.step(H, u=0.5, env_K_e=0.0, env_y_e=0.0)
        assert math.isfinite(d.get("theta"))
    finally:
        d.close()


def test_negative_stiffness_is_refused(native_fmu):
    d = FmuDriver(native_fmu, "neg")
    try:
        d.initialize()
        with pytest.raises(FMICallException):
            d.step(H, env_K_e=-1.0)
        assert "env_K_e = -1.0 must be >= 0" in d.log_text()
    finally:
        d.close()


# -- FMU state -------------------------------------------------------------------------------

def test_fmu_state_and_serialization_cover_integrator_and_noise(native_fmu):
    d = FmuDriver(native_fmu, "state")
    try:
        d.set(seed=9, theta_noise=1e-3)
        d.initialize()
        for _ in range(300):
            d.step(H, u=pulse(d.t))
        state = d.fmu.getFMUState()
        blob = d.fmu.serializeFMUState(state)
        t_snap = d.t

        def continue_run():
            d.t = t_snap
            out = []
            for _ in range(300):
                d.step(H, u=pulse(d.t))
                out.append(d.get("theta", "alpha", "theta_meas", "alpha_meas"))
            return np.array(out)

        first = continue_run()
        d.fmu.setFMUState(state)
        again = continue_run()
        restored = d.fmu.deSerializeFMUstate(blob)
        d.fmu.setFMUState(restored)
        third = continue_run()
        assert np.array_equal(first, again) and np.array_equal(first, third)
        d.fmu.freeFMUState(state)
        d.fmu.freeFMUState(restored)
        with pytest.raises(FMICallException):
            d.fmu.deSerializeFMUstate(blob[:-1])
    finally:
        d.close()


# -- the building blocks, through the C sources compiled as a plain library ------------------

@pytest.fixture(scope="module")
def model_lib(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    d = tmp_path_factory.mktemp("model")
    (d / "config.h").write_text(native_config_header("plant"))
    so = d / "model.so"
    sources = [str(f) for f in native_source_files("plant") if f.suffix == ".c" and f.parent.name != "fmi2"
               and f.name != "fmu.c"]
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-ffp-contract=off", f"-I{d}", f"-I{NATIVE_DIR / 'common'}",
                        *sources, "-o", str(so), "-lm"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    lib = ctypes.CDLL(str(so))
    lib.rng_standard_normal.restype = ctypes.c_double
    return lib


def test_frequency_roots(model_lib):
    from components.beam import frequency_roots

    for mu, oracle in ((0.0, [1.87510, 4.69409, 7.85476, 10.99554]), (1.0, [1.24792, 4.03114, 7.13413])):
        out = (ctypes.c_double * 5)()
        assert model_lib.beam_frequency_roots(ctypes.c_double(mu), 5, out) == 0
        np.testing.assert_allclose(list(out)[:len(oracle)], oracle, atol=5e-6)
        np.testing.assert_allclose(list(out), frequency_roots(mu, 5), rtol=1e-14)


def test_gauss_legendre_nodes(model_lib):
    x, w = (ctypes.c_double * 96)(), (ctypes.c_double * 96)()
    model_lib.beam_gauss_legendre(96, x, w)
    xr, wr = np.polynomial.legendre.leggauss(96)
    assert np.max(np.abs(np.array(x) - xr)) < 1e-15
    # relative: numpy's weights are the less accurate ones here (1.5e-12 against
    # 1.7e-13 for ours, checked against 40-digit mpmath)
    assert np.max(np.abs(np.array(w) / wr - 1)) < 5e-12


def test_expm_against_scipy(model_lib):
    from scipy.linalg import expm

    rng = np.random.default_rng(1)
    for scale in (1e-3, 0.5, 5.0, 300.0):
        a = rng.standard_normal((13, 13)) * scale / 13
        out = np.zeros((13, 13))
        assert model_lib.linalg_expm(13, a.ctypes.data_as(ctypes.c_void_p), out.ctypes.data_as(ctypes.c_void_p)) == 0
        ref = expm(a)
        assert np.max(np.abs(out - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_expm_taylor_matches_the_python_one(model_lib):
    """The shared C copy of components/linalg.py's expm_taylor (the observer's), to rounding."""
    from components.linalg import expm_taylor

    rng = np.random.default_rng(2)
    for n, scale in ((3, 1e-3), (4, 0.2), (6, 3.0), (13, 40.0)):
        a = rng.standard_normal((n, n)) * scale
        out = np.zeros((n, n))
        assert model_lib.linalg_expm_taylor(n, a.ctypes.data_as(ctypes.c_void_p),
                                            out.ctypes.data_as(ctypes.c_void_p)) == 0
        ref = expm_taylor(a)
        assert np.max(np.abs(out - ref)) <= 1e-13 * np.max(np.abs(ref))


@pytest.mark.parametrize("seed", [0, 1, 12345, -7, 2**62])
def test_noise_generator_matches_python(model_lib, seed):
    from components.plant.noise import Xoshiro256

    s = (ctypes.c_uint64 * 4)()
    model_lib.rng_seed(s, ctypes.c_int64(seed))
    r = Xoshiro256(seed)
    assert tuple(s) == r.state
    c = [model_lib.rng_standard_normal(s) for _ in range(1000)]
    p = [r.standard_normal() for _ in range(1000)]
    assert c == p and tuple(s) == r.state


def test_build_is_reproducible(native_fmu, tmp_path):
    """Same sources, same bytes: the GUID is a hash of the sources and the modelDescription.
    A build here, in another directory, against the one `make fmus` (or the fixture) made."""
    assert build_native("plant", tmp_path / "a").read_bytes() == native_fmu.read_bytes()


@pytest.mark.parametrize("which", ["native", "python"])
def test_rollback_to_a_state_before_an_error_recovers(python_fmu, native_fmu, which):
    d = FmuDriver(native_fmu if which == "native" else python_fmu, "rollback")
    try:
        d.initialize()
        for _ in range(3):
            d.step(H, u=0.5)
        state = d.fmu.getFMUstate()
        with pytest.raises(FMICallException):
            d.step(H, u=float("nan"))
        d.fmu.setFMUstate(state)
        d.t = 3 * H
        d.step(H, u=0.5)  # the error happened after the state was taken
        d.fmu.freeFMUstate(state)
    finally:
        d.close()


def test_native_plant_swapped_into_paper_soft_agrees_over_the_whole_run(python_fmu, native_fmu):
    """The swap the README shows, five FMUs in the loop, 14 s.  The encoder's
    quantiser is off here: with it on, a 1e-13 rad difference can land theta
    on the other side of a count boundary (a 1.5e-3 rad jump of theta_meas),
    after which the two closed loops legitimately part (seen at 8.15 s)."""
    from native_support import run_set

    from orchestrator.api import run_scenario

    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "paper_soft.toml"
    param = {"plant.theta_resolution": 0.0}
    a = run_set("paper_soft", False, tuple(param.items()))   # the all-Python run, shared (session_cache.py)
    b = run_scenario(scenario, param=param, fmu={"plant": str(native_fmu)})
    assert a.status == b.status == "ok"
    for col in ("plant.theta", "plant.alpha", "plant.y"):
        err = float(np.max(np.abs(a.data[col] - b.data[col])))
        print(f"{col}: max |python - native| = {err:.2e} rad")
        assert err < 1e-9
    assert np.max(a.data["plant.f_e"]) > 0.1  # the run did touch the wall
