"""A Python FMU on a machine that does not have the build's paths (docs/interop.md).

Each case runs in a mount namespace of its own (``unshare -m``, as root) in
which the build's virtual environment, and for some cases the base Python
installation too, are hidden under empty tmpfs mounts: the FMU sees the file
system of another machine.  "Another machine with Python elsewhere" is the
same two directories bind-mounted at new paths, with the venv's pyvenv.cfg
pointing at the moved installation.

Hosts: the C host (tests/c/host.c, the FMU's loader boots Python itself) and
fmpy (a Python host: the FMU runs in the host's interpreter).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from c_host import build_host
from conftest import fmu_file
from namespaces import BASE, SITE, VENV, moved_python, namespace, needs_namespaces
from test_foreign_host import CLEAN_ENV, TOL, Setup, Unzipped

pytestmark = needs_namespaces

N = 200
CATEGORY = re.compile(r"^\[(\S+) (\d) (\S+)\] ", re.M)


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return build_host(tmp_path_factory.mktemp("host") / "host")


@pytest.fixture(scope="module")
def moved(tmp_path_factory) -> dict:
    return moved_python(tmp_path_factory.mktemp("other"))


def _plant(tmp_path: Path) -> Setup:
    s = Setup()
    plant = Unzipped(fmu_file("FlexibleLinkPlant"), tmp_path, "plant")
    s.fmus.append(plant)
    s.pd = plant
    s.params.append((plant, "seed", 5))
    s.records += [(plant, v) for v in plant.outputs()]
    return s


def run_c_host(host: Path, setup: Setup, tmp_path: Path, **kw):
    csv, script = tmp_path / "host.csv", tmp_path / "script.txt"
    script.write_text(setup.script(N, csv))
    r = namespace([str(host), str(script)], kw.pop("env", CLEAN_ENV), cwd=tmp_path, **kw)
    statuses = {}
    for line in r.stdout.splitlines():
        _, call, name, code = line.split()
        statuses[call] = int(code)
    return r, statuses, csv


def _show(r) -> str:
    return f"exit status {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr[-4000:]}"


def _recorded(setup: Setup) -> list[str]:
    return (setup.fmus[0].dir / "resources" / "slfm_python.txt").read_text().splitlines()


def assert_refused(r, statuses, setup: Setup, *expected: str) -> str:
    """fmi2Instantiate returned NULL and logged one error naming the file, the paths and the fix."""
    assert r.returncode == 0, _show(r)  # the host itself is fine: no signal, no crash
    assert statuses == {"instantiate": 4}, _show(r)
    cats = CATEGORY.findall(r.stderr)
    assert cats == [("plant", "3", "logStatusError")], _show(r)
    msg = r.stderr
    assert "slfm_python.txt" in msg and "Fix: set SLFM_PYTHON" in msg and "requirements.txt" in msg, msg
    lib, _, *sites = _recorded(setup)
    for path in (lib, *sites):
        assert path in msg, f"{path} not named in\n{msg}"
    for text in expected:
        assert text in msg, f"{text!r} not in\n{msg}"
    return msg


def test_site_packages_missing(host, tmp_path):
    setup = _plant(tmp_path)
    r, statuses, _ = run_c_host(host, setup, tmp_path, hide=[VENV])
    assert_refused(r, statuses, setup, f"site-packages {SITE}: missing", "(SLFM_PYTHON is not set)")


def test_libpython_missing(host, tmp_path):
    setup = _plant(tmp_path)
    r, statuses, _ = run_c_host(host, setup, tmp_path, hide=[VENV, BASE])
    lib = _recorded(setup)[0]
    assert_refused(r, statuses, setup, f"libpython {lib}: missing")


def test_package_missing(host, tmp_path):
    """filterpy gone from the venv (its directory empty): refused before Python
    starts, although the plant itself would never import it."""
    setup = _plant(tmp_path)
    r, statuses, _ = run_c_host(host, setup, tmp_path, hide=[SITE / "filterpy"])
    assert_refused(r, statuses, setup, f"site-packages {SITE}: found", "package filterpy: in none")


def test_unusable_slfm_python_is_reported_too(host, tmp_path, moved):
    setup = _plant(tmp_path)
    env = dict(CLEAN_ENV, SLFM_PYTHON=str(moved["env"]))  # nothing mounted there: an empty directory
    r, statuses, _ = run_c_host(host, setup, tmp_path, hide=[VENV], env=env)
    msg = assert_refused(r, statuses, setup, f"1. SLFM_PYTHON={moved['env']}", "2. the paths in")
    assert msg.index("SLFM_PYTHON=") < msg.index("2. the paths in")


@pytest.mark.parametrize("named", ["env", "env/", "env/bin/python"])
def test_slfm_python_on_another_machine(host, tmp_path, moved, named):
    """The build's paths are gone; SLFM_PYTHON names the environment at its new
    place (or its python), whose base installation moved too.  The run matches
    fmpy in this process."""
    setup = _plant(tmp_path)
    env = dict(CLEAN_ENV, SLFM_PYTHON=str(moved["env"].parent) + "/" + named)
    r, statuses, csv = run_c_host(host, setup, tmp_path, hide=[VENV, BASE], binds=moved["binds"], env=env)
    assert r.returncode == 0 and statuses and all(v == 0 for v in statuses.values()), _show(r)
    assert not CATEGORY.findall(r.stderr), _show(r)  # nothing to say
    got = np.loadtxt(csv, delimiter=",", ndmin=2)
    want = setup.run_python(N, tmp_path)
    assert got.shape == want.shape
    err = float(np.max(np.abs(got - want)))
    print(f"relocated C host vs fmpy, {N} steps: max |diff| {err:.3g}")
    assert err <= TOL


def test_bad_slfm_python_falls_back_with_a_warning(host, tmp_path):
    setup = _plant(tmp_path)
    env = dict(CLEAN_ENV, SLFM_PYTHON=str(tmp_path / "nowhere"))
    r, statuses, _ = run_c_host(host, setup, tmp_path, env=env)
    assert r.returncode == 0 and all(v == 0 for v in statuses.values()), _show(r)
    assert CATEGORY.findall(r.stderr) == [("plant", "1", "logStatusWarning")], _show(r)
    assert f"SLFM_PYTHON={tmp_path / 'nowhere'} is not a usable" in r.stderr


def test_python_messages_get_a_category(host, tmp_path):
    """pythonfmu logs its own errors (here: the slave module imports a package
    that requirements.txt does not list) with a NULL category; the host must
    see a real one, and the name of the missing module."""
    setup = _plant(tmp_path)
    res = setup.fmus[0].dir / "resources"
    slave = res / ((res / "slavemodule.txt").read_text().strip() + ".py")
    slave.write_text(slave.read_text() + "import slfm_unlisted_package  # noqa: F401\n")
    r, statuses, _ = run_c_host(host, setup, tmp_path)
    assert r.returncode == 0 and statuses == {"instantiate": 4}, _show(r)
    assert "<NULL>" not in r.stderr, _show(r)
    cats = CATEGORY.findall(r.stderr)
    # pythonfmu reports it as fmi2Fatal (4); the category follows the status
    assert cats and all(c in (("plant", "3", "logStatusError"), ("plant", "4", "logStatusFatal"))
                        for c in cats), _show(r)
    assert "slfm_unlisted_package" in r.stderr, _show(r)


# -- fmpy, from the moved venv: the FMU runs in the host's own interpreter ------------

FMPY_SCRIPT = """
import json, sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
d, n = sys.argv[1], int(sys.argv[2])
md = read_model_description(d + "/modelDescription.xml")
log = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: log.append(
    [name and name.decode(), status, cat and cat.decode(), msg and msg.decode()]))
cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmu")
try:
    s.instantiate(callbacks=cb, loggingOn=False)
except Exception as e:
    print(json.dumps({"error": str(e), "log": log}))
    sys.exit(3)
outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
for k in range(n):
    s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
print(json.dumps({"outputs": s.getReal(outs), "log": log, "prefix": sys.prefix}))
s.terminate()
s.freeInstance()
"""


def run_fmpy(fmu: Unzipped, moved, tmp_path: Path, hide=()):
    script = tmp_path / "fmpy_run.py"
    script.write_text(FMPY_SCRIPT)
    python = moved["env"] / "bin" / "python"
    r = namespace([str(python), str(script), str(fmu.dir), str(N)], CLEAN_ENV, hide=[VENV, *hide],
                  binds=[(VENV, moved["env"])], cwd=tmp_path)
    assert r.returncode in (0, 3), _show(r)  # an answer, not a signal
    return r, json.loads(r.stdout.splitlines()[-1])


def test_fmpy_from_a_moved_venv(tmp_path, moved):
    obs = Unzipped(fmu_file("ForceObserver"), tmp_path, "observer")
    r, out = run_fmpy(obs, moved, tmp_path)
    assert r.returncode == 0 and out["prefix"] == str(moved["env"]), _show(r)
    here = Setup()
    here.fmus.append(obs)
    here.records += [(obs, v) for v in obs.outputs()]
    want = here.run_python(N, tmp_path)[-1, 1:]
    assert np.max(np.abs(np.array(out["outputs"]) - want)) <= TOL


def test_fmpy_package_missing(tmp_path, moved):
    """The observer imports filterpy; without it, fmi2Instantiate fails with a
    message that says so, under a real category."""
    obs = Unzipped(fmu_file("ForceObserver"), tmp_path, "observer")
    site = moved["env"] / SITE.relative_to(VENV)
    r, out = run_fmpy(obs, moved, tmp_path, hide=[site / "filterpy"])
    assert r.returncode == 3 and "error" in out, _show(r)
    assert out["log"] and all(cat and name for name, _, cat, msg in out["log"]), out
    assert any("filterpy" in (msg or "") for _, _, _, msg in out["log"]), out

