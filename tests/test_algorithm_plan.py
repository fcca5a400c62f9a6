"""The algorithm runs what it is handed (algorithm.Plan, docs/orchestrator.md): the bus's
stages and lines, the recorder's first row and lines, the failure's message; it returns
a Failure for a failed step and turns back to neither the bus nor the recorder."""
from __future__ import annotations

from functools import partial

import pytest
from orch_helpers import write_scenario

pytest_plugins = ("orch_support",)  # the test_fmus fixture

from orchestrator import algorithm
from orchestrator.algorithm import Plan, simulate
from orchestrator.connections import Bus
from orchestrator.interface import wire
from orchestrator.run_observers import Recorder
from orchestrator.scenario_file import read_scenario

SCENARIO = """
[experiment]
stop = 0.01
step = 0.001
[components.f]
fmu = "@FaultInjector@"
parameters = {{ t_fail = 0.005, mode = {mode} }}
[sources]
"f.u" = 1.0
"""


def _run(tmp_path, test_fmus, mode: int):
    w = wire(read_scenario(write_scenario(tmp_path, test_fmus, SCENARIO.format(mode=mode))))
    bus = Bus(w)
    env: dict = {}
    stages, tail = bus.stages(env), bus.source_lines(env) + bus.finite_check_lines(env)
    rec = Recorder(bus.record_columns, bus.record_slots, w.scenario.experiment.n_steps, 1)
    seen = []
    plan = Plan(stages, tail + rec.kernel_lines(bus.out, env), env, first_row=partial(rec.first_row, bus.out),
                explain=lambda f: seen.append(f) or f"explained {f.call} at step {f.k}")
    return simulate(w, plan), rec, seen


@pytest.mark.parametrize("mode, index, call, label", [(1, 0, "fmi2DoStep", "fmi2Error"),
                                                      (2, -1, "non-finite", "")])
def test_a_failed_step_comes_back_as_a_failure_explained_by_the_plan(tmp_path, test_fmus, mode, index, call, label):
    out, rec, seen = _run(tmp_path, test_fmus, mode)
    f = out.failure
    assert (out.status, out.error) == ("failed", f"explained {call} at step 4")
    assert seen == [f] and (f.index, f.call, f.k, f.label) == (index, call, 4, label)
    assert out.steps_done == 4 and out.rows == 5          # t_0 and the 4 steps before the failure
    assert rec.n == 1                                      # the master keeps the rows (Recorder.close)
    rec.close(out.rows, None)
    assert rec.n == 5 and list(rec.steps[:5]) == [0, 1, 2, 3, 4]


def test_the_algorithm_imports_no_bus_and_no_recorder():
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(algorithm))
    imported = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert ("connections", "Stage") in imported and ("run_observers", "Observer") in imported
    assert not {name for mod, name in imported if mod in ("connections", "run_observers")} - {"Stage", "Observer"}
    used = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert not used & {"Bus", "Recorder", "to_fmu"}
