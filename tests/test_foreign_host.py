"""Our FMUs in a host that is not Python (docs/design.md section 12).

``tests/c/host.c`` is a small FMI 2.0 master in C that dlopens each FMU's
binary with RTLD_LOCAL, the way Modelica and Simulink tools do.  It runs with
an empty environment (no LD_PRELOAD, no PYTHONHOME, not even HOME), so
everything the embedded interpreter needs has to come from the FMU itself.
The same loop is run in this process through fmpy; the two must agree to
1e-12 (they are in fact bit-identical: the same code runs on the same inputs).
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from c_host import build_host
from conftest import FMU_DIR, fmu_file
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from components.fmi.build import available_models

H = 1e-3
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}
# a tool's own Python settings must not leak into the FMU's interpreter
HOSTILE_ENV = {"PATH": "/usr/bin:/bin", "PYTHONHOME": "/nonexistent", "PYTHONPATH": "/nonexistent",
               "PYTHONNOUSERSITE": "", "PYTHONSTARTUP": "/nonexistent"}
TOL = 1e-12
PD = {"Kp": 20.0, "Kd": 0.5, "ref": -0.3}


@pytest.fixture(scope="session")
def host(tmp_path_factory) -> Path:
    return build_host(tmp_path_factory.mktemp("host") / "host")


class Unzipped:
    """One FMU unzipped with zipfile, with its variables by name."""

    def __init__(self, fmu: Path, dest: Path, name: str):
        self.name = name
        self.dir = dest / name
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(self.dir)
        self.md = read_model_description(str(self.dir / "modelDescription.xml"))
        self.id = self.md.coSimulation.modelIdentifier
        self.vars = {v.name: v for v in self.md.modelVariables}

    def vr(self, var: str) -> int:
        return self.vars[var].valueReference

    def outputs(self) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == "output" and v.type == "Real"]


class Setup:
    """A co-simulation described once, run by the C host and by fmpy."""

    def __init__(self):
        self.fmus: list[Unzipped] = []
        self.params: list[tuple[Unzipped, str, float | int]] = []
        self.links: list[tuple[Unzipped, str, Unzipped, str]] = []
        self.records: list[tuple[Unzipped, str]] = []
        self.pd: Unzipped | None = None
        self.unload_each = False

    def script(self, n: int, csv: Path) -> str:
        lines = [f"fmu {f.name} {f.dir} {f.id} {f.md.guid}" for f in self.fmus]
        for f, var, value in self.params:
            kind = "int" if f.vars[var].type == "Integer" else "real"
            lines.append(f"{kind} {f.name} {f.vr(var)} {value!r}")
        if self.pd is not None:
            p = self.pd
            lines.append(f"pd {p.name} {p.vr('theta')} {p.vr('dtheta')} {p.vr('u')} "
                         f"{PD['Kp']!r} {PD['Kd']!r} {PD['ref']!r}")
        for src, out, dst, inp in self.links:
            lines.append(f"link {src.name} {src.vr(out)} {dst.name} {dst.vr(inp)}")
        for f, var in self.records:
            lines.append(f"record {f.name} {f.vr(var)}")
        if self.unload_each:
            lines.append("unload each")
        lines.append(f"run {H!r} {n} {csv}")
        return "\n".join(lines) + "\n"

    def run_host(self, host: Path, n: int, workdir: Path, env=CLEAN_ENV):
        csv = workdir / "host.csv"
        script = workdir / "script.txt"
        script.write_text(self.script(n, csv))
        r = subprocess.run([str(host), str(script)], capture_output=True, text=True, env=env, cwd=workdir,
                           timeout=300, check=False)
        statuses = {}
        for line in r.stdout.splitlines():
            _, call, name, code = line.split()
            statuses[(call, name)] = int(code)
        data = np.loadtxt(csv, delimiter=",", ndmin=2) if csv.stat().st_size else np.zeros((0, 1))
        return r, statuses, data

    def run_python(self, n: int, workdir: Path) -> np.ndarray:
        """The host's loop, step for step, through fmpy in this process."""
        slaves = {}
        for f in self.fmus:
            # an unzipped copy of its own: a host never shares a directory with another process
            d = workdir / "py" / f.name
            shutil.copytree(f.dir, d)
            s = FMU2Slave(guid=f.md.guid, unzipDirectory=str(d), modelIdentifier=f.id,
                          instanceName=f.name)
            s.instantiate(loggingOn=False)
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            slaves[f.name] = s
        for f, var, value in self.params:
            if f.vars[var].type == "Integer":
                slaves[f.name].setInteger([f.vr(var)], [int(value)])
            else:
                slaves[f.name].setReal([f.vr(var)], [float(value)])
        for s in slaves.values():
            s.exitInitializationMode()
        rows = []
        for k in range(n):
            t = k * H
            if self.pd is not None:
                p, s = self.pd, slaves[self.pd.name]
                th, dth = s.getReal([p.vr("theta"), p.vr("dtheta")])
                s.setReal([p.vr("u")], [-PD["Kp"] * (th - PD["ref"]) - PD["Kd"] * dth])
            vals = [slaves[src.name].getReal([src.vr(out)])[0] for src, out, _, _ in self.links]
            for (_, _, dst, inp), v in zip(self.links, vals):
                slaves[dst.name].setReal([dst.vr(inp)], [v])
            for s in slaves.values():
                s.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            rows.append([(k + 1) * H] + [slaves[f.name].getReal([f.vr(v)])[0] for f, v in self.records])
        for s in slaves.values():
            s.terminate()
            s.freeInstance()
        return np.array(rows)


def _ok(r) -> str:
    return f"exit status {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr[-4000:]}"


def _plant_setup(tmp_path: Path, **params) -> tuple[Setup, Unzipped]:
    s = Setup()
    plant = Unzipped(fmu_file("FlexibleLinkPlant"), tmp_path, "plant")
    s.fmus.append(plant)
    s.pd = plant
    s.params += [(plant, k, v) for k, v in params.items()]
    s.records += [(plant, v) for v in plant.outputs()]
    return s, plant


def _compare(setup: Setup, host: Path, tmp_path: Path, n: int, env=CLEAN_ENV) -> float:
    r, statuses, got = setup.run_host(host, n, tmp_path, env)
    assert r.returncode == 0, _ok(r)
    assert all(code == 0 for code in statuses.values()), _ok(r)
    for f in setup.fmus:
        assert ("free", f.name) in statuses, _ok(r)
    want = setup.run_python(n, tmp_path)
    assert got.shape == want.shape
    err = float(np.max(np.abs(got - want)))
    print(f"max |C host - fmpy| over {n} steps, {got.shape[1] - 1} outputs: {err:.3g}")
    assert err <= TOL
    return err


def test_plant_with_pd_controller_matches_fmpy(host, tmp_path):
    """1 s of the plant under a PD voltage computed by the host, noisy sensors on."""
    setup, _ = _plant_setup(tmp_path, theta_noise=1e-3, alpha_noise=2e-4, seed=7)
    _compare(setup, host, tmp_path, 1000)


def test_host_environment_is_ignored(host, tmp_path):
    """PYTHONHOME/PYTHONPATH of the host (a tool's own Python) do not reach the FMU."""
    setup, _ = _plant_setup(tmp_path)
    _compare(setup, host, tmp_path, 50, env=HOSTILE_ENV)


def test_filterpy_and_a_second_fmu_in_one_host(host, tmp_path):
    """numpy, scipy and filterpy in one foreign process; ForceObserver when it exists.

    Until ForceObserver is built, a copy of the plant whose slave module also
    imports filterpy stands in for it; both run from different directories,
    so the host loads two copies of the binaries and one interpreter."""
    _compare(_plant_and_second_fmu(tmp_path), host, tmp_path, 1000)


def _plant_and_second_fmu(tmp_path: Path) -> Setup:
    setup, plant = _plant_setup(tmp_path, seed=3)
    if "ForceObserver" in available_models():
        obs = Unzipped(fmu_file("ForceObserver"), tmp_path, "observer")
        setup.fmus.append(obs)
        setup.links += [(plant, "u_applied", obs, "u"), (plant, "theta_meas", obs, "theta_meas"),
                        (plant, "alpha_meas", obs, "alpha_meas")]
        setup.records += [(obs, v) for v in obs.outputs()]
    else:
        twin = Unzipped(fmu_file("FlexibleLinkPlant"), tmp_path, "twin")
        slave = twin.dir / "resources" / ((twin.dir / "resources" / "slavemodule.txt").read_text().strip() + ".py")
        slave.write_text(slave.read_text() + "import filterpy.kalman  # noqa: F401 - the test's point\n")
        setup.fmus.append(twin)
        setup.links.append((plant, "u_applied", twin, "u"))
        setup.records += [(twin, "theta"), (twin, "alpha_meas")]
    return setup


def test_every_fmu_in_one_host(host, tmp_path):
    """Every FMU we build, at its defaults, in one foreign process, unloaded one by one.

    Unloading each library right after its instance is freed is what tools
    that manage FMUs separately do; the interpreter must survive until the
    last one is gone and be finalised at exit.  The native plant shares the
    process with the Python FMUs."""
    setup = Setup()
    paths = [(model, fmu_file(model)) for model in available_models()]
    native = FMU_DIR / "native" / "FlexibleLinkPlant.fmu"  # built by build_all with the others
    if native.is_file():
        paths.append(("NativePlant", native))
    for name, path in paths:
        f = Unzipped(path, tmp_path, name)
        setup.fmus.append(f)
        setup.records += [(f, v) for v in f.outputs()]
    setup.unload_each = True
    _compare(setup, host, tmp_path, 200)


def test_fmu_error_is_fmi2error_and_host_exits_cleanly(host, tmp_path):
    setup, _ = _plant_setup(tmp_path, l=-1.0)
    r, statuses, data = setup.run_host(host, 100, tmp_path)
    assert r.returncode == 0, _ok(r)
    assert statuses[("exit_init", "plant")] == 3, _ok(r)  # fmi2Error, not fmi2Fatal (4)
    assert statuses[("terminate", "plant")] <= 3 and ("free", "plant") in statuses, _ok(r)
    assert "parameter l = -1.0 must be > 0" in r.stderr, _ok(r)
    assert data.shape[0] == 0


def test_input_error_mid_run_is_fmi2error(host, tmp_path):
    """A bad input (a negative environment stiffness) stops the host loop with
    fmi2Error from fmi2DoStep; terminate and free still work."""
    setup, _ = _plant_setup(tmp_path, env_K_e=-1.0)  # env_K_e < 0 is refused at the first step
    r, statuses, _ = setup.run_host(host, 100, tmp_path)
    assert r.returncode == 0, _ok(r)
    assert statuses[("do_step", "plant")] == 3, _ok(r)
    assert ("free", "plant") in statuses, _ok(r)


def test_pythonfmu_exit_hook_is_replaced(host, tmp_path):
    """pythonfmu's exit-time finalizePythonInterpreter (a use-after-free, see
    components/native/pythonfmu_exit.c) binds to our no-op, in the C host."""
    setup, _ = _plant_setup(tmp_path)
    env = dict(CLEAN_ENV, LD_DEBUG="bindings")  # the dynamic linker's own report, nothing for the FMU
    r, _, _ = setup.run_host(host, 2, tmp_path, env=env)
    assert r.returncode == 0, _ok(r)
    lines = [ln for ln in r.stderr.splitlines() if "`finalizePythonInterpreter'" in ln]
    assert lines and all("libslfm-pythonfmu-exit.so" in ln.split(" to ")[1] for ln in lines), lines


@pytest.mark.skipif(not (shutil.which("valgrind") and __import__("os").environ.get("SLFM_VALGRIND")),
                    reason="set SLFM_VALGRIND=1 to run it (about 90 s under valgrind)")
def test_no_invalid_memory_access_at_exit(host, tmp_path):
    """Under valgrind, the only errors left are the dynamic linker's known
    false positives (strncmp in rpath handling): no invalid access from
    pythonfmu's exit hook or from finalising after scipy's C++ statics, with
    two FMUs unloaded one by one."""
    setup = _plant_and_second_fmu(tmp_path)
    setup.unload_each = True
    csv, script = tmp_path / "vg.csv", tmp_path / "vg.txt"
    script.write_text(setup.script(20, csv))
    r = subprocess.run(["valgrind", "--error-limit=no", str(host), str(script)], capture_output=True, text=True,
                       env=CLEAN_ENV, timeout=900, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stderr.splitlines()
    # an error report: "==pid== Invalid read of size 8", then "==pid==    at 0x...: function (...)"
    bad = [f"{ln}\n{lines[i + 1]}" for i, ln in enumerate(lines[:-1])
           if " Invalid " in ln and "strncmp" not in lines[i + 1]]
    assert not bad, "\n".join(bad)[:4000]
