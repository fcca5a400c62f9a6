"""The scenario reader's two passes (docs/orchestrator.md, "One path from the file to the CSV"):
every value checked alone first, then how they fit together."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from orchestrator.scenario import ScenarioError
from orchestrator.scenario_file import parse_scenario
from orchestrator.scenario_values import decode_toml, read_document

GOOD = """
[experiment]
stop = "20 ms"
step = "1 ms"
ordering = "jacobi"
[components.g]
fmu = "g.fmu"
parameters = { k = "90 deg", n = 3 }
[sources]
"g.u" = { type = "table", times = ["0 ms", "10 ms"], values = ["0 deg", "180 deg"] }
"""


def test_the_value_pass_gives_typed_si_values_and_no_grid(tmp_path):
    path = tmp_path / "s.toml"
    v = read_document(decode_toml(GOOD, path), path)
    assert (v.experiment.stop, v.experiment.step, v.experiment.ordering) == (0.02, 0.001, "jacobi")
    assert not hasattr(v.experiment, "n_steps")           # the grid is the second pass's
    assert v.components["g"].fmu == tmp_path.resolve() / "g.fmu"
    assert v.components["g"].parameters["k"].value == math.pi / 2
    src = v.sources[0]
    assert (src.target, src.times, src.unit) == (("g", "u"), [0.0, 0.01], "rad")
    assert src.values == [0.0, math.pi]


def test_the_grid_is_checked_after_every_value(tmp_path):
    path = tmp_path / "s.toml"
    bad_step = GOOD.replace('step = "1 ms"', "step = 0")
    with pytest.raises(ScenarioError, match=r"experiment\.step.*must be > 0"):
        parse_scenario(bad_step, path)
    # with a value error further down as well, the value error is the one reported
    both = bad_step.replace("n = 3 }", "n = 3 }\ncolour = 1")
    with pytest.raises(ScenarioError, match=r"components\.g\.colour.*unknown key") as exc:
        parse_scenario(both, path)
    assert "must be > 0" not in str(exc.value)


def test_the_second_pass_gives_the_grid_and_checks_the_names(tmp_path):
    sc = parse_scenario(GOOD, Path(tmp_path / "s.toml"))
    assert sc.experiment.n_steps == 20
    with pytest.raises(ScenarioError, match=r"sources\.\"h\.u\".*unknown component 'h'"):
        parse_scenario(GOOD.replace('"g.u" =', '"h.u" ='), tmp_path / "s.toml")
