"""slfm sweep's executors: the same table from 1 and 2 local workers, a Dask
LocalCluster and a running Dask scheduler; a run reproduced alone equals its row.
The eight-run sweep on two local workers is made once for this file."""
from __future__ import annotations

import pytest
from sweep_helpers import eight_runs, table_without_wall

from orchestrator.cli_text import run_line
from orchestrator.sweep import load_design, reproduce, run_sweep

pytest_plugins = ("sweep_support",)


@pytest.fixture(scope="module")
def two_workers(short_soft, tmp_path_factory):
    """The eight runs on a local pool of two processes: (design, scenario, sweep result)."""
    d, sc = eight_runs(short_soft)
    return d, sc, run_sweep(d, sc, tmp_path_factory.mktemp("w2"), workers=2)


def test_the_same_sweep_gives_the_same_table_on_every_executor(two_workers, tmp_path):
    d, sc, two = two_workers
    one = run_sweep(d, sc, tmp_path / "w1", workers=1)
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


def test_a_run_reproduced_alone_equals_its_row(two_workers):
    from orchestrator.analysis.summary import paper_summary
    from orchestrator.sweep.table import cell

    d, sc, res = two_workers
    for i in (2, 7):
        row = res.rows[i]
        alone = reproduce(d, i)                       # fresh FMUs, the recorded parameters and seed
        got = paper_summary(alone, n_windows=2)
        for k, v in got.items():
            assert cell(v) == row[k], (i, k)
        assert row["seed"] == str(d.runs()[i].seed)
        assert f"--seed {row['seed']}" in run_line(d.scenario, d.base_overrides, d.runs()[i].overrides)
        assert f"--param plant.EI={row['plant.EI']}" in run_line(d.scenario, d.base_overrides, d.runs()[i].overrides)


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
