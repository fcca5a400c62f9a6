"""slfm export-fmu: a group of components as one FMI 2.0 co-simulation FMU.

Our container (the default, components/native/container) steps the members
in the scenario's order with the master's semantics, so the container plus
the rest is the five-FMU run with the group moved to its first member's
place: bit for bit the same as the five-FMU run in that order.

fmpy's container (``--container fmpy``) delays every inside connection by one
step (it copies them after each step) and copies nothing at initialisation:
under Jacobi ordering it reproduces the five-FMU run bit for bit when no
inside connection carries, at t0, a value other than its destination's start
value; the controller group differs from the first step on (docs/interop.md).
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import FMU_DIR, ROOT, fmu_file
from fmpy.validation import validate_fmu

from orchestrator.api import load_scenario, run_scenario
from orchestrator.export_fmu import export_fmu, plan, timing_changes
from orchestrator.interface import wire
from orchestrator.scenario import ScenarioError

MODELS = {"plant": "FlexibleLinkPlant", "traj": "Trajectory", "imp": "Impedance", "ttarc": "TTARC",
          "obs": "ForceObserver"}
STOP = 8.0  # the first wall contact (5.5 s to 7.4 s) included


def _scenario(ordering="gauss-seidel", order=None, param=None):
    fmu_file("FlexibleLinkPlant")
    sc = load_scenario(ROOT / "scenarios" / "paper_soft.toml",
                       {"fmu": {c: str(FMU_DIR / "native" / f"{m}.fmu") for c, m in MODELS.items()},
                        "param": param or {}})
    sc.experiment.stop, sc.experiment.n_steps = STOP, round(STOP / sc.experiment.step)
    sc.experiment.ordering = ordering
    if order is not None:
        sc.experiment.order = order
    return sc


def _columns(full, exported, members):
    """(name, five-FMU column, container-run column) for every recorded variable."""
    out = []
    for name in full.data.dtype.names:
        other = f"controller.{name}" if name.split(".")[0] in members else name
        out.append((name, full.data[name], exported.data[other]))
    return out


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """Under Jacobi ordering, in an order whose initialisation matches the container's (no member
    initialised after one it reads inside): the five-FMU run and the container runs."""
    sc = _scenario("jacobi", ["plant", "ttarc", "imp", "traj", "obs"])
    full = run_scenario(sc)
    out = {"full": full}
    for label, members in (("three", ["traj", "imp", "ttarc"]), ("four", ["traj", "imp", "ttarc", "obs"])):
        d = tmp_path_factory.mktemp(label)
        fmu, scenario, p = export_fmu(sc, members, d / "Controller.fmu", container="fmpy")
        out[label] = (run_scenario(scenario), fmu, p, members)
    return out


def test_fmpy_container_of_traj_imp_ttarc_reproduces_the_five_fmu_run_bit_for_bit(runs):
    r, fmu, p, members = runs["three"]
    assert runs["full"].status == r.status == "ok"
    assert validate_fmu(str(fmu)) == []
    for name, a, b in _columns(runs["full"], r, members):
        assert np.array_equal(a, b), name
    assert np.any(r.data["plant.f_e"] != 0)


def test_fmpy_container_of_the_controller_differs_from_the_first_step_and_says_why(runs):
    r, fmu, p, members = runs["four"]
    full = runs["full"]
    assert r.status == "ok" and validate_fmu(str(fmu)) == []
    first = min(int(np.argmax(a != b)) for name, a, b in _columns(full, r, members) if not np.array_equal(a, b))
    assert first == 1  # identical at t0, apart from the first step on
    # the first step: inside, ttarc read its inputs' start values (0), not obs's outputs at t0
    assert r.data["controller.ttarc.e_r"][1] == 0.0 != full.data["ttarc.e_r"][1]
    assert full.data["obs.y_hat"][0] != 0.0
    print(f"\ncontroller container vs five FMUs (Jacobi, to {STOP} s): max |theta| difference "
          f"{np.abs(r.data['plant.theta'] - full.data['plant.theta']).max():.3g} rad")


def test_the_containers_interface_keeps_names_and_units(runs):
    r, fmu, p, members = runs["four"]
    assert p.inputs == [("obs", "u"), ("obs", "theta_meas"), ("obs", "alpha_meas")]
    assert ("ttarc", "u") in p.outputs and ("obs", "f_e_hat") in p.outputs
    info = subprocess.run([sys.executable, "-m", "orchestrator.cli", "info", str(fmu)], capture_output=True,
                          text=True, cwd=ROOT)
    assert info.returncode == 0, info.stderr
    rows = {line.split()[0]: line.split() for line in info.stdout.splitlines()[3:]}
    assert rows["obs.theta_meas"][1:4] == ["input", "Real", "rad"]
    assert rows["ttarc.u"][1:4] == ["output", "Real", "V"]
    assert rows["ttarc.Gamma"][1:5] == ["parameter", "Real", "1", "0.5"]  # the scenario's value


def test_timing_changes_under_the_papers_order():
    sc = _scenario()
    w = wire(sc)
    p = plan(sc, w, ["traj", "imp", "ttarc", "obs"])
    # ours: the group steps at ttarc's place, before the plant, so obs reads the plant one step late
    assert timing_changes(w, p, "slfm") == [
        f"plant.{v} -> obs.{u}: immediate in the scenario, one step late with the container"
        for v, u in (("u_applied", "u"), ("theta_meas", "theta_meas"), ("alpha_meas", "alpha_meas"))]
    lines = timing_changes(w, p, "fmpy")
    assert "traj.y_d -> imp.y_d: immediate in the scenario, one step late inside the container" in lines
    assert len(lines) == 7


def test_export_fmu_cli(tmp_path):
    cmd = [sys.executable, "-m", "orchestrator.cli", "export-fmu", str(ROOT / "scenarios" / "paper_soft.toml"),
           "--native", "--components", "traj,imp,ttarc,obs", "-o", str(tmp_path / "Controller.fmu")]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "3 inputs" in r.stdout and "timing: 3 connections change their delay" in r.stdout
    assert (tmp_path / "Controller.toml").is_file()
    bad = subprocess.run(cmd[:-4] + ["--components", "traj,nosuch", "-o", str(tmp_path / "x.fmu")],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "no component 'nosuch'" in bad.stderr and "Traceback" not in bad.stderr
    name = subprocess.run(cmd[:-1] + [str(tmp_path / "my-controller.fmu")], capture_output=True, text=True, cwd=ROOT)
    assert name.returncode == 2 and "becomes the model identifier" in name.stderr


def test_a_group_of_everything_is_refused():
    sc = _scenario()
    with pytest.raises(ScenarioError, match="leaves nothing outside"):
        export_fmu(sc, list(MODELS), ROOT / "build" / "never.fmu")


def test_the_container_runs_in_fmi_sim_and_in_the_c_host(slfm_runs, tmp_path):
    import shutil
    import zipfile
    from pathlib import Path

    import fmpy
    from fmpy import read_model_description

    fmu = slfm_runs["fmu"]
    exe = shutil.which("fmi-sim") or str(Path.home() / ".cargo" / "bin" / "fmi-sim")
    if Path(exe).is_file():
        out = tmp_path / "fmi_sim.csv"
        sim = subprocess.run([exe, "--model", str(fmu), "-o", str(out), "co-simulation", "-f", "0.5", "--step",
                              "0.001", "-n", "0"], capture_output=True, text=True, timeout=120)
        assert sim.returncode == 0, sim.stderr[-500:]
        assert out.read_text().splitlines()[0].startswith("time,ttarc.u,")
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for tests/c/host.c")
    host = tmp_path / "host"
    subprocess.run([cc, "-O2", "-ffp-contract=off", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    str(ROOT / "tests" / "c" / "host.c"), "-o", str(host), "-ldl"], check=True)
    plant = FMU_DIR / "native" / "FlexibleLinkPlant.fmu"
    dirs = {}
    for name, path in (("ctrl", fmu), ("plant", plant)):
        dirs[name] = tmp_path / name
        with zipfile.ZipFile(path) as zf:
            zf.extractall(dirs[name])
    c, pl = read_model_description(str(fmu)), read_model_description(str(plant))
    cv = {v.name: v.valueReference for v in c.modelVariables}
    pv = {v.name: v.valueReference for v in pl.modelVariables}
    script = [f"fmu ctrl {dirs['ctrl']} {c.coSimulation.modelIdentifier} {c.guid}",
              f"fmu plant {dirs['plant']} FlexibleLinkPlant {pl.guid}", f"int plant {pv['n_modes']} 3",
              f"link ctrl {cv['ttarc.u']} plant {pv['u']}", f"link plant {pv['u_applied']} ctrl {cv['obs.u']}",
              f"link plant {pv['theta_meas']} ctrl {cv['obs.theta_meas']}",
              f"link plant {pv['alpha_meas']} ctrl {cv['obs.alpha_meas']}",
              f"record plant {pv['theta']}", f"run 0.001 3000 {tmp_path / 'host.csv'}"]
    (tmp_path / "script").write_text("\n".join(script) + "\n")
    run = subprocess.run([str(host), str(tmp_path / "script")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert all(line.endswith(" 0") for line in run.stdout.splitlines() if line.startswith("status")), run.stdout
    t, theta = np.loadtxt(tmp_path / "host.csv", delimiter=",", unpack=True)
    assert t[-1] == pytest.approx(3.0)
    # the arm went to the first set point, -40 deg at 1 s to 3 s (no wall before 5.5 s)
    assert abs(theta[-1] - np.deg2rad(-40.0)) < 0.02


@pytest.fixture(scope="session")
def slfm_runs(tmp_path_factory):
    """Our container of the controller group, under paper_soft's order (to 8 s), and the
    five-FMU runs it must equal: the scenario's order with the group at ttarc's place."""
    sc = _scenario()
    d = tmp_path_factory.mktemp("slfm")
    members = ["traj", "imp", "ttarc", "obs"]
    fmu, scenario, p = export_fmu(sc, members, d / "Controller.fmu")
    moved = _scenario(order=["ttarc", "obs", "traj", "imp", "plant"])
    return {"fmu": fmu, "plan": p, "members": members, "container": run_scenario(scenario),
            "moved": run_scenario(moved), "paper": run_scenario(sc)}


def test_our_container_is_the_five_fmu_run_with_the_group_in_one_place(slfm_runs):
    r, moved, paper = slfm_runs["container"], slfm_runs["moved"], slfm_runs["paper"]
    assert r.status == moved.status == paper.status == "ok"
    assert validate_fmu(str(slfm_runs["fmu"])) == []
    for name, a, b in _columns(moved, r, slfm_runs["members"]):
        assert np.array_equal(a, b), name
    # and what that move does to paper_soft: obs reads the plant one step later (timing_changes)
    d = np.abs(r.data["plant.theta"] - paper.data["plant.theta"])
    assert 0 < d.max() < 1e-2
    print(f"\nour container under paper_soft's order vs the five FMUs: max |theta| difference {d.max():.3g} rad")


def test_our_container_reproduces_a_gauss_seidel_run_whose_group_is_contiguous(tmp_path):
    # parameters away from the blocks' defaults: the container must carry the scenario's values
    sc = _scenario(order=["plant", "obs", "traj", "imp", "ttarc"], param={"imp.K_d": 7.0, "ttarc.Gamma": 0.3})
    members = ["traj", "imp", "ttarc", "obs"]
    fmu, scenario, p = export_fmu(sc, members, tmp_path / "Controller.fmu")
    assert timing_changes(wire(sc), p) == []
    full, r = run_scenario(sc), run_scenario(scenario)
    assert full.status == r.status == "ok"
    for name, a, b in _columns(full, r, members):
        assert np.array_equal(a, b), name
    assert np.any(r.data["plant.f_e"] != 0)


def test_a_members_refusal_reaches_the_master_with_its_reason(tmp_path):
    sc = _scenario(param={"ttarc.Gamma": -1.0})
    _, scenario, _ = export_fmu(sc, ["traj", "imp", "ttarc", "obs"], tmp_path / "Controller.fmu")
    r = run_scenario(scenario)
    assert r.status == "failed"
    assert r.error.startswith("FMU controller: fmi2ExitInitializationMode returned fmi2Error: TTARC 'controller' "
                              "at fmi2ExitInitializationMode: parameter Gamma = -1.0 is outside [0, Gamma*)")
