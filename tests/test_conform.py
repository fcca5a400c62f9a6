"""The conformance kit (docs/conformance.md): our own FMUs pass their contracts,
a vendor-style plant with other names and units passes through its map, each
deliberately broken variant fails naming the broken property, and bad input
exits 2 with one line."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import FMU_DIR, fmu_file

from components.fmi.build import CATALOG
from orchestrator.cli import main
from orchestrator.conform import KINDS, conform, detect_kind
from orchestrator.conform.contract import FAIL, NOT_CHECKED, PASS

ROOT = Path(__file__).resolve().parents[1]
VENDOR = ROOT / "tests" / "conform_vendor"
VENDOR_MAP = VENDOR / "vendor_map.toml"
# the vendor plant has no payload and no Coulomb friction: its data sheet says so
VENDOR_SHEET = {"m_p": "0", "A_f": "0"}


@pytest.fixture(scope="session")
def vendor_fmus(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("vendor_fmus")
    subprocess.run([sys.executable, str(VENDOR / "build.py"), str(dest)], check=True, cwd=VENDOR)
    return {p.stem.removeprefix("VendorPlant_"): p for p in dest.glob("VendorPlant_*.fmu")}


# -- our own FMUs, Python and native --------------------------------------------------
# whatever fmus/ and fmus/native/ hold (native twins of more blocks come), and at least what the build makes
OWN = sorted({f"{m}.fmu" for m in CATALOG} | {"native/FlexibleLinkPlant.fmu"}
             | {p.relative_to(FMU_DIR).as_posix() for p in [*FMU_DIR.glob("*.fmu"), *FMU_DIR.glob("native/*.fmu")]})


@pytest.mark.parametrize("name", OWN)
def test_our_fmu_passes_its_contract(slfm_conform, name):
    fmu_file("FlexibleLinkPlant")  # builds fmus/ (and fmus/native/) if stale
    path = FMU_DIR / name
    kind = detect_kind(path)
    assert kind in KINDS, f"{name}: fits no contract"
    report = slfm_conform(kind, path)
    assert report.passed and not report.not_checked, report.lines()


# -- the vendor plant through its map -------------------------------------------------
def test_vendor_plant_passes_through_its_map(slfm_conform, vendor_fmus):
    report = slfm_conform("plant", vendor_fmus["good"], map_file=VENDOR_MAP, params=VENDOR_SHEET)
    assert {o.prop for o in report.passed} >= {"voltage_sign", "force_sign", "static_force", "static_position",
                                               "frequency", "time_grid"}
    energy = report.outcome("energy")
    assert energy.status == NOT_CHECKED and "no output energy" in energy.why
    # the oracle read the vendor's own parameters through the map: link_len 381 mm -> l
    assert "0.33727 N" in report.outcome("static_force").why


@pytest.mark.parametrize("variant, broken", [
    ("force_sign", "force_sign"),
    ("voltage_sign", "voltage_sign"),
    ("delay", "time_grid"),
    ("unit_factor", "static_force"),
])
def test_broken_vendor_variant_fails_naming_the_property(vendor_fmus, variant, broken):
    report = conform("plant", vendor_fmus[variant], map_file=VENDOR_MAP, params=VENDOR_SHEET)
    assert not report.ok
    assert report.outcome(broken).status == FAIL
    assert f"FAIL        plant.{broken}:" in "\n".join(report.lines())
    # what the defect leaves intact still holds
    intact = {"force_sign": "voltage_sign", "voltage_sign": "tip_angle", "delay": "static_force",
              "unit_factor": "force_sign"}[variant]
    assert report.outcome(intact).status == PASS


def test_cli_fails_with_status_1_and_writes_the_report(vendor_fmus, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc = main(["conform", "plant", str(vendor_fmus["unit_factor"]), "--map", str(VENDOR_MAP),
               "--param", "m_p=0", "--param", "A_f=0 N.m"])
    out = capsys.readouterr().out.splitlines()
    assert rc == 1
    assert any(line.startswith("FAIL        plant.static_force: ") and "limit |.| <= 1 %" in line for line in out)
    assert sum(line.startswith(("PASS", "FAIL", "NOT CHECKED")) for line in out) == len(out) - 1
    folder = tmp_path / "results" / "conform" / "VendorPlant_unit_factor-plant"
    md = (folder / "report.md").read_text()
    assert "| FAIL | `static_force` |" in md and "![runs](conform.png)" in md
    assert (folder / "conform.png").stat().st_size > 10_000
    assert (folder / "scenarios" / "wall.toml").is_file()


def test_a_property_without_its_parameter_is_not_checked(vendor_fmus):
    """Without the data sheet's A_f = 0, Coulomb friction cannot be switched off."""
    report = conform("plant", vendor_fmus["good"], map_file=VENDOR_MAP, params={"m_p": 0})
    for prop in ("static_force", "frequency", "energy"):
        o = report.outcome(prop)
        assert o.status == NOT_CHECKED and "A_f" in o.why, o
    assert report.ok and report.outcome("force_sign").status == PASS


# -- bad input: exit 2, one line ------------------------------------------------------
def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("slfm: error: "), err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("case, problem", [
    ("wrong_kind", "not a plant FMU: no Real input u"),
    ("no_map", "not a plant FMU"),
    ("bad_name", "has no variable 'hub_dg'; did you mean 'hub_deg'"),
    ("bad_unit", "declares hub_deg in 'deg', not 'rad'"),
    ("rename_only", "theta is in 'deg', the contract's unit is 'rad'"),
    ("unknown_param", "declares no parameter wobble"),
    ("missing_map", "map file not found"),
    ("not_an_fmu", "not a readable FMU"),
    ("sheet_unit", "m_p is in 'kg', not 'rad'"),
    ("no_equals", "expected NAME=VALUE"),
])
def test_bad_input_exits_2_with_one_line(vendor_fmus, tmp_path, capsys, case, problem):
    vendor, mapfile = str(vendor_fmus["good"]), tmp_path / "map.toml"
    text = VENDOR_MAP.read_text()
    edits = {"bad_name": ('name = "hub_deg"', 'name = "hub_dg"'), "bad_unit": ('"hub_deg", unit = "deg"',
                                                                              '"hub_deg", unit = "rad"'),
             "rename_only": ('theta = { name = "hub_deg", unit = "deg" }', 'theta = "hub_deg"')}
    if case in edits:
        text = text.replace(*edits[case])
    mapfile.write_text(text)
    args = {"wrong_kind": [str(FMU_DIR / "Trajectory.fmu")], "no_map": [vendor],
            "unknown_param": [vendor, "--map", str(mapfile), "--param", "wobble=1"],
            "missing_map": [vendor, "--map", str(tmp_path / "nothing.toml")],
            "not_an_fmu": [str(mapfile)],
            "sheet_unit": [vendor, "--map", str(mapfile), "--param", "m_p=5 deg"],
            "no_equals": [vendor, "--map", str(mapfile), "--param", "m_p"]}.get(case, [vendor, "--map", str(mapfile)])
    assert main(["conform", "plant", *args, "--out", str(tmp_path / "out")]) == 2
    assert problem in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


def test_unknown_kind_is_refused_by_the_parser(capsys):
    with pytest.raises(SystemExit) as ei:
        main(["conform", "gripper", str(FMU_DIR / "Trajectory.fmu")])
    assert ei.value.code == 2


def test_plugin_failure_names_each_failed_property(vendor_fmus):
    from orchestrator.conform.pytest_plugin import assert_conforms

    report = conform("plant", vendor_fmus["force_sign"], map_file=VENDOR_MAP, params=VENDOR_SHEET)
    with pytest.raises(pytest.fail.Exception) as ei:
        assert_conforms(report)
    assert "plant.force_sign: " in str(ei.value) and "measured" in str(ei.value)


# -- the other contracts can fail: our own blocks with a defect put in by a map -------
@pytest.mark.parametrize("kind, model, map_text, broken", [
    ("impedance", "Impedance", 'f_e = { name = "f_e", factor = -1.0 }', "steady_offset"),
    ("observer", "ForceObserver", 'f_e_hat = { name = "f_e_hat", factor = 1.2 }', "force_accuracy"),
    ("trajectory", "Trajectory", 'dy_d = { name = "dy_d", factor = 57.29577951308232 }', "derivatives"),
])
def test_a_defect_behind_a_map_fails_its_property(tmp_path, kind, model, map_text, broken):
    mapfile = tmp_path / "defect.toml"
    mapfile.write_text(map_text + "\n")
    report = conform(kind, FMU_DIR / f"{model}.fmu", map_file=mapfile)
    assert report.outcome(broken).status == FAIL, report.lines()


def test_ttarc_with_its_sign_flipped_is_unstable_on_our_plant(tmp_path):
    mapfile = tmp_path / "flip.toml"
    mapfile.write_text('u = { name = "u", factor = -1.0 }\n')
    report = conform("ttarc", FMU_DIR / "TTARC.fmu", map_file=mapfile)
    assert {"u_sign_up", "u_sign_down", "closed_loop_stable", "tracking"} <= {o.prop for o in report.failed}
    assert report.outcome("gamma_negative_refused").status == PASS


def test_best_lag_finds_a_one_step_delay():
    from orchestrator.conform.observer import best_lag

    t = np.arange(2000) * 1e-3
    x = np.sin(7 * t) + 0.3 * np.sin(31 * t)
    assert best_lag(x, x) == 0
    assert best_lag(np.concatenate([[0.0], x[:-1]]), x) == 1
    assert best_lag(x[2:], x[:-2]) == -2
