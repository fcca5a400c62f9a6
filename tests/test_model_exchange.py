"""Model Exchange of the native plant, FMI 2.0 (in the co-simulation FMU) and FMI 3.0.

The host's solver integrates the plant's continuous model x' = f(x, u); the
co-simulation plant's own integrator (exponential RK4 with friction-driven
step halving) must agree with CVode on it: within 1e-6 rad on the voltage
pulse and on a push against the wall (what they achieve is printed with -s).
"""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
from conftest import FMU_DIR, ROOT, fmu_file
from fmpy import calloc, extract, free, read_model_description, simulate_fmu
from fmpy.fmi2 import (
    FMU2Model,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu

from orchestrator.api import load_scenario, run_scenario

TOL = 1e-6
NX, NZ = 12, 2
PULSE = ROOT / "scenarios" / "plant_pulse.toml"
# the paper's stiff wall (K_e = 20 N/m) 0.1 rad below the start, pushed against for 0.5 s
WALL = {"u": ([0.0, 0.1, 0.6], [0.0, -1.5, 0.0]), "env_K_e": 20.0, "env_y_e": -0.1}


@pytest.fixture(scope="session")
def plants() -> dict[str, object]:
    fmu_file("FlexibleLinkPlant")
    return {"2.0": FMU_DIR / "native" / "FlexibleLinkPlant.fmu", "3.0": FMU_DIR / "native3" / "FlexibleLinkPlant.fmu"}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_model_exchange_is_declared_and_validates(plants, version):
    md = read_model_description(str(plants[version]))
    assert validate_fmu(str(plants[version])) == []
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "FlexibleLinkPlant"
    assert md.numberOfContinuousStates == NX and md.numberOfEventIndicators == NZ
    states = [d.variable.name for d in md.derivatives]
    assert states == [f"der_x_{k}" for k in range(1, NX + 1)]
    assert [d.variable.derivative.name for d in md.derivatives] == [f"x_{k}" for k in range(1, NX + 1)]


def _scenario(stop, wall=False):
    sc = load_scenario(PULSE)
    sc.experiment.stop = stop
    sc.experiment.n_steps = round(stop / sc.experiment.step)
    src = {s.target[1]: s for s in sc.sources}
    if wall:
        src["u"].times, src["u"].values = list(WALL["u"][0]), list(WALL["u"][1])
        src["env_K_e"].value, src["env_y_e"].value = WALL["env_K_e"], WALL["env_y_e"]
    return sc, src


def _step_signal(times, values, stop):
    """The master's table source (previous value) as fmpy input: a step at each time."""
    rows = [(0.0, values[0])]
    for t, v in zip(times[1:], values[1:]):
        rows += [(t, rows[-1][1]), (t, v)]
    rows.append((stop, rows[-1][1]))
    return np.array(rows, dtype=[("time", float), ("u", float)])


def _compare(path, stop, wall):
    sc, src = _scenario(stop, wall)
    cs = run_scenario(sc, fmu={"plant": str(path)}, param={"plant.alpha_noise": 0.0})
    assert cs.status == "ok"
    me = simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                      record_events=False, stop_time=stop, output_interval=sc.experiment.step,
                      input=_step_signal(src["u"].times, src["u"].values, stop),
                      start_values={"alpha_noise": 0.0, "n_modes": 3, "env_K_e": src["env_K_e"].value,
                                    "env_y_e": src["env_y_e"].value},
                      output=["theta", "alpha", "f_e"])
    assert len(me) == len(cs.data) == sc.experiment.n_steps + 1
    assert np.allclose(me["time"], cs.data["time"], rtol=0, atol=1e-12)
    d = np.abs(me["theta"] - cs.data["plant.theta"])
    print(f"\n{path.parent.name} {'wall push' if wall else 'voltage pulse'}: max |theta_ME - theta_CS| = "
          f"{d.max():.3g} rad at t = {cs.data['time'][d.argmax()]:.3f} s, "
          f"max |alpha_ME - alpha_CS| = {np.abs(me['alpha'] - cs.data['plant.alpha']).max():.3g} rad")
    return me, cs, d


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_cvode_on_model_exchange_matches_the_cosimulation_plant_on_the_pulse(plants, version):
    me, cs, d = _compare(plants[version], 2.0, wall=False)
    assert d.max() < TOL
    assert np.ptp(cs.data["plant.theta"]) > 0.05  # it moved (the comparison is not of two rests)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_cvode_on_model_exchange_matches_the_cosimulation_plant_on_a_wall_push(plants, version):
    me, cs, d = _compare(plants[version], 1.5, wall=True)
    assert d.max() < TOL
    touching = cs.data["plant.f_e"] > 0
    assert touching.sum() > 300  # in contact for a good part of the run
    assert np.all(np.abs(me["f_e"] - cs.data["plant.f_e"]) < 1e-4)


class Model:
    """The FMI 2.0 ME interface through fmpy, with the log kept."""

    def __init__(self, path, **params):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = []
        self.m = FMU2Model(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="FlexibleLinkPlant",
                           instanceName="me")
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, st, cat, msg: self.log.append((st, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb  # the FMU keeps the pointer
        self.m.instantiate(callbacks=cb)
        self.start(**params)

    def start(self, **params):
        self.m.setupExperiment(startTime=0.0)
        self.m.enterInitializationMode()
        for k, v in params.items():
            self.m.setReal([self.vr[k]], [v])
        self.m.exitInitializationMode()

    def call(self, name, *args):
        # the instance as a pointer: fmpy binds no argtypes for the co-simulation calls of an ME model
        return getattr(self.m.dll, name)(ctypes.c_void_p(self.m.component), *args)


def test_event_indicators_change_sign_at_the_wall_and_the_friction_regime(plants):
    p = Model(plants["2.0"], alpha_noise=0.0)
    z = (ctypes.c_double * NZ)()
    assert p.call("fmi2GetEventIndicators", z, NZ) == 0
    assert list(z) == [1.0, -1.0]  # no wall (env_K_e = 0); at rest: inside tanh's steep part
    p.m.setReal([p.vr["env_K_e"], p.vr["env_y_e"]], [20.0, -0.1])
    x = (ctypes.c_double * NX)()
    p.call("fmi2GetContinuousStates", x, NX)
    for theta, dtheta, sign in ((-0.05, 0.0, -1), (-0.15, 0.02, 1)):
        x[0], x[6] = theta, dtheta
        assert p.call("fmi2SetContinuousStates", x, NX) == 0
        assert p.call("fmi2GetEventIndicators", z, NZ) == 0
        assert np.sign(z[0]) == sign and np.sign(z[1]) == sign  # penetration > 0 below y_e; |100 dtheta| > 1
        # the outputs follow the state set: contact force only when penetrating
        (f_e,) = p.m.getReal([p.vr["f_e"]])
        assert (f_e > 0) == (sign > 0)
    dx = (ctypes.c_double * NX)()
    assert p.call("fmi2GetDerivatives", dx, NX) == 0
    assert dx[0] == x[6]  # theta' = dtheta
    assert all(dx[k] == 0.0 for k in (4, 5, 10, 11))  # n_modes = 3: the 4th and 5th modes are not there


def test_model_exchange_rules(plants):
    p = Model(plants["2.0"])
    assert any(st == 1 and "carry no noise" in m for st, m in p.log)  # alpha_noise > 0: warned, not refused
    x = (ctypes.c_double * NX)()
    assert p.call("fmi2GetContinuousStates", x, NX - 1) == 3
    assert "11 values given, the FMU has 12" in p.log[-1][1]
    p.m.reset()
    p.start()
    x[3] = float("nan")
    assert p.call("fmi2SetContinuousStates", x, NX) == 3
    assert "state x_4 = nan is not finite" in p.log[-1][1]
    p.m.reset()
    p.start()
    assert p.call("fmi2DoStep", ctypes.c_double(0.0), ctypes.c_double(1e-3), 1) == 3
    assert "instantiated for Model Exchange" in p.log[-1][1]
    p.m.terminate()
    p.m.freeInstance()
