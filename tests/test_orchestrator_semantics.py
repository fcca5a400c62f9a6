"""Co-simulation semantics of the master, value by value, with the test FMUs."""
from __future__ import annotations

import numpy as np
import pytest
from orch_helpers import chain, write_scenario

pytest_plugins = ("orch_support",)  # the test_fmus fixture

from orchestrator.api import run_scenario
from orchestrator.results import read_csv
from orchestrator.signals import grid_time, time_grid


def test_grid_is_exact_over_a_million_steps():
    t0, h, n = 0.25, 1e-3, 10**6
    t = time_grid(t0, h, n)
    k = np.arange(n + 1)
    assert t.shape == (n + 1,)
    assert np.array_equal(t, t0 + k.astype(np.float64) * h)   # multiplied, never accumulated
    for kk in (0, 1, 12345, 999_999, 10**6):
        assert grid_time(t0, h, kk) == t[kk]
    assert t[-1] == t0 + 1000.0                                 # 0.25 + 10^6 * 1e-3 exactly
    acc = np.cumsum(np.full(n, h))                              # what t += h would give
    assert abs(acc[-1] - 1000.0) > 1e-10                        # (drift the grid avoids)


def test_recorded_times_are_the_grid(test_fmus, tmp_path):
    sc = write_scenario(tmp_path, test_fmus, chain(stop=3.0, step=1e-3))
    r = run_scenario(sc)
    assert r.status == "ok"
    k = np.arange(3001)
    assert np.array_equal(r.data["time"], 0.0 + k * 1e-3)
    assert r.data["time"][-1] == 3000 * 1e-3


def test_gauss_seidel_chain_values(test_fmus, tmp_path):
    h = 1e-3
    r = run_scenario(write_scenario(tmp_path, test_fmus, chain("gauss-seidel")))
    d = r.data
    k = np.arange(11)
    integ = 1.0 + k * h           # y0 = 1, u = 1; exact for a held input up to rounding
    np.testing.assert_allclose(d["integ.y"], integ, rtol=0, atol=1e-14)
    # each gain sees its upstream's output at the same communication point
    np.testing.assert_array_equal(d["g1.y"], 2.0 * d["integ.y"])
    np.testing.assert_array_equal(d["g2.y"], 3.0 * d["g1.y"])
    assert r.meta["experiment"]["order"] == ["integ", "g1", "g2"]
    assert r.meta["experiment"]["delayed_connections"] == []


def test_jacobi_chain_values(test_fmus, tmp_path):
    r = run_scenario(write_scenario(tmp_path, test_fmus, chain("jacobi")))
    d = r.data
    # t = 0: consistent initial exchange, the same for both orderings
    assert (d["integ.y"][0], d["g1.y"][0], d["g2.y"][0]) == (1.0, 2.0, 6.0)
    # every input uses the outputs of the previous communication point
    np.testing.assert_array_equal(d["g1.y"][1:], 2.0 * d["integ.y"][:-1])
    np.testing.assert_array_equal(d["g2.y"][1:], 3.0 * d["g1.y"][:-1])
    assert d["g2.y"][1] == 6.0 and d["g2.y"][2] == 6.0
    assert r.meta["experiment"]["delayed_connections"] == "all"


def test_initial_exchange_is_consistent_at_t0(test_fmus, tmp_path):
    for ordering in ("gauss-seidel", "jacobi"):
        r = run_scenario(write_scenario(tmp_path, test_fmus, chain(ordering)))
        assert (r.data["integ.y"][0], r.data["g1.y"][0], r.data["g2.y"][0]) == (1.0, 2.0, 6.0)


LOOP = """
[experiment]
stop = 0.005
step = 0.001
{order}

[components.d]
fmu = "@UnitDelay@"
parameters = {{ y0 = 1.0 }}

[components.g]
fmu = "@Gain@"
parameters = {{ k = 2.0 }}
start = {{ u = 0.5 }}

[[connections]]
from = "d.y"
to = "g.u"

[[connections]]
from = "g.y"
to = "d.u"
"""


def test_feedback_loop_delay_depends_on_order(test_fmus, tmp_path):
    # order d -> g: g sees d at t_{k+1}, d sees g at t_k (the one delayed connection)
    r = run_scenario(write_scenario(tmp_path, test_fmus, LOOP.format(order='order = ["d", "g"]')))
    d, g = r.data["d.y"], r.data["g.y"]
    assert list(d) == [1, 2, 4, 8, 16, 32] and list(g) == [2, 4, 8, 16, 32, 64]
    assert r.meta["experiment"]["delayed_connections"] == ["g.y -> d.u"]
    # order g -> d: the loop is closed at g, whose input keeps its start value at t0
    r = run_scenario(write_scenario(tmp_path, test_fmus, LOOP.format(order='order = ["g", "d"]')))
    d, g = r.data["d.y"], r.data["g.y"]
    assert g[0] == 1.0            # 2 * start value 0.5: the loop input lags at t0
    # g steps first with d(t_k); d then holds g(t_{k+1}) over its step
    assert list(d) == [1, 2, 4, 8, 16, 32] and list(g) == [1, 2, 4, 8, 16, 32]
    assert r.meta["experiment"]["delayed_connections"] == ["d.y -> g.u"]


SOURCES = """
[experiment]
stop = 0.01
step = 0.001

[components.a]
fmu = "@Gain@"
[components.b]
fmu = "@Gain@"
[components.c]
fmu = "@Gain@"
[components.e]
fmu = "@Gain@"

[sources]
"a.u" = {{ type = "step", time = 0.003, before = 1.0, after = 5.0 }}
"b.u" = {{ type = "table", times = [0.0, 0.002, 0.005], values = [1.0, 2.0, 3.0] }}
"c.u" = {{ type = "csv", file = "u.csv", interpolation = "linear" }}
"e.u" = "50 %"

[record]
variables = ["*.*", "a.u", "c.u"]
decimation = {dec}
"""


def test_sources_on_the_grid(test_fmus, tmp_path):
    (tmp_path / "u.csv").write_text("time,value\n0.0,0.0\n0.01,10.0\n")
    r = run_scenario(write_scenario(tmp_path, test_fmus, SOURCES.format(dec=1)))
    d = r.data
    # a gain's output at t_{k+1} is k*u held over [t_k, t_{k+1}], the source sampled at t_k
    assert list(d["a.u"]) == [1, 1, 1, 5, 5, 5, 5, 5, 5, 5, 5]
    assert list(d["a.y"]) == [1, 1, 1, 1, 5, 5, 5, 5, 5, 5, 5]
    assert list(d["b.y"]) == [1, 1, 1, 2, 2, 2, 3, 3, 3, 3, 3]
    np.testing.assert_allclose(d["c.u"], np.arange(11) * 1.0, atol=1e-12)
    assert np.all(d["e.y"] == 0.5)
    assert r.columns == ["time", "a.y", "b.y", "c.y", "e.y", "a.u", "c.u"]


def test_decimation_and_csv_roundtrip(test_fmus, tmp_path):
    (tmp_path / "u.csv").write_text("time,value\n0.0,0.0\n0.01,10.0\n")
    r = run_scenario(write_scenario(tmp_path, test_fmus, SOURCES.format(dec=3)), out_dir=tmp_path / "out")
    assert list(r.data["time"]) == [k * 1e-3 for k in (0, 3, 6, 9)]
    back = read_csv(r.files["csv"])
    assert back.dtype.names == r.data.dtype.names
    for name in r.data.dtype.names:
        assert np.array_equal(back[name], r.data[name])
    assert r.meta["rows"] == 4 and r.meta["status"] == "ok"


SEEDED = """
[experiment]
stop = 0.002
step = 0.001
seed = 42

[components.i1]
fmu = "@Integrator@"
[components.i2]
fmu = "@Integrator@"
parameters = {{ seed = 7 }}
[components.f]
fmu = "@FaultInjector@"
parameters = {{ mode = 0 }}

[[connections]]
from = "i1.steps"
to = "f.flag"

[record]
variables = ["i1.steps", "f.flag"]
"""


def test_seed_and_integer_connection(test_fmus, tmp_path):
    r = run_scenario(write_scenario(tmp_path, test_fmus, SEEDED.format()))
    comps = r.meta["components"]
    assert comps["i1"]["parameters"]["seed"] == 42      # the experiment's seed
    assert comps["i2"]["parameters"]["seed"] == 7       # set explicitly: kept
    assert "seed" not in comps["f"]["parameters"]
    assert list(r.data["i1.steps"]) == [0, 1, 2]
    assert list(r.data["f.flag"]) == [0, 1, 2]


@pytest.mark.parametrize("override", [{"param": {"g1.k": 5}}, {"param": {"g1.k": "5"}}])
def test_param_override(test_fmus, tmp_path, override):
    r = run_scenario(write_scenario(tmp_path, test_fmus, chain()), override)
    assert r.data["g1.y"][0] == 5.0 and r.meta["components"]["g1"]["parameters"]["k"] == 5.0


def test_record_patterns(test_fmus, tmp_path):
    text = chain().replace('variables = ["integ.y", "g1.y", "g2.y"]', 'variables = ["g*.y", "*.steps", "g1.u", "integ.*"]')
    r = run_scenario(write_scenario(tmp_path, test_fmus, text))
    assert r.columns == ["time", "g1.y", "g2.y", "integ.steps", "g1.u", "integ.y"]


def test_record_pattern_matching_nothing(test_fmus, tmp_path):
    from orchestrator.scenario import ScenarioError

    text = chain().replace('variables = ["integ.y", "g1.y", "g2.y"]', 'variables = ["g*.zz*"]')
    with pytest.raises(ScenarioError, match=r"record.variables\[0\] = 'g\*.zz\*': matches no output"):
        run_scenario(write_scenario(tmp_path, test_fmus, text))
