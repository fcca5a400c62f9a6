"""End to end with the plant FMU: scenarios/plant_pulse.toml through the CLI."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.results import read_csv

pytest_plugins = ("orch_support",)  # the test_fmus fixture

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "plant_pulse.toml"


@pytest.fixture(scope="module")
def pulse_run(plant_fmu, tmp_path_factory):
    out = tmp_path_factory.mktemp("pulse")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(SCENARIO), "--out", str(out), "--quiet"],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=300, check=False)
    return r, out


def test_plant_pulse_runs_end_to_end(pulse_run):
    r, out = pulse_run
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""          # --quiet
    data = read_csv(out / "plant_pulse.csv")
    assert len(data) == 2001
    assert np.array_equal(data["time"], np.arange(2001) * 1e-3)
    names = data.dtype.names
    assert names[0] == "time" and "plant.theta" in names and "plant.alpha_meas" in names
    u = data["plant.u"]
    t = data["time"]
    assert np.all(u[(t >= 0.1 - 1e-12) & (t < 0.3 - 1e-12)] == 2.0) and np.all(u[(t < 0.1 - 1e-12) | (t >= 0.3 - 1e-12)] == 0.0)
    theta = data["plant.theta"]
    assert np.all(theta[t <= 0.1] == 0.0) and theta[-1] > 0.1      # a positive pulse turns the hub forward
    meta = json.loads((out / "plant_pulse.json").read_text())
    assert meta["status"] == "ok" and meta["error"] is None
    assert meta["components"]["plant"]["parameters"]["seed"] == 1     # [experiment] seed
    assert meta["components"]["plant"]["parameters"]["n_modes"] == 3
    assert meta["versions"]["fmpy"] and meta["versions"]["numpy"]
    assert meta["scenario"]["content"] == SCENARIO.read_text()
    assert meta["wall_time_s"] > 0


def test_check_and_info(plant_fmu, capsys):
    assert main(["check", str(SCENARIO)]) == 0
    assert "ok: 1 components, 2000 steps" in capsys.readouterr().out
    assert main(["info", str(plant_fmu)]) == 0
    out = capsys.readouterr().out
    assert "env_y_e" in out and "input" in out and "rad" in out and "environment rest position" in out


def test_swapping_in_a_block_without_the_interface(plant_fmu, test_fmus, capsys):
    rc = main(["check", str(SCENARIO), "--fmu", f"plant={test_fmus['Gain']}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert "components.plant.parameters.n_modes" in err and "component plant (Gain.fmu) has no variable 'n_modes'" in err


def test_param_override_changes_the_run(plant_fmu, tmp_path):
    from orchestrator.api import run_scenario

    base = run_scenario(SCENARIO)
    damped = run_scenario(SCENARIO, param={"plant.b_v": 0.05, "plant.alpha_noise": 0.0}, out_dir=tmp_path)
    assert base.status == damped.status == "ok"
    assert damped.data["plant.theta"][-1] < base.data["plant.theta"][-1]
    assert np.all(damped.data["plant.alpha_meas"][1:] == damped.data["plant.alpha"][1:])  # noise off
    assert damped.meta["components"]["plant"]["parameters"]["b_v"] == 0.05


NATIVE = ROOT / "fmus" / "native" / "FlexibleLinkPlant.fmu"


def test_swap_in_the_native_plant(plant_fmu):
    from orchestrator.api import run_scenario

    if not NATIVE.is_file():  # checked after plant_fmu has built whatever the builder builds
        pytest.skip("no native plant FMU built")
    py = run_scenario(SCENARIO)
    c = run_scenario(SCENARIO, fmu={"plant": NATIVE})
    assert c.status == "ok", c.error
    assert c.columns == py.columns
    np.testing.assert_allclose(c.data["plant.theta"], py.data["plant.theta"], atol=1e-9)


def test_a_parameter_the_fmu_refuses_fails_in_initialisation(plant_fmu, tmp_path, capsys):
    rc = main(["run", str(SCENARIO), "--param", "plant.l=-1", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "\n" not in err
    assert "FMU plant: fmi2ExitInitializationMode returned fmi2Error" in err and "l = -1.0" in err, err
    meta = json.loads((tmp_path / "plant_pulse.json").read_text())
    assert meta["status"] == "failed" and meta["rows"] == 0
    assert (tmp_path / "plant_pulse.csv").read_text().startswith("time,plant.theta,")
