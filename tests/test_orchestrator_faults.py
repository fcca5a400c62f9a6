"""Runs that an FMU stops: exit status 1, a message naming the FMU, the
variable or call and the time; results up to the failure written; every FMU
terminated and freed."""
from __future__ import annotations

import json

import numpy as np
import pytest
from orch_helpers import FAULT, write_scenario

pytest_plugins = ("orch_support",)  # the test_fmus fixture

from orchestrator import slave as slave_mod
from orchestrator.api import run_scenario
from orchestrator.cli import main
from orchestrator.results import read_csv


@pytest.fixture
def closes(monkeypatch):
    """The names of the slaves closed (terminated and freed) during the test."""
    closed = []
    orig = slave_mod.Slave.close

    def close(self):
        closed.append((self.name, self.state))
        orig(self)

    monkeypatch.setattr(slave_mod.Slave, "close", close)
    return closed


def test_fmu_error_stops_the_run(tmp_path, test_fmus, capsys, closes):
    sc = write_scenario(tmp_path, test_fmus, FAULT.format(ordering="gauss-seidel", mode=1))
    out = tmp_path / "out"
    rc = main(["run", str(sc), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    msg = err[0]
    for piece in ("FMU f (FaultInjector.fmu)", "fmi2DoStep returned fmi2Error", "from t = 0.004 s to 0.005 s",
                  "injected fault"):
        assert piece in msg, msg
    data = read_csv(out / "scenario.csv")
    assert list(data["time"]) == [k * 1e-3 for k in range(5)]         # t_0 .. t_4: up to the failure
    np.testing.assert_allclose(data["g.y"], np.arange(5) * 1e-3, atol=1e-15)
    meta = json.loads((out / "scenario.json").read_text())
    assert meta["status"] == "failed" and "injected fault" in meta["error"]
    assert meta["experiment"]["steps_done"] == 4
    assert sorted(n for n, _ in closes) == ["f", "g", "integ"]


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_nan_output_is_named_as_the_cause(tmp_path, test_fmus, ordering, closes):
    r = run_scenario(write_scenario(tmp_path, test_fmus, FAULT.format(ordering=ordering, mode=2)),
                     out_dir=tmp_path / "o")
    assert r.status == "failed"
    # in Gauss-Seidel the Gain then refuses the NaN input; the NaN is still the reported cause
    assert r.error.startswith("FMU f (FaultInjector.fmu): output y = nan at t = 0.005 s"), r.error
    assert r.data["time"][-1] <= 0.005
    assert np.all(np.isfinite(r.data["f.y"][:-1]))
    assert len(closes) == 3
    assert (tmp_path / "o" / "scenario.csv").is_file()


def test_infinite_output(tmp_path, test_fmus):
    r = run_scenario(write_scenario(tmp_path, test_fmus, FAULT.format(ordering="jacobi", mode=3)))
    assert r.status == "failed" and "output y = inf at t = 0.005 s" in r.error
    # the failing communication point is recorded, with the value that stopped the run
    assert r.data["time"][-1] == 0.005 and r.data["f.y"][-1] == np.inf


def test_failure_in_initialisation(tmp_path, test_fmus, closes):
    # FaultInjector with t_fail = 0 and mode 1 fails in its first step; a bad
    # parameter makes the plant-like failure at exit-init: use a negative mode? Blocks accept
    # any mode, so exercise the first step instead.
    text = FAULT.format(ordering="gauss-seidel", mode=1).replace("t_fail = 0.005", "t_fail = 0.0")
    r = run_scenario(write_scenario(tmp_path, test_fmus, text))
    assert r.status == "failed" and "from t = 0.0 s to 0.001 s" in r.error
    assert list(r.data["time"]) == [0.0]
    assert len(closes) == 3


def test_a_later_run_in_the_same_process_is_clean(tmp_path, test_fmus):
    bad = run_scenario(write_scenario(tmp_path, test_fmus, FAULT.format(ordering="jacobi", mode=1)))
    good = run_scenario(write_scenario(tmp_path, test_fmus, FAULT.format(ordering="jacobi", mode=0), name="b.toml"))
    assert bad.status == "failed" and good.status == "ok"
    assert len(good.data) == 11


def test_ctrl_c_writes_what_was_recorded(tmp_path, test_fmus, closes):
    from orchestrator.run_observers import Observer

    class Interrupt(Observer):
        def advanced(self, k, t):
            raise KeyboardInterrupt

    text = FAULT.format(ordering="jacobi", mode=0).replace("stop = 0.01", "stop = 3.0")
    with pytest.raises(KeyboardInterrupt):
        run_scenario(write_scenario(tmp_path, test_fmus, text), out_dir=tmp_path / "o", observers=[Interrupt()])
    meta = json.loads((tmp_path / "o" / "scenario.json").read_text())
    assert meta["status"] == "failed" and meta["error"] == "interrupted at t = 1.0 s"
    assert meta["rows"] == 1001 and len(closes) == 3
