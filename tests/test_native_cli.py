"""--native: every component whose FMU has a native twin (fmus/native/<Model>.fmu)
uses it, in slfm run, check, export-ssp, sweep and study; --fmu still wins."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, fmu_file
from native_support import NATIVE_DIR, native_models

from orchestrator.native import native_fmus, native_twin, with_native
from orchestrator.scenario_file import load_scenario

SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="module", autouse=True)
def built():
    fmu_file("FlexibleLinkPlant")  # every FMU, native ones too


def slfm(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], cwd=cwd, capture_output=True,
                          text=True, check=False)


def test_twins_of_the_paper_scenario():
    sc = load_scenario(SCENARIOS / "paper_soft.toml")
    twins = native_fmus(sc)
    models = {"traj": "Trajectory", "imp": "Impedance", "ttarc": "TTARC", "plant": "FlexibleLinkPlant",
              "obs": "ForceObserver"}
    expected = {c: str((NATIVE_DIR / f"{m}.fmu").resolve()) for c, m in models.items() if m in native_models()}
    assert twins == expected and "plant" in twins and "imp" in twins
    assert native_twin(NATIVE_DIR / "Impedance.fmu") is None  # a native FMU has no twin of its own
    mixed = with_native({"fmu": {"plant": "fmus/FlexibleLinkPlant.fmu"}}, sc)
    assert mixed.fmu["plant"] == "fmus/FlexibleLinkPlant.fmu" and mixed.fmu["imp"] == expected["imp"]
    assert "plant" not in native_fmus(sc, keep=["plant"])


def test_native_is_a_typed_override_resolved_in_the_core():
    from orchestrator.api import Overrides, ScenarioError, check_scenario

    w = check_scenario(SCENARIOS / "paper_soft.toml", Overrides(native=True, fmu={"imp": str(ROOT / "fmus" / "Impedance.fmu")}))
    assert w.comps["plant"].info.path == (NATIVE_DIR / "FlexibleLinkPlant.fmu").resolve()
    assert w.comps["imp"].info.path == (ROOT / "fmus" / "Impedance.fmu").resolve()   # --fmu still wins
    ov = w.scenario.overrides   # what the metadata and a sweep's fingerprint show: the twins as fmu entries
    assert not ov.native and ov.fmu["plant"] == str((NATIVE_DIR / "FlexibleLinkPlant.fmu").resolve())
    with pytest.raises(ScenarioError, match="overrides.native = 'yes': must be true or false"):
        check_scenario(SCENARIOS / "plant_pulse.toml", {"native": "yes"})


def test_run_native_and_mixed(tmp_path):
    r = slfm("run", "scenarios/plant_pulse.toml", "--native", "--quiet", "--out", str(tmp_path / "n"))
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "n" / "plant_pulse.json").read_text())
    assert Path(meta["components"]["plant"]["fmu"]) == (NATIVE_DIR / "FlexibleLinkPlant.fmu").resolve()
    r = slfm("run", "scenarios/plant_pulse.toml", "--native", "--fmu", "plant=fmus/FlexibleLinkPlant.fmu",
             "--quiet", "--out", str(tmp_path / "m"))
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "m" / "plant_pulse.json").read_text())
    assert Path(meta["components"]["plant"]["fmu"]) == (ROOT / "fmus" / "FlexibleLinkPlant.fmu").resolve()


def test_check_and_sweep_take_native():
    r = slfm("check", "scenarios/paper_soft.toml", "--native")
    assert r.returncode == 0 and "ok: 5 components" in r.stdout, r.stderr
    r = slfm("sweep", "scenarios/sweeps/gamma_pfd.toml", "--native", "--reproduce", "0")
    assert r.returncode == 0, r.stderr
    assert f"--fmu imp={(NATIVE_DIR / 'Impedance.fmu').resolve()}" in r.stdout
    r = slfm("sweep", "scenarios/sweeps/gamma_pfd.toml", "--reproduce", "0")
    assert "native" not in r.stdout


@pytest.mark.parametrize("command", ["run", "check", "export-ssp", "sweep", "study", None])
def test_native_is_documented_in_help(command):
    r = slfm(*([command] if command else []), "--help")
    assert r.returncode == 0 and "--native" in r.stdout and "fmus/native" in r.stdout
