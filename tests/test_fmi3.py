"""FMI 3.0: the native blocks' FMI 3.0 twins and the master running them.

Each native block is also built as an FMI 3.0 co-simulation FMU
(fmus/native3/, components/native/fmi3 over the FMI 2.0 layer).  Its
results must be the FMI 2.0 twin's bit for bit, under fmpy and under our
master, with the same rules and the same messages (FMI 3.0 names).
"""
from __future__ import annotations

import ctypes
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import FMU_DIR, ROOT, fmu_file
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from components.fmi.build import native_blocks, native_model_name
from orchestrator.api import load_scenario, run_scenario

MODELS = [native_model_name(b) for b in native_blocks()]
PAPER_SOFT = ROOT / "scenarios" / "paper_soft.toml"
PULSE = ROOT / "scenarios" / "plant_pulse.toml"


@pytest.fixture(scope="session")
def built() -> dict[str, tuple]:
    """(FMI 2.0, FMI 3.0) native FMU of every native block."""
    fmu_file("FlexibleLinkPlant")  # builds everything when stale
    return {m: (FMU_DIR / "native" / f"{m}.fmu", FMU_DIR / "native3" / f"{m}.fmu") for m in MODELS}


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_twin_validates_and_declares_the_same_variables(built, model):
    f2, f3 = built[model]
    assert validate_fmu(str(f3)) == []
    md2, md3 = read_model_description(str(f2)), read_model_description(str(f3))
    assert md3.fmiVersion == "3.0" and md3.coSimulation is not None
    assert md3.guid != md2.guid  # one instantiation token per FMU
    kinds = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    v2 = {v.name: (v.valueReference, kinds[v.type], v.causality, v.variability, v.unit, v.start)
          for v in md2.modelVariables}
    v3 = {v.name: (v.valueReference, v.type, v.causality, v.variability,
                   v.declaredType.unit if v.declaredType is not None else None, v.start)
          for v in md3.modelVariables if v.causality != "independent"}
    assert v3 == v2
    (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
    assert time.name == "time" and time.valueReference == max(v[0] for v in v2.values()) + 1


def test_fmpy_simulates_the_fmi3_plant_as_the_fmi2_one(built):
    f2, f3 = built["FlexibleLinkPlant"]
    kw = dict(stop_time=0.5, output_interval=1e-3, start_values={"u": 2.0, "env_K_e": 5.0, "env_y_e": 0.02},
              output=["theta", "alpha", "f_e", "theta_meas"])
    r2, r3 = simulate_fmu(str(f2), **kw), simulate_fmu(str(f3), **kw)
    assert len(r3) == 501
    for name in kw["output"]:
        assert np.array_equal(r2[name], r3[name]), name
    assert np.any(r3["f_e"] != 0.0)  # the wall was reached: contact is compared too


class Messages:
    def __init__(self):
        self.lines = []

    def __call__(self, env, status, category, message):
        self.lines.append((status, message.decode()))


def fmu3(path, name="p"):
    md = read_model_description(str(path))
    log = Messages()
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(logMessage=log)
    return s, log, {v.name: v.valueReference for v in md.modelVariables}


def test_fmi3_rules_and_messages(built):
    s, log, vr = fmu3(built["FlexibleLinkPlant"][1])
    dll, c = s.dll, s.component
    vrs = (ctypes.c_uint * 1)(vr["l"])
    # an element count that does not match: refused, named
    assert dll.fmi3SetFloat64(c, vrs, 1, (ctypes.c_double * 2)(0.5, 0.5), 2) == 3
    assert "2 values for 1 value references" in log.lines[-1][1]
    # types: Int32 is FMI 2.0's Integer, a Boolean is one byte, the other types have no variable
    assert s.getInt32([vr["n_modes"]]) == [3]
    assert dll.fmi3GetBoolean(c, vrs, 1, (ctypes.c_bool * 1)(), 1) == 3
    assert f"no Boolean variable with value reference {vr['l']} (l is a Real)" in log.lines[-1][1]
    assert "fmi3GetBoolean" in log.lines[-1][1]
    assert dll.fmi3GetFloat32(c, vrs, 1, (ctypes.c_float * 1)(), 1) == 3
    assert "no variable has type Float32" in log.lines[-1][1]
    s.enterInitializationMode(startTime=0.0)
    # the layer's rules come through with FMI 3.0 names: time is not settable
    assert dll.fmi3SetFloat64(c, (ctypes.c_uint * 1)(vr["time"]), 1, (ctypes.c_double * 1)(1.0), 1) == 3
    assert "time is the independent variable" in log.lines[-1][1]
    s.exitInitializationMode()
    assert s.getFloat64([vr["time"]]) == [0.0]
    # a fixed parameter after initialisation: the FMI 2.0 layer's rule, FMI 3.0's words
    assert dll.fmi3SetFloat64(c, vrs, 1, (ctypes.c_double * 1)(0.5), 1) == 3
    msg = log.lines[-1][1]
    assert "l (value reference" in msg and "is a fixed parameter" in msg and "fmi3SetFloat64" in msg
    assert "fmi3ExitInitializationMode" in msg
    assert "fmi2" not in msg
    s.reset()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    eh, term, early, last = ctypes.c_bool(True), ctypes.c_bool(True), ctypes.c_bool(True), ctypes.c_double()
    assert dll.fmi3DoStep(c, 0.0, 1e-3, True, ctypes.byref(eh), ctypes.byref(term), ctypes.byref(early),
                          ctypes.byref(last)) == 0
    assert (eh.value, term.value, early.value, last.value) == (False, False, False, 1e-3)
    assert s.getFloat64([vr["time"]]) == [1e-3]
    # h = 0: refused by the layer, named as FMI 3.0 calls it
    assert dll.fmi3DoStep(c, 1e-3, 0.0, True, ctypes.byref(eh), ctypes.byref(term), ctypes.byref(early),
                          ctypes.byref(last)) == 3
    assert "fmi3DoStep" in log.lines[-1][1] and "must be positive and finite" in log.lines[-1][1]
    s.terminate()
    s.freeInstance()


def test_fmi3_state_round_trip_and_foreign_bytes(built):
    s, log, vr = fmu3(built["FlexibleLinkPlant"][1])
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([vr["u"]], [3.0])
    for k in range(50):
        s.doStep(k * 1e-3, 1e-3)
    state = s.getFMUState()
    blob = s.serializeFMUState(state)
    after = []
    for k in range(50, 100):
        s.doStep(k * 1e-3, 1e-3)
    after.append(s.getFloat64([vr["theta"], vr["alpha"]]))
    restored = s.deserializeFMUState(blob)
    s.setFMUState(restored)
    for k in range(50, 100):
        s.doStep(k * 1e-3, 1e-3)
    assert s.getFloat64([vr["theta"], vr["alpha"]]) == after[0]
    bad = bytearray(blob)
    bad[-20] ^= 1
    st = ctypes.c_void_p()
    assert s.dll.fmi3DeserializeFMUState(s.component, (ctypes.c_uint8 * len(bad))(*bad), len(bad),
                                         ctypes.byref(st)) == 3
    assert "fmi3DeserializeFMUState" in log.lines[-1][1]
    s.freeFMUState(state)
    s.freeFMUState(restored)
    s.terminate()
    s.freeInstance()


def _short(path, stop):
    sc = load_scenario(path)
    sc.experiment.stop = stop
    sc.experiment.n_steps = round((stop - sc.experiment.start) / sc.experiment.step)
    return sc


COMPS = {"plant": "FlexibleLinkPlant", "traj": "Trajectory", "imp": "Impedance", "ttarc": "TTARC",
         "obs": "ForceObserver"}
# which FMU each component gets: 2/3 its native FMI 2.0/3.0 twin, "py" the Python FMU
SETS = {"native2": dict.fromkeys(COMPS, 2), "native3": dict.fromkeys(COMPS, 3),
        "mixed_ref": {"plant": 2, "obs": 2, "ttarc": 2, "traj": "py", "imp": "py"},
        "mixed": {"plant": 3, "obs": 3, "ttarc": 2, "traj": "py", "imp": "py"}}


@pytest.fixture(scope="session")
def paper_soft_runs(built, tmp_path_factory):
    """paper_soft to 8 s (the first wall contact included) with each set of FMUs."""
    sc = _short(PAPER_SOFT, 8.0)
    out = {}
    for label, choice in SETS.items():
        fmu = {c: str(built[COMPS[c]][choice[c] - 2]) for c in COMPS if choice[c] != "py" and COMPS[c] in built}
        d = tmp_path_factory.mktemp(label)
        out[label] = (run_scenario(sc, fmu=fmu, out_dir=d), d / "paper_soft.csv")
    return out


@pytest.mark.parametrize("a, b", [("native2", "native3"), ("mixed_ref", "mixed")])
def test_paper_soft_on_fmi3_native_blocks_is_bit_identical(paper_soft_runs, a, b):
    (ra, ca), (rb, cb) = paper_soft_runs[a], paper_soft_runs[b]
    assert ra.status == rb.status == "ok"
    assert ca.read_bytes() == cb.read_bytes()
    assert np.any(rb.data["plant.f_e"] != 0.0)
    used = {name: Path(c["fmu"]).parent.name for name, c in rb.meta["components"].items()}
    want = {c: {2: "native", 3: "native3", "py": "fmus"}[v] for c, v in SETS[b].items()}
    assert used == want


def test_master_errors_name_fmi3_calls(built, tmp_path):
    r = run_scenario(_short(PULSE, 0.01), fmu={"plant": str(built["FlexibleLinkPlant"][1])},
                     param={"plant.l": 0.0})
    assert r.status == "failed"
    assert r.error.startswith("FMU plant: fmi3ExitInitializationMode returned fmi3Error: FlexibleLinkPlant "
                              "'plant' at fmi3ExitInitializationMode: parameter l = 0.0 must be > 0")
    # the same check and words as the FMI 2.0 twin's
    r2 = run_scenario(_short(PULSE, 0.01), fmu={"plant": str(built["FlexibleLinkPlant"][0])},
                      param={"plant.l": 0.0})
    assert r2.error.replace("fmi2", "fmi3") == r.error
    # a step refused at run time: the step is named, values kept up to it
    sc = _short(PULSE, 0.01)
    (k_e,) = [src for src in sc.sources if src.target == ("plant", "env_K_e")]
    k_e.value = -1.0
    r = run_scenario(sc, fmu={"plant": str(built["FlexibleLinkPlant"][1])})
    assert r.status == "failed" and "fmi3DoStep returned fmi3Error in the step from t = 0.0 s" in r.error
    assert "env_K_e = -1.0 must be >= 0" in r.error
    assert len(r.data) == 1  # the initial row, kept


def test_wiring_checks_apply_to_fmi3(built):
    with pytest.raises(Exception) as e:
        run_scenario(_short(PULSE, 0.01), fmu={"plant": str(built["FlexibleLinkPlant"][1])},
                     param={"plant.nosuch": 1.0})
    assert "nosuch" in str(e.value)


def test_slfm_info_on_fmi3(built):
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "info", str(built["FlexibleLinkPlant"][1])],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0]
    assert "(FMI 3.0 co-simulation and model exchange, instantiation token {" in first
    assert "\nenv_K_e " in r.stdout and "N/m" in r.stdout and "\ntime " not in r.stdout


def test_fmi3_instances_are_reused_between_runs(built):
    from orchestrator.slave_pool import ReusedSlaves

    pool = ReusedSlaves("reset")
    sc = _short(PULSE, 0.5)
    fmu = {"plant": str(built["FlexibleLinkPlant"][1])}
    try:
        a = run_scenario(sc, fmu=fmu, slaves_from=pool)
        b = run_scenario(sc, fmu=fmu, slaves_from=pool)
    finally:
        pool.close()
    assert (pool.created, pool.reused) == (1, 1)
    assert a.status == b.status == "ok" and np.array_equal(a.data, b.data)


def _fmi_sim():
    import shutil

    return shutil.which("fmi-sim") or next((str(p) for p in [Path.home() / ".cargo" / "bin" / "fmi-sim"]
                                            if p.is_file()), None)


def _base_units(path) -> set[str]:
    import zipfile

    with zipfile.ZipFile(path) as zf:
        xml = zf.read("modelDescription.xml").decode()
    return {a for a in ("A", "K", "mol", "cd") if f' {a}="' in xml}


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("version", [0, 1])
def test_fmi_sim_runs_the_native_fmus(built, model, version, tmp_path):
    """fmi-sim (a Rust FMI host, when installed) steps each native FMU of both versions."""
    exe = _fmi_sim()
    if exe is None:
        pytest.skip("fmi-sim is not installed")
    path = built[model][version]
    if version == 1:  # fmi-sim 0.7 refuses an ampere exponent: units in volts keep no BaseUnit in FMI 3.0
        assert "A" not in _base_units(path)
    out = tmp_path / "out.csv"
    r = subprocess.run([exe, "--model", str(path), "-o", str(out), "co-simulation", "-f", "0.5", "--step", "0.001",
                        "-n", "0"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-500:]
    rows = out.read_text().splitlines()
    assert rows[0].startswith("time,") and len(rows) == 502


def test_fmi_sim_integrates_the_plant_through_model_exchange(built, tmp_path):
    exe = _fmi_sim()
    if exe is None:
        pytest.skip("fmi-sim is not installed")
    out = tmp_path / "me.csv"
    # fmi-sim's Model Exchange is forward Euler: a step far below the link's fastest mode
    r = subprocess.run([exe, "--model", str(built["FlexibleLinkPlant"][0]), "-o", str(out), "model-exchange",
                        "-f", "0.3", "--output-interval", "2e-6", "--init-values", "u=2.0",
                        "--init-values", "alpha_noise=0"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-500:]
    last = out.read_text().splitlines()[-1].split(",")
    cs = simulate_fmu(str(built["FlexibleLinkPlant"][0]), stop_time=0.3, output_interval=1e-3,
                      start_values={"u": 2.0, "alpha_noise": 0.0}, output=["theta"])
    assert float(last[0]) == pytest.approx(0.3)
    assert abs(float(last[1]) - cs["theta"][-1]) < 1e-5  # 1.2e-6 rad: Euler's error at 2 us, not the model's


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_source_fmu_rebuilds_to_the_same_results(built, model, tmp_path):
    """sources/ of the FMI 3.0 FMU compiles alone; that binary steps as the shipped one."""
    import shutil
    import zipfile

    from fmpy.model_description import read_build_description

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    f3 = built[model][1]
    (bc,) = read_build_description(str(f3), validate=True)
    assert "fmi3_layer.c" in bc.sourceFileSets[0].sourceFiles
    d = tmp_path / "fmu"
    with zipfile.ZipFile(f3) as zf:
        zf.extractall(d)
    so = d / "binaries" / "x86_64-linux" / f"{model}.so"
    so.unlink()
    r = subprocess.run(f"{cc} -shared -fPIC -ffp-contract=off sources/*.c -o {so} -lm", shell=True, cwd=d,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rebuilt = tmp_path / f"{model}.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for f in sorted(d.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(d).as_posix())
    md = read_model_description(str(f3))
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    a = simulate_fmu(str(f3), stop_time=0.3, output_interval=1e-3, output=outs)
    b = simulate_fmu(str(rebuilt), stop_time=0.3, output_interval=1e-3, output=outs)
    for name in outs:
        assert np.array_equal(a[name], b[name]), name
