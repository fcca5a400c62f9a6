"""slfm sweep: designs and seeds, the table, resume, failures, reused instances
(the executors: test_sweep_executors.py; the command line: test_sweep_cli.py).

The closed-loop sweeps run paper_soft cut to 1.2 s (sweep_support.py).
"""
from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from orch_helpers import write_scenario
from sweep_helpers import ROOT, eight_runs, table_without_wall

from orchestrator.scenario import ScenarioError
from orchestrator.sweep import SweepObserver, load_design, run_seed, run_sweep
from orchestrator.sweep.design import parse_grid, parse_vary

pytest_plugins = ("orch_support", "sweep_support")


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
