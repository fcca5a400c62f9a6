"""The native (C) ForceObserver against the Python one.

The FMUs are driven with what the observer receives in the paper scenarios
(the plant's u_applied, theta_meas and alpha_meas, recorded from a Python run
of paper_soft and paper_stiff), and every output is compared, in SI units.
The figures are printed with -s; docs/native.md ("ForceObserver") lists them.
"""
from __future__ import annotations

import ctypes
import glob
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import fmu_file
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_driver import FmuDriver, init_refused_log
from native_support import native_fmu, recorded_inputs

from components.fmi.build import NATIVE_DIR, native_config_header, native_source_files
from components.observer import model as py_model
from components.observer.model import ObserverModel
from components.params import PHYSICAL, Physical

H = 1e-3
TOL = 1e-10
OUTPUTS = ("theta_hat", "dtheta_hat", "alpha_hat", "dalpha_hat", "f_e_hat", "contact",
           "y_e_hat", "K_e_hat", "f_e_std", "y_hat")
INPUTS = ("u", "theta_meas", "alpha_meas")
MEASURED: dict[str, float] = {}


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    if MEASURED:
        print("\nmax |python - native| of the ForceObserver outputs:")
        for k, v in MEASURED.items():
            print(f"  {k}: {v:.2g}")


@pytest.fixture(scope="module")
def python_fmu() -> Path:
    return fmu_file("ForceObserver")


@pytest.fixture(scope="module")
def c_fmu() -> Path:
    return native_fmu("ForceObserver")


@pytest.fixture(scope="session")
def recorded() -> dict[str, dict[str, np.ndarray]]:
    """The inputs the observer was given in the all-Python run of each paper window:
    row 0 before initialisation, row k + 1 for the step from t_k to t_k+1."""
    return {name: recorded_inputs(name, "obs").inputs for name in ("paper_soft", "paper_stiff")}


def observe(path: Path, rec: dict[str, np.ndarray], stride: int = 1, **params) -> np.ndarray:
    """Every output at t_0 and after each step of stride * H, through fmpy."""
    d = FmuDriver(path, "obs")
    try:
        vr = {v.name: v.valueReference for v in d.md.modelVariables}
        d.set(**params)
        d.set(theta_meas=rec["theta_meas"][0], alpha_meas=rec["alpha_meas"][0])
        d.initialize()
        fmu, ins, outs = d.fmu, [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
        n = (len(rec["u"]) - 1) // stride
        rows = np.empty((n + 1, len(OUTPUTS)))
        rows[0] = fmu.getReal(outs)
        u, th, al = (rec[k][stride::stride] for k in INPUTS)
        for k in range(n):
            fmu.setReal(ins, [u[k], th[k], al[k]])
            fmu.doStep(currentCommunicationPoint=k * stride * H, communicationStepSize=stride * H)
            rows[k + 1] = fmu.getReal(outs)
        return rows
    finally:
        d.close()


# -- agreement with the Python FMU on the paper windows ------------------------------------

# The estimator outputs are quotients: K_e_hat = -f_e_hat/(l (y_hat - y_e_hat)) with a
# denominator down to 1 mrad, and the RLS wall y_e_hat = y_on + theta_1/theta_0 with
# theta_0 from 1e-6 N/m up.  They multiply the one difference left between the two
# observers, the last bits of the one-mode model (zeta agrees to 1e-15 relative: the
# Gauss-Legendre nodes, numpy's vectorised exp/sin/cos and scipy's brentq against
# common/beam.c; test_same_model_gives_the_same_bits shows the rest is the same
# arithmetic), by up to 1e4-1e5.  The paper windows at the defaults meet TOL in every
# output; the other settings meet it in the filter's outputs and QUOTIENT_TOL in
# these two (measured: up to 3.3e-10, docs/native.md; 1.3e-9 in y_e_hat on the inputs
# recorded with the default TTARC of issue 16, paper_soft, static_correction 0, RLSE).
QUOTIENTS = ("K_e_hat", "y_e_hat")
QUOTIENT_TOL = 2e-9
CASES = [
    ("paper_soft", {}), ("paper_stiff", {}),
    ("paper_soft", {"env_estimator": 1}), ("paper_stiff", {"env_estimator": 1}),
    ("paper_soft", {"static_correction": 0}), ("paper_stiff", {"static_correction": 0}),
    ("paper_soft", {"static_correction": 0, "env_estimator": 1}),
    ("paper_stiff", {"static_correction": 0, "env_estimator": 1}),
]


def check(err: dict[str, float], strict: bool) -> None:
    for name, e in err.items():
        tol = TOL if strict or name not in QUOTIENTS else QUOTIENT_TOL
        assert e <= tol, f"{name}: {e:.3g} > {tol:.3g}"


@pytest.mark.parametrize("scenario, params", CASES,
                         ids=[f"{s}-{'-'.join(f'{k}{v}' for k, v in p.items()) or 'default'}" for s, p in CASES])
def test_agrees_with_the_python_fmu(python_fmu, c_fmu, recorded, scenario, params):
    rec = recorded[scenario]
    a = observe(python_fmu, rec, **params)
    b = observe(c_fmu, rec, **params)
    err = dict(zip(OUTPUTS, np.max(np.abs(a - b), axis=0)))
    key = f"{scenario} {params or 'defaults'}"
    MEASURED[key] = max(err.values())
    print(f"{key}: " + ", ".join(f"{k} {v:.2g}" for k, v in err.items()))
    assert a[:, OUTPUTS.index("contact")].sum() > 3000  # both contacts seen
    assert a[:, OUTPUTS.index("K_e_hat")].max() > 1.0  # and K_e estimated
    check(err, strict=not params)


def test_substeps_and_other_settings_agree(python_fmu, c_fmu, recorded):
    """A 3 ms step split into substeps of 0.8 ms (ceil(3/0.8) = 4: F is a product of four),
    the RLS with other forgetting and lag, and another hysteresis, release time and noise model."""
    params = {"max_substep": 8e-4, "env_estimator": 1, "forgetting": 0.99, "rls_lag": 0.0,
              "f_threshold": 0.1, "f_threshold_off": 0.02, "t_release": 0.1, "leave_speed": 0.0,
              "q_f": 0.5, "sigma_ddtheta": 1.0, "r_alpha": 2e-4, "b_v": 0.01, "m_p": 0.02}
    rec = recorded["paper_soft"]
    a = observe(python_fmu, rec, stride=3, **params)
    b = observe(c_fmu, rec, stride=3, **params)
    err = dict(zip(OUTPUTS, np.max(np.abs(a - b), axis=0)))
    MEASURED["paper_soft, 3 ms steps, other settings"] = max(err.values())
    print("3 ms steps, other settings: " + ", ".join(f"{k} {v:.2g}" for k, v in err.items()))
    assert a[:, OUTPUTS.index("contact")].sum() > 1000
    check(err, strict=False)


# -- the model alone: the same arithmetic as model.py ----------------------------------------

class _Params(ctypes.Structure):
    _fields_ = ([(n, ctypes.c_double) for n in PHYSICAL] + [("static_correction", ctypes.c_int)]
                + [(n, ctypes.c_double) for n in ("q_f", "sigma_ddtheta", "sigma_ddalpha", "r_theta", "r_alpha",
                                                   "f_threshold", "f_threshold_off")]
                + [("env_estimator", ctypes.c_int)]
                + [(n, ctypes.c_double) for n in ("forgetting", "max_substep", "theta_0", "alpha_0", "leave_speed",
                                                   "t_release", "rls_lag")])


class _State(ctypes.Structure):
    _fields_ = [("x", ctypes.c_double * 5), ("P", ctypes.c_double * 25), ("contact", ctypes.c_int),
                ("t_below", ctypes.c_double), ("y_e_hat", ctypes.c_double), ("K_e_hat", ctypes.c_double),
                ("y_on", ctypes.c_double), ("rls_theta", ctypes.c_double * 2), ("rls_P", ctypes.c_double * 3)]


def _compile_model(directory: Path, *flags: str):
    """components/native/observer/model.c and common/, compiled as a plain library."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    (directory / "config.h").write_text(native_config_header("observer"))
    so = directory / "observer.so"
    sources = [str(f) for f in native_source_files("observer") if f.suffix == ".c" and f.parent.name != "fmi2"
               and f.name != "fmu.c"]
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", *flags, f"-I{directory}",
                        f"-I{NATIVE_DIR / 'common'}", *sources, "-o", str(so), "-lm"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    lib = ctypes.CDLL(str(so))
    lib.ob_model_size.restype = ctypes.c_size_t
    lib.ob_state.restype = ctypes.POINTER(_State)
    lib.ob_state.argtypes = [ctypes.c_void_p]
    lib.ob_step.argtypes = [ctypes.c_void_p, *[ctypes.c_double] * 4, ctypes.c_char_p, ctypes.c_size_t]
    return lib


@pytest.fixture(scope="module")
def model_lib(tmp_path_factory):
    return _compile_model(tmp_path_factory.mktemp("observer"))


class CObserver:
    """ObModel through ctypes, with ObserverModel's arguments."""

    def __init__(self, lib, p: Physical, **kw):
        args = {"static_correction": 1, "q_f": 0.1, "sigma_ddtheta": 0.3, "sigma_ddalpha": 3.0, "r_theta": 4.5e-4,
                "r_alpha": 4e-4, "f_threshold": 0.07, "f_threshold_off": 0.035, "env_estimator": 0,
                "forgetting": 0.999, "max_substep": 1e-3, "theta_0": 0.0, "alpha_0": 0.0, "leave_speed": 0.05,
                "t_release": 0.05, "rls_lag": 0.005}
        args.update(kw)
        prm = _Params(**{n: getattr(p, n) for n in PHYSICAL}, **args)
        self.lib = lib
        self.m = ctypes.create_string_buffer(lib.ob_model_size())
        self.why = ctypes.create_string_buffer(512)
        if lib.ob_init(self.m, ctypes.byref(prm), self.why, 512) != 0:
            raise ValueError(self.why.value.decode())
        self.s = lib.ob_state(self.m).contents
        self.zeta = np.zeros(13)
        omega1, scale = ctypes.c_double(), ctypes.c_double()
        assert lib.ob_corrected_model(ctypes.byref(prm), args["static_correction"],
                                      self.zeta.ctypes.data_as(ctypes.c_void_p), ctypes.byref(omega1),
                                      ctypes.byref(scale)) == 0

    def step(self, h, u, th, al):
        assert self.lib.ob_step(self.m, h, u, th, al, self.why, 512) == 0, self.why.value

    def outputs(self) -> list[float]:
        s = self.s
        return [*s.x, float(s.contact), s.y_e_hat, s.K_e_hat, s.P[24]]


def with_model_of(py: ObserverModel, zeta: np.ndarray) -> ObserverModel:
    """``py`` with its transition built from ``zeta`` (ObserverModel.__init__'s placement)."""
    z = zeta
    py.A[0] = [z[3], 0.0, z[4], z[2], z[11]]
    py.A[2] = [z[7], 0.0, z[8], z[6], z[12]]
    py.b[:] = [z[1], 0.0, z[5], 0.0, 0.0]
    py.g[:] = [z[9], 0.0, z[10], 0.0, 0.0]
    py._plans.clear()
    py._substeps.clear()
    return py


def _openblas_core() -> str | None:
    libs = glob.glob(str(Path(np.__file__).parents[1] / "numpy.libs" / "libscipy_openblas*.so"))
    for path in libs:
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename"):
            f = getattr(lib, name, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                return f().decode()
    return None


# the cores whose dgemv/dgemm kernels model.c's products follow (AVX-512, FMA)
EXACT_CORES = {"SkylakeX", "Cooperlake", "SapphireRapids"}


@pytest.mark.parametrize("scenario, est, stride", [("paper_stiff", 0, 1), ("paper_soft", 1, 2)])
def test_same_model_gives_the_same_bits(model_lib, recorded, scenario, est, stride):
    """Given the same one-mode model (the C zeta copied into the Python observer), the C
    observer repeats model.py's arithmetic: Lawson map, Jacobian, covariance, gain,
    estimators.  Bit for bit where numpy's BLAS uses the kernels model.c follows."""
    p = Physical()
    rec = recorded[scenario]
    c = CObserver(model_lib, p, env_estimator=est, theta_0=rec["theta_meas"][0], alpha_0=rec["alpha_meas"][0])
    py = with_model_of(ObserverModel(p, env_estimator=est, theta_0=rec["theta_meas"][0],
                                     alpha_0=rec["alpha_meas"][0]), c.zeta)
    h = stride * H
    err = 0.0
    for k in range(stride, len(rec["u"]), stride):
        args = (h, rec["u"][k], rec["theta_meas"][k], rec["alpha_meas"][k])
        py.step(*args)
        c.step(*args)
        ref = [*py.x, float(py.contact), py.y_e_hat, py.K_e_hat, py.ekf.P[4, 4]]
        err = max(err, max(abs(a - b) for a, b in zip(ref, c.outputs())))
    MEASURED[f"same one-mode model, {scenario}, env_estimator {est}, {h * 1e3:g} ms steps"] = err
    assert py.contact or py.K_e_hat > 1.0
    core = _openblas_core()
    assert err == 0.0 if core in EXACT_CORES else err <= 1e-12, (core, err)


def test_portable_step_gives_the_same_bits(model_lib, recorded, tmp_path):
    """The step's copy for FMA hardware and the portable one (libm's fma) agree bit for bit."""
    plain = _compile_model(tmp_path, "-DOB_NO_FMA_COPY")
    rec = recorded["paper_stiff"]
    a, b = (CObserver(lib, Physical(), env_estimator=1) for lib in (model_lib, plain))
    contact = 0
    for k in range(1, 8001):
        for c in (a, b):
            c.step(H, rec["u"][k], rec["theta_meas"][k], rec["alpha_meas"][k])
        assert a.outputs() == b.outputs()
        contact += a.s.contact
    assert contact > 1000 and a.s.K_e_hat > 1.0


def test_one_mode_model_matches_onemode_py(model_lib):
    from components.observer.model import corrected_model

    for sc in (0, 1):
        for p in (Physical(), Physical(m_p=0.05, J_h=3e-3)):
            c = CObserver(model_lib, p, static_correction=sc)
            m, _ = corrected_model(p, bool(sc))
            np.testing.assert_allclose(c.zeta[1:], m.zeta[1:], rtol=1e-13)  # z_11 = (l - a1 phi_1e)/D cancels


def test_friction_shares_come_from_model_py():
    assert f"{{{', '.join(repr(float(c)) for c in py_model.FRICTION_SLOPES)}}}" in native_config_header("observer")


# -- the interface --------------------------------------------------------------------------

def test_validates(c_fmu):
    assert validate_fmu(str(c_fmu)) == []


def test_same_variables_as_the_python_observer(python_fmu, c_fmu):
    py, na = read_model_description(str(python_fmu)), read_model_description(str(c_fmu))
    assert na.coSimulation.modelIdentifier == "ForceObserver" and na.guid != py.guid
    assert na.coSimulation.canGetAndSetFMUstate and na.coSimulation.canSerializeFMUstate

    def key(v):
        return (v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.unit,
                v.description)

    assert [key(v) for v in na.modelVariables] == [key(v) for v in py.modelVariables]


BAD = [
    {"static_correction": 2}, {"env_estimator": 3}, {"env_estimator": -1},
    {"l": 0.0}, {"EI": -0.1}, {"kappa_1": 0.0}, {"xi": math.nan}, {"lambda_v": -1.0},
    {"q_f": -1.0}, {"sigma_ddtheta": -0.1}, {"sigma_ddalpha": math.inf}, {"r_theta": 0.0}, {"r_alpha": -4e-4},
    {"f_threshold": 0.0}, {"f_threshold_off": 0.08}, {"f_threshold_off": -0.01},
    {"forgetting": 0.0}, {"forgetting": 1.5}, {"max_substep": 0.0}, {"max_substep": math.nan},
    {"leave_speed": -1.0}, {"t_release": -0.05}, {"rls_lag": -1e-3},
    {"theta_meas": math.nan}, {"alpha_meas": -math.inf},
]


@pytest.mark.parametrize("params", BAD, ids=[f"{k}={v}" for p in BAD for k, v in p.items()])
def test_bad_parameters_are_refused_in_the_python_words(python_fmu, c_fmu, params):
    native = init_refused_log(c_fmu, **params)
    python = init_refused_log(python_fmu, **params)
    name = next(iter(params))
    assert name in native and "ForceObserver 'bad' at fmi2ExitInitializationMode: " in native
    assert native == python


def _step(d: FmuDriver, rec, k: int) -> list[float]:
    d.step(H, u=rec["u"][k], theta_meas=rec["theta_meas"][k], alpha_meas=rec["alpha_meas"][k])
    return d.get(*OUTPUTS)


def test_fmu_state_restores_bit_identically(c_fmu, recorded):
    """Saved mid-contact of the stiff window with the RLS running (5.6 s), the state brings
    back every estimate: get/set on the instance and serialize/deserialize into another."""
    rec = recorded["paper_stiff"]
    k0, n = 5600, 400
    d = FmuDriver(c_fmu, "a")
    other = FmuDriver(c_fmu, "b")
    try:
        for x in (d, other):
            x.set(env_estimator=1, theta_meas=rec["theta_meas"][0], alpha_meas=rec["alpha_meas"][0])
            x.initialize()
        for k in range(1, k0 + 1):
            _step(d, rec, k)
        assert d.get("contact") == 1.0
        state = d.fmu.getFMUState()
        blob = d.fmu.serializeFMUState(state)
        first = [_step(d, rec, k) for k in range(k0 + 1, k0 + n + 1)]
        assert len({tuple(r) for r in first}) == n  # the estimates move
        d.fmu.setFMUState(state)
        d.t = k0 * H
        again = [_step(d, rec, k) for k in range(k0 + 1, k0 + n + 1)]
        other.fmu.setFMUState(other.fmu.deserializeFMUState(blob))
        other.t = k0 * H
        elsewhere = [_step(other, rec, k) for k in range(k0 + 1, k0 + n + 1)]
        assert again == first and elsewhere == first
        d.fmu.freeFMUState(state)
    finally:
        d.close()
        other.close()


def test_a_step_of_too_many_substeps_is_refused(c_fmu):
    d = FmuDriver(c_fmu, "long")
    try:
        d.set(max_substep=1e-9)
        d.initialize()
        with pytest.raises(FMICallException):
            d.step(0.01)
        assert "step size h = 0.01 s needs more than 1000000 substeps of max_substep = 1e-09 s" in d.log_text()
    finally:
        d.close()


def test_step_errors_keep_the_python_behaviour(c_fmu):
    d = FmuDriver(c_fmu, "nan")
    try:
        d.initialize()
        d.step(H, u=0.1)
        with pytest.raises(FMICallException) as info:
            d.step(H, theta_meas=math.nan)
        assert info.value.status == 3
        assert "ForceObserver 'nan' at t = 0.002 s: input theta_meas = nan is not finite" in d.log_text()
    finally:
        d.close()
