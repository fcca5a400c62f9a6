"""The native (C) TTARC, fmus/native/TTARC.fmu, against the Python one.

The C law is the Python law statement for statement; given the same one-mode
model the two agree to the last bit.  The one-mode model itself (the beam's
first mode, by root finding and quadrature) differs in the last bits between
C and numpy, and the adaptation amplifies that on the recorded inputs: it is
measured here and explained in docs/native.md (TTARC).  Run with -s for the
figures.
"""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import zipfile

import numpy as np
import pytest
from conftest import ROOT, fmu_file
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_driver import FmuDriver
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from native_support import native_fmu, recorded_inputs

from components.onemode import OneMode
from components.params import PHYSICAL, Physical
from components.ttarc.model import FIRST_DESIGN, OLD_DESIGN
from components.zeros import gamma_star, zeros

H = 1e-3
INPUTS = ("y_r", "dy_r", "ddy_r", "theta", "dtheta", "alpha", "dalpha", "f_e", "ddy_d")
SCENARIOS = ("paper_soft", "paper_stiff")
TOL = 1e-10
# With the adaptation on, the two FMUs part by up to 3.4e-9 on paper_soft (d_hat,
# K_f1) because their one-mode models differ in the last bits (see the module
# doc); one ulp in K_cl alone moves the Python law's d_hat by 5e-10.
TOL_ADAPTING = 2e-8


@pytest.fixture(scope="module")
def python_fmu():
    return fmu_file("TTARC")


@pytest.fixture(scope="module")
def native():
    return native_fmu("TTARC")


@pytest.fixture(scope="module")
def recorded():
    """TTARC's inputs (rows: before initialisation, then before each step) and
    parameters in the all-Python paper_soft and paper_stiff runs."""
    out = {}
    for name in SCENARIOS:
        rec = recorded_inputs(name, "ttarc")
        out[name] = (np.column_stack([rec.inputs[n] for n in INPUTS]), rec.params)
    return out


def run(path, params: dict, inputs: np.ndarray):
    """Every output at t = 0 and after each step; inputs row 0 before
    initialisation, row k + 1 before the step from t_k."""
    d = FmuDriver(path, "cmp")
    try:
        d.set(**params)
        outs = [v for v in d.md.modelVariables if v.causality == "output"]
        names = [v.name for v in outs if v.type == "Real"] + [v.name for v in outs if v.type != "Real"]
        in_vr = [d.vars[n].valueReference for n in INPUTS]
        real_vr = [v.valueReference for v in outs if v.type == "Real"]
        int_vr = [v.valueReference for v in outs if v.type != "Real"]
        f = d.fmu
        f.setReal(in_vr, inputs[0].tolist())
        d.initialize()
        rows = [f.getReal(real_vr) + f.getInteger(int_vr)]
        for k, x in enumerate(inputs[1:].tolist()):
            f.setReal(in_vr, x)
            f.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            rows.append(f.getReal(real_vr) + f.getInteger(int_vr))
    finally:
        d.close()
    return names, np.array(rows, dtype=float)


def differences(a, b) -> dict[str, float]:
    (names, x), (_, y) = a, b
    return dict(zip(names, np.max(np.abs(x - y), axis=0)))


def show(label: str, err: dict[str, float]) -> None:
    print(f"\n{label}: max |python - native| " + ", ".join(f"{k} {v:.2g}" for k, v in err.items()))


# -- the C sources as a plain library, for the model and the zeros ------------------------

@pytest.fixture(scope="module")
def clib(native, tmp_path_factory):
    """The native FMU's own sources/, compiled without hidden visibility."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    d = tmp_path_factory.mktemp("ttarc_c")
    with zipfile.ZipFile(native) as z:
        for m in z.namelist():
            if m.startswith("sources/") and m.endswith((".c", ".h")):
                (d / m.split("/")[-1]).write_bytes(z.read(m))
    so = d / "ttarc.so"
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", f"-I{d}",
                        *map(str, sorted(d.glob("*.c"))), "-o", str(so), "-lm"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    lib = ctypes.CDLL(str(so))
    lib.zeros_of.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                             ctypes.c_void_p, ctypes.c_void_p]
    return lib


class CPhysical(ctypes.Structure):
    _fields_ = [(k, ctypes.c_double) for k in PHYSICAL]

    @classmethod
    def of(cls, p: Physical):
        return cls(**{k: getattr(p, k) for k in PHYSICAL})


class COneMode(ctypes.Structure):
    _fields_ = [("zeta", ctypes.c_double * 13)] + [(k, ctypes.c_double) for k in
                                                    ("a0", "a1", "phi1e", "omega1", "l", "lambda_v")]


class CBeamModes(ctypes.Structure):
    _fields_ = ([("n_modes", ctypes.c_int)] + [(k, ctypes.c_double * 5) for k in ("b", "omega", "phi_e", "a")]
                + [("a0", ctypes.c_double), ("scale", ctypes.c_double * 5)])


def c_one_mode(lib, p: Physical) -> OneMode:
    m = COneMode()
    assert lib.one_mode(ctypes.byref(CPhysical.of(p)), ctypes.byref(m)) == 0
    return OneMode(zeta=np.array(m.zeta[:]), a0=m.a0, a1=m.a1, phi1e=m.phi1e, omega1=m.omega1, l=m.l,
                   lambda_v=m.lambda_v)


def c_zeros(lib, p: Physical, n: int, gamma: float) -> np.ndarray:
    md = CBeamModes()
    assert lib.beam_modal_model(ctypes.byref(CPhysical.of(p)), n, ctypes.byref(md)) == 0
    re, im = (ctypes.c_double * 10)(), (ctypes.c_double * 10)()
    m = lib.zeros_of(ctypes.byref(md), p.l, p.xi, gamma, re, im)
    assert m == 2 * n
    return np.array(re[:m]) + 1j * np.array(im[:m])


# -- equivalence on recorded inputs -------------------------------------------------------

def python_law_with(one_mode: OneMode, params: dict, inputs: np.ndarray, monkeypatch):
    """The Python facade and law, in this process, on the given one-mode model."""
    from components.ttarc import model
    from components.ttarc.fmu import TTARC

    monkeypatch.setattr(model, "one_mode", lambda p: one_mode)
    f = TTARC(instance_name="law", resources=None)
    for k, v in params.items():
        setattr(f, k, v)
    outs = [v for v in TTARC.variables if v.kind == "output"]
    names = [v.name for v in outs if v.type is float] + [v.name for v in outs if v.type is not float]
    for name, x in zip(INPUTS, inputs[0]):
        setattr(f, name, float(x))
    f.setup()
    rows = [[getattr(f, n) for n in names]]
    for k, x in enumerate(inputs[1:].tolist()):
        for name, v in zip(INPUTS, x):
            setattr(f, name, v)
        f.step(k * H, H)
        rows.append([getattr(f, n) for n in names])
    return names, np.array(rows, dtype=float)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_law_as_python(scenario, recorded, native, clib, monkeypatch):
    """The native FMU against the Python facade and law given the native one-mode model:
    what is left is the rounding of the law itself, and of Gamma*_N (brentq's xtol)."""
    inputs, params = recorded[scenario]
    err = differences(python_law_with(c_one_mode(clib, Physical()), params, inputs, monkeypatch),
                      run(native, params, inputs))
    show(f"{scenario}, Python law on the C one-mode model", err)
    assert all(v <= TOL for v in err.values()), err
    assert all(v == 0 for k, v in err.items() if k != "Gamma_star_N"), err


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_against_python_fmu(scenario, recorded, python_fmu, native):
    inputs, params = recorded[scenario]
    err = differences(run(python_fmu, params, inputs), run(native, params, inputs))
    show(f"{scenario}, FMU against FMU", err)
    assert set(err) == {v.name for v in read_model_description(str(python_fmu)).modelVariables
                        if v.causality == "output"}
    assert err["saturated"] == 0
    assert all(v <= TOL_ADAPTING for v in err.values()), err


@pytest.mark.parametrize("design", ["old", "first"])
def test_against_python_fmu_other_designs(design, recorded, python_fmu, native):
    """The switches of the earlier designs (docs/settling.md): the old one (u_f beside the
    slow law, the force ungated) and the first fast loop through the reference (the dead
    zone on the force): the same law in C."""
    inputs, params = recorded["paper_soft"]
    params = {**params, **(OLD_DESIGN if design == "old" else FIRST_DESIGN)}
    err = differences(run(python_fmu, params, inputs), run(native, params, inputs))
    show(f"paper_soft, {design} design, FMU against FMU", err)
    assert all(v <= TOL_ADAPTING for v in err.values()), err


def test_against_python_fmu_estimates_frozen(recorded, python_fmu, native):
    """Without adaptation nothing amplifies the last bits of the one-mode model."""
    inputs, params = recorded["paper_soft"]
    params = {**params, "adapt_on": 0}
    err = differences(run(python_fmu, params, inputs), run(native, params, inputs))
    show("paper_soft, adapt_on = 0, FMU against FMU", err)
    assert all(v <= TOL for v in err.values()), err


def test_in_the_python_loop(native):
    """paper_soft with the native TTARC among the Python FMUs, encoder quantiser
    off, against the all-Python run.  Closed, the loop keeps the two together
    (what the replay above amplifies, the plant's response corrects)."""
    from native_support import run_set

    from orchestrator.api import run_scenario

    cols = ("plant.theta", "plant.alpha", "plant.y", "ttarc.u", "obs.f_e_hat")
    runs = [np.column_stack([run_set("paper_soft", False, (("plant.theta_resolution", 0.0),)).data[c] for c in cols])]
    r = run_scenario(ROOT / "scenarios" / "paper_soft.toml", fmu={"ttarc": str(native)},
                     param={"plant.theta_resolution": 0.0})
    assert r.status == "ok", r.error
    runs.append(np.column_stack([r.data[c] for c in cols]))
    err = dict(zip(cols, np.max(np.abs(runs[0] - runs[1]), axis=0)))
    show("paper_soft closed loop, quantiser off, native TTARC in the Python set", err)
    assert max(err["plant.theta"], err["plant.alpha"], err["plant.y"]) <= 1e-12, err
    assert err["ttarc.u"] <= TOL and err["obs.f_e_hat"] <= TOL, err


# -- the interface ------------------------------------------------------------------------

def test_validates(native):
    assert validate_fmu(str(native)) == []


def test_same_variables_as_the_python_fmu(python_fmu, native):
    def table(path):
        md = read_model_description(str(path))
        return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.unit,
                 v.description) for v in md.modelVariables]

    assert table(native) == table(python_fmu)


def setup_log(path, **params):
    """(fmi2 status of fmi2ExitInitializationMode, log lines) for the given parameters."""
    d = FmuDriver(path, "bad")
    try:
        d.set(**params)
        try:
            d.initialize()
            status = "ok"
        except FMICallException:
            status = "error"
        return status, d.log
    finally:
        d.close()


BAD = [
    {"k1": -1.0},
    {"k_r": 0.0},
    {"eps": 0.0},
    {"h_s": -0.5},
    {"mu_f": -1.0},
    {"p_fd": 40.0},
    {"fast_on": 2},
    {"adapt_ignore_fast": -1},
    {"f_gate_smooth": 2},
    {"f_gate_feedforward": -1},
    {"f_dead": -0.01},
    {"f_adapt": -0.1},
    {"theta_uncertainty": -0.1},
    {"d_max": -1.0},
    {"gamma_d": -5.0},
    {"gamma_K_u": math.nan},
    {"eps": math.inf},
    {"l": 0.0},
    {"kappa_1": 0.0},
    {"n_modes_check": 6},
    {"Gamma": -0.1},
    {"Gamma": 0.88},
    {"Gamma": 0.9},
    {"Gamma": math.nan},
]


@pytest.mark.parametrize("params", BAD, ids=lambda p: ",".join(f"{k}={v}" for k, v in p.items()))
def test_bad_parameter_in_python_words(python_fmu, native, params):
    py_status, py_log = setup_log(python_fmu, **params)
    c_status, c_log = setup_log(native, **params)
    assert py_status == c_status == "error"
    assert [m for s, m in c_log if s >= 3] == [m for s, m in py_log if s >= 3]
    name = next(iter(params))
    assert f"parameter {name} = " in c_log[-1][1] or name == "gamma_K_u"


def test_gamma_range(native):
    """[0, Gamma*) with the FMU's own Gamma*, to the last bit."""
    for gamma in (0.0, 0.3, 0.72):
        status, log = setup_log(native, Gamma=gamma)
        assert status == "ok" and not log, (gamma, log)
    d = FmuDriver(native, "probe")
    try:
        d.initialize()
        one = d.get("Gamma_star")
    finally:
        d.close()
    status, log = setup_log(native, Gamma=one)
    assert status == "error" and f"parameter Gamma = {one!r} is outside [0, Gamma*)" in log[-1][1]
    below = math.nextafter(one, 0.0)
    status, log = setup_log(native, Gamma=below)
    assert status == "ok" and [s for s, _ in log] == [1]  # beyond the 3-mode limit: a warning only
    status, log = setup_log(native, Gamma=-0.0)
    assert status == "ok" and not log
    status, log = setup_log(native, Gamma=-5e-324)
    assert status == "error"


def test_n_mode_warning(python_fmu, native):
    """0.8 is inside the one-mode [0, 0.879) but beyond the 3-mode 0.7228: accepted, with fmi2Warning."""
    d = FmuDriver(native, "g08")
    try:
        d.set(Gamma=0.8)
        d.fmu.exitInitializationMode()
        one, n3 = d.get("Gamma_star", "Gamma_star_N")
        assert n3 == pytest.approx(gamma_star(Physical(), 3, hi=1.2 * one, points=49), abs=1e-10)
        d.step(H)  # the warning does not stop the controller
        warn = [m for s, m in d.log if s == 1]
    finally:
        d.close()
    py = [m for s, m in setup_log(python_fmu, Gamma=0.8)[1] if s == 1]
    assert len(warn) == 1 and "Gamma = 0.8 is at or beyond the critical value 0.7228" in warn[0]
    # the same sentence; the shared layer names the call where the Python facade names none
    assert warn[0].split(": ", 1)[1] == py[0].split(": ", 1)[1]
    status, log = setup_log(native, Gamma=0.8, n_modes_check=0)
    assert status == "ok" and not log
    d = FmuDriver(native, "off")
    try:
        d.set(Gamma=0.8, n_modes_check=0)
        d.initialize()
        assert d.get("Gamma_star_N") == 0.0
    finally:
        d.close()


# -- the zeros of u -> y_G ----------------------------------------------------------------

LINKS = [
    Physical(),
    Physical(m_p=0.05),
    Physical(m_p=0.2, l=0.5),
    Physical(EI=0.05, rho_A=0.25, xi=0.005),
    Physical(l=0.3, J_h=1e-3, xi=0.08),
]


@pytest.mark.parametrize("p", LINKS, ids=range(len(LINKS)))
def test_zeros_against_python(clib, p):
    """Every zero, 1 to 5 modes, Gamma from 0 to beyond the one-mode Gamma*.  The
    difference is scipy's: its QZ on the (2N+3)-pencil is good to ~1e-10
    relative, the 2N x 2N eigenproblem to ~1e-14 (checked against numpy's
    balanced eig of the same matrix while writing zeros.c)."""
    worst = 0.0
    gs = c_one_mode(clib, p)
    for n in range(1, 6):
        for g in np.linspace(0.0, 1.15 * (gs.l / (gs.a1 * gs.phi1e)), 12):
            py = zeros(g, p, n)
            c = c_zeros(clib, p, n, g)
            assert len(py) == len(c) == 2 * n
            # each Python zero has a C zero next to it, and the other way round
            for a, b in ((py, c), (c, py)):
                for z in a:
                    d = np.min(np.abs(b - z)) / max(1.0, abs(z))
                    worst = max(worst, d)
    print(f"\nzeros, link {LINKS.index(p)}: max relative difference {worst:.2g}")
    assert worst < 1e-9


@pytest.mark.parametrize("p", LINKS, ids=range(len(LINKS)))
def test_gamma_star_n_against_python(native, p):
    """Gamma*_N of the FMU against components.zeros.gamma_star for 1 to 5 modes.
    brentq stops within xtol = 1e-10 (+ 4 eps relative) of the crossing, which
    the C code locates to the last bit."""
    one = None
    for n in range(1, 6):
        d = FmuDriver(native, "gsn")
        try:
            d.set(**{k: getattr(p, k) for k in PHYSICAL}, Gamma=0.0, n_modes_check=n)
            d.initialize()
            one, c = d.get("Gamma_star", "Gamma_star_N")
        finally:
            d.close()
        py = gamma_star(p, n, hi=1.2 * one, points=49)
        print(f"\nGamma*_{n} of link {LINKS.index(p)}: C {c!r}, Python {py!r}, difference {c - py:.2g}")
        assert abs(c - py) <= 1e-10 + 1e-15, (n, c, py)
        if n == 1:
            assert c == pytest.approx(one, abs=1e-10)  # for one mode, the zero leaves through infinity


def test_gamma_star_n_undamped(native):
    """xi = 0: the zeros sit on the imaginary axis until two of them collide and
    split (flutter), at the Gamma where -N^-1 Omega^2 first has complex
    eigenvalues.  (zeros.py's answer there is decided by rounding; with a
    little damping the limit is lower, 0.7226: destabilisation by damping.)
    Found to ~1e-8: just before the collision the two zeros are a nearly double
    eigenvalue, which rounding splits off the axis a little early."""
    from components.beam import modal_model

    p = Physical(xi=0.0)
    d = FmuDriver(native, "undamped")
    try:
        d.set(xi=0.0, Gamma=0.3)
        d.initialize()
        g = d.get("Gamma_star_N")
    finally:
        d.close()
    md = modal_model(p, 3)
    w = md.phi_e / p.l

    def eig(gamma):
        n = np.eye(3) - gamma * np.outer(md.a, w)
        return np.linalg.eigvals(-np.linalg.solve(n, np.diag(md.omega**2)))

    print(f"\nGamma*_3 of the undamped link: {g!r}")
    assert 0.75 < g < 0.77
    assert np.all(np.isreal(eig(g - 1e-7))) and np.all(eig(g - 1e-7).real < 0)
    assert not np.all(np.isreal(eig(g + 1e-7)))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(l=st.floats(1e-3, 1e3), EI=st.floats(1e-5, 1e5), rho_A=st.floats(1e-4, 1e4),
       m_p=st.one_of(st.just(0.0), st.floats(1e-6, 1e6)), xi=st.one_of(st.just(0.0), st.floats(1e-6, 10.0)),
       n=st.integers(1, 5))
def test_any_link_gives_a_finite_gamma_star_n(native, l, EI, rho_A, m_p, xi, n):
    """Wide, physical links: the check ends with a finite Gamma*_N in (0, 1.2 Gamma*]."""
    d = FmuDriver(native, "any")
    try:
        d.set(l=l, EI=EI, rho_A=rho_A, m_p=m_p, xi=xi, Gamma=0.0, n_modes_check=n)
        d.initialize()
        one, g = d.get("Gamma_star", "Gamma_star_N")
    finally:
        d.close()
    assert math.isfinite(g) and 0.0 < g <= 1.2 * one, (one, g, d.log)


# -- the FMU state ------------------------------------------------------------------------

def test_state_restores_bit_identically(native, recorded):
    inputs, params = recorded["paper_soft"]
    inputs = inputs[5000:5600]  # in contact: the estimates move
    d = FmuDriver(native, "state")
    try:
        d.set(**params)
        f = d.fmu
        in_vr = [d.vars[n].valueReference for n in INPUTS]
        out_vr = [v.valueReference for v in d.md.modelVariables if v.causality == "output" and v.type == "Real"]
        f.setReal(in_vr, inputs[0].tolist())
        d.initialize()

        def steps(k0, k1):
            rows = []
            for k in range(k0, k1):
                f.setReal(in_vr, inputs[k].tolist())
                f.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
                rows.append(f.getReal(out_vr) + f.getInteger([d.vars["saturated"].valueReference]))
            return rows

        steps(0, 300)
        state = f.getFMUState()
        blob = f.serializeFMUState(state)
        first = steps(300, 600)
        f.setFMUState(state)
        assert steps(300, 600) == first
        restored = f.deSerializeFMUstate(blob)
        f.setFMUState(restored)
        assert steps(300, 600) == first
        f.freeFMUState(state)
        f.freeFMUState(restored)
    finally:
        d.close()
