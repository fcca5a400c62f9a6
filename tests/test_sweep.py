"""slfm sweep: designs and seeds, executors, the table, resume, failures, reproduction.

The closed-loop sweeps run paper_soft cut to 1.2 s (the FMUs, connections and
noise of the paper scenario; 1200 steps a run) so a test sweep takes seconds.
"""
from __future__ import annotations

import csv
import io
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from orch_helpers import write_scenario

from orchestrator.cli_text import run_line
from orchestrator.scenario import ScenarioError
from orchestrator.sweep import SweepObserver, load_design, reproduce, run_seed, run_sweep
from orchestrator.sweep.design import parse_grid, parse_vary

pytest_plugins = ("orch_support",)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def short_soft(tmp_path_factory) -> Path:
    """paper_soft cut to 1.2 s, its FMU paths absolute."""
    from conftest import fmu_file

    fmu_file("TTARC")  # builds the FMUs if stale
    text = (ROOT / "scenarios" / "paper_soft.toml").read_text()
    text = text.replace("stop = 14.0", "stop = 1.2").replace('"../fmus/', f'"{ROOT / "fmus"}/')
    p = tmp_path_factory.mktemp("sweep") / "short_soft.toml"
    p.write_text(text)
    return p


def eight_runs(path: Path):
    """8 runs: Gamma 0.3 / 0.5, 4 Monte Carlo samples of EI (factor) and payload."""
    return load_design(path, grid=["ttarc.Gamma=0.3,0.5"], vary=["plant.EI*=uniform:0.8,1.2", "plant.m_p=uniform:0,0.05"],
                       samples=4, seed=5)


def table_without_wall(path: Path) -> list[list[str]]:
    rows = list(csv.reader(io.StringIO(path.read_text())))
    assert rows[0][-1] == "wall_time_s"
    return [r[:-1] for r in rows]


# ---------------------------------------------------------------------------
# the design: grammar, seeds, values
# ---------------------------------------------------------------------------

def test_seeds_depend_on_the_sweep_seed_and_the_index_only(short_soft):
    d, _ = eight_runs(short_soft)
    runs = d.runs()
    assert [r.index for r in runs] == list(range(8))
    assert len({r.seed for r in runs}) == 8
    assert all(0 <= r.seed < 2**31 for r in runs)
    assert runs[3].seed == run_seed(5, 3)
    # the same samples at both grid points (paired), different run seeds
    assert runs[1].values["plant.m_p"] == runs[5].values["plant.m_p"]
    assert runs[1].seed != runs[5].seed
    # more samples keep the draws of the first ones; another sweep seed changes them
    more, _ = load_design(short_soft, grid=["ttarc.Gamma=0.3"], vary=["plant.EI*=uniform:0.8,1.2",
                                                                      "plant.m_p=uniform:0,0.05"], samples=9, seed=5)
    assert [r.values for r in more.runs()[:4]] == [r.values for r in runs[:4]]
    other, _ = load_design(short_soft, vary=["plant.m_p=uniform:0,0.05"], samples=4, seed=6)
    assert other.runs()[0].values["plant.m_p"] != runs[0].values["plant.m_p"]


def test_a_factor_multiplies_the_base_value(short_soft):
    d, _ = load_design(short_soft, grid=["plant.EI*=0.5,2", "imp.K_d*=2"])
    runs = d.runs()
    assert [r.values["plant.EI"] for r in runs] == [0.1036 * 0.5, 0.1036 * 2]   # the FMU's default EI
    assert runs[0].values["imp.K_d"] == 10.0                                       # the scenario's "5 N/m"
    assert runs[0].overrides.param == {"plant.EI": 0.1036 * 0.5, "imp.K_d": 10.0}


def test_a_source_driven_input_is_scaled(short_soft):
    d, _ = load_design(short_soft, grid=["plant.env_K_e*=1.5"])
    assert d.runs()[0].overrides.scale == {"plant.env_K_e": 1.5}
    with pytest.raises(ScenarioError, match=r"plant.env_K_e is driven by a source.*plant.env_K_e\*="):
        load_design(short_soft, grid=["plant.env_K_e=3"])


@pytest.mark.parametrize("grid, vary, message", [
    (["ttarc.Gama=0.3"], None, r"--grid: ttarc.Gama = '0.3': TTARC.fmu has no variable 'Gama'; did you mean 'Gamma'"),
    (["ctrl.Gamma=0.3"], None, r"unknown component 'ctrl'"),
    (["ttarc.Gamma"], None, r"--grid = 'ttarc.Gamma': expected component.variable=SPEC"),
    (["ttarc.Gamma=linspace:0,1"], None, r"linspace takes three values"),
    (["ttarc.Gamma*=a,b"], None, r"factors must be finite numbers"),
    (["plant.theta=1"], None, r"'theta' as an output, not a parameter"),
    (["ttarc.adapt_on*=2"], None, r"ttarc.adapt_on is Integer: a factor applies to a Real parameter"),
    (None, ["plant.m_p=uniform:0.05,0"], r"uniform needs low < high"),
    (None, ["plant.m_p=gauss:0,1"], r"unknown distribution 'gauss'"),
    (["plant.m_p=0,0.01"], ["plant.m_p=uniform:0,0.05"], r"both a grid and a vary factor"),
])
def test_bad_designs_name_the_flag_and_the_value(short_soft, grid, vary, message):
    with pytest.raises(ScenarioError, match=message):
        load_design(short_soft, grid=grid, vary=vary, samples=2 if vary else None)


def test_a_sweep_file_with_a_bad_key_is_named(tmp_path, short_soft):
    f = tmp_path / "s.toml"
    f.write_text(f'[sweep]\nscenario = "{short_soft}"\nsample = 3\n[sweep.grid]\n"ttarc.Gamma" = [0.3]\n')
    with pytest.raises(ScenarioError, match=r"s.toml: sweep.sample = 3: unknown key; did you mean 'samples'"):
        load_design(f)
    f.write_text('[sweep]\n[sweep.grid]\n"ttarc.Gamma" = [0.3]\n')
    with pytest.raises(ScenarioError, match=r"sweep.scenario.*names its base scenario"):
        load_design(f)


def test_the_shipped_sweep_files_load():
    for name, n in (("gamma_pfd", 144), ("robust_soft", 200), ("robust_stiff", 200)):
        d, _ = load_design(ROOT / "scenarios" / "sweeps" / f"{name}.toml")
        assert d.n_runs == n and len(d.runs()) == n and d.plots


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=6))
def test_grid_values_survive_the_command_line(values):
    """What the table and the reproduce command print (repr) reads back to the same floats."""
    f = parse_grid("a.b", ",".join(repr(v) for v in values), "--grid", "a.b")
    assert f.values == values


@settings(max_examples=40, deadline=None)
@given(st.floats(-10, 10), st.floats(0.001, 10), st.integers(0, 2**31 - 1))
def test_uniform_draws_stay_in_their_bounds(a, w, seed):
    f = parse_vary("a.b", f"uniform:{a!r},{a + w!r}", "--vary", "a.b")
    rng = np.random.default_rng(seed)
    assert all(a <= f.draw(rng) <= a + w for _ in range(20))


# ---------------------------------------------------------------------------
# executors: the same table from 1 and 2 local workers and a Dask LocalCluster
# ---------------------------------------------------------------------------

def test_the_same_sweep_gives_the_same_table_on_every_executor(short_soft, tmp_path):
    d, sc = eight_runs(short_soft)
    one = run_sweep(d, sc, tmp_path / "w1", workers=1)
    two = run_sweep(d, sc, tmp_path / "w2", workers=2)
    dask = run_sweep(d, sc, tmp_path / "dask", executor="dask", workers=2)
    assert (one.n_computed, two.n_computed, dask.n_computed) == (8, 8, 8)
    assert "local Dask cluster of 2 workers" in dask.executor
    ref = table_without_wall(one.table)
    assert len(ref) == 9 and all(r[ref[0].index("status")] == "ok" for r in ref[1:])
    assert table_without_wall(two.table) == ref
    assert table_without_wall(dask.table) == ref
    # and the runs differ from each other (a table of copies would also be identical)
    col = ref[0].index("tracking_rms")
    assert len({r[col] for r in ref[1:]}) == 8


# ---------------------------------------------------------------------------
# resume, failures, reproduction
# ---------------------------------------------------------------------------

class StopAfter(SweepObserver):
    def __init__(self, n: int):
        self.n, self.seen = n, 0

    def row(self, row: dict) -> None:
        self.seen += 1
        if self.seen == self.n:
            raise KeyboardInterrupt("test: stop the sweep")


def test_an_interrupted_sweep_resumes_without_recomputing(short_soft, tmp_path):
    d, sc = eight_runs(short_soft)
    out = tmp_path / "resume"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(d, sc, out, workers=2, observers=[StopAfter(3)])
    before = {r[0]: r for r in list(csv.reader(io.StringIO((out / "table.csv").read_text())))[1:]}
    assert len(before) >= 3
    res = run_sweep(d, sc, out, workers=2)
    assert res.n_computed == 8 - len(before) and res.n_from_table == len(before)
    after = {r[0]: r for r in list(csv.reader(io.StringIO(res.table.read_text())))[1:]}
    assert sorted(after, key=int) == [str(i) for i in range(8)]
    for i, row in before.items():
        assert after[i] == row          # wall time included: the row was not computed again
    # a complete table: nothing left to compute
    again = run_sweep(d, sc, out, workers=1)
    assert again.n_computed == 0 and again.n_from_table == 8


def test_a_torn_last_line_is_computed_again(short_soft, tmp_path):
    d, sc = load_design(short_soft, grid=["ttarc.Gamma=0.3,0.4,0.5"])
    out = tmp_path / "torn"
    first = run_sweep(d, sc, out, workers=1)
    text = first.table.read_text()
    first.table.write_text(text[: text.rstrip("\n").rfind("\n") + 1] + text.rstrip("\n").splitlines()[-1][:25])
    res = run_sweep(d, sc, out, workers=1)
    assert res.n_computed == 1 and res.n_from_table == 2
    assert table_without_wall(res.table) == table_without_wall(first.table)


def test_a_different_sweep_in_the_same_directory_is_refused(short_soft, tmp_path):
    d, sc = load_design(short_soft, grid=["ttarc.Gamma=0.3"])
    run_sweep(d, sc, tmp_path / "x", workers=1)
    d2, sc2 = load_design(short_soft, grid=["ttarc.Gamma=0.4"])
    with pytest.raises(ScenarioError, match=r"sweep.json: fingerprint = 'grid': this directory holds a different sweep"):
        run_sweep(d2, sc2, tmp_path / "x", workers=1)
    assert run_sweep(d2, sc2, tmp_path / "x", workers=1, fresh=True).n_computed == 1


def test_failing_runs_are_rows_and_the_others_finish(short_soft, tmp_path):
    d, sc = load_design(short_soft, grid=["plant.EI=0.1036,-1,0.09"])
    res = run_sweep(d, sc, tmp_path / "fail", workers=2)
    rows = [res.rows[i] for i in range(3)]
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "EI = -1.0 must be > 0" in rows[1]["error"] and rows[1]["tracking_rms"] in ("", "nan")
    assert math.isfinite(float(rows[2]["tracking_rms"]))
    assert res.n_failed == 1


def test_nan_and_a_dying_worker_are_recorded(test_fmus, tmp_path):
    """A NaN output fails its run; the runs lost with a worker that an FMU killed are
    run again one at a time, the killer is recorded, every other run finishes."""
    sc = write_scenario(tmp_path, test_fmus, """
        [experiment]
        stop = 0.05
        step = 0.001
        [components.f]
        fmu = "@FaultInjector@"
        parameters = { t_fail = 0.02, mode = 0 }
        [sources]
        "f.u" = 1.0
        [record]
        variables = ["f.y"]
        """)
    d, s = load_design(sc, grid=["f.mode=0,2,4,0"])
    res = run_sweep(d, s, tmp_path / "faults", workers=2)
    rows = [res.rows[i] for i in range(4)]
    assert [r["status"] for r in rows] == ["ok", "failed", "error", "ok"]
    assert "output y = nan at t = 0.02 s" in rows[1]["error"]
    assert rows[2]["error"] == "the worker process died during this run (run alone, after a first loss)"
    assert float(rows[0]["f.y:final"]) == 1.0 and float(rows[3]["t_end"]) == pytest.approx(0.05)


def test_a_run_reproduced_alone_equals_its_row(short_soft, tmp_path):
    from orchestrator.analysis.summary import paper_summary
    from orchestrator.sweep.table import cell

    d, sc = eight_runs(short_soft)
    res = run_sweep(d, sc, tmp_path / "repro", workers=2)
    for i in (2, 7):
        row = res.rows[i]
        alone = reproduce(d, i)                       # fresh FMUs, the recorded parameters and seed
        got = paper_summary(alone, n_windows=2)
        for k, v in got.items():
            assert cell(v) == row[k], (i, k)
        assert row["seed"] == str(d.runs()[i].seed)
        assert f"--seed {row['seed']}" in run_line(d.scenario, d.base_overrides, d.runs()[i].overrides)
        assert f"--param plant.EI={row['plant.EI']}" in run_line(d.scenario, d.base_overrides, d.runs()[i].overrides)


def test_reused_instances_give_the_runs_of_fresh_ones(short_soft):
    from orchestrator.api import run_scenario
    from orchestrator.slave_pool import ReusedSlaves

    ref = run_scenario(short_soft)
    for how in ("reset", "reinstantiate"):
        pool = ReusedSlaves(how)
        run_scenario(short_soft, param={"ttarc.Gamma": 0.3, "plant.m_p": 0.03}, slaves_from=pool)
        r = run_scenario(short_soft, slaves_from=pool)
        assert pool.created == 5 and pool.reused == 5
        for c in ref.data.dtype.names:
            assert np.array_equal(r.data[c], ref.data[c]), (how, c)
        pool.close()


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------

def slfm(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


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


def test_a_running_scheduler_and_per_run_files(short_soft, tmp_path):
    """--scheduler tcp://...: the Client-to-an-address path, on a cluster started here;
    --save-runs: each run's CSV and JSON beside the table."""
    import logging

    from distributed import LocalCluster

    d, sc = load_design(short_soft, grid=["ttarc.Gamma=0.3,0.5"])
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        res = run_sweep(d, sc, tmp_path / "remote", executor="dask", scheduler=cluster.scheduler_address,
                        save_runs=True)
    assert res.executor == f"Dask cluster at {cluster.scheduler_address} of 1 worker"
    assert [res.rows[i]["status"] for i in range(2)] == ["ok", "ok"]
    for i in range(2):
        files = sorted(p.name for p in (tmp_path / "remote" / "runs" / f"run_{i:05d}").iterdir())
        assert files == ["short_soft.csv", "short_soft.json"]
    local = run_sweep(d, sc, tmp_path / "local", workers=1)
    assert table_without_wall(local.table) == table_without_wall(res.table)


def test_cli_unreachable_scheduler_is_one_line(short_soft):
    p = slfm("sweep", short_soft, "--grid", "ttarc.Gamma=0.3", "--scheduler", "tcp://127.0.0.1:9")
    assert p.returncode == 2, p.stderr
    assert "--scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_cli_ctrl_c_keeps_the_finished_runs_and_resumes(short_soft, tmp_path):
    """A real SIGINT to the whole process group (as a terminal's Ctrl-C): exit 130, one line,
    the finished runs in the table; the same command then computes only the rest."""
    import os
    import signal
    import time

    out = tmp_path / "int"
    args = [sys.executable, "-m", "orchestrator.cli", "sweep", str(short_soft), "--grid",
            "ttarc.Gamma=linspace:0.3,0.7,24", "--out", str(out), "--workers", "2", "--quiet"]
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
    assert 1 <= n < 24
    again = slfm(*args[3:])
    assert again.returncode == 0, again.stderr
    assert table.read_text().count("\n") - 1 == 24
