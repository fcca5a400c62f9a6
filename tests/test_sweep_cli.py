"""slfm sweep on the command line: table, summary and figure, one-line errors,
a row reproduced by `slfm run`, overrides, an unreachable scheduler, Ctrl-C."""
from __future__ import annotations

import csv
import io
import subprocess
import sys

import numpy as np
import pytest
from sweep_helpers import ROOT, slfm, slfm_command

from orchestrator.scenario import ScenarioError
from orchestrator.sweep import load_design, run_sweep

pytest_plugins = ("sweep_support",)

# runs of the interrupted sweep: enough that two workers are still busy when the
# signal follows the first finished row (each run takes a tenth of a second or more)
N_CTRL_C = 12


@pytest.fixture(scope="module", autouse=True)
def unreachable_scheduler(short_soft, tmp_path_factory):
    """`slfm sweep --scheduler` at an address where nothing listens, started with the
    module: Dask gives up on the address after its 10 s connect timeout, which passes
    while the other tests of this file run (test_cli_unreachable_scheduler_is_one_line
    reads what it said)."""
    p = subprocess.Popen(slfm_command("sweep", short_soft, "--grid", "ttarc.Gamma=0.3", "--scheduler",
                                      "tcp://127.0.0.1:9", "--out",
                                      tmp_path_factory.mktemp("unreachable") / "o"), cwd=ROOT, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    yield p
    if p.poll() is None:
        p.kill()
    p.communicate()


def test_cli_sweep_writes_table_summary_and_figure(short_soft, tmp_path):
    f = tmp_path / "map.toml"
    f.write_text(f'[sweep]\nscenario = "{short_soft}"\n[sweep.grid]\n"ttarc.Gamma" = [0.3, 0.5]\n'
                 '"ttarc.p_fd" = [-20.0, -30.0]\n[[sweep.plot]]\nkind = "heatmap"\nx = "ttarc.p_fd"\n'
                 'y = "ttarc.Gamma"\nvalues = ["tracking_rms"]\n')
    p = slfm("sweep", f, "--out", tmp_path / "o", "--workers", "2", "--quiet")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o" / "table.csv").read_text().count("\n") == 5
    assert (tmp_path / "o" / "heatmap.png").stat().st_size > 10_000
    summary = (tmp_path / "o" / "summary.md").read_text()
    assert "| ttarc.Gamma \\ ttarc.p_fd | -30 | -20 |" in summary   # axes in numeric order


@pytest.mark.parametrize("args, message", [
    (["--grid", "ttarc.Gamma=0.3", "--workers", "2", "--dask-local", "2"], "--workers and --dask-local: give one executor"),
    (["--grid", "ttarc.Gama=0.3"], "did you mean 'Gamma'"),
    (["--vary", "plant.m_p=uniform:0,1"], "vary factors need samples >= 1"),
    (["--grid", "ttarc.Gamma=0.3", "--reproduce", "5"], "--reproduce 5: the sweep has runs 0 .. 0"),
])
def test_cli_errors_are_one_line(short_soft, args, message):
    p = slfm("sweep", short_soft, *args)
    assert p.returncode == 2
    assert message in p.stderr and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_cli_run_reproduces_a_row(short_soft, tmp_path):
    d, sc = load_design(short_soft, grid=["plant.m_p=0.02"], vary=["plant.EI*=uniform:0.9,1.1"], samples=1)
    res = run_sweep(d, sc, tmp_path / "r", workers=1)
    line = slfm("sweep", short_soft, "--grid", "plant.m_p=0.02", "--vary", "plant.EI*=uniform:0.9,1.1",
                "--samples", "1", "--reproduce", "0").stdout.strip()
    args = line.split()[2:]
    p = slfm("run", *args, "--out", tmp_path / "alone", "--quiet")
    assert p.returncode == 0, p.stderr
    rows = list(csv.reader(io.StringIO((tmp_path / "alone" / "short_soft.csv").read_text())))
    e_r = np.array([float(r[rows[0].index("ttarc.e_r")]) for r in rows[1:]])
    assert repr(float(np.sqrt(np.mean(e_r**2)))) == res.rows[0]["tracking_rms"]


def test_scale_and_seed_overrides(short_soft):
    from orchestrator.scenario_file import load_scenario

    sc = load_scenario(short_soft, {"scale": {"plant.env_K_e": 1.5}, "seed": 77})
    src = next(s for s in sc.sources if s.target == ("plant", "env_K_e"))
    assert src.values == [0.0, 3.0, 0.0, 3.0, 0.0]
    assert sc.experiment.seed == 77 and sc.overrides.seed == 77
    with pytest.raises(ScenarioError, match=r"--scale plant.theta: .*no source drives plant.theta.*sources drive: "):
        load_scenario(short_soft, {"scale": {"plant.theta": 2}})
    with pytest.raises(ScenarioError, match=r"--seed: seed = -3: must be an integer in 0 .. 2\*\*31-1"):
        load_scenario(short_soft, {"seed": -3})
    p = slfm("run", short_soft, "--scale", "plant.env_K_e=x2")
    assert p.returncode == 2 and "a scale factor must be a number" in p.stderr


def test_cli_ctrl_c_keeps_the_finished_runs_and_resumes(short_soft, tmp_path):
    """A real SIGINT to the whole process group (as a terminal's Ctrl-C): exit 130, one line,
    the finished runs in the table; the same command then computes only the rest."""
    import os
    import signal
    import time

    out = tmp_path / "int"
    args = [sys.executable, "-m", "orchestrator.cli", "sweep", str(short_soft), "--grid",
            f"ttarc.Gamma=linspace:0.3,0.7,{N_CTRL_C}", "--out", str(out), "--workers", "2", "--quiet"]
    # a shell's background job ignores SIGINT, and Python keeps it ignored: restore it
    p = subprocess.Popen(args, cwd=ROOT, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: (os.setsid(), signal.signal(signal.SIGINT, signal.SIG_DFL)))
    table = out / "table.csv"
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and not (table.exists() and table.read_text().count("\n") >= 2):
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 130, err
    assert "sweep interrupted; the table keeps every finished run" in err and len(err.strip().splitlines()) == 1
    n = table.read_text().count("\n") - 1
    assert 1 <= n < N_CTRL_C
    again = slfm(*args[3:])
    assert again.returncode == 0, again.stderr
    assert table.read_text().count("\n") - 1 == N_CTRL_C


def test_cli_unreachable_scheduler_is_one_line(unreachable_scheduler):
    err = unreachable_scheduler.communicate(timeout=300)[1]
    assert unreachable_scheduler.returncode == 2, err
    assert "--scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler" in err
    assert len(err.strip().splitlines()) == 1
